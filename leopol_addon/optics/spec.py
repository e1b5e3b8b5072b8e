"""Optical constants of one surface, as every part of leopol passes them around."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import LeopolError

#: The per-material scattering models (:mod:`.models`): the paper's Priest–Meier pBRDF (its
#: optional diffuse term Lambertian), a Maxwell–Beard-type pBRDF (Beard–Maxwell volumetric term,
#: depolarizing) and a polarized-diffuse base as Mitsuba 3's ``pplastic`` (Baek et al. 2018).
MODELS: tuple[str, ...] = ("priest_meier", "maxwell_beard", "pplastic")
#: Largest Maxwell–Beard volumetric albedo ρv: the term ``2ρv/(cos θi + cos θr)`` has a
#: directional-hemispherical reflectance up to 4πρv (θi → 90°), so ρd + 4πρv <= 1 keeps energy.
VOLUME_ALBEDO_MAX = 1.0 / (4.0 * math.pi)

#: Smallest rms slope the model evaluates. Below it the Gaussian lobe is narrower than the Sun's
#: disc (angular radius 0.27° ≈ 0.0047 rad), so a smaller σ only trades accuracy for 0·∞ hazards.
SIGMA_FLOOR = 0.005


@dataclass(frozen=True)
class SurfaceOptics:
    """One modelled surface.

    n, k: refractive index n + ik as tabulated (k >= 0; for "pplastic" and the sub-surface
    terms of "maxwell_beard" the binder's index); sigma: rms facet slope (per axis,
    dimensionless, > 0); diffuse_albedo: albedo ρd in [0, 1] of the depolarizing diffuse term
    (Lambertian for "priest_meier", the Lambertian ρD of "maxwell_beard", the base's albedo of
    "pplastic"); model: one of :data:`MODELS`; volume_albedo: the Maxwell–Beard volumetric
    albedo ρv in [0, VOLUME_ALBEDO_MAX] with ρd + 4πρv <= 1 (0 for the other models);
    name: label for reports.
    """

    name: str
    n: float
    k: float
    sigma: float
    diffuse_albedo: float = 0.0
    model: str = "priest_meier"
    volume_albedo: float = 0.0

    def __post_init__(self) -> None:
        validate_optics(self.n, self.k, self.sigma, self.diffuse_albedo, where=self.name,
                        model=self.model, volume_albedo=self.volume_albedo)


def validate_optics(n: float, k: float, sigma: float, diffuse_albedo: float = 0.0,
                    where: str = "", model: str = "priest_meier",
                    volume_albedo: float = 0.0) -> None:
    """Raise :class:`LeopolError` naming the parameter if the constants are not physical."""
    tag = f" for {where}" if where else ""
    if model not in MODELS:
        raise LeopolError(f"model{tag} must be one of {', '.join(MODELS)} (got {model!r})")
    for label, value in (("n", n), ("k", k), ("sigma", sigma), ("diffuse_albedo", diffuse_albedo),
                         ("volume_albedo", volume_albedo)):
        if not math.isfinite(float(value)):
            raise LeopolError(f"{label}{tag} must be finite (got {value})")
    if n <= 0:
        raise LeopolError(f"n{tag} must be > 0 (got {n})")
    if k < 0:
        raise LeopolError(f"k{tag} must be >= 0 (got {k})")
    if sigma <= 0:
        raise LeopolError(f"sigma{tag} must be > 0 (got {sigma})")
    if not 0.0 <= diffuse_albedo <= 1.0:
        raise LeopolError(f"diffuse_albedo{tag} must be in [0, 1] (got {diffuse_albedo})")
    if volume_albedo < 0 or volume_albedo > VOLUME_ALBEDO_MAX * (1 + 1e-12):
        raise LeopolError(f"volume_albedo{tag} must be in [0, 1/(4π) = {VOLUME_ALBEDO_MAX:.5f}] "
                          f"(got {volume_albedo})")
    if volume_albedo > 0 and model != "maxwell_beard":
        raise LeopolError(f"volume_albedo{tag} is a Maxwell–Beard parameter: it needs model "
                          f"'maxwell_beard' (got model {model!r})")
    if diffuse_albedo + 4.0 * math.pi * volume_albedo > 1.0 + 1e-12:
        raise LeopolError(f"diffuse_albedo + 4π·volume_albedo{tag} must be <= 1 (got "
                          f"{diffuse_albedo} + {4.0 * math.pi * volume_albedo:.4f}): the "
                          "sub-surface terms would reflect more than they receive")


def effective_sigma(sigma: ArrayLike) -> NDArray[np.float64]:
    """The rms slope the model evaluates: ``max(σ, SIGMA_FLOOR)`` (element-wise). A σ below the
    floor is physics, not an error (a lobe narrower than the Sun's disc); callers that report
    the constants they used report this value."""
    return np.maximum(np.asarray(sigma, dtype=float), SIGMA_FLOOR)
