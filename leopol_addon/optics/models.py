"""The per-material scattering models beside the paper's Priest–Meier pBRDF, and the one entry
point that evaluates each material with its own model (:func:`surface_stokes_unpolarized`).

Every model is the Priest–Meier specular microfacet term (:mod:`.pbrdf`: D, Smith G when
``options.shadowing == "smith"``, the facet's Fresnel Mueller matrix) plus the model's diffuse or
sub-surface term, added when ``options.diffuse`` is on:

- ``"priest_meier"``: the Lambertian depolarizing term ``ρd/π · diag(1, 0, 0, 0)`` (physics.md §3,
  as Hyde et al. 2009). Not energy-kept at grazing incidence when ρd is large (the specular and
  the diffuse albedo add up; tested and reported).
- ``"pplastic"`` (:func:`pplastic_mueller`): a polarized diffuse base as Mitsuba 3's
  ``pplastic`` (src/bsdfs/pplastic.cpp, after Baek, Jeon, Kim & Jarabo, "Simultaneous acquisition
  of polarimetric SVBRDF and normals", ACM TOG 37(6) 268, 2018): light refracts into the binder
  (smooth interface, Fresnel transmission Mueller ``T(θi)``), is depolarized by sub-surface
  scattering with albedo ρd, and refracts out (``T(θr)``): ``ρd/π · T(θr)·diag(1,0,0,0)·T(θi)``,
  in the macro-surface s/p bases (s ⟂ the plane of the normal and the beam). The exit refraction
  polarizes the diffuse light in the plane of emission (p), 90° from the specular reflection.
- ``"maxwell_beard"`` (:func:`maxwell_beard_mueller`): the Maxwell–Beard-type pBRDF (Maxwell,
  Beard, Weiner, Ladd & Ladd, "Bidirectional reflectance model validation and utilization",
  AFAL-TR-73-303, 1973; the DIRSIG Beard–Maxwell form): specular microfacet term + Lambertian
  ρD + the volumetric term ``2ρv/(cos θi + cos θr)``, both sub-surface terms fully depolarizing
  (``diag(1,0,0,0)``). leopol departures, stated: the specular term's shadowing is Smith's
  (the 1973 shadowing-obscuration function SO(θN, β; τ, Ω) does not vanish at grazing incidence,
  so the specular albedo would grow without bound there; SO is not implemented), and the
  sub-surface terms enter and leave through the binder's Fresnel transmittance
  ``T̄ = 1 − (Rs + Rp)/2`` (as in ``pplastic``) so that energy is kept: ρD + 4πρv <= 1.

All terms are reciprocal (``M(L→V) = Q M(V→L)ᵀ Q``, Q = diag(1, 1, −1, 1), tested) and the
sub-surface terms are rank one with non-negative Cloude eigenvalues.

Directions and bases as :mod:`.pbrdf`: ``k_s`` toward the Sun, ``k_v`` toward the observer,
``normal`` the macro normal (unit (..., 3), one frame); default bases the macro-surface s/p bases.
Units sr⁻¹.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import replace

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import LeopolError
from . import _vec
from .fresnel import fresnel_mueller_terms, fresnel_transmission_terms
from .microfacet import (
    HORIZON_COS,
    facet_from_cosines,
    half_vector,
    microfacet_scale,
    smith_g1,
)
from .mueller import _beam_basis, _rotation_cs
from .pbrdf import (
    PAPER_MODE,
    Basis,
    PBRDFOptions,
    _beam_x,
    _check_constants,
    _normalised,
    check_angles,
    macro_bases,
    material_rows,
    pbrdf_mueller,
    pbrdf_stokes_unpolarized,
)
from .spec import MODELS, SurfaceOptics
from .spectral import SpectralSampling

_Z = np.array([0.0, 0.0, 1.0])
#: (face, direction) pairs per chunk of :func:`surface_stokes_over_directions`: ~128 KiB per
#: temporary. glibc's malloc hands arrays above its mmap threshold (128 KiB to start) to the
#: kernel and back, so each temporary of a larger chunk is fresh pages to fault in: the
#: earthshine of a block of 16 epochs (~300 k pairs) took 2.1 times as long in chunks of
#: 2^18 pairs as in chunks of 2^14 (bench/bench_spectral.py's tumble, replayed).
CHUNK_PAIRS = 1 << 14


# --------------------------------------------------------------------------- the terms
def _macro_rotations(k_s, k_v, normal, in_basis, out_basis, need_input: bool,
                     need_output: bool = True):
    """(cos i, cos r, rotation macro-out → out basis or None, rotation in basis → macro-in or
    None)."""
    ks, kv, nn = (_normalised(nm, v) for nm, v in (("k_s", k_s), ("k_v", k_v),
                                                     ("normal", normal)))
    cos_i, cos_r = _vec.dot(ks, nn), _vec.dot(kv, nn)
    rot_out = None
    if need_output:
        mx, my = _beam_basis(kv, nn)  # s_out ∝ n × k_v, p_out = k_v × s_out
        rot_out = _rotation_cs(_beam_x("out_basis", out_basis, kv, nn), mx, my)
    rot_in = None
    if need_input:
        k_in = _vec.neg(ks)
        ix, iy = _beam_basis(k_in, nn)  # s_in ∝ k_s × n
        c, s = _rotation_cs(_beam_x("in_basis", in_basis, k_in, nn), ix, iy)
        rot_in = (c, -s)
    return cos_i, cos_r, rot_out, rot_in


def _transmission(cos_theta, n, k):
    """(T̄, (Ts − Tp)/2) of the binder interface at a macro angle (0 below the horizon)."""
    t = fresnel_transmission_terms(np.maximum(cos_theta, 0.0), n, k)
    return t.half_sum, t.half_diff


def sub_surface_columns(cos_i: ArrayLike, cos_r: ArrayLike, n: ArrayLike, k: ArrayLike,
                        rho_d: ArrayLike, rho_v: ArrayLike, polarized: ArrayLike
                        ) -> tuple[NDArray, NDArray, NDArray, NDArray]:
    """The rank-one sub-surface term in the macro-surface s/p bases, as
    ``(scale, b_out, a_in, b_in)``: the matrix is ``scale · (1, b_out, 0, 0)ᵀ (a_in, b_in, 0, 0)``
    with ``scale = (ρd/π + 2ρv/(cos θi + cos θr)) · T̄(θr)``;
    ``b_out = B(θr)/T̄(θr)`` and ``b_in = B(θi)`` where ``polarized`` (pplastic), else 0
    (depolarizing: Maxwell–Beard). 0 where a beam is at or below the horizon."""
    ci = np.asarray(cos_i, dtype=float)
    cr = np.asarray(cos_r, dtype=float)
    valid = (ci > HORIZON_COS) & (cr > HORIZON_COS)
    # both interfaces in one evaluation (a trailing axis: in, out)
    a, b = _transmission(np.stack(np.broadcast_arrays(ci, cr), axis=-1),
                         np.asarray(n, dtype=float)[..., None],
                         np.asarray(k, dtype=float)[..., None])
    a_i, b_i, a_o, b_o = a[..., 0], b[..., 0], a[..., 1], b[..., 1]
    with np.errstate(divide="ignore", invalid="ignore"):
        vol = np.where(valid, 2.0 * np.asarray(rho_v, dtype=float)
                       / np.where(valid, ci + cr, 1.0), 0.0)
        b_rel = np.where(a_o > 0, b_o / np.where(a_o > 0, a_o, 1.0), 0.0)
    scale = np.where(valid, (np.asarray(rho_d, dtype=float) / np.pi + vol) * a_o, 0.0)
    pol = np.asarray(polarized, dtype=bool)
    return scale, np.where(pol, b_rel, 0.0), a_i, np.where(pol, b_i, 0.0)


def _sub_surface_matrix(cos_i, cos_r, n, k, rho_d, rho_v, polarized, rot_out, rot_in):
    """(..., 4, 4) sub-surface Mueller matrix in the caller's bases."""
    scale, b_out, a_in, b_in = sub_surface_columns(cos_i, cos_r, n, k, rho_d, rho_v, polarized)
    co, so = rot_out
    ci, si = rot_in
    col = (np.ones_like(scale), co * b_out, -so * b_out, np.zeros_like(scale))  # R_out t_out
    row = (a_in, b_in * ci, b_in * si, np.zeros_like(scale))                    # t_inᵀ R_in
    shape = np.broadcast_shapes(*(np.shape(x) for x in (*col, *row, scale)))
    m = np.empty(shape + (4, 4))
    for a in range(4):
        for b in range(4):
            m[..., a, b] = scale * col[a] * row[b]
    return m


def _sub_surface_stokes(cos_i, cos_r, n, k, rho_d, rho_v, polarized, rot_out):
    """(..., 4) first column of the sub-surface term in the caller's output basis."""
    scale, b_out, a_in, _ = sub_surface_columns(cos_i, cos_r, n, k, rho_d, rho_v, polarized)
    co, so = rot_out
    w = scale * a_in
    return np.stack(np.broadcast_arrays(w, w * co * b_out, -w * so * b_out, 0.0 * w), axis=-1)


# --------------------------------------------------------------------------- named models
def _specular_options(options: PBRDFOptions) -> PBRDFOptions:
    if not isinstance(options, PBRDFOptions):
        raise LeopolError("options must be a PBRDFOptions")
    return PBRDFOptions(shadowing=options.shadowing, diffuse=False)


def _check_albedos(rho_d: ArrayLike, rho_v: ArrayLike) -> None:
    for label, arr in (("diffuse_albedo", rho_d), ("volume_albedo", rho_v)):
        a = np.asarray(arr, dtype=float)
        if not np.all(np.isfinite(a)) or np.any(a < 0):
            raise LeopolError(f"{label} must be finite and >= 0")
    if np.any(np.asarray(rho_d, dtype=float) + 4 * np.pi * np.asarray(rho_v, dtype=float)
              > 1 + 1e-12):
        raise LeopolError("diffuse_albedo + 4π·volume_albedo must be <= 1")


def pplastic_mueller(k_s: ArrayLike, k_v: ArrayLike, normal: ArrayLike, n: ArrayLike,
                     k: ArrayLike, sigma: ArrayLike, *, diffuse_albedo: ArrayLike = 0.0,
                     options: PBRDFOptions = PAPER_MODE, in_basis: Basis | None = None,
                     out_basis: Basis | None = None) -> NDArray[np.float64]:
    """The polarized-diffuse-base pBRDF (Mitsuba 3 ``pplastic``, Baek et al. 2018; module
    docstring) as a (..., 4, 4) Mueller matrix, sr⁻¹: the specular term of
    :func:`~.pbrdf.pbrdf_mueller` + (with ``options.diffuse``) ``ρd/π · T(θr)·diag(1,0,0,0)·
    T(θi)`` with T the binder's Fresnel transmission Mueller matrix
    (:func:`~.fresnel.fresnel_transmission_terms`). n, k: the binder's index; σ its rms slope;
    diffuse_albedo: the base's albedo ρd in [0, 1]."""
    _check_albedos(diffuse_albedo, 0.0)
    m = pbrdf_mueller(k_s, k_v, normal, n, k, sigma, options=_specular_options(options),
                      in_basis=in_basis, out_basis=out_basis)
    if options.diffuse:
        cos_i, cos_r, ro, ri = _macro_rotations(k_s, k_v, normal, in_basis, out_basis, True)
        m = m + _sub_surface_matrix(cos_i, cos_r, n, k, diffuse_albedo, 0.0, True, ro, ri)
    return m


def maxwell_beard_mueller(k_s: ArrayLike, k_v: ArrayLike, normal: ArrayLike, n: ArrayLike,
                          k: ArrayLike, sigma: ArrayLike, *, diffuse_albedo: ArrayLike = 0.0,
                          volume_albedo: ArrayLike = 0.0, options: PBRDFOptions = PAPER_MODE,
                          in_basis: Basis | None = None, out_basis: Basis | None = None
                          ) -> NDArray[np.float64]:
    """The Maxwell–Beard-type pBRDF (module docstring) as a (..., 4, 4) Mueller matrix, sr⁻¹:
    the specular term of :func:`~.pbrdf.pbrdf_mueller` + (with ``options.diffuse``)
    ``T̄(θi)·T̄(θr)·(ρD/π + 2ρv/(cos θi + cos θr))·diag(1, 0, 0, 0)``. diffuse_albedo: ρD;
    volume_albedo: ρv (ρD + 4πρv <= 1)."""
    _check_albedos(diffuse_albedo, volume_albedo)
    m = pbrdf_mueller(k_s, k_v, normal, n, k, sigma, options=_specular_options(options),
                      in_basis=in_basis, out_basis=out_basis)
    if options.diffuse:
        cos_i, cos_r, ro, ri = _macro_rotations(k_s, k_v, normal, in_basis, out_basis, True)
        m = m + _sub_surface_matrix(cos_i, cos_r, n, k, diffuse_albedo, volume_albedo, False,
                                    ro, ri)
    return m


# --------------------------------------------------------------------------- dispatch
def surface_mueller(k_s: ArrayLike, k_v: ArrayLike, normal: ArrayLike, optics: SurfaceOptics,
                    *, options: PBRDFOptions = PAPER_MODE, in_basis: Basis | None = None,
                    out_basis: Basis | None = None) -> NDArray[np.float64]:
    """The (..., 4, 4) Mueller matrix (sr⁻¹) of one surface with its own model
    (``optics.model``); in paper mode every model is pure Priest–Meier."""
    if not isinstance(optics, SurfaceOptics):
        raise LeopolError(f"optics must be a SurfaceOptics (got {type(optics).__name__})")
    args = (k_s, k_v, normal, optics.n, optics.k, optics.sigma)
    kw = {"options": options, "in_basis": in_basis, "out_basis": out_basis}
    if optics.model == "pplastic":
        return pplastic_mueller(*args, diffuse_albedo=optics.diffuse_albedo, **kw)
    if optics.model == "maxwell_beard":
        return maxwell_beard_mueller(*args, diffuse_albedo=optics.diffuse_albedo,
                                     volume_albedo=optics.volume_albedo, **kw)
    return pbrdf_mueller(*args, diffuse_albedo=optics.diffuse_albedo, **kw)


def surface_angles(theta_i: ArrayLike, phi_i: ArrayLike, theta_r: ArrayLike, phi_r: ArrayLike,
                   optics: SurfaceOptics, *, options: PBRDFOptions = PAPER_MODE
                   ) -> NDArray[np.float64]:
    """:func:`surface_mueller` at angles (radians, macro frame z = normal), in the
    macro-surface s/p bases of the two beams (:func:`~.pbrdf.macro_bases`)."""
    check_angles(theta_i, phi_i, theta_r, phi_r)
    k_s, k_v, b_in, b_out = macro_bases(theta_i, phi_i, theta_r, phi_r)
    return surface_mueller(k_s, k_v, _Z, optics, options=options, in_basis=b_in,
                           out_basis=b_out)


def _table(materials: Sequence[SurfaceOptics]) -> tuple[NDArray, ...]:
    """(n, k, σ, ρd, ρv, model id) per material, (M,) each."""
    if isinstance(materials, SurfaceOptics):
        materials = (materials,)
    mats = tuple(materials)
    if not mats:
        raise LeopolError("materials must not be empty")
    for m in mats:
        if not isinstance(m, SurfaceOptics):
            raise LeopolError(f"materials must be SurfaceOptics (got {type(m).__name__})")
    cols = np.array([[m.n, m.k, m.sigma, m.diffuse_albedo, m.volume_albedo] for m in mats],
                    dtype=float)
    model = np.array([MODELS.index(m.model) for m in mats], dtype=np.int64)
    return (*cols.T, model)


def with_constants(materials: Sequence[SurfaceOptics], n: ArrayLike, k: ArrayLike
                   ) -> tuple[SurfaceOptics, ...]:
    """``materials`` with their n, k replaced by the (M,) arrays ``n``, ``k`` (one wavelength
    of a band: :meth:`~.spectral.SpectralSampling.integrate`), every other setting kept."""
    n, k = np.asarray(n, dtype=float).reshape(-1), np.asarray(k, dtype=float).reshape(-1)
    if n.shape != (len(materials),) or k.shape != n.shape:
        raise LeopolError(f"n and k need one value per material ({len(materials)}; got "
                          f"{n.shape}, {k.shape})")
    return tuple(replace(m, n=float(a), k=float(b))
                 for m, a, b in zip(materials, n, k, strict=True))


def surface_stokes_unpolarized(
    k_s: ArrayLike, k_v: ArrayLike, normal: ArrayLike,
    materials: SurfaceOptics | Sequence[SurfaceOptics],
    material_index: ArrayLike | None = None, *, options: PBRDFOptions = PAPER_MODE,
    out_basis: Basis | None = None, spectral: SpectralSampling | None = None,
) -> NDArray[np.float64]:
    """Stokes vector (..., 4), sr⁻¹, of ``f @ (1, 0, 0, 0)`` with each row's material and that
    material's model (multiply by cos θi · E for radiance) — the renderer's one optics call.

    materials: one SurfaceOptics (then material_index is None) or a sequence of M; with
    material_index (integers in [0, M), broadcastable to the rows) row i uses
    ``materials[material_index[i]]``. The specular term of all rows is one
    :func:`~.pbrdf.pbrdf_stokes_unpolarized` call (with the Lambertian term of the
    "priest_meier" rows); the other models' sub-surface terms are added where
    ``options.diffuse`` is on. Column 0 of :func:`surface_mueller` (tested).

    spectral: band-integrate, ``Σ_j w_j · f(n_j, k_j) @ (1, 0, 0, 0)`` over the sampling's
    wavelengths (``spectral.n``, ``spectral.k`` (K, M): each material's constants at node j,
    replacing the materials' own n, k; weights ``spectral.weights``). One call: the geometry
    (β, D, Smith G, the bases) is evaluated once, the Fresnel terms per wavelength (a
    wavelength axis over a K·M table), the weighted sum taken last.
    """
    n, k, sigma, rho, rho_v, model = _table(materials)
    m_count = len(n)
    idx = material_rows(material_index, m_count)
    if not isinstance(options, PBRDFOptions):
        raise LeopolError("options must be a PBRDFOptions")
    pm = model == 0
    rho_pm = np.where(pm, rho, 0.0)
    weights = None
    if spectral is None:
        s = pbrdf_stokes_unpolarized(k_s, k_v, normal, n, k, sigma[idx],
                                     diffuse_albedo=rho_pm[idx], options=options,
                                     out_basis=out_basis, material_index=idx)
    else:
        n_l, k_l, weights = _spectral_table(spectral, m_count)
        rows_shape = np.broadcast_shapes(np.shape(k_s)[:-1], np.shape(k_v)[:-1],
                                         np.shape(normal)[:-1], idx.shape)
        idx = np.broadcast_to(idx, rows_shape)
        # entry j·M + m of the flat (K·M,) table: material m at node j; rows get a leading
        # wavelength axis only where n, k enter (Fresnel), σ and ρd stay per row
        node = np.arange(len(weights)).reshape((-1,) + (1,) * len(rows_shape))
        s = pbrdf_stokes_unpolarized(k_s, k_v, normal, n_l.reshape(-1), k_l.reshape(-1),
                                     sigma[idx], diffuse_albedo=rho_pm[idx], options=options,
                                     out_basis=out_basis, material_index=idx + m_count * node)
        s = _weighted_sum(weights, s)
    shape = s.shape[:-1]
    flat = shape if shape else (1,)
    other = np.broadcast_to((~pm)[idx], shape).reshape(flat)
    if not options.diffuse or not np.any(other):
        return s
    # The sub-surface terms of the rows whose model has one (a subset: cost only there).
    sel = np.nonzero(other)

    def rows(v: ArrayLike) -> NDArray:
        return np.broadcast_to(np.asarray(v, dtype=float), shape + (3,)).reshape(flat + (3,))[sel]

    basis = None if out_basis is None else (rows(out_basis[0]), rows(out_basis[1]))
    mi = np.broadcast_to(idx, shape).reshape(flat)[sel]
    out = s.reshape(flat + (4,)).copy()
    out[sel] += _sub_surface_rows(rows(k_s), rows(k_v), rows(normal), basis, mi,
                                  (n, k, sigma, rho, rho_v, model),
                                  None if weights is None else (n_l, k_l, weights))
    return out.reshape(s.shape)


#: Sub-surface rows of band-constant materials are evaluated apart from the others (once,
#: not per wavelength) when that saves at least this many (row, wavelength) evaluations:
#: about what one more call costs (~0.35 ms against ~0.33 µs per evaluation, measured here).
SPLIT_MIN_EVALUATIONS = 1024


def band_constant(band) -> NDArray[np.bool_]:
    """(M,) whether each material's n and k are the same at every wavelength of ``band``
    ((n (K, M), k (K, M), weights (K,)))."""
    n_l, k_l, _ = band
    return np.all(n_l == n_l[:1], axis=0) & np.all(k_l == k_l[:1], axis=0)


def _sub_surface_rows(k_s, k_v, normal, out_basis, mi, table, band) -> NDArray:
    """(..., 4) Stokes of the sub-surface terms (:func:`_sub_surface_stokes`) of rows with
    material ``mi`` (integers broadcastable with the directions): ``table`` from
    :func:`_table`, ``band`` None or (n (K, M), k (K, M), weights (K,)) — the transmittances
    per wavelength, then the weighted sum; rows whose material has the same n, k at every
    wavelength (paints, binders: :func:`band_constant`) are evaluated once × Σ weights."""
    n, k, _sigma, rho, rho_v, model = table
    polarized = model[mi] == MODELS.index("pplastic")
    # the output basis matters only to the polarized (pplastic) rows
    need = bool(np.any(polarized))
    cos_i, cos_r, rot_out, _ = _macro_rotations(k_s, k_v, normal, None, out_basis, False, need)
    if not need:
        zero = np.zeros(np.broadcast_shapes(np.shape(cos_i), np.shape(cos_r)))
        rot_out = (zero, zero)

    def terms(sel, n_sel, k_sel):  # the rows ``sel`` with constants n_sel, k_sel
        m = mi[sel]
        return _sub_surface_stokes(cos_i[sel], cos_r[sel], n_sel, k_sel, rho[m], rho_v[m],
                                   polarized[sel], tuple(r[sel] for r in rot_out))

    if band is None:
        return terms(..., n[mi], k[mi])
    n_l, k_l, weights = band  # n_l[:, mi]: (K, ...)
    const = band_constant(band)[mi]

    def once(sel=...):  # the first wavelength's n, k × Σ weights
        return float(np.sum(weights)) * terms(sel, n_l[0, mi[sel]], k_l[0, mi[sel]])

    def per_wavelength(sel=...):
        return _weighted_sum(weights, terms(sel, n_l[:, mi[sel]], k_l[:, mi[sel]]))

    if np.all(const):
        return once()
    flat = np.ndim(mi) == 1 and all(np.shape(a) == np.shape(mi)
                                    for a in (cos_i, cos_r, *rot_out))
    # apart only where that saves more evaluations than a second call costs
    if not flat or np.count_nonzero(const) * (len(weights) - 1) < SPLIT_MIN_EVALUATIONS:
        return per_wavelength()
    out = np.empty(np.shape(mi) + (4,))  # rows apart: each kind at its own cost
    out[const] = once(const)
    out[~const] = per_wavelength(~const)
    return out


def surface_stokes_over_directions(
    k_s: ArrayLike, weights: ArrayLike, k_v: ArrayLike, normal: ArrayLike,
    materials: SurfaceOptics | Sequence[SurfaceOptics],
    material_index: ArrayLike | None = None, *, options: PBRDFOptions = PAPER_MODE,
    out_basis: Basis | None = None, spectral: SpectralSampling | None = None,
    segments: Sequence[int] | None = None, max_pairs: int = CHUNK_PAIRS,
    views: ArrayLike | None = None, segment_views: Sequence[int] | None = None,
    s0_only: bool = False,
) -> NDArray[np.float64]:
    """(G, 4) Stokes vectors, sr⁻¹ per unit irradiance, of G faces lit by J directions and
    seen from one: ``Σ_j W_j · max(0, n_g · k_s_j) · f(k_s_j → k_v; n_g) @ (1, 0, 0, 0)`` with
    each face's material and model — the sum over the (face, direction) pairs of
    :func:`surface_stokes_unpolarized` (to 1e-12, tested), for an extended source (the Earth
    cap of :func:`~..orbit.earthshine.earthshine_stokes`) and a distant observer.

    k_s (J, 3) unit directions toward the source elements, ``weights`` (J,) their weights
    (e.g. solid angle × radiance); k_v (3,) toward the observer; ``normal`` (G, 3) and
    ``material_index`` (G,) per face (materials and spectral as
    :func:`surface_stokes_unpolarized`); ``out_basis`` one (x, y) basis of the reflected beam
    ((3,) each), or None for each face's macro-surface basis. ``segments``: C counts of
    consecutive directions (e.g. the nodes of C quadrature rules, summing to J): the sum over
    each segment apart, (C, G, 4), in the one evaluation.

    Several observers in one call (e.g. the epochs of a light curve, each with its own faces
    and Earth cap): k_v (V, 3) and ``out_basis`` (V, 3) each, ``views`` (G,) the observer of
    each face and ``segment_views`` (C,) that of each segment (non-decreasing: the
    directions of one observer consecutive); a face is lit only by its observer's directions.
    Returns (S, G, 4), S the most segments of one observer: entry s of face g is the sum
    over the s-th segment of its observer (0 where that observer has fewer) — the same as a
    call per observer (tested).

    ``s0_only``: S0 alone (S1..S3 left 0: e.g. an error estimate or a skip test).

    Evaluated in the order its dependencies allow (the same definitions composed differently):
    what depends on the two directions alone — β, the facet's s/p basis and its rotation into
    ``out_basis``, every material's Fresnel terms at every wavelength and their band-weighted
    sum — once per direction; only ``D·G/(4 cos θi cos θr)``, the cosines and the sub-surface
    terms per (face, direction) pair, in chunks of about ``max_pairs`` pairs.
    """
    n, k, sigma, sig, rho, rho_v, model = _checked_table(
        (materials,) if isinstance(materials, SurfaceOptics) else tuple(materials))
    m_count = len(n)
    if not isinstance(options, PBRDFOptions):
        raise LeopolError("options must be a PBRDFOptions")
    ks = np.asarray(k_s, dtype=float).reshape(-1, 3)
    w = np.asarray(weights, dtype=float).reshape(-1)
    if w.shape != (len(ks),) or not np.all(np.isfinite(w)):
        raise LeopolError(f"weights must be {len(ks)} finite values, one per direction k_s")
    kv = np.asarray(k_v, dtype=float)
    several = views is not None or segment_views is not None
    if not (kv.shape == (3,) or (several and kv.ndim == 2 and kv.shape[1:] == (3,)
                                 and len(kv))):
        raise LeopolError(f"k_v must be one direction (3,), or (V, 3) with views and "
                          f"segment_views (got shape {kv.shape})")
    kv = kv.reshape(-1, 3)
    v_count = len(kv)
    nrm = np.asarray(normal, dtype=float).reshape(-1, 3)
    g_count = len(nrm)
    idx = np.broadcast_to(material_rows(material_index, m_count), (g_count,))
    basis = None
    if out_basis is not None:
        basis = tuple(np.asarray(b, dtype=float) for b in out_basis)
        if any(b.shape not in ((3,), (v_count, 3)) for b in basis):
            raise LeopolError(f"out_basis must be one (x, y) basis, (3,) each"
                              f"{'' if v_count == 1 else f' or ({v_count}, 3)'}")
        basis = tuple(np.broadcast_to(b, (v_count, 3)) for b in basis)
    j_count = len(ks)
    counts = np.array([j_count] if segments is None else segments, dtype=np.int64).reshape(-1)
    if np.any(counts < 0) or counts.sum() != j_count:
        raise LeopolError(f"segments must be direction counts >= 0 summing to {j_count}")
    row_view = _view_index("views", views, g_count, v_count)
    seg_view = _view_index("segment_views", segment_views, len(counts), v_count)
    if np.any(np.diff(seg_view) < 0):
        raise LeopolError("segment_views must be non-decreasing (each observer's directions "
                          "consecutive)")
    # each segment's rank among its observer's: its slot in the output
    first_seg = np.searchsorted(seg_view, seg_view, side="left")
    rank = np.arange(len(counts)) - first_seg
    s_count = int(rank.max()) + 1 if len(rank) else 1
    out = np.zeros((s_count, g_count, 4))
    if not g_count or not j_count:
        return out if segments is not None else out[0]
    band = None if spectral is None else _spectral_table(spectral, m_count)

    seg_of = np.repeat(np.arange(len(counts)), counts)  # (J,) the segment of each direction
    j_view = seg_view[seg_of]
    j_slot = rank[seg_of]
    # each observer's directions: [start, start + length)
    d_start = np.searchsorted(j_view, np.arange(v_count), side="left")
    d_len = np.searchsorted(j_view, np.arange(v_count), side="right") - d_start

    # per direction: β, the facet basis s ∝ k_s × k_v, p_out = k_v × s, its rotation into a
    # given out basis, and the Fresnel terms of every (wavelength, material) at β
    ksv = _normalised("k_s", ks)  # (J,) components
    kv_all = _normalised("k_v", kv)  # (V,) components
    kvv = tuple(c[j_view] for c in kv_all)  # each direction's observer (J,)
    s_f, p_f = _beam_basis(kvv, ksv)
    rot = None if basis is None or s0_only else _rotation_cs(
        _beam_x("out_basis", (basis[0][j_view], basis[1][j_view]), kvv, kvv), s_f, p_f)
    # (J,) |k_s + k_v| and cos β of each direction and its observer (a zero norm as inf:
    # facet_from_cosines' all_valid)
    hnorm, cos_beta = half_vector(_vec.dot(ksv, kvv))
    hnorm = np.where(hnorm > 0, hnorm, np.inf)
    used, slot = np.unique(idx, return_inverse=True)  # the table's rows: materials present
    if band is None:
        fres = fresnel_mueller_terms(cos_beta, n[used, None], k[used, None], cross=False)
        a_tab, b_tab = fres.half_sum, fres.half_diff  # (U, J)
    else:
        n_l, k_l, wl = band
        fres = fresnel_mueller_terms(cos_beta, n_l[:, used, None], k_l[:, used, None],
                                     cross=False)
        a_tab, b_tab = _weighted_sum(wl, fres.half_sum), _weighted_sum(wl, fres.half_diff)
    if rot is not None:
        bc_tab, bs_tab = b_tab * rot[0], b_tab * rot[1]  # (U, J)
    pm = model == 0
    rho_pm = np.where(pm, rho, 0.0)
    table = (n, k, sigma, rho, rho_v, model)
    j_most = int(d_len.max())
    # every observer with J_most directions, in order: each face's directions are a row of
    # (V, J_most) tables (row gathers, no index table per pair)
    regular = v_count > 1 and bool(np.all(d_len == j_most))
    ks_rows = tuple(c.reshape(v_count, j_most) for c in ksv) if regular else ()
    # the per-pair arrays of a chunk are (wavelength-free) pairs; the sub-surface terms
    # (K per pair with a band) are evaluated after the loop for all the pairs that need
    # them, in chunks of their own
    step = max(1, int(max_pairs) // j_most)
    smith = options.shadowing == "smith"
    nv_all = _normalised("normal", nrm)  # (G,) components
    cos_r_all = _vec.dot(tuple(c[row_view] for c in kv_all), nv_all)  # (G,)
    g1_r_all = smith_g1(cos_r_all, sig[idx]) if smith else None  # G1 of the view per face
    subs: list[tuple[NDArray, ...]] = []  # (face, direction, slot index, lit) of those pairs

    for a0 in range(0, g_count, step):
        rows = slice(a0, min(g_count, a0 + step))
        mi, ti, rv = idx[rows], slot[rows], row_view[rows]  # material, table row, observer
        nv = tuple(c[rows] for c in nv_all)  # (R,) components
        cos_r = cos_r_all[rows]  # (R,)
        # the pairs lit and seen (n·k_s and n·k_v above the horizon), each face with its
        # observer's directions only: only these are evaluated
        if v_count == 1:
            cos_i = _vec.dot(tuple(c[None, :] for c in ksv), tuple(c[:, None] for c in nv))
            f, j = np.nonzero((cos_i > HORIZON_COS) & (cos_r[:, None] > HORIZON_COS))
            cos_i = cos_i[f, j]
        elif regular:  # J_most directions per observer, laid out observer by observer
            seen = np.flatnonzero(cos_r > HORIZON_COS)
            cos_i = _vec.dot(tuple(c[rv[seen]] for c in ks_rows),
                             tuple(c[seen, None] for c in nv))  # (R', J_most)
            flat = np.flatnonzero(cos_i > HORIZON_COS)
            f, col = np.divmod(flat, j_most)
            f = seen[f]
            j, cos_i = rv[f] * j_most + col, cos_i.reshape(-1)[flat]
        else:
            offs = np.arange(j_most)
            jj = np.minimum(d_start[rv][:, None] + offs, j_count - 1)  # (R, J_most)
            cos_i = _vec.dot(tuple(c[jj] for c in ksv), tuple(c[:, None] for c in nv))
            f, col = np.nonzero((offs < d_len[rv][:, None]) & (cos_i > HORIZON_COS)
                                & (cos_r[:, None] > HORIZON_COS))
            j, cos_i = jj[f, col], cos_i[f, col]
        if not len(f):
            continue
        pairs = facet_from_cosines(cos_i, cos_r[f], half=(hnorm[j], cos_beta[j]),
                                   all_valid=True)
        lit = pairs.cos_i * w[j]  # W_j n·k_s_j
        g1_r = None if g1_r_all is None else g1_r_all[rows][f]
        scale = microfacet_scale(pairs, sig[mi[f]], smith=smith, g1_r=g1_r) * lit
        into = f * s_count + j_slot[j]  # each pair's (face, slot)
        size = len(mi) * s_count

        def total(x: NDArray, into=into, size=size) -> NDArray:  # Σ over each slot's pairs
            return np.bincount(into, weights=x, minlength=size)

        acc = np.zeros((size, 4))
        entry = ti[f] * j_count + j  # each pair's (material, direction) in the (U, J) tables
        acc[:, 0] = total(scale * a_tab.take(entry))
        if not s0_only and rot is None:  # each face's macro basis: the rotation per pair
            s_p, p_p = tuple(c[j] for c in s_f), tuple(c[j] for c in p_f)
            kv_p, n_f = tuple(c[j] for c in kvv), tuple(c[f] for c in nv)
            co, so = _rotation_cs(_beam_basis(kv_p, n_f)[0], s_p, p_p)
            fb = scale * b_tab.take(entry)
            acc[:, 1] = total(fb * co)
            acc[:, 2] = -total(fb * so)
        elif not s0_only:
            acc[:, 1] = total(scale * bc_tab.take(entry))
            acc[:, 2] = -total(scale * bs_tab.take(entry))
        if options.diffuse:
            lambert = rho_pm[mi] / np.pi  # (R,) per face: × its irradiance per slot
            if np.any(lambert):
                acc[:, 0] += total(lit) * np.repeat(lambert, s_count)
            # the pairs of the faces with a sub-surface model: after the loop
            if not np.all(pm[mi]):
                sub = np.flatnonzero(~pm[mi[f]])
                subs.append((a0 + f[sub], j[sub], j_slot[j[sub]], lit[sub]))
        out[:, rows] = acc.reshape(len(mi), s_count, 4).transpose(1, 0, 2)
    if subs:
        _add_sub_surface(out, subs, ks, kv, nrm, row_view, basis, idx, table, band,
                         max(1, int(max_pairs) // (1 if band is None else len(band[2]))),
                         1 if s0_only else 3)
    return out if segments is not None else out[0]


def _add_sub_surface(out: NDArray, subs: list[tuple[NDArray, ...]], ks: NDArray, kv: NDArray,
                     nrm: NDArray, row_view: NDArray, basis: tuple | None, idx: NDArray,
                     table: tuple, band: tuple | None, chunk: int, components: int) -> None:
    """Add to ``out`` (S, G, 4) the sub-surface terms of the (face, direction) pairs
    ``subs`` (face, direction, output slot, W_j n·k_s per pair, collected chunk by chunk:
    :func:`surface_stokes_over_directions`), in chunks of ``chunk`` pairs; the first
    ``components`` Stokes components."""
    face, dirs, slot, lit = (np.concatenate(a) for a in zip(*subs, strict=True))
    s_count, g_count = out.shape[:2]
    into = slot * g_count + face  # each pair's (slot, face) of ``out``
    for a0 in range(0, len(face), chunk):
        sl = slice(a0, a0 + chunk)
        f, v = face[sl], row_view[face[sl]]
        terms = _sub_surface_rows(ks[dirs[sl]], kv[v], nrm[f],
                                  None if basis is None else (basis[0][v], basis[1][v]),
                                  idx[f], table, band)  # (P, 4)
        for c in range(components):
            out[:, :, c] += np.bincount(into[sl], weights=lit[sl] * terms[:, c],
                                        minlength=s_count * g_count).reshape(s_count, g_count)


def _view_index(name: str, views: ArrayLike | None, count: int, v_count: int) -> NDArray:
    """(count,) observer indices in [0, v_count) (zeros when None and there is one)."""
    if views is None:
        if v_count != 1:
            raise LeopolError(f"{name} is needed with several observers (k_v (V, 3))")
        return np.zeros(count, np.int64)
    v = np.asarray(views)
    if v.shape != (count,) or v.dtype.kind not in "iu" or (
            count and (v.min() < 0 or v.max() >= v_count)):
        raise LeopolError(f"{name} must be {count} integers in [0, {v_count})")
    return v.astype(np.int64, copy=False)


@functools.lru_cache(maxsize=64)
def _checked_table(materials: tuple[SurfaceOptics, ...]) -> tuple[NDArray, ...]:
    """(n, k, σ, effective σ, ρd, ρv, model id) per material, checked
    (:func:`~.pbrdf._check_constants`), read-only; cached by the (frozen, hashable)
    materials, which a light curve passes unchanged epoch after epoch."""
    n, k, sigma, rho, rho_v, model = _table(materials)
    n, k, sig, rho = _check_constants(n, k, sigma, rho)
    out = (n, k, sigma, sig, rho, rho_v, model)
    for a in out:
        a.flags.writeable = False
    return out


def _weighted_sum(weights: NDArray, values: NDArray) -> NDArray:
    """Σ_j weights[j] · values[j] over the leading (wavelength) axis — by einsum's own loops,
    not BLAS (whose threads keep spinning after these small products on a shared machine)."""
    return np.einsum("k,k...->...", weights, values)


def _spectral_table(spectral: SpectralSampling, m_count: int
                    ) -> tuple[NDArray, NDArray, NDArray]:
    """(n (K, M), k (K, M), weights (K,)) of a sampling, checked against M materials."""
    if not isinstance(spectral, SpectralSampling):
        raise LeopolError(f"spectral must be a SpectralSampling (got {type(spectral).__name__})")
    n_l = np.asarray(spectral.n, dtype=float)
    k_l = np.asarray(spectral.k, dtype=float)
    w = np.asarray(spectral.weights, dtype=float).reshape(-1)
    if n_l.shape != (len(w), m_count) or k_l.shape != n_l.shape:
        raise LeopolError(f"spectral: n and k must be (K, M) = ({len(w)}, {m_count}), one "
                          f"column per material (got {n_l.shape}, {k_l.shape})")
    return n_l, k_l, w
