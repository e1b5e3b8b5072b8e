"""The paper's analyses (leopol_addon.optics.analysis) against closed forms written here.

Independent oracles: the Fresnel reflectances of an absorbing medium in the real-valued
Heavens/Born & Wolf form (no complex square root, so no branch to share with the core), the
closed-form DOP of physics.md §5, seed Eq. 2 for the scalar BRDF, and Eqs. 7–9 recomputed
from B and P.
"""

from __future__ import annotations

import math

import numpy as np
import pytest

from leopol_addon.errors import LeopolError
from leopol_addon.io.atomic import atomic_write, atomic_write_text
from leopol_addon.optics.analysis import (
    S0_FLOOR,
    contrast,
    hemisphere_map,
    material_contrast,
)
from leopol_addon.optics.materials import get_material
from leopol_addon.optics.pbrdf import PBRDFOptions
from leopol_addon.optics.spec import SurfaceOptics


# --------------------------------------------------------------------------- oracles
def rs_rp(theta: np.ndarray, n: float, k: float) -> tuple[np.ndarray, np.ndarray]:
    """Rs, Rp of a medium n + ik at incidence angle theta (radians), real-valued form:
    a² − b² = n² − k² − sin²θ, 2ab = 2nk;  Rs = ((a − cos)² + b²)/((a + cos)² + b²),
    Rp = Rs · ((a − sin·tan)² + b²)/((a + sin·tan)² + b²)."""
    s2 = np.sin(theta) ** 2
    c = np.cos(theta)
    t = n * n - k * k - s2
    root = np.sqrt(t * t + 4 * n * n * k * k)
    a = np.sqrt(0.5 * (root + t))
    b = np.sqrt(np.maximum(0.5 * (root - t), 0.0))
    rs = ((a - c) ** 2 + b**2) / ((a + c) ** 2 + b**2)
    st = np.sin(theta) * np.tan(theta)
    rp = rs * ((a - st) ** 2 + b**2) / ((a + st) ** 2 + b**2)
    return rs, rp


def cos_phase(ti, pi_, tr, pr):
    """cos 2β = k_s·k_v by spherical trigonometry (all in degrees)."""
    ti, pi_, tr, pr = (np.radians(x) for x in (ti, pi_, tr, pr))
    return np.cos(ti) * np.cos(tr) + np.sin(ti) * np.sin(tr) * np.cos(pr - pi_)


def closed_form_dop(ti, pi_, tr, pr, n, k):
    beta = 0.5 * np.arccos(np.clip(cos_phase(ti, pi_, tr, pr), -1, 1))
    rs, rp = rs_rp(beta, n, k)
    return np.abs(rs - rp) / (rs + rp), beta


def seed_eq2_f00(ti, pi_, tr, pr, n, k, sigma):
    """Scalar f00 of seed Eq. 2 with M00 = (Rs + Rp)/2 (paper mode)."""
    beta = 0.5 * np.arccos(np.clip(cos_phase(ti, pi_, tr, pr), -1, 1))
    ci, cr = np.cos(np.radians(ti)), np.cos(np.radians(tr))
    cos_a = (ci + cr) / (2 * np.cos(beta))
    tan2 = (1 - cos_a**2) / cos_a**2
    d = np.exp(-tan2 / (2 * sigma**2)) / (2 * np.pi * sigma**2 * cos_a**4)
    rs, rp = rs_rp(beta, n, k)
    return d * 0.5 * (rs + rp) / (4 * ci * cr)


AL = SurfaceOptics("Al", 1.015, 6.627, 0.2)
GLASS = SurfaceOptics("glass", 1.5, 0.0, 0.2)


def test_oracle_fresnel_matches_physics_reference_values():
    rs, rp = rs_rp(np.radians([0.0, 45.0, 60.0, 80.0]), 1.015, 6.627)
    np.testing.assert_allclose(rs, [0.91538, 0.93971, 0.95709, 0.98492], atol=6e-5)
    np.testing.assert_allclose(rp, [0.91538, 0.88305, 0.84360, 0.73463], atol=6e-5)
    rs, rp = rs_rp(np.radians([45.0, math.degrees(math.atan(1.5))]), 1.5, 0.0)
    np.testing.assert_allclose([rs[0], rp[0]], [0.09201, 0.00847], atol=6e-5)
    assert rp[1] < 1e-12


# --------------------------------------------------------------------------- hemisphere
def _mirror_index(phi: np.ndarray, axis_deg: float) -> np.ndarray:
    """For each φ on the grid, the index of its mirror 2·axis − φ (mod 360) on the grid."""
    target = (2 * axis_deg - phi) % 360.0
    diff = np.abs((phi[None, :] - target[:, None] + 180.0) % 360.0 - 180.0)
    idx = np.argmin(diff, axis=1)
    assert np.all(diff[np.arange(phi.size), idx] < 1e-9), "grid has no mirrored point"
    return idx


@pytest.mark.parametrize("optics", [AL, GLASS, SurfaceOptics("Si", 4.077, 0.028, 0.05)])
def test_hemisphere_symmetric_about_forward_plane(optics):
    m = hemisphere_map(optics, 40.0, 0.0, n_theta=45, n_phi=181)
    j = _mirror_index(m.phi_r_deg, 180.0)
    np.testing.assert_allclose(m.dop, m.dop[:, j], atol=1e-12)
    np.testing.assert_allclose(m.brdf, m.brdf[:, j], rtol=1e-10, atol=1e-300)
    # The mirror reverses the sense of rotation: AoP(φ) = −AoP(mirror) (mod 180°).
    both = np.isfinite(m.aop_deg) & np.isfinite(m.aop_deg[:, j])
    s = (m.aop_deg + m.aop_deg[:, j])[both]
    assert both.sum() > 0.5 * both.size
    np.testing.assert_allclose(np.abs((s + 90.0) % 180.0 - 90.0), 0.0, atol=1e-7)


def test_hemisphere_symmetric_for_other_sun_azimuth():
    m = hemisphere_map(AL, 25.0, 40.0, n_theta=30, n_phi=361)  # axis φr = 220°
    j = _mirror_index(m.phi_r_deg, 220.0)
    np.testing.assert_allclose(m.dop, m.dop[:, j], atol=1e-12)


@pytest.mark.parametrize(
    "optics, theta_i",
    [(AL, 15.0), (AL, 60.0), (GLASS, 30.0), (SurfaceOptics("Ti", 2.542, 3.435, 0.35), 45.0),
     (SurfaceOptics("Si", 4.077, 0.028, 0.05), 60.0), (SurfaceOptics("n<1", 0.4, 2.5, 0.1), 0.0)],
)
def test_hemisphere_dop_is_the_closed_form_everywhere_lit(optics, theta_i):
    m = hemisphere_map(optics, theta_i, 0.0, n_theta=45, n_phi=91)
    tt, pp = np.meshgrid(m.theta_r_deg, m.phi_r_deg, indexing="ij")
    dop, beta = closed_form_dop(theta_i, 0.0, tt, pp, optics.n, optics.k)
    assert m.dop.shape == tt.shape
    assert np.all(np.isfinite(m.dop))
    np.testing.assert_allclose(m.dop[m.lit], dop[m.lit], atol=1e-9)
    # Unlit points are genuine underflow of the Gaussian lobe, nothing else.
    assert m.lit.mean() > 0.8
    if not m.lit.all():
        cos_a = (np.cos(np.radians(theta_i)) + np.cos(np.radians(tt))) / (2 * np.cos(beta))
        exponent = (1 / cos_a**2 - 1) / (2 * optics.sigma**2)
        assert np.all(exponent[~m.lit] > 600.0)
        assert np.all(m.brdf[~m.lit] <= S0_FLOOR)
        assert np.all(m.dop[~m.lit] == 0.0) and np.all(np.isnan(m.aop_deg[~m.lit]))


def test_hemisphere_brdf_is_seed_eq2():
    m = hemisphere_map(AL, 30.0, 0.0, n_theta=30, n_phi=73)
    tt, pp = np.meshgrid(m.theta_r_deg, m.phi_r_deg, indexing="ij")
    f = seed_eq2_f00(30.0, 0.0, tt, pp, AL.n, AL.k, AL.sigma)
    np.testing.assert_allclose(m.brdf, f, rtol=1e-9)


def test_hemisphere_aop_is_perpendicular_to_scattering_plane():
    """physics.md §5: for Rs > Rp the E-vector lies along k_s × k_v."""
    ti = 35.0
    m = hemisphere_map(AL, ti, 0.0, n_theta=30, n_phi=73)
    tt, pp = (np.radians(x) for x in np.meshgrid(m.theta_r_deg, m.phi_r_deg, indexing="ij"))
    ks = np.array([math.sin(math.radians(ti)), 0.0, math.cos(math.radians(ti))])
    kv = np.stack([np.sin(tt) * np.cos(pp), np.sin(tt) * np.sin(pp), np.cos(tt)], axis=-1)
    s_out = np.stack([-np.sin(pp), np.cos(pp), np.zeros_like(pp)], axis=-1)  # z × k_v, unit
    p_out = np.cross(kv, s_out)
    a = np.radians(m.aop_deg)
    e = np.cos(a)[..., None] * s_out + np.sin(a)[..., None] * p_out
    normal = np.cross(ks, kv)
    norm = np.linalg.norm(normal, axis=-1)
    ok = np.isfinite(a) & (norm > 1e-6)
    assert ok.mean() > 0.9
    align = np.abs(np.sum(e * normal, axis=-1))[ok] / norm[ok]
    np.testing.assert_allclose(align, 1.0, atol=1e-9)


def test_hemisphere_grid_and_edge_angles():
    m = hemisphere_map(AL, 0.0, 0.0, n_theta=90, n_phi=361)
    np.testing.assert_allclose(m.theta_r_deg, np.arange(90.0))
    np.testing.assert_allclose(m.phi_r_deg, np.arange(361.0))
    assert m.theta_r_deg.max() < 90.0
    assert np.all(np.isfinite(m.dop)) and np.all(np.isfinite(m.brdf))
    # Sun on the horizon (valid input): finite everywhere, DOP never NaN, within [0, 1].
    g = hemisphere_map(AL, 90.0, 0.0, n_theta=10, n_phi=13)
    assert np.all(np.isfinite(g.dop)) and np.all(np.isfinite(g.brdf))
    assert np.all((g.dop >= 0.0) & (g.dop <= 1.0 + 1e-12))


def test_hemisphere_options_change_brdf_not_paper_dop():
    plain = hemisphere_map(AL, 45.0, n_theta=20, n_phi=37)
    smith = hemisphere_map(AL, 45.0, n_theta=20, n_phi=37, options=PBRDFOptions("smith"))
    assert np.all(smith.brdf <= plain.brdf * (1 + 1e-12))
    np.testing.assert_allclose(smith.dop[smith.lit], plain.dop[smith.lit], atol=1e-9)
    paint = SurfaceOptics("paint", 1.5, 0.0, 0.3, diffuse_albedo=0.8)
    dif = hemisphere_map(paint, 45.0, n_theta=20, n_phi=37,
                         options=PBRDFOptions(diffuse=True))
    spec = hemisphere_map(paint, 45.0, n_theta=20, n_phi=37)
    np.testing.assert_allclose(dif.brdf, spec.brdf + 0.8 / math.pi, rtol=1e-10)
    assert np.all(dif.dop <= spec.dop + 1e-12)  # the diffuse term only dilutes the DOP


@pytest.mark.parametrize("bad", [-1.0, 90.5, float("nan"), float("inf")])
def test_hemisphere_rejects_bad_theta(bad):
    with pytest.raises(LeopolError, match="theta_i"):
        hemisphere_map(AL, bad)


def test_hemisphere_rejects_bad_phi_and_grid():
    with pytest.raises(LeopolError, match="phi_i"):
        hemisphere_map(AL, 30.0, float("nan"))
    with pytest.raises(LeopolError, match="n_theta"):
        hemisphere_map(AL, 30.0, n_theta=1)


# --------------------------------------------------------------------------- the paper's claims
@pytest.fixture(scope="module")
def paper_maps():
    si = get_material("Si").optics(550.0)
    al = get_material("Al").optics(550.0)
    return {o.name: [hemisphere_map(o, t, 0.0, n_theta=90, n_phi=181)
                     for t in (15.0, 30.0, 45.0, 60.0)] for o in (si, al)}


def test_paper_panel_reaches_high_dop_at_60(paper_maps):
    m60 = paper_maps["Si"][3]
    assert m60.theta_i_deg == 60.0
    assert m60.dop[m60.lit].max() >= 0.8


def test_paper_body_dop_stays_low(paper_maps):
    for m in paper_maps["Al"]:
        assert m.dop.max() <= 0.15


def test_paper_dop_rises_with_theta_i(paper_maps):
    for maps in paper_maps.values():
        peak = [m.dop[m.lit].max() for m in maps]
        spec = [m.dop[int(round(m.theta_i_deg)), 90] for m in maps]  # θr = θi, φr = 180°
        assert all(m.phi_r_deg[90] == 180.0 for m in maps)
        assert np.all(np.diff(peak) > 0) and np.all(np.diff(spec) > 0)


# --------------------------------------------------------------------------- contrasts
@pytest.fixture(scope="module")
def metals():
    return [get_material(n).optics(550.0) for n in ("Al", "Mg", "Ti")]


def test_contrast_curves_are_the_closed_forms(metals):
    r = material_contrast(metals, "Al")
    np.testing.assert_allclose(r.theta_i_deg, np.arange(86.0))
    for o in metals:
        dop, _ = closed_form_dop(r.theta_i_deg, 0.0, 45.0, 180.0, o.n, o.k)
        np.testing.assert_allclose(r.dop[o.name], dop, atol=1e-10)
        f = seed_eq2_f00(r.theta_i_deg, 0.0, 45.0, 180.0, o.n, o.k, o.sigma)
        np.testing.assert_allclose(r.brdf[o.name], f, rtol=1e-9)


def test_contrasts_follow_eqs_7_to_9(metals):
    r = material_contrast(metals, "Al", theta_i_deg=np.arange(0.0, 86.0, 5.0))
    assert r.others == ("Mg", "Ti")
    assert set(r.c_b) == {"Mg", "Ti"}
    b_al, p_al = r.brdf["Al"], r.dop["Al"]
    for name in r.others:
        cb = np.abs(b_al - r.brdf[name]) / r.brdf[name]
        cp = np.abs(p_al - r.dop[name]) / r.dop[name]
        np.testing.assert_allclose(r.c_b[name], cb, rtol=1e-12)
        np.testing.assert_allclose(r.c_p[name], cp, rtol=1e-12)
        np.testing.assert_allclose(r.delta_pct[name], (cp - cb) * 100.0, rtol=1e-12)
        assert not r.masked[name].any()
        peak, where = r.max_delta(name)
        j = int(np.argmax((cp - cb) * 100.0))
        assert peak == pytest.approx((cp - cb)[j] * 100.0) and where == r.theta_i_deg[j]


def test_paper_titanium_contrast_gain(metals):
    r = material_contrast(metals, "Al")
    peak, _ = r.max_delta("Ti")
    assert 15.0 <= peak <= 35.0  # the paper: "nearly 25 %"
    assert np.all(r.delta_pct["Ti"] > 0)  # DOP separates Ti from Al better than BRDF


def test_contrast_masks_vanishing_dop_instead_of_inf():
    """Receiver in the Sun's half-plane at θr = 45°: at θi = 45° the Sun is behind the observer
    (exact backscatter, β = 0), P_i = 0 for every material, Eq. 8 is undefined there."""
    r = material_contrast([AL, GLASS], "Al", theta_i_deg=np.arange(30.0, 61.0),
                          theta_r_deg=45.0, phi_r_deg=0.0)
    at = r.theta_i_deg == 45.0
    assert r.dop["glass"][at] == pytest.approx(0.0, abs=1e-12)
    np.testing.assert_array_equal(r.masked["glass"], at)
    assert np.all(np.isnan(r.c_p["glass"][at])) and np.all(np.isnan(r.delta_pct["glass"][at]))
    for arr in (r.c_b["glass"], r.c_p["glass"], r.delta_pct["glass"]):
        assert not np.any(np.isinf(arr))
        assert np.all(np.isfinite(arr[~at]))
    # C_B stays defined there (B_i > 0), only C_P and Δ are masked.
    assert np.all(np.isfinite(r.c_b["glass"]))


def test_contrast_helper_masks_zero_denominators():
    c, ok = contrast([1.0, 2.0, 3.0, np.nan], [0.0, 1e-9, 4.0, 1.0], floor=1e-6)
    np.testing.assert_array_equal(ok, [False, False, True, False])
    assert np.all(np.isnan(c[~ok])) and c[2] == pytest.approx(0.25)


def test_contrast_rejects_bad_input(metals):
    with pytest.raises(LeopolError, match="reference"):
        material_contrast(metals, "Cu")
    with pytest.raises(LeopolError, match="unique"):
        material_contrast([AL, AL], "Al")
    with pytest.raises(LeopolError, match="theta_i"):
        material_contrast(metals, "Al", theta_i_deg=[10.0, 95.0])
    with pytest.raises(LeopolError, match="theta_r"):
        material_contrast(metals, "Al", theta_r_deg=-5.0)
    with pytest.raises(LeopolError, match="phi_r"):
        material_contrast(metals, "Al", phi_r_deg=float("inf"))


# --------------------------------------------------------------------------- atomic_write
def test_atomic_write_success_replaces(tmp_path):
    target = tmp_path / "sub" / "a.csv"
    atomic_write_text(target, "old\n")
    with atomic_write(target) as tmp:
        assert tmp.parent == target.parent and tmp.suffix == ".csv" and tmp != target
        tmp.write_text("new\n")
        assert target.read_text() == "old\n"  # not visible before the body finishes
    assert target.read_text() == "new\n"
    assert sorted(p.name for p in target.parent.iterdir()) == ["a.csv"]


def test_atomic_write_leaves_nothing_when_body_raises(tmp_path):
    target = tmp_path / "b.png"
    with pytest.raises(RuntimeError, match="boom"), atomic_write(target) as tmp:
        tmp.write_bytes(b"partial")
        raise RuntimeError("boom")
    assert list(tmp_path.iterdir()) == []
    atomic_write_text(target, "kept")
    with pytest.raises(KeyError), atomic_write(target) as tmp:
        tmp.write_text("half")
        raise KeyError("x")
    assert target.read_text() == "kept"
    assert [p.name for p in tmp_path.iterdir()] == ["b.png"]


# --------------------------------------------------------------------------- issue 17
def test_sphere_dop_in_paper_mode_is_fresnel_at_half_the_phase_angle():
    """In paper mode every facet of the sphere that reflects toward the observer does so with
    β = g/2 (cos 2β = k_s·k_v) and the same s axis (∝ k_s × k_v): the disk-integrated DOP is
    the Fresnel DOP (Rs − Rp)/(Rs + Rp) at β = g/2, whatever σ, and it is polarized ⟂ the
    scattering plane (S1 > 0 in the basis x ⟂ that plane)."""
    from leopol_addon.optics.dop_phase import sphere_phase_curve
    from leopol_addon.optics.fresnel import fresnel_reflectance
    from leopol_addon.optics.pbrdf import PAPER_MODE

    g = np.array([20.0, 60.0, 100.0, 140.0])
    for o in (SurfaceOptics("glass", 1.5, 0.0, 0.3), SurfaceOptics("Si", 4.077, 0.028, 0.05)):
        c = sphere_phase_curve(o, g, options=PAPER_MODE, n_normals=4000)
        rs, rp = fresnel_reflectance(np.cos(np.radians(g / 2)), o.n, o.k)
        np.testing.assert_allclose(c.dop, (rs - rp) / (rs + rp), rtol=1e-9)
        assert np.all(c.stokes[:, 1] > 0)


def test_sphere_of_an_interface_free_diffuser_is_unpolarized():
    """n = 1: no specular term and T = 1, so every model's sphere is unpolarized (DOP 0) and its
    S0 follows the Lambert sphere phase law ∝ (sin g + (π − g) cos g) for the Lambertian term."""
    from leopol_addon.optics.dop_phase import sphere_phase_curve
    from leopol_addon.optics.pbrdf import MATERIAL_MODE

    g = np.array([10.0, 50.0, 90.0, 130.0])
    gr = np.radians(g)
    law = np.sin(gr) + (np.pi - gr) * np.cos(gr)
    for model in ("priest_meier", "pplastic", "maxwell_beard"):
        c = sphere_phase_curve(SurfaceOptics("d", 1.0, 0.0, 0.2, 0.7, model), g,
                               options=MATERIAL_MODE, n_normals=40000)
        assert np.all(c.dop < 1e-12)
        np.testing.assert_allclose(c.stokes[:, 0] / c.stokes[0, 0], law / law[0], rtol=2e-3)


def test_paper_summary_says_paper_mode_and_claims_reproduced(tmp_path):
    from leopol_addon.optics.paper import run_paper, summary_markdown
    from leopol_addon.optics.pbrdf import MATERIAL_MODE

    result = run_paper()
    assert result.options.is_paper_mode
    assert all(c.reproduced for c in result.claims) and len(result.claims) == 4
    text = summary_markdown(result)
    assert "paper mode (pure Priest–Meier: no shadowing, no diffuse term)" in text
    assert "explicit switch" in text
    other = summary_markdown(run_paper(options=MATERIAL_MODE, n_theta=12, n_phi=13))
    assert "Not paper mode" in other


def test_hemisphere_map_and_contrast_for_any_model():
    """The analyses dispatch on the material's model: paper mode ignores it; with the
    depolarizing sub-surface terms (priest_meier, maxwell_beard) a painted surface's DOP is
    below the bare binder's everywhere lit; pplastic's base is itself polarized (p, by the exit
    refraction), so near the horizon, far from the specular lobe, its DOP can exceed it."""
    from leopol_addon.optics.materials import get_material
    from leopol_addon.optics.pbrdf import MATERIAL_MODE, PAPER_MODE

    paint = get_material("white_paint").optics(550.0)
    bare = hemisphere_map(paint, 45.0, options=PAPER_MODE, n_theta=18, n_phi=37)
    for model in ("priest_meier", "maxwell_beard", "pplastic"):
        o = get_material("white_paint").optics(550.0, model=model)
        assert np.array_equal(hemisphere_map(o, 45.0, options=PAPER_MODE, n_theta=18,
                                             n_phi=37).dop, bare.dop)
        m = hemisphere_map(o, 45.0, options=MATERIAL_MODE, n_theta=18, n_phi=37)
        lit = m.lit & bare.lit & (bare.dop > 1e-3)
        if model == "pplastic":
            assert np.any(m.dop[lit] > bare.dop[lit])
            assert np.median(m.dop[lit] / bare.dop[lit]) < 0.5
        else:
            assert np.all(m.dop[lit] < bare.dop[lit])
    glass = get_material("cover_glass").optics(550.0)
    c = material_contrast([paint, glass], "white_paint", options=MATERIAL_MODE)
    assert np.all(np.isfinite(c.brdf["cover_glass"])) and c.options == MATERIAL_MODE
