"""The scalar microfacet terms of the Priest–Meier pBRDF (physics.md §1, §3): the facet geometry
(β, α and validity), the Gaussian slope distribution D, Smith masking G1 for it, and their
product ``D·G / (4 cos θi cos θr)`` — each defined here once.

Directions: ``k_s`` from the surface toward the Sun, ``k_v`` toward the observer, ``normal`` the
macro-surface (geometric face) normal; unit (..., 3) arrays in one frame, any frame. Angles in
radians, cosines dimensionless, D in sr⁻¹ (per unit projected area: ∫ D cos α dω = 1).
σ is the per-axis rms facet slope; the model evaluates ``effective_sigma(σ)``
(:func:`~leopol_addon.optics.spec.effective_sigma`), the callers of the public pBRDF functions
need not clamp it.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _vec
from ._vec import Vec
from .special import erfcx

#: Floor of cos θi and cos θr in the 1/(4 cos θi cos θr) factor (grazing angles stay finite).
COS_FLOOR = 1e-6
#: A beam with n·k below this is on the horizon (cos 90° evaluates to 6e-17, not 0): masked.
HORIZON_COS = 1e-12
_SQRT_PI = float(np.sqrt(np.pi))


def slope_distribution(cos_alpha: ArrayLike, sigma: ArrayLike) -> NDArray[np.float64]:
    """Gaussian slope distribution per projected area, sr⁻¹ (physics.md §3; Beckmann with
    α_B = √2 σ): ``D = exp(-tan²α / 2σ²) / (2π σ² cos⁴α)``; 0 for cos α <= 0.

    cos_alpha: cos of the facet tilt (cos α > 1 is taken as 1); sigma > 0 as given (the pBRDF
    passes effective_sigma(σ)). tan²α/2σ² is evaluated as (1 - c²)/(2 (σc)²), finite for any
    σ > 0 and c in (0, 1]; where exp(-tan²α/2σ²) underflows D is 0.
    """
    c = np.minimum(np.asarray(cos_alpha, dtype=float), 1.0)
    sigma = np.asarray(sigma, dtype=float)
    ok = c > 0
    every = bool(np.all(ok))  # (the usual case: no masking needed)
    cs = c if every else np.where(ok, c, 1.0)
    c2 = cs * cs
    with np.errstate(over="ignore", under="ignore", divide="ignore", invalid="ignore"):
        sc = sigma * cs
        neg_expo = (c2 - 1.0) / (2.0 * (sc * sc))  # −tan²α / 2σ²
        sc2 = sc * cs  # σ c²
        d = np.exp(neg_expo) / (2.0 * np.pi * (sc2 * sc2))
    keep = neg_expo > -746.0
    return np.where(keep if every else ok & keep, d, 0.0)


def smith_g1(cos_theta: ArrayLike, sigma: ArrayLike) -> NDArray[np.float64]:
    """Smith masking for the Beckmann distribution with α_B = √2 σ (Walter et al. 2007):
    ``G1 = 1/(1 + Λ(a))``, ``a = cot θ / α_B``, ``Λ = (erf a - 1)/2 + exp(-a²)/(2a√π)``,
    evaluated as ``exp(-a²)·(1/(a√π) - erfcx(a))/2`` with the float64 Cody erfcx
    (:mod:`~leopol_addon.optics.special`). 1 at θ = 0, → 0 at grazing, 0 for cos θ <= 0;
    sigma > 0 as given."""
    c = np.clip(np.asarray(cos_theta, dtype=float), -1.0, 1.0)
    ok = c > 0
    cs = np.where(ok, c, 1.0)
    sin = np.sqrt(np.maximum(1.0 - cs * cs, 0.0))
    alpha_b = np.sqrt(2.0) * np.asarray(sigma, dtype=float)
    normal = sin == 0  # θ = 0: a = ∞, Λ = 0
    with np.errstate(divide="ignore", over="ignore", under="ignore", invalid="ignore"):
        a = cs / (alpha_b * np.where(normal, 1.0, sin))
        # a = 0 only where cot θ/α_B underflows: Λ = ∞, G1 = 0.
        tiny = a == 0
        a_safe = np.where(tiny | normal, 1.0, a)
        lam = 0.5 * np.exp(-a_safe * a_safe) * (1.0 / (a_safe * _SQRT_PI) - erfcx(a_safe))
        g1 = 1.0 / (1.0 + np.maximum(lam, 0.0))
    g1 = np.where(normal, 1.0, np.where(tiny, 0.0, g1))
    return np.where(ok, g1, 0.0)


@dataclass(frozen=True)
class FacetGeometry:
    """Per-sample geometry of the specular facet (arrays of the broadcast leading shape):
    ``cos_i = n·k_s``, ``cos_r = n·k_v``, ``cos_beta`` (local incidence angle, cos 2β =
    k_s·k_v), ``cos_alpha`` (facet tilt, h·n), ``valid`` (n·k_s and n·k_v above HORIZON_COS;
    None: all of them, the caller kept only those)."""

    cos_i: NDArray
    cos_r: NDArray
    cos_beta: NDArray
    cos_alpha: NDArray
    valid: NDArray | None


def facet_geometry(k_s: ArrayLike, k_v: ArrayLike, normal: ArrayLike) -> FacetGeometry:
    """β and α of the facet mirroring k_s into k_v, and its validity (unit (..., 3) arrays)."""
    return _facet_geometry(*(_vec.as_vec(v) for v in (k_s, k_v, normal)))


def _facet_geometry(k_s: Vec, k_v: Vec, normal: Vec) -> FacetGeometry:
    return facet_from_cosines(_vec.dot(k_s, normal), _vec.dot(k_v, normal), _vec.dot(k_s, k_v))


def half_vector(cos_2beta: ArrayLike) -> tuple[NDArray, NDArray]:
    """``|k_s + k_v| = √(2 + 2 k_s·k_v)`` and ``cos β = |k_s + k_v| / 2`` from ``k_s·k_v``:
    the part of the facet geometry that depends on the two directions alone."""
    hnorm = np.sqrt(2.0 + 2.0 * np.clip(cos_2beta, -1.0, 1.0))
    return hnorm, np.minimum(0.5 * hnorm, 1.0)


def facet_from_cosines(cos_i: NDArray, cos_r: NDArray, cos_2beta: NDArray | None = None, *,
                       half: tuple[NDArray, NDArray] | None = None,
                       all_valid: bool = False) -> FacetGeometry:
    """:class:`FacetGeometry` from ``n·k_s``, ``n·k_v`` and ``k_s·k_v`` (broadcast), or with
    ``half`` = :func:`half_vector` of ``k_s·k_v`` already evaluated (per pair): for a caller
    that has them already (one view direction per face and one source direction per node,
    :func:`~.models.surface_stokes_over_directions`). ``all_valid``: the caller kept only
    pairs with both cosines above HORIZON_COS (``valid`` None; the sum of the cosines is then
    > 0, and a ``half`` norm of 0 — k_s = −k_v to rounding — must be passed as inf, giving
    cos α = 0 as the checked path does)."""
    hnorm, cos_beta = half_vector(cos_2beta) if half is None else half
    if all_valid:
        if half is None:
            hnorm = np.where(hnorm > 0, hnorm, np.inf)
        cos_alpha = (cos_i + cos_r) / hnorm
        return FacetGeometry(cos_i, cos_r, cos_beta, np.minimum(cos_alpha, 1.0), None)
    pos = hnorm > 0
    cos_alpha = np.where(pos, (cos_i + cos_r) / np.where(pos, hnorm, 1.0), 0.0)
    valid = (cos_i > HORIZON_COS) & (cos_r > HORIZON_COS)
    return FacetGeometry(cos_i, cos_r, cos_beta, np.clip(cos_alpha, -1.0, 1.0), valid)


def microfacet_scale(geometry: FacetGeometry, sigma: ArrayLike, smith: bool = False,
                     g1_r: ArrayLike | None = None) -> NDArray[np.float64]:
    """The scalar factor of the specular pBRDF, sr⁻¹: ``D(α)·G / (4 cos θi cos θr)`` with
    ``G = G1(θi)·G1(θr)`` if ``smith`` else 1, the cosines floored at COS_FLOOR, and exactly 0
    where the geometry is not valid. sigma > 0 as given (pass effective_sigma(σ)).
    ``g1_r``: ``smith_g1(cos θr, σ)`` when the caller already has it (one value per face
    for many incident directions), else evaluated here."""
    g = geometry
    with np.errstate(over="ignore"):
        scale = slope_distribution(g.cos_alpha, sigma) / (
            4.0 * np.maximum(g.cos_i, COS_FLOOR) * np.maximum(g.cos_r, COS_FLOOR))
    if smith:
        scale = scale * smith_g1(g.cos_i, sigma) * (smith_g1(g.cos_r, sigma) if g1_r is None
                                                    else np.asarray(g1_r, dtype=float))
    return scale if g.valid is None else np.where(g.valid, scale, 0.0)
