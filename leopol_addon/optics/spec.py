"""Optical constants of one surface, as every part of leopol passes them around."""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import LeopolError

#: Smallest rms slope the model evaluates. Below it the Gaussian lobe is narrower than the Sun's
#: disc (angular radius 0.27° ≈ 0.0047 rad), so a smaller σ only trades accuracy for 0·∞ hazards.
SIGMA_FLOOR = 0.005


@dataclass(frozen=True)
class SurfaceOptics:
    """One modelled surface.

    n, k: refractive index n + ik as tabulated (k >= 0); sigma: rms facet slope (per axis,
    dimensionless, > 0); diffuse_albedo: Lambertian depolarizing albedo ρd in [0, 1];
    name: label for reports.
    """

    name: str
    n: float
    k: float
    sigma: float
    diffuse_albedo: float = 0.0

    def __post_init__(self) -> None:
        validate_optics(self.n, self.k, self.sigma, self.diffuse_albedo, where=self.name)


def validate_optics(n: float, k: float, sigma: float, diffuse_albedo: float = 0.0,
                    where: str = "") -> None:
    """Raise :class:`LeopolError` naming the parameter if the constants are not physical."""
    tag = f" for {where}" if where else ""
    for label, value in (("n", n), ("k", k), ("sigma", sigma), ("diffuse_albedo", diffuse_albedo)):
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


def effective_sigma(sigma: ArrayLike) -> NDArray[np.float64]:
    """The rms slope the model evaluates: ``max(σ, SIGMA_FLOOR)`` (element-wise). A σ below the
    floor is physics, not an error (a lobe narrower than the Sun's disc); callers that report
    the constants they used report this value."""
    return np.maximum(np.asarray(sigma, dtype=float), SIGMA_FLOOR)
