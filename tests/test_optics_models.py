"""The per-material models (optics/models.py, issue 17): energy (white furnace), Mueller
reciprocity, realizability (Cloude), closed-form limits, paper mode, the renderer's dispatch."""

from __future__ import annotations

import math

import numpy as np
import pytest

from leopol_addon.errors import LeopolError
from leopol_addon.optics.analysis import directional_hemispherical_reflectance
from leopol_addon.optics.fresnel import fresnel_reflectance
from leopol_addon.optics.materials import get_material, list_materials
from leopol_addon.optics.models import (
    maxwell_beard_mueller,
    pplastic_mueller,
    surface_mueller,
    surface_stokes_over_directions,
    surface_stokes_unpolarized,
)
from leopol_addon.optics.mueller import A_INV, A, beam_basis
from leopol_addon.optics.pbrdf import MATERIAL_MODE, PAPER_MODE, PBRDFOptions, pbrdf_mueller
from leopol_addon.optics.spec import MODELS, VOLUME_ALBEDO_MAX, SurfaceOptics
from leopol_addon.optics.stokes import dolp

Z = np.array([0.0, 0.0, 1.0])
GRAZING = (0.0, 30.0, 60.0, 80.0, 85.0, 89.0, 89.9)
PRESETS = tuple(list_materials())


def _optics(key: str, model: str) -> SurfaceOptics:
    return get_material(key).optics(550.0, model=model)


def _random_pairs(rng, n, max_deg=88.0):
    th = np.radians(rng.uniform(0.0, max_deg, size=(2, n)))
    ph = rng.uniform(0.0, 2 * np.pi, size=(2, n))
    d = np.stack([np.sin(th) * np.cos(ph), np.sin(th) * np.sin(ph), np.cos(th)], axis=-1)
    return d[0], d[1]


# --------------------------------------------------------------------------- energy
@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("key", PRESETS)
def test_white_furnace_every_preset_under_every_model(key, model):
    """DHR(θi) <= 1 up to θi = 89.9° with Smith and each model's sub-surface term; the
    priest_meier Lambertian term is the one exception (next test), so it is checked here for
    the presets without a diffuse albedo, and for the others with the diffuse term off."""
    optics = _optics(key, model)
    options = MATERIAL_MODE
    if model == "priest_meier" and optics.diffuse_albedo > 0:
        options = PBRDFOptions(shadowing="smith", diffuse=False)
    dhr = directional_hemispherical_reflectance(optics, GRAZING, options=options, n_theta=128,
                                                n_phi=128)
    assert np.all(dhr <= 1.0), dict(zip(GRAZING, dhr.round(4), strict=True))
    assert np.all(dhr > 0.0)


def test_priest_meier_lambertian_and_paper_mode_are_not_energy_kept():
    """Why the defaults and the coating models changed: pure Priest–Meier (no shadowing)
    reflects more than it receives at grazing incidence (Al 1.29 at 85°, issue 17), and the
    Lambertian ρd/π added to a Smith-shadowed specular lobe exceeds 1 near 90° for white paint
    (its specular albedo and ρd add up); its Maxwell–Beard preset stays below 1."""
    al = get_material("Al").optics(550.0)
    paper = directional_hemispherical_reflectance(al, [0.0, 85.0], options=PAPER_MODE)
    assert paper[0] < 1.0 and paper[1] == pytest.approx(1.29, abs=0.01)
    smith = directional_hemispherical_reflectance(al, [85.0], options=MATERIAL_MODE)
    assert smith[0] < 0.9
    lambert = _optics("white_paint", "priest_meier")
    assert directional_hemispherical_reflectance(lambert, [89.9], options=MATERIAL_MODE)[0] > 1
    mb = _optics("white_paint", "maxwell_beard")
    assert directional_hemispherical_reflectance(mb, [89.9], options=MATERIAL_MODE)[0] < 1


def test_furnace_quadrature_against_closed_forms():
    """The quadrature to 3e-4 where n = 1 (no interface: R = 0, T = 1, no specular term): the
    Lambertian DHR is ρd, the
    Maxwell–Beard volumetric DHR is 4πρv (1 − c ln((1 + c)/c)), c = cos θi (∫ 2ρv μ/(c + μ) dω)."""
    rho_v = 0.05
    mb = SurfaceOptics("vol", 1.0, 0.0, 0.2, 0.0, "maxwell_beard", rho_v)
    theta = np.array([0.0, 40.0, 75.0, 89.0])
    c = np.cos(np.radians(theta))
    expected = 4 * np.pi * rho_v * (1 - c * np.log((1 + c) / c))
    got = directional_hemispherical_reflectance(mb, theta, options=MATERIAL_MODE)
    np.testing.assert_allclose(got, expected, rtol=3e-4)
    for model in ("priest_meier", "pplastic", "maxwell_beard"):
        lam = SurfaceOptics("lam", 1.0, 0.0, 0.2, 0.6, model)
        got = directional_hemispherical_reflectance(lam, [0.0, 60.0], options=MATERIAL_MODE)
        np.testing.assert_allclose(got, 0.6, rtol=3e-4)


def test_maxwell_beard_closed_form_terms():
    """The sub-surface term at one geometry: T̄(θi) T̄(θr) (ρD/π + 2ρv/(cos θi + cos θr)) in
    M00 only (depolarizing), T̄ = 1 − (Rs + Rp)/2; without it (σ → floor, far from the lobe)
    the whole matrix is that term."""
    n, rho_d, rho_v = 1.5, 0.4, 0.03
    ti, tr = np.radians(35.0), np.radians(70.0)
    ks = np.array([np.sin(ti), 0.0, np.cos(ti)])
    kv = np.array([np.sin(tr) * np.cos(2.0), np.sin(tr) * np.sin(2.0), np.cos(tr)])
    m = maxwell_beard_mueller(ks, kv, Z, n, 0.0, 0.005, diffuse_albedo=rho_d,
                              volume_albedo=rho_v, options=MATERIAL_MODE)
    t_i = 1 - 0.5 * sum(fresnel_reflectance(math.cos(ti), n, 0.0))
    t_r = 1 - 0.5 * sum(fresnel_reflectance(math.cos(tr), n, 0.0))
    expect = t_i * t_r * (rho_d / np.pi + 2 * rho_v / (math.cos(ti) + math.cos(tr)))
    assert m[0, 0] == pytest.approx(expect, rel=1e-12)
    m[0, 0] = 0.0
    assert np.all(m == 0.0)


def test_pplastic_diffuse_polarization_closed_form():
    """Far from the specular lobe pplastic's light is the base's: DOP = |Ts − Tp|/(Ts + Tp)
    of the exit refraction at θr (independent of θi), E-vector in the plane of emission
    (S1 < 0 in the macro basis s ⟂ that plane)."""
    n = 1.6
    for t_i, t_r in ((20.0, 75.0), (60.0, 75.0), (10.0, 50.0)):
        ks = np.array([np.sin(np.radians(t_i)), 0.0, np.cos(np.radians(t_i))])
        kv = np.array([0.0, np.sin(np.radians(t_r)), np.cos(np.radians(t_r))])
        o = SurfaceOptics("p", n, 0.0, 0.005, 0.7, "pplastic")
        s = surface_stokes_unpolarized(ks, kv, Z, o, options=MATERIAL_MODE)
        rs, rp = fresnel_reflectance(np.cos(np.radians(t_r)), n, 0.0)
        assert float(dolp(s)) == pytest.approx(abs(rp - rs) / (2 - rs - rp), rel=1e-12)
        assert s[1] < 0 and abs(s[2]) < 1e-15 * s[0]


# --------------------------------------------------------------------------- reciprocity
def _bases(k_s, k_v, rng):
    """Random right-handed bases of the incident beam (along −k_s) and the reflected (k_v)."""
    x_in, y_in = beam_basis(-k_s, rng.normal(size=k_s.shape))
    x_out, y_out = beam_basis(k_v, rng.normal(size=k_v.shape))
    return (x_in, y_in), (x_out, y_out)


Q = np.diag([1.0, 1.0, -1.0, 1.0])


@pytest.mark.parametrize("model", MODELS)
@pytest.mark.parametrize("options", [PAPER_MODE, MATERIAL_MODE], ids=["paper", "material"])
def test_mueller_reciprocity(model, options):
    """M(L→V) = Q·M(V→L)ᵀ·Q with the reversed beams' bases (x, −y) of the forward ones."""
    rng = np.random.default_rng(17)
    k_s, k_v = _random_pairs(rng, 200)
    b_in, b_out = _bases(k_s, k_v, rng)
    for key in PRESETS:
        o = _optics(key, model)
        fwd = surface_mueller(k_s, k_v, Z, o, options=options, in_basis=b_in, out_basis=b_out)
        rev = surface_mueller(k_v, k_s, Z, o, options=options,
                              in_basis=(b_out[0], -b_out[1]), out_basis=(b_in[0], -b_in[1]))
        scale = np.maximum(np.abs(fwd).max(axis=(-2, -1), keepdims=True), 1e-300)
        np.testing.assert_allclose(fwd / scale, Q @ np.swapaxes(rev, -2, -1) @ Q / scale,
                                   atol=1e-12, rtol=0, err_msg=f"{key} {model}")


# --------------------------------------------------------------------------- realizability
def cloude_eigenvalues(m):
    """Eigenvalues of the Cloude coherency matrix of Mueller matrices (..., 4, 4): with
    K = A⁻¹ M A (= J ⊗ J* for a Jones matrix), C[(a c), (b d)] = K[(a b), (c d)] is
    Σ vec(J) vec(J)ᴴ over the ensemble: Hermitian and positive semi-definite iff M is a
    realizable (ensemble-of-Jones) Mueller matrix."""
    k = A_INV @ np.asarray(m, dtype=complex) @ A
    k = k.reshape(k.shape[:-2] + (2, 2, 2, 2))  # [a, b, c, d]
    c = np.swapaxes(k, -3, -2).reshape(k.shape[:-4] + (4, 4))  # [a, c, b, d]
    return np.linalg.eigvalsh(0.5 * (c + np.conj(np.swapaxes(c, -2, -1))))


def test_cloude_criterion_separates_physical_from_unphysical():
    rng = np.random.default_rng(3)
    from leopol_addon.optics.mueller import jones_to_mueller
    j = rng.normal(size=(50, 2, 2)) + 1j * rng.normal(size=(50, 2, 2))
    assert cloude_eigenvalues(jones_to_mueller(j)).min() > -1e-10
    assert cloude_eigenvalues(np.diag([1.0, 0, 0, 0])).min() >= 0  # ideal depolarizer
    assert cloude_eigenvalues(np.diag([1.0, 1, 1, -1])).min() < -0.4  # not realizable


@pytest.mark.parametrize("model", MODELS)
def test_every_matrix_is_realizable(model):
    rng = np.random.default_rng(29)
    k_s, k_v = _random_pairs(rng, 400, max_deg=89.9)
    b_in, b_out = _bases(k_s, k_v, rng)
    for key in PRESETS:
        o = _optics(key, model)
        for options in (PAPER_MODE, MATERIAL_MODE):
            m = surface_mueller(k_s, k_v, Z, o, options=options, in_basis=b_in, out_basis=b_out)
            ev = cloude_eigenvalues(m)
            tol = 1e-12 * np.maximum(m[..., 0, 0], 1e-300)
            assert np.all(ev.min(axis=-1) >= -tol), (key, model)


# --------------------------------------------------------------------------- dispatch
def test_paper_mode_is_pure_priest_meier_for_every_model():
    rng = np.random.default_rng(5)
    k_s, k_v = _random_pairs(rng, 100)
    for key in PRESETS:
        for model in MODELS:
            o = _optics(key, model)
            m = surface_mueller(k_s, k_v, Z, o, options=PAPER_MODE)
            np.testing.assert_array_equal(m, pbrdf_mueller(k_s, k_v, Z, o.n, o.k, o.sigma))


def test_one_call_for_mixed_materials_is_column_zero_of_each_mueller():
    rng = np.random.default_rng(11)
    k_s, k_v = _random_pairs(rng, 300)
    mats = [get_material(k).optics(550.0) for k in ("Al", "white_paint", "cover_glass",
                                                      "kapton_mli", "black_paint")]
    idx = rng.integers(0, len(mats), size=300)
    _, b_out = _bases(k_s, k_v, rng)
    s = surface_stokes_unpolarized(k_s, k_v, Z, mats, idx, options=MATERIAL_MODE,
                                   out_basis=b_out)
    for i, o in enumerate(mats):
        sel = idx == i
        m = surface_mueller(k_s[sel], k_v[sel], Z, o, options=MATERIAL_MODE,
                            out_basis=(b_out[0][sel], b_out[1][sel]))
        np.testing.assert_allclose(s[sel], m[..., :, 0], rtol=1e-13, atol=1e-300)


def _pairwise_sum(k_s, w, k_v, nrm, mats, idx, options, basis, spectral):
    """Σ_j W_j max(0, n·k_s_j) f @ (1,0,0,0) from the per-pair optics call (dense pairs)."""
    b = None if basis is None else (basis[0], basis[1])
    s = surface_stokes_unpolarized(k_s[None], k_v, nrm[:, None], mats, idx[:, None],
                                   options=options, out_basis=b, spectral=spectral)
    lit = np.clip(nrm @ k_s.T, 0.0, None) * w
    return np.einsum("gj,gjc->gc", lit, s)


@pytest.mark.parametrize("options", (PAPER_MODE, MATERIAL_MODE,
                                     PBRDFOptions(shadowing="smith", diffuse=False)))
@pytest.mark.parametrize("band", (False, True))
def test_sum_over_directions_is_the_pairwise_sum(options, band):
    """The per-direction evaluation order (the terms of (k_s, k_v) once per direction) equals
    the per-pair optics call summed over directions: every model, with and without a band,
    with a given out basis and with each face's macro basis; faces turned away from some or all
    directions, grazing and backscatter directions included."""
    from leopol_addon.optics.spectral import choose_wavelengths

    rng = np.random.default_rng(5)
    keys = ("Au", "white_paint", "kapton_mli", "Al", "Si")
    models = ("priest_meier", "pplastic", "maxwell_beard", "maxwell_beard", "priest_meier")
    lib = [get_material(k) for k in keys]
    mats = [m.optics(550.0, model=mo) for m, mo in zip(lib, models, strict=True)]
    spectral = choose_wavelengths("clear", lib, count=3) if band else None
    k_v = np.array([0.3, -0.2, 0.93])
    k_v /= np.linalg.norm(k_v)
    k_s = rng.normal(size=(40, 3))
    k_s /= np.linalg.norm(k_s, axis=1)[:, None]
    k_s[0] = k_v  # backscatter: the facet basis's fallback
    k_s[1] = np.cross(k_v, [1.0, 0.0, 0.0])
    k_s[1] /= np.linalg.norm(k_s[1])  # 90° from the view
    w = rng.uniform(0.0, 1.0, 40)
    nrm = rng.normal(size=(30, 3))
    nrm[0] = -k_v  # turned away from the observer
    nrm[1] = np.cross(k_v, [0.0, 1.0, 0.0])  # on the observer's horizon
    nrm /= np.linalg.norm(nrm, axis=1)[:, None]
    idx = rng.integers(0, len(mats), 30)
    x = np.cross([0.0, 0.0, 1.0], k_v)
    x /= np.linalg.norm(x)
    basis = (x, np.cross(k_v, x))
    for b in (basis, None):
        got = surface_stokes_over_directions(k_s, w, k_v, nrm, mats, idx, options=options,
                                             out_basis=b, spectral=spectral, max_pairs=200)
        want = _pairwise_sum(k_s, w, k_v, nrm, mats, idx, options, b, spectral)
        assert np.all(np.isfinite(got))
        np.testing.assert_allclose(got, want, rtol=1e-12, atol=1e-14 * np.abs(want).max())
        assert np.all(got[:2] == 0.0)  # the faces the observer cannot see
        if options.diffuse and not band:
            assert np.any(got[:, 1:3] != 0.0)
        # segments: the sums over consecutive runs of directions apart (an empty one is 0)
        per = surface_stokes_over_directions(k_s, w, k_v, nrm, mats, idx, options=options,
                                             out_basis=b, spectral=spectral,
                                             segments=[12, 0, 28])
        assert per.shape == (3, 30, 4) and np.all(per[1] == 0.0)
        for part, sl in ((per[0], slice(0, 12)), (per[2], slice(12, 40))):
            want = _pairwise_sum(k_s[sl], w[sl], k_v, nrm, mats, idx, options, b, spectral)
            np.testing.assert_allclose(part, want, rtol=1e-12, atol=1e-14 * np.abs(want).max())


@pytest.mark.parametrize("options", (MATERIAL_MODE, PBRDFOptions(shadowing="smith",
                                                                  diffuse=False)))
@pytest.mark.parametrize("given_basis", (True, False))
@pytest.mark.parametrize("seg_counts", ([[9, 5], [7], [], [6, 0]],  # observer 2: none
                                        [[6, 4], [10], [3, 7], [10]]),  # 10 each: regular
                         ids=("ragged", "regular"))
def test_sum_over_directions_for_several_observers_is_a_call_per_observer(options,
                                                                          given_basis,
                                                                          seg_counts):
    """Several observers in one call (the epochs of a light curve): each face summed over its
    own observer's segments only, equal to one call per observer; an observer with fewer
    segments leaves the extra slots 0, one with no faces or no directions is harmless; the
    same with every observer's directions equally many (the regular layout's row tables);
    ``s0_only`` gives the same S0 and nothing else."""
    from leopol_addon.optics.spectral import choose_wavelengths

    rng = np.random.default_rng(11)
    keys = ("Au", "white_paint", "kapton_mli", "Si")
    models = ("priest_meier", "pplastic", "maxwell_beard", "priest_meier")
    lib = [get_material(kk) for kk in keys]
    mats = [m.optics(550.0, model=mo) for m, mo in zip(lib, models, strict=True)]
    spectral = choose_wavelengths("V", lib, count=2)

    def unit(a):
        return a / np.linalg.norm(a, axis=-1, keepdims=True)

    k_v = unit(rng.normal(size=(4, 3)))
    x = unit(np.cross([0.0, 0.0, 1.0], k_v))
    basis = (x, np.cross(k_v, x))
    seg_views = [v for v, c in enumerate(seg_counts) for _ in c]
    segments = [c for cs in seg_counts for c in cs]
    k_s = unit(rng.normal(size=(sum(segments), 3)))
    w = rng.uniform(0.1, 1.0, len(k_s))
    face_views = np.array([0] * 8 + [1] * 5 + [2] * 3 + [3] * 6)
    rng.shuffle(face_views)  # the faces of one observer need not be consecutive
    nrm = unit(rng.normal(size=(len(face_views), 3)))
    nrm[0] = -k_v[face_views[0]]  # turned away from its observer
    idx = rng.integers(0, len(mats), len(nrm))
    b = basis if given_basis else None
    got = surface_stokes_over_directions(k_s, w, k_v, nrm, mats, idx, options=options,
                                         out_basis=b, spectral=spectral, segments=segments,
                                         views=face_views, segment_views=seg_views,
                                         max_pairs=40)
    assert got.shape == (2, len(nrm), 4) and np.all(np.isfinite(got))
    assert np.all(got[:, 0] == 0.0)
    s0 = surface_stokes_over_directions(k_s, w, k_v, nrm, mats, idx, options=options,
                                        out_basis=b, spectral=spectral, segments=segments,
                                        views=face_views, segment_views=seg_views,
                                        max_pairs=40, s0_only=True)  # S0 alone: the same
    np.testing.assert_allclose(s0[..., 0], got[..., 0], rtol=1e-14, atol=0.0)
    assert np.all(s0[..., 1:] == 0.0) and np.any(got[..., 1:] != 0.0)
    start = np.cumsum([0] + [sum(c) for c in seg_counts])
    for v, cs in enumerate(seg_counts):
        rows = np.flatnonzero(face_views == v)
        if not cs:
            assert np.all(got[:, rows] == 0.0)
            continue
        sl = slice(start[v], start[v + 1])
        want = surface_stokes_over_directions(
            k_s[sl], w[sl], k_v[v], nrm[rows], mats, idx[rows], options=options,
            out_basis=None if b is None else (b[0][v], b[1][v]), spectral=spectral,
            segments=cs)
        np.testing.assert_allclose(got[:len(cs), rows], want, rtol=1e-12,
                                   atol=1e-14 * max(np.abs(want).max(), 1e-300))
        assert np.all(got[len(cs):, rows] == 0.0)
        assert np.any(want != 0.0)
    for kw, pattern in (({"views": None}, "views is needed"),
                        ({"views": face_views[:-1]}, "views must be"),
                        ({"segment_views": seg_views[::-1]}, "non-decreasing"),
                        ({"segment_views": [0] * (len(segments) - 1) + [4]}, "segment_views")):
        args = {"segments": segments, "views": face_views, "segment_views": seg_views, **kw}
        with pytest.raises(LeopolError, match=pattern):
            surface_stokes_over_directions(k_s, w, k_v, nrm, mats, idx, options=options,
                                           **args)


def test_sum_over_directions_bad_inputs():
    mats = [get_material("Al").optics(550.0)]
    k_s = np.array([[0.0, 0.0, 1.0]])
    for kw, pattern in (({"weights": [1.0, 2.0]}, "weights"),
                        ({"weights": [np.nan]}, "weights"),
                        ({"k_v": np.ones((2, 3))}, "k_v must be one direction"),
                        ({"material_index": [3]}, "material_index"),
                        ({"segments": [2]}, "segments"),
                        ({"out_basis": (np.ones((2, 3)), np.ones((2, 3)))}, "out_basis")):
        args = {"k_s": k_s, "weights": [1.0], "k_v": [0.0, 0.0, 1.0], "normal": [[0, 0, 1.0]],
                "materials": mats, "material_index": [0], **kw}
        with pytest.raises(LeopolError, match=pattern):
            surface_stokes_over_directions(**args)


def test_bad_inputs_name_the_parameter():
    o = SurfaceOptics("p", 1.5, 0.0, 0.2, 0.5, "pplastic")
    with pytest.raises(LeopolError, match="model"):
        SurfaceOptics("x", 1.5, 0.0, 0.2, 0.5, "lambert")
    with pytest.raises(LeopolError, match="volume_albedo"):
        SurfaceOptics("x", 1.5, 0.0, 0.2, 0.0, "maxwell_beard", VOLUME_ALBEDO_MAX * 1.01)
    with pytest.raises(LeopolError, match="material_index"):
        surface_stokes_unpolarized(Z, Z, Z, [o, o], np.array([0, 2]), options=MATERIAL_MODE)
    with pytest.raises(LeopolError, match="material_index"):
        surface_stokes_unpolarized(Z, Z, Z, [o, o], options=MATERIAL_MODE)
    with pytest.raises(LeopolError, match="4π"):
        maxwell_beard_mueller(Z, Z, Z, 1.5, 0.0, 0.2, diffuse_albedo=0.9, volume_albedo=0.05,
                              options=MATERIAL_MODE)
    with pytest.raises(LeopolError, match="options"):
        pplastic_mueller(Z, Z, Z, 1.5, 0.0, 0.2, options="smith")  # type: ignore[arg-type]


# --------------------------------------------------------------------------- renderer
def test_render_default_is_material_mode_and_white_paint_renders_as_paint():
    """RenderOptions' default is MATERIAL_MODE; a white-painted plate's image equals the optics
    entry point (× cos θi) and its DOP is the paint's, well below the bare binder's (paper
    mode: a rough dielectric mirror near Brewster's angle)."""
    from leopol_addon.imaging import meshes
    from leopol_addon.imaging.camera import Camera, rotation_from_view
    from leopol_addon.imaging.lights import DirectionalLight
    from leopol_addon.imaging.options import RenderOptions
    from leopol_addon.imaging.render import render_stokes

    assert RenderOptions().pbrdf == MATERIAL_MODE
    paint = get_material("white_paint").optics(550.0)
    scene = meshes.merge([meshes.plate((0, 0, 0), (2, 0, 0), (0, 2, 0))], [paint])
    ks = np.array([np.sin(np.radians(50)), 0.0, np.cos(np.radians(50))])
    kv = np.array([-np.sin(np.radians(62)), 0.1, np.cos(np.radians(62))])
    kv /= np.linalg.norm(kv)
    cam = Camera(np.array([1.0, 1.0, 0.0]) + 15 * kv, rotation_from_view(kv), 32, 32,
                 projection="orthographic", ortho_scale=3.0)
    one = {"samples": 1, "backend": "numpy"}
    img = render_stokes(scene, cam, DirectionalLight(ks), RenderOptions(**one))
    bare = render_stokes(scene, cam, DirectionalLight(ks), RenderOptions(**one,
                                                                         pbrdf=PAPER_MODE))
    lit = img.S[..., 0] > 0
    assert lit.sum() > 100
    expected = surface_stokes_unpolarized(ks, kv, Z, paint, options=MATERIAL_MODE,
                                          out_basis=cam.stokes_basis(kv[None])) * ks[2]
    np.testing.assert_allclose(img.S[lit], np.broadcast_to(expected, img.S[lit].shape),
                               rtol=2e-6, atol=1e-9)
    assert img.dop()[lit].max() < 0.5 * bare.dop()[lit].min()
    assert bare.dop()[lit].min() > 0.7
