"""The Priest–Meier polarimetric microfacet BRDF (seed Eqs. 1–2; physics.md §1, §3, §4).

``f = D(α) · M_F / (4 cos θi cos θr)`` in sr⁻¹, where ``D`` is the Gaussian slope distribution
per projected area (Beckmann with α_B = √2 σ, normalised so that ∫ D cos α dω = 1) and ``M_F``
is the Fresnel Mueller matrix of the facet that mirrors ``k_s`` into ``k_v``, taken from the
facet's plane of incidence into the bases of the incident and reflected beams.

Directions: ``k_s`` points from the surface toward the Sun, ``k_v`` toward the observer, ``normal``
is the macro-surface (geometric face) normal; all unit (..., 3) arrays in one frame, any frame.
Beam bases: a basis (x, y) of a beam is right-handed with its propagation direction — the
incident beam propagates along ``-k_s`` (x × y = -k_s), the reflected one along ``k_v``
(x × y = k_v). The default bases are the paper's macro-surface s/p bases,
``s_in ∝ k_s × n``, ``p_in = -k_s × s_in``, ``s_out ∝ n × k_v``, ``p_out = k_v × s_out``
(for specular reflection they coincide with the facet's s/p bases).

Paper mode (the default) has no shadowing and no diffuse term. Options: Smith shadowing–masking
for the Beckmann distribution (uncorrelated, scalar) and a Lambertian depolarizing diffuse term
``ρd/π · diag(1, 0, 0, 0)``.

Guards (physics.md §7): facets with ``n·k_s <= 0`` or ``n·k_v <= 0`` give exactly 0 (masked;
"<= 0" means below :data:`HORIZON_COS`, so that θ = 90° given in degrees is on the horizon);
the ``1/(cos θi cos θr)`` denominators use ``max(cos, COS_FLOOR)``; σ is clamped to
:data:`~leopol_addon.optics.spec.SIGMA_FLOOR`; at exact backscatter the facet s-vector is any
vector ⟂ k_s (harmless: Rs = Rp there); where a macro basis is undefined (beam along the
normal) the facet basis is used instead (pass explicit bases, e.g. from :func:`pbrdf_angles`,
to pin it down).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import LeopolError
from .fresnel import fresnel_amplitudes, half_sum_diff_one_beta
from .spec import SIGMA_FLOOR

#: Floor of cos θi and cos θr in the 1/(4 cos θi cos θr) factor (grazing angles stay finite).
COS_FLOOR = 1e-6
#: A beam with n·k below this is on the horizon (cos 90° evaluates to 6e-17, not 0): masked.
HORIZON_COS = 1e-12
#: Below this |k_s × k_v| the plane of scattering is treated as undefined (backscatter).
_DEGENERATE = 1e-12
#: Rows per block of the trusted entry's common case (float temporaries of 64 kB).
_BLOCK = 8192

Shadowing = Literal["none", "smith"]
Basis = tuple[ArrayLike, ArrayLike]


@dataclass(frozen=True)
class PBRDFOptions:
    """Model options. ``shadowing``: "none" (paper) or "smith"; ``diffuse``: add the
    Lambertian depolarizing term with each surface's ``diffuse_albedo`` (off in paper mode)."""

    shadowing: Shadowing = "none"
    diffuse: bool = False

    def __post_init__(self) -> None:
        if self.shadowing not in ("none", "smith"):
            raise LeopolError(f"shadowing must be 'none' or 'smith' (got {self.shadowing!r})")


PAPER_MODE = PBRDFOptions()


# --------------------------------------------------------------------------- small vector maths
# Vectors are handled as tuples of three component arrays: contiguous element-wise products are
# several times faster than reductions over a trailing axis of length 3.
Vec = tuple[NDArray, NDArray, NDArray]


def _split3(v: NDArray) -> Vec:
    return v[..., 0], v[..., 1], v[..., 2]


def _dot(a: Vec, b: Vec) -> NDArray:
    return a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def _cross(a: Vec, b: Vec) -> Vec:
    return (a[1] * b[2] - a[2] * b[1], a[2] * b[0] - a[0] * b[2], a[0] * b[1] - a[1] * b[0])


def _neg(a: Vec) -> Vec:
    return (-a[0], -a[1], -a[2])


def _unit(v: Vec) -> tuple[Vec, NDArray]:
    """v/|v| and |v|; zero vectors stay zero."""
    norm = np.sqrt(_dot(v, v))
    inv = 1.0 / np.where(norm > 0, norm, 1.0)
    return (v[0] * inv, v[1] * inv, v[2] * inv), norm


def _select(mask: NDArray, a: Vec, b: Vec) -> Vec:
    return tuple(np.where(mask, x, y) for x, y in zip(a, b, strict=True))  # type: ignore[return-value]


def _any_perpendicular(k: Vec) -> Vec:
    """A unit vector ⟂ k (k unit)."""
    use_x = np.abs(k[0]) < 0.9
    one, zero = np.ones_like(k[0]), np.zeros_like(k[0])
    helper = (np.where(use_x, one, zero), np.where(use_x, zero, one), zero)
    return _unit(_cross(k, helper))[0]


def _normalised(name: str, v: ArrayLike) -> Vec:
    arr = np.asarray(v, dtype=float)
    if arr.shape[-1:] != (3,):
        raise LeopolError(f"{name} must have a last axis of length 3 (got shape {arr.shape})")
    unit, norm = _unit(_split3(arr))
    if not np.all(np.isfinite(norm)) or np.any(norm == 0):
        raise LeopolError(f"{name} must be finite, non-zero direction vectors")
    if np.all(np.abs(norm - 1.0) < 1e-12):
        return _split3(arr)
    return unit


def _check_constants(n: ArrayLike, k: ArrayLike, sigma: ArrayLike,
                     diffuse_albedo: ArrayLike) -> tuple[NDArray, NDArray, NDArray, NDArray]:
    """Validate optical constants (LeopolError naming the parameter); clamp σ to its floor."""
    n, k, sigma, rho = (np.asarray(x, dtype=float) for x in (n, k, sigma, diffuse_albedo))
    for label, arr in (("n", n), ("k", k), ("sigma", sigma), ("diffuse_albedo", rho)):
        if not np.all(np.isfinite(arr)):
            raise LeopolError(f"{label} must be finite")
    if np.any(n <= 0):
        raise LeopolError(f"n must be > 0 (got min {n.min()})")
    if np.any(k < 0):
        raise LeopolError(f"k must be >= 0 (got min {k.min()})")
    if np.any(sigma <= 0):
        raise LeopolError(f"sigma must be > 0 (got min {sigma.min()})")
    if np.any((rho < 0) | (rho > 1)):
        raise LeopolError("diffuse_albedo must be in [0, 1]")
    return n, k, np.maximum(sigma, SIGMA_FLOOR), rho


# --------------------------------------------------------------------------- distribution terms
def slope_distribution(cos_alpha: ArrayLike, sigma: ArrayLike) -> NDArray[np.float64]:
    """Gaussian slope distribution per projected area, sr⁻¹ (physics.md §3):
    ``D = exp(-tan²α / 2σ²) / (2π σ² cos⁴α)``; 0 for cos α <= 0."""
    c = np.asarray(cos_alpha, dtype=float)
    s2 = np.asarray(sigma, dtype=float) ** 2
    ok = c > 0
    cs = np.where(ok, c, 1.0)
    c2 = cs * cs
    tan2 = np.maximum(1.0 - c2, 0.0) / c2
    with np.errstate(over="ignore", under="ignore"):
        d = np.exp(-tan2 / (2.0 * s2)) / (2.0 * np.pi * s2 * c2 * c2)
    return np.where(ok, d, 0.0)


def _erf(x: NDArray) -> NDArray:
    """Vectorised erf (Numerical Recipes erfc Chebyshev fit, |relative error| < 1.2e-7)."""
    z = np.abs(x)
    t = 1.0 / (1.0 + 0.5 * z)
    poly = -z * z - 1.26551223 + t * (1.00002368 + t * (0.37409196 + t * (0.09678418 + t * (
        -0.18628806 + t * (0.27886807 + t * (-1.13520398 + t * (1.48851587 + t * (
            -0.82215223 + t * 0.17087277))))))))
    erfc = t * np.exp(poly)
    return np.where(x >= 0, 1.0 - erfc, erfc - 1.0)


def smith_g1(cos_theta: ArrayLike, sigma: ArrayLike) -> NDArray[np.float64]:
    """Smith masking for the Beckmann distribution with α_B = √2 σ (Walter et al. 2007):
    ``G1 = 1/(1 + Λ(a))``, ``a = cot θ / α_B``, ``Λ = (erf a - 1)/2 + exp(-a²)/(2a√π)``;
    1 at θ = 0, → 0 at grazing, 0 for cos θ <= 0."""
    c = np.clip(np.asarray(cos_theta, dtype=float), -1.0, 1.0)
    ok = c > 0
    cs = np.where(ok, c, 1.0)
    sin = np.sqrt(np.maximum(1.0 - cs * cs, 0.0))
    alpha_b = np.sqrt(2.0) * np.asarray(sigma, dtype=float)
    with np.errstate(divide="ignore", over="ignore", invalid="ignore"):
        a = np.where(sin > 0, cs / (alpha_b * np.where(sin > 0, sin, 1.0)), np.inf)
        a_safe = np.where(np.isfinite(a) & (a > 0), a, 1.0)
        lam = 0.5 * (_erf(a_safe) - 1.0) + np.exp(-a_safe * a_safe) / (
            2.0 * a_safe * np.sqrt(np.pi))
    lam = np.where(np.isfinite(a), np.maximum(lam, 0.0), 0.0)
    return np.where(ok, 1.0 / (1.0 + lam), 0.0)


# --------------------------------------------------------------------------- geometry
@dataclass(frozen=True)
class FacetGeometry:
    """Per-sample geometry of the specular facet (arrays of the broadcast leading shape)."""

    cos_i: NDArray  # n·k_s
    cos_r: NDArray  # n·k_v
    cos_beta: NDArray  # local incidence angle: cos 2β = k_s·k_v
    cos_alpha: NDArray  # facet tilt: h·n
    valid: NDArray  # n·k_s > 0 and n·k_v > 0


def facet_geometry(k_s: ArrayLike, k_v: ArrayLike, normal: ArrayLike) -> FacetGeometry:
    """β and α of the facet mirroring k_s into k_v (unit (..., 3) arrays)."""
    return _facet_geometry(*(_split3(np.asarray(v, dtype=float)) for v in (k_s, k_v, normal)))


def _facet_geometry(k_s: Vec, k_v: Vec, normal: Vec) -> FacetGeometry:
    cos_i = _dot(k_s, normal)
    cos_r = _dot(k_v, normal)
    cos2b = np.clip(_dot(k_s, k_v), -1.0, 1.0)
    hnorm = np.sqrt(2.0 + 2.0 * cos2b)  # |k_s + k_v|
    cos_beta = np.minimum(0.5 * hnorm, 1.0)
    pos = hnorm > 0
    cos_alpha = np.where(pos, (cos_i + cos_r) / np.where(pos, hnorm, 1.0), 0.0)
    valid = (cos_i > HORIZON_COS) & (cos_r > HORIZON_COS)
    return FacetGeometry(cos_i, cos_r, cos_beta, np.clip(cos_alpha, -1.0, 1.0), valid)


def _beam_cos_sin(x: Vec, s: Vec, p: Vec) -> tuple[NDArray, NDArray]:
    """(cos 2ψ, sin 2ψ) of the beam basis x relative to the facet basis (s, p)."""
    c = _dot(x, s)
    sn = _dot(x, p)
    return c * c - sn * sn, 2.0 * c * sn


def _resolve_basis(name: str, basis: Basis | None, default_x: Vec, fallback_x: Vec,
                   k_prop: Vec, check: bool = True) -> Vec:
    """The x vector of a beam basis; validates the handedness of a caller's basis."""
    if basis is None:
        ux, norm = _unit(default_x)
        degenerate = norm <= _DEGENERATE
        return _select(degenerate, fallback_x, ux) if np.any(degenerate) else ux
    x = _split3(np.asarray(basis[0], dtype=float))
    y = _split3(np.asarray(basis[1], dtype=float))
    if check and np.any(_dot(_cross(x, y), k_prop) <= 0):
        raise LeopolError(f"{name} must be right-handed with the beam's propagation direction")
    return x


# --------------------------------------------------------------------------- the model
def _mueller_parts(k_s, k_v, normal, n, k, sigma, diffuse_albedo, in_basis, out_basis, options,
                   need_input: bool = True):
    """Scaled facet Fresnel terms and beam rotations shared by the two public evaluators."""
    k_s = _normalised("k_s", k_s)
    k_v = _normalised("k_v", k_v)
    normal = _normalised("normal", normal)
    n, k, sigma, rho = _check_constants(n, k, sigma, diffuse_albedo)
    if not isinstance(options, PBRDFOptions):
        raise LeopolError("options must be a PBRDFOptions")
    return _parts_checked(k_s, k_v, normal, n, k, sigma, rho, in_basis, out_basis, options,
                          need_input)


def _parts_checked(k_s: Vec, k_v: Vec, normal: Vec, n, k, sigma, rho, in_basis, out_basis,
                   options: PBRDFOptions, need_input: bool, check_bases: bool = True,
                   expand: bool = True, nk_index: NDArray | None = None):
    """:func:`_mueller_parts` after its validation (directions split and unit, constants
    checked, σ clamped). ``expand=False``: k_s and k_v keep their own shapes, so the terms
    that depend on them only (β, the facet s/p basis, the beam rotations) are computed once
    per distinct row — elementwise the same IEEE operations on the same values, broadcast
    afterwards (the renderer's per-face rows: one k_s and one k_v for all rows).
    ``nk_index``: ``n`` and ``k`` are per material, row i uses entry ``nk_index[i]``; with a
    single β the Fresnel terms are then evaluated once per material and gathered by row."""
    shape = np.broadcast_shapes(k_s[0].shape, k_v[0].shape, normal[0].shape)
    if expand:
        k_s, k_v = (tuple(np.broadcast_to(c, shape) for c in v) for v in (k_s, k_v))
    normal = tuple(np.broadcast_to(c, shape) for c in normal)

    g = _facet_geometry(k_s, k_v, normal)
    # Facet s/p bases: s = k_s × k_v / |…| (the same for both beams).
    s, s_norm = _unit(_cross(k_s, k_v))
    degenerate = s_norm <= _DEGENERATE
    if np.any(degenerate):
        s = _select(degenerate, _any_perpendicular(k_s), s)
    p_out = _cross(k_v, s)
    x_out = _resolve_basis("out_basis", out_basis, _cross(normal, k_v), s, k_v, check_bases)
    c_out, s_out = _beam_cos_sin(x_out, s, p_out)
    if need_input:
        p_in = _cross(_neg(k_s), s)
        x_in = _resolve_basis("in_basis", in_basis, _cross(k_s, normal), s, _neg(k_s))
        c_in, s_in = _beam_cos_sin(x_in, s, p_in)
    else:
        c_in = s_in = None

    if nk_index is not None and g.cos_beta.size == 1:
        a_s, a_p = fresnel_amplitudes(np.broadcast_to(g.cos_beta, np.shape(n)), n, k)
        rs = (a_s.real ** 2 + a_s.imag ** 2)[nk_index]
        rp = (a_p.real ** 2 + a_p.imag ** 2)[nk_index]
        a_s, a_p = a_s[nk_index], a_p[nk_index]
    else:
        if nk_index is not None:
            n, k = n[nk_index], k[nk_index]
        a_s, a_p = fresnel_amplitudes(np.broadcast_to(g.cos_beta, shape), n, k)
        rs = a_s.real ** 2 + a_s.imag ** 2
        rp = a_p.real ** 2 + a_p.imag ** 2

    scale = slope_distribution(g.cos_alpha, sigma) / (
        4.0 * np.maximum(g.cos_i, COS_FLOOR) * np.maximum(g.cos_r, COS_FLOOR))
    if options.shadowing == "smith":
        scale = scale * smith_g1(g.cos_i, sigma) * smith_g1(g.cos_r, sigma)
    scale = np.where(g.valid, scale, 0.0)
    # Scaled facet Mueller terms: M_F = [[A, B, 0, 0], [B, A, 0, 0], [0, 0, C, S], [0, 0, -S, C]].
    big_a = 0.5 * (rs + rp) * scale
    big_b = 0.5 * (rs - rp) * scale
    if need_input:
        cross = a_s * np.conj(a_p)
        big_c, big_s = cross.real * scale, cross.imag * scale
    else:
        big_c = big_s = None
    diffuse = np.where(g.valid, rho / np.pi, 0.0) if options.diffuse else None
    return g, (big_a, big_b, big_c, big_s), (c_in, s_in, c_out, s_out), diffuse


def pbrdf_mueller(
    k_s: ArrayLike,
    k_v: ArrayLike,
    normal: ArrayLike,
    n: ArrayLike,
    k: ArrayLike,
    sigma: ArrayLike,
    *,
    diffuse_albedo: ArrayLike = 0.0,
    options: PBRDFOptions = PAPER_MODE,
    in_basis: Basis | None = None,
    out_basis: Basis | None = None,
) -> NDArray[np.float64]:
    """The pBRDF Mueller matrix (..., 4, 4) in sr⁻¹ (module docstring for frames and bases).

    ``M = f_scalar · R_out · M_F · R_in`` with ``M_F`` the facet's Fresnel Mueller matrix in its
    own s/p bases and ``R`` the real rotations into the beam bases; this equals
    ``A (J⊗J*) A⁻¹`` of ``J = P_out · diag(a_s, a_p) · P_in`` (tested).
    """
    g, (fa, fb, fc, fs), (ci, si, co, so), diffuse = _mueller_parts(
        k_s, k_v, normal, n, k, sigma, diffuse_albedo, in_basis, out_basis, options)
    shape = g.cos_i.shape
    # Filled element-major (contiguous rows), returned as a (..., 4, 4) view.
    m = np.empty((4, 4) + shape)
    fb_ci, fb_si = fb * ci, fb * si
    fa_ci, fa_si = fa * ci, fa * si
    fc_ci, fc_si = fc * ci, fc * si
    m[0, 0] = fa
    m[0, 1] = fb_ci
    m[0, 2] = -fb_si
    m[0, 3] = 0.0
    m[1, 0] = co * fb
    m[1, 1] = co * fa_ci + so * fc_si
    m[1, 2] = so * fc_ci - co * fa_si
    m[1, 3] = so * fs
    m[2, 0] = -so * fb
    m[2, 1] = co * fc_si - so * fa_ci
    m[2, 2] = so * fa_si + co * fc_ci
    m[2, 3] = co * fs
    m[3, 0] = 0.0
    m[3, 1] = -fs * si
    m[3, 2] = -fs * ci
    m[3, 3] = fc
    if diffuse is not None:
        m[0, 0] += diffuse
    return np.moveaxis(m, (0, 1), (-2, -1))


def pbrdf_stokes_unpolarized(
    k_s: ArrayLike,
    k_v: ArrayLike,
    normal: ArrayLike,
    n: ArrayLike,
    k: ArrayLike,
    sigma: ArrayLike,
    *,
    diffuse_albedo: ArrayLike = 0.0,
    options: PBRDFOptions = PAPER_MODE,
    out_basis: Basis | None = None,
) -> NDArray[np.float64]:
    """Stokes vector (..., 4) in sr⁻¹ of ``f @ (1, 0, 0, 0)``: the reflected light per unit
    unpolarized irradiance (multiply by cos θi · E for radiance). Column 0 of
    :func:`pbrdf_mueller`, at a fraction of its cost."""
    return _stokes_from_parts(*_mueller_parts(
        k_s, k_v, normal, n, k, sigma, diffuse_albedo, None, out_basis, options,
        need_input=False))


def _stokes_unpolarized_trusted(k_s: NDArray, k_v: NDArray, normal: NDArray, n: NDArray,
                                k: NDArray, sigma: NDArray, diffuse_albedo: NDArray,
                                options: PBRDFOptions, out_basis: Basis,
                                nk_index: NDArray | None = None,
                                terms: OneBetaTerms | None = None) -> NDArray[np.float64]:
    """:func:`pbrdf_stokes_unpolarized` without its input validation, for callers that
    validated their inputs once (the renderer: once per render, not once per call).

    The caller guarantees what the public function checks: ``k_s``, ``k_v``, ``normal``
    float64 (..., 3) arrays whose norms are all within 1e-12 of 1 (then the public function
    uses them as given, so the results are bitwise the same), ``n``, ``k``, ``sigma``,
    ``diffuse_albedo`` float64 arrays that pass :func:`_check_constants` (σ is clamped here
    again, idempotently), ``options`` a :class:`PBRDFOptions` and ``out_basis`` an (x, y)
    pair right-handed with ``k_v`` (not checked). ``nk_index``: ``n`` and ``k`` per material,
    row i using entry ``nk_index[i]`` (the same values as ``n[nk_index]``, ``k[nk_index]``);
    ``terms``: :func:`one_beta_terms` of these k_s, k_v, out-basis and materials, kept by a
    caller that makes several calls."""
    if nk_index is not None:
        out = _stokes_one_beta(k_s, k_v, normal, n, k, sigma, diffuse_albedo, options,
                               out_basis, nk_index, terms)
        if out is not None:
            return out
    return _stokes_from_parts(*_parts_checked(
        _split3(k_s), _split3(k_v), _split3(normal), n, k, np.maximum(sigma, SIGMA_FLOOR),
        diffuse_albedo, None, out_basis, options, False, check_bases=False, expand=False,
        nk_index=nk_index))


@dataclass(frozen=True)
class OneBetaTerms:
    """The one-row terms of the trusted entry's common case (one k_s, one k_v, one out-basis
    x), shared by every row of a call: the rows then need only their normal and material.
    ``k_s``, ``k_v``: the directions as Python floats; ``hnorm`` = |k_s + k_v|; ``c_out``,
    ``s_out``: cos 2ψ, sin 2ψ of the rotation from the facet s/p basis into the out-basis;
    ``half``: (2, M) 0.5 (Rs ± Rp) per material at β."""

    k_s: tuple[float, float, float]
    k_v: tuple[float, float, float]
    hnorm: float
    c_out: float
    s_out: float
    half: NDArray[np.float64]


def one_beta_terms(k_s: NDArray, k_v: NDArray, x_out: NDArray, n: NDArray,
                   k: NDArray) -> OneBetaTerms | None:
    """:class:`OneBetaTerms` of one k_s, one k_v and one out-basis x (size-3 float64 arrays)
    and the materials' ``n``, ``k`` (M,); None for a degenerate β or facet basis
    (backscatter, forward scatter: the general path's fallbacks)."""
    ks0, ks1, ks2 = k_s.reshape(3).tolist()
    kv0, kv1, kv2 = k_v.reshape(3).tolist()
    x0, x1, x2 = x_out.reshape(3).tolist()
    # β (_facet_geometry on the one row).
    cos2b = min(max(ks0 * kv0 + ks1 * kv1 + ks2 * kv2, -1.0), 1.0)
    hnorm = math.sqrt(2.0 + 2.0 * cos2b)
    # Facet s = k_s × k_v / |…| (_unit), p_out = k_v × s, out-beam rotation (_beam_cos_sin).
    q0, q1, q2 = ks1 * kv2 - ks2 * kv1, ks2 * kv0 - ks0 * kv2, ks0 * kv1 - ks1 * kv0
    q_norm = math.sqrt(q0 * q0 + q1 * q1 + q2 * q2)
    if not (hnorm > 0 and q_norm > _DEGENERATE):
        return None
    cos_beta = min(0.5 * hnorm, 1.0)
    inv = 1.0 / q_norm
    f0, f1, f2 = q0 * inv, q1 * inv, q2 * inv
    p0, p1, p2 = kv1 * f2 - kv2 * f1, kv2 * f0 - kv0 * f2, kv0 * f1 - kv1 * f0
    cx = x0 * f0 + x1 * f1 + x2 * f2
    sx = x0 * p0 + x1 * p1 + x2 * p2
    # Fresnel once per material (fresnel_amplitudes of the broadcast cos β), 0.5 (Rs ± Rp).
    return OneBetaTerms((ks0, ks1, ks2), (kv0, kv1, kv2), hnorm, cx * cx - sx * sx,
                        2.0 * cx * sx, half_sum_diff_one_beta(cos_beta, n, k))


def _stokes_one_beta(k_s: NDArray, k_v: NDArray, normal: NDArray, n: NDArray, k: NDArray,
                     sigma: NDArray, rho: NDArray, options: PBRDFOptions, out_basis: Basis,
                     nk_index: NDArray, terms: OneBetaTerms | None = None
                     ) -> NDArray[np.float64] | None:
    """The trusted entry for its common case, with a small fixed cost: one k_s, one k_v and one
    out-basis x (size-3 arrays), (R, 3) normals, per-material ``n``, ``k`` (M,) with
    ``nk_index`` (R,), ``sigma`` and ``rho`` (R,) or scalars; else (or for a degenerate β or
    facet basis) None, and the caller takes the general path. ``terms``: their
    :func:`one_beta_terms`, when the caller keeps them across calls.

    Bitwise the same as :func:`_parts_checked` + :func:`_stokes_from_parts`: the same IEEE
    operations in the same order on the same values, with the one-row terms (β, the facet
    s/p basis, the out-beam rotation) in Python floats (double precision, correctly rounded
    sqrt, as numpy's), cos θi and cos θr evaluated as one (2, R) array, and the per-material
    Fresnel terms 0.5 (Rs ± Rp) gathered by row instead of Rs and Rp. Where the general path
    masks (``n·k <= 0``) it also gives exactly 0; within the valid rows cos α > 0, so its
    ``cos α > 0`` selection is the identity there. The per-row steps are mirrored, operation
    for operation, by the compiled ``imaging.kernels.table_rows``."""
    x_out = np.asarray(out_basis[0])
    rows = normal.shape[0] if normal.ndim == 2 else -1
    if (rows < 1 or normal.shape[1] != 3 or n.ndim != 1 or k.shape != n.shape
            or nk_index.shape != (rows,)
            or any(v.ndim > 2 or v.size != 3 or v.shape[-1] != 3 for v in (k_s, k_v, x_out))
            or any(np.ndim(v) > 1 or np.size(v) not in (1, rows) for v in (sigma, rho))):
        return None
    if terms is None:
        terms = one_beta_terms(k_s, k_v, x_out, n, k)
        if terms is None:
            return None
    hnorm, c_out, s_out, half = terms.hnorm, terms.c_out, terms.s_out, terms.half
    k_rows = (terms.k_s, terms.k_v)
    sig = np.broadcast_to(np.maximum(sigma, SIGMA_FLOOR), (rows,))
    smith = options.shadowing == "smith"
    rho_d = np.broadcast_to(np.divide(rho, np.pi), (rows,)) if options.diffuse else None
    # Stokes (A, co·B, -so·B, 0) element-major, returned as an (R, 4) view (_stokes_from_parts).
    out = np.empty((4, rows))
    # Blocks of rows: every operation is elementwise, so blocking changes no value; it keeps
    # the temporaries small (cache-resident, reused heap memory instead of fresh pages).
    with np.errstate(over="ignore", under="ignore"):
        for lo in range(0, rows, _BLOCK):
            hi = min(lo + _BLOCK, rows)
            whole = lo == 0 and hi == rows
            # cos θi, cos θr: ((k0 n0 + k1 n1) + k2 n2), as _dot, as one (2, B) array.
            nb = normal if whole else normal[lo:hi]
            n0, n1, n2 = nb[:, 0], nb[:, 1], nb[:, 2]
            cos_ir = np.empty((2, hi - lo))
            tmp = np.empty(hi - lo)
            for row, (k0, k1, k2) in zip(cos_ir, k_rows, strict=True):
                np.multiply(k0, n0, out=row)
                row += np.multiply(k1, n1, out=tmp)
                row += np.multiply(k2, n2, out=tmp)
            above = cos_ir > HORIZON_COS
            valid = np.logical_and(above[0], above[1])
            # cos α = min((cos θi + cos θr)/|k_s + k_v|, 1) (> 0 where valid), 1 elsewhere.
            cos_a = np.add(cos_ir[0], cos_ir[1])
            cos_a /= hnorm
            np.minimum(cos_a, 1.0, out=cos_a)
            c2 = np.where(valid, cos_a, 1.0)
            c2 *= c2
            sg = sig if whole else sig[lo:hi]
            s2 = np.multiply(sg, sg, out=cos_a)
            # slope_distribution exp(-tan²α / 2σ²) / (2π σ² cos⁴α), / (4 cos θi cos θr).
            d = np.subtract(1.0, c2)
            np.maximum(d, 0.0, out=d)
            d /= c2
            np.negative(d, out=d)
            den = np.multiply(2.0, s2)
            d /= den
            np.exp(d, out=d)
            np.multiply(2.0 * np.pi, s2, out=den)
            den *= c2
            den *= c2
            d /= den
            floor = np.maximum(cos_ir, COS_FLOOR)
            np.multiply(4.0, floor[0], out=den)
            den *= floor[1]
            d /= den
            if smith:
                g1 = smith_g1(cos_ir, sg)
                d *= g1[0]
                d *= g1[1]
            scale = np.where(valid, d, 0.0)
            o = out if whole else out[:, lo:hi]
            ab = o[:2]
            np.multiply(np.take(half, nk_index if whole else nk_index[lo:hi], axis=1), scale,
                        out=ab)
            np.multiply(o[1], -s_out, out=o[2])
            o[1] *= c_out
            o[3] = 0.0
            if rho_d is not None:
                o[0] += np.where(valid, rho_d if whole else rho_d[lo:hi], 0.0)
    return out.T


def _stokes_from_parts(g, terms, rot, diffuse) -> NDArray[np.float64]:
    fa, fb = terms[0], terms[1]
    co, so = rot[2], rot[3]
    out = np.empty((4,) + g.cos_i.shape)
    out[0] = fa
    out[1] = co * fb
    out[2] = -so * fb
    out[3] = 0.0
    if diffuse is not None:
        out[0] += diffuse
    return np.moveaxis(out, 0, -1)


# --------------------------------------------------------------------------- angle interface
def direction(theta: ArrayLike, phi: ArrayLike) -> NDArray[np.float64]:
    """Unit vector (..., 3) at zenith θ and azimuth φ (radians) in the macro frame (z = n)."""
    theta = np.asarray(theta, dtype=float)
    phi = np.asarray(phi, dtype=float)
    st = np.sin(theta)
    return np.stack(np.broadcast_arrays(st * np.cos(phi), st * np.sin(phi), np.cos(theta)),
                    axis=-1)


def macro_bases(theta_i: ArrayLike, phi_i: ArrayLike, theta_r: ArrayLike, phi_r: ArrayLike
                ) -> tuple[NDArray, NDArray, tuple[NDArray, NDArray], tuple[NDArray, NDArray]]:
    """k_s, k_v and the paper's macro-surface s/p bases of both beams, from angles (radians).

    ``s_in = (sin φi, -cos φi, 0)`` (= k_s × z / |…| for θi > 0) and ``s_out = (-sin φr,
    cos φr, 0)`` (= z × k_v / |…|); defined through φ, so also at θ = 0.
    """
    k_s = direction(theta_i, phi_i)
    k_v = direction(theta_r, phi_r)
    phi_i = np.asarray(phi_i, dtype=float)
    phi_r = np.asarray(phi_r, dtype=float)
    zero_i = np.zeros_like(phi_i)
    zero_r = np.zeros_like(phi_r)
    s_in = np.stack([np.sin(phi_i), -np.cos(phi_i), zero_i], axis=-1)
    s_out = np.stack([-np.sin(phi_r), np.cos(phi_r), zero_r], axis=-1)
    s_in, k_s_b = np.broadcast_arrays(s_in, k_s)
    s_out, k_v_b = np.broadcast_arrays(s_out, k_v)
    return k_s, k_v, (s_in, np.cross(-k_s_b, s_in)), (s_out, np.cross(k_v_b, s_out))


def check_angles(theta_i, phi_i, theta_r, phi_r) -> None:
    """Raise LeopolError unless θ ∈ [0, π/2] and φ finite (radians)."""
    for label, th in (("theta_i", theta_i), ("theta_r", theta_r)):
        th = np.asarray(th, dtype=float)
        if not np.all(np.isfinite(th)) or np.any((th < 0) | (th > np.pi / 2 + 1e-12)):
            raise LeopolError(f"{label} must be in [0, 90] degrees")
    for label, ph in (("phi_i", phi_i), ("phi_r", phi_r)):
        if not np.all(np.isfinite(np.asarray(ph, dtype=float))):
            raise LeopolError(f"{label} must be finite")


def pbrdf_angles(
    theta_i: ArrayLike,
    phi_i: ArrayLike,
    theta_r: ArrayLike,
    phi_r: ArrayLike,
    n: ArrayLike,
    k: ArrayLike,
    sigma: ArrayLike,
    *,
    diffuse_albedo: ArrayLike = 0.0,
    options: PBRDFOptions = PAPER_MODE,
) -> NDArray[np.float64]:
    """``f(θi, φi, θr, φr)`` (..., 4, 4) in sr⁻¹, in the macro-surface s/p bases of the two
    beams (:func:`macro_bases`); angles in radians, macro frame z = normal."""
    check_angles(theta_i, phi_i, theta_r, phi_r)
    k_s, k_v, b_in, b_out = macro_bases(theta_i, phi_i, theta_r, phi_r)
    return pbrdf_mueller(k_s, k_v, np.array([0.0, 0.0, 1.0]), n, k, sigma,
                         diffuse_albedo=diffuse_albedo, options=options,
                         in_basis=b_in, out_basis=b_out)
