"""The Priest–Meier polarimetric microfacet BRDF (seed Eqs. 1–2; physics.md §1, §3, §4).

``f = D(α)·G / (4 cos θi cos θr) · R_out · M_F · R_in`` (+ the diffuse term) in sr⁻¹, assembled
from one definition of each term: the facet geometry, D and Smith G1 (:mod:`.microfacet`; D is
the Gaussian slope distribution per projected area, Beckmann with α_B = √2 σ, G = 1 in paper
mode), the facet's Fresnel Mueller matrix ``M_F`` in its s/p bases
(:func:`.fresnel.fresnel_mueller`) and the rotations R from the facet's plane of incidence
into the bases of the incident and reflected beams (:func:`.mueller.beam_basis`,
:func:`.mueller.basis_rotation`).

Directions: ``k_s`` points from the surface toward the Sun, ``k_v`` toward the observer, ``normal``
is the macro-surface (geometric face) normal; all unit (..., 3) arrays in one frame, any frame.
Beam bases: a basis (x, y) of a beam is right-handed with its propagation direction — the
incident beam propagates along ``-k_s`` (x × y = -k_s), the reflected one along ``k_v``
(x × y = k_v). The default bases are the paper's macro-surface s/p bases,
``s_in ∝ k_s × n``, ``p_in = -k_s × s_in``, ``s_out ∝ n × k_v``, ``p_out = k_v × s_out``
(for specular reflection they coincide with the facet's s/p bases); the facet's are
``s ∝ k_s × k_v`` (the same vector for both beams), ``p_in = -k_s × s``, ``p_out = k_v × s``.

Paper mode (the default) has no shadowing and no diffuse term. Options: Smith shadowing–masking
for the Beckmann distribution (uncorrelated, scalar) and a Lambertian depolarizing diffuse term
``ρd/π · diag(1, 0, 0, 0)``.

Guards (physics.md §7): facets with ``n·k_s <= 0`` or ``n·k_v <= 0`` give exactly 0 (masked;
"<= 0" means below :data:`HORIZON_COS`, so that θ = 90° given in degrees is on the horizon);
the ``1/(cos θi cos θr)`` denominators use ``max(cos, COS_FLOOR)``; σ is evaluated as
:func:`~leopol_addon.optics.spec.effective_sigma` (clamped to SIGMA_FLOOR); where a basis is
undefined (exact backscatter for the facet basis, a beam along the normal for the macro basis)
:func:`~leopol_addon.optics.mueller.beam_basis` takes its one fallback axis (harmless for the
facet basis: Rs = Rp there; pass explicit bases, e.g. from :func:`pbrdf_angles`, to pin a macro
basis down). Any finite n > 0, k >= 0 is evaluated without overflow (:mod:`.fresnel`).
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import LeopolError
from . import _vec
from ._vec import Vec
from .fresnel import FresnelMuellerTerms, fresnel_mueller_terms
from .microfacet import (  # noqa: F401  (re-exported: the pBRDF's public names)
    COS_FLOOR,
    HORIZON_COS,
    FacetGeometry,
    _facet_geometry,
    facet_geometry,
    microfacet_scale,
    slope_distribution,
    smith_g1,
)
from .mueller import _beam_basis, _rotation_cs
from .spec import SIGMA_FLOOR, effective_sigma  # noqa: F401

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

    @property
    def is_paper_mode(self) -> bool:
        """True for the paper's pure Priest–Meier model (no shadowing, no diffuse term): every
        material is then evaluated as Priest–Meier, whatever its own model (:mod:`.models`)."""
        return self.shadowing == "none" and not self.diffuse

    def describe(self) -> str:
        """One line for reports: "paper mode (…)" or the options."""
        if self.is_paper_mode:
            return "paper mode (pure Priest–Meier: no shadowing, no diffuse term)"
        return (f"materials as modelled (shadowing {self.shadowing}, diffuse/sub-surface "
                f"terms {'on' if self.diffuse else 'off'})")


#: The paper's model: pure Priest–Meier (the default of the pBRDF functions and the paper's
#: analyses, which report it).
PAPER_MODE = PBRDFOptions()
#: Materials as modelled: Smith shadowing–masking on and each material's diffuse/sub-surface
#: term wherever its albedo is > 0 (the default of renders and light curves).
MATERIAL_MODE = PBRDFOptions(shadowing="smith", diffuse=True)


# --------------------------------------------------------------------------- input checks
def _normalised(name: str, v: ArrayLike) -> Vec:
    arr = np.asarray(v, dtype=float)
    if arr.shape[-1:] != (3,):
        raise LeopolError(f"{name} must have a last axis of length 3 (got shape {arr.shape})")
    comps = _vec.split3(arr)
    # unit already (the usual case; |v|² within 2e-12 of 1 means |v| within 1e-12): as given
    if np.all(np.abs(_vec.dot(comps, comps) - 1.0) < 2e-12):
        return comps
    unit, norm = _vec.unit(comps)
    if not np.all(np.isfinite(norm)) or np.any(norm == 0):
        raise LeopolError(f"{name} must be finite, non-zero direction vectors")
    return unit


def _check_constants(n: ArrayLike, k: ArrayLike, sigma: ArrayLike,
                     diffuse_albedo: ArrayLike) -> tuple[NDArray, NDArray, NDArray, NDArray]:
    """Validate optical constants (LeopolError naming the parameter); σ -> effective_sigma."""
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
    return n, k, effective_sigma(sigma), rho


def material_rows(material_index: ArrayLike | None, m_count: int) -> NDArray:
    """``material_index`` as an integer array with every entry in [0, m_count) (LeopolError
    otherwise); None is allowed for one material only and gives a 0-d zero."""
    if material_index is None:
        if m_count != 1:
            raise LeopolError("several materials need a material_index")
        return np.zeros((), dtype=np.int64)
    idx = np.asarray(material_index)
    if idx.dtype.kind not in "iu":
        raise LeopolError(f"material_index must be integers (got dtype {idx.dtype})")
    if idx.size and (idx.min() < 0 or idx.max() >= m_count):
        raise LeopolError(f"material_index must be in [0, {m_count}) (the number of materials)")
    return idx


def _check_index(material_index: ArrayLike, n: NDArray, k: NDArray) -> NDArray:
    if n.ndim != 1 or k.shape != n.shape:
        raise LeopolError("with material_index, n and k must be (M,) arrays of one length "
                          f"(got shapes {n.shape} and {k.shape})")
    return material_rows(material_index, n.size)


def _beam_x(name: str, basis: Basis | None, k_prop: Vec, default_ref: Vec) -> Vec:
    """The x vector of a beam basis: the caller's (handedness checked) or the default
    :func:`~.mueller.beam_basis` of ``k_prop`` with ``default_ref``."""
    if basis is None:
        return _beam_basis(k_prop, default_ref)[0]
    x = _vec.as_vec(basis[0])
    y = _vec.as_vec(basis[1])
    if np.any(_vec.dot(_vec.cross(x, y), k_prop) <= 0):
        raise LeopolError(f"{name} must be right-handed with the beam's propagation direction")
    return x


# --------------------------------------------------------------------------- the model
@dataclass(frozen=True)
class _Parts:
    """The pieces of one evaluation: geometry, per-row Fresnel terms, the scalar factor, the
    rotations (cos 2ψ, sin 2ψ) into the beam bases (in: None if not needed), the diffuse M00."""

    geometry: FacetGeometry
    fresnel: FresnelMuellerTerms
    scale: NDArray
    rot_in: tuple[NDArray, NDArray] | None
    rot_out: tuple[NDArray, NDArray]
    diffuse: NDArray | None
    shape: tuple[int, ...]


def _parts(k_s, k_v, normal, n, k, sigma, diffuse_albedo, in_basis, out_basis,
           options: PBRDFOptions, need_input: bool, material_index=None) -> _Parts:
    """Validate the inputs and evaluate each term once per distinct value: terms of k_s and
    k_v only (β, the facet basis, a given basis's rotation) keep their own shape and broadcast
    afterwards (one k_s, one k_v for many normals costs those once)."""
    k_s = _normalised("k_s", k_s)
    k_v = _normalised("k_v", k_v)
    normal = _normalised("normal", normal)
    n, k, sigma, rho = _check_constants(n, k, sigma, diffuse_albedo)
    if not isinstance(options, PBRDFOptions):
        raise LeopolError("options must be a PBRDFOptions")
    idx = None if material_index is None else _check_index(material_index, n, k)

    g = _facet_geometry(k_s, k_v, normal)
    # The facet's s/p bases: s = k_s × k_v/|…| (shared by both beams), p_out = k_v × s.
    s, p_out = _beam_basis(k_v, k_s)
    x_out = _beam_x("out_basis", out_basis, k_v, normal)
    rot_out = _rotation_cs(x_out, s, p_out)
    rot_in = None
    if need_input:
        k_in = _vec.neg(k_s)
        p_in = _vec.cross(k_in, s)
        # The facet basis (s, p_in) seen from the caller's basis x_in: R_in = R(-ψ_in).
        c_in, s_in = _rotation_cs(_beam_x("in_basis", in_basis, k_in, normal), s, p_in)
        rot_in = (c_in, -s_in)

    if idx is not None and g.cos_beta.size == 1:  # one β: Fresnel once per material
        fres = fresnel_mueller_terms(g.cos_beta.reshape(()), n, k, cross=need_input).take(idx)
    else:
        if idx is not None:
            n, k = n[idx], k[idx]
        fres = fresnel_mueller_terms(g.cos_beta, n, k, cross=need_input)
    scale = microfacet_scale(g, sigma, smith=options.shadowing == "smith")
    diffuse = np.where(g.valid, rho / np.pi, 0.0) if options.diffuse else None
    shape = np.broadcast_shapes(g.cos_i.shape, g.cos_r.shape, scale.shape,
                                np.shape(fres.half_sum), np.shape(rot_out[0]),
                                () if diffuse is None else diffuse.shape,
                                () if idx is None else idx.shape)
    return _Parts(g, fres, scale, rot_in, rot_out, diffuse, shape)


def _specular_mueller(p: _Parts) -> NDArray[np.float64]:
    """``scale · R(c_out, s_out) · M_F · R(c_in, s_in)`` element by element, as (4, 4, ...)
    (R = :func:`~.mueller.rotation_mueller_cs`, M_F = :meth:`FresnelMuellerTerms.matrix`)."""
    fa = p.fresnel.half_sum * p.scale
    fb = p.fresnel.half_diff * p.scale
    fc = p.fresnel.cross_re * p.scale
    fs = p.fresnel.cross_im * p.scale
    ci, si = p.rot_in
    co, so = p.rot_out
    # Rows of M_F·R_in: (A, B ci, B si, 0), (B, A ci, A si, 0), (0, -C si, C ci, S),
    # (0, S si, -S ci, C); R_out then mixes rows 1 and 2 with (co, so).
    m = np.empty((4, 4) + p.shape)
    fb_ci, fb_si = fb * ci, fb * si
    fa_ci, fa_si = fa * ci, fa * si
    fc_ci, fc_si = fc * ci, fc * si
    m[0, 0] = fa
    m[0, 1] = fb_ci
    m[0, 2] = fb_si
    m[0, 3] = 0.0
    m[1, 0] = co * fb
    m[1, 1] = co * fa_ci - so * fc_si
    m[1, 2] = co * fa_si + so * fc_ci
    m[1, 3] = so * fs
    m[2, 0] = -so * fb
    m[2, 1] = -so * fa_ci - co * fc_si
    m[2, 2] = co * fc_ci - so * fa_si
    m[2, 3] = co * fs
    m[3, 0] = 0.0
    m[3, 1] = fs * si
    m[3, 2] = -fs * ci
    m[3, 3] = fc
    return m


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

    ``M = D·G/(4 cos θi cos θr) · R_out · M_F · R_in`` (+ ``ρd/π`` in M00 with the diffuse
    option) with ``M_F`` the facet's Fresnel Mueller matrix in its own s/p bases and ``R`` the
    real rotations into the beam bases; this equals ``A (J⊗J*) A⁻¹`` of
    ``J = P_out · diag(a_s, a_p) · P_in`` (tested). n, k, sigma, diffuse_albedo: scalars or
    arrays broadcastable to the leading shape.
    """
    p = _parts(k_s, k_v, normal, n, k, sigma, diffuse_albedo, in_basis, out_basis, options,
               need_input=True)
    m = _specular_mueller(p)
    if p.diffuse is not None:
        m[0, 0] += p.diffuse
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
    material_index: ArrayLike | None = None,
) -> NDArray[np.float64]:
    """Stokes vector (..., 4) in sr⁻¹ of ``f @ (1, 0, 0, 0)``: the reflected light per unit
    unpolarized irradiance (multiply by cos θi · E for radiance). Column 0 of
    :func:`pbrdf_mueller` (to 1e-13 relative, tested), at a fraction of its cost.

    ``material_index``: with it, ``n`` and ``k`` are per-material (M,) arrays and row i uses
    entry ``material_index[i]`` (integers in [0, M), broadcastable to the leading shape);
    where β is one value for all rows (one k_s, one k_v: a distant Sun and an orthographic
    camera, or one pixel's rays) Fresnel is then evaluated once per material.
    """
    p = _parts(k_s, k_v, normal, n, k, sigma, diffuse_albedo, None, out_basis, options,
               need_input=False, material_index=material_index)
    fa = p.fresnel.half_sum * p.scale
    fb = p.fresnel.half_diff * p.scale
    co, so = p.rot_out
    out = np.empty((4,) + p.shape)
    out[0] = fa
    out[1] = co * fb
    out[2] = -so * fb
    out[3] = 0.0
    if p.diffuse is not None:
        out[0] += p.diffuse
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
    cos φr, 0)`` (= z × k_v / |…|): for θ > 0 the bases ``beam_basis(-k_s, z)`` and
    ``beam_basis(k_v, z)`` (tested), but defined through φ, so also at θ = 0 (where
    beam_basis would take its fallback axis).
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
