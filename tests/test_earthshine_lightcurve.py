"""Earthshine and bands in light curves (issue 13 items 1–3): per-source columns, the
self-shadowing toward the Earth against an independent ray count, the automatic skip, band
magnitudes and extinction."""

from __future__ import annotations

import math

import numpy as np
import pytest

from leopol_addon.errors import LeopolError
from leopol_addon.imaging.lightcurve import LightCurveOptions, light_curve
from leopol_addon.imaging.meshes import merge, plate
from leopol_addon.optics.pbrdf import PBRDFOptions
from leopol_addon.optics.spec import SurfaceOptics
from leopol_addon.optics.spectral import get_band
from leopol_addon.orbit.earthshine import R_EARTH_KM, earth_cap
from leopol_addon.orbit.magnitudes import airmass_kasten_young, apparent_magnitude

WHITE = SurfaceOptics("white", 1.0, 0.0, 0.3, 0.9)  # n = 1: diffuse only
ALT = 500.0
R = R_EARTH_KM + ALT
NADIR = np.array([0.0, 0.0, 1.0])  # body +Z toward the Earth (placement.py)
KS = np.array([[0.0, 0.0, -1.0]])  # Sun at the zenith: the sub-satellite point is lit
KV = np.array([[0.6, 0.0, 0.8]])  # observer below, seeing the Earth-facing side
DIFFUSE = PBRDFOptions(diffuse=True)


def _opts(**kw):
    base = dict(pbrdf=DIFFUSE, earthshine="on", pixels_across=32, earthshine_rays=64,
                earthshine_nodes=(32, 64))
    base.update(kw)
    return LightCurveOptions(**base)


def test_unshadowed_plate_sees_the_cap_irradiance():
    """A white plate facing the Earth, lit only by it: S0_earth = ρ/π · E_cap · A cos θr."""
    scene = merge([plate([0, 0, 0], [1, 0, 0], [0, 1, 0], 2)], [WHITE])
    lc = light_curve(scene, KS, KV, nadir=[NADIR], distance_km=[R], options=_opts())
    cap = earth_cap(NADIR, R, KS[0], 0.3, n_theta=32, n_phi=64)
    want = 0.9 / math.pi * float(cap.irradiance(NADIR)) * 1.0 * 0.8
    assert lc.S_earth[0, 0] == pytest.approx(want, rel=1e-9)
    assert lc.S[0, 0] == pytest.approx(want, rel=1e-9)  # the Sun does not light its face
    cols = lc.columns()
    assert cols["S0_sun_m2_sr"][0] == pytest.approx(0.0, abs=1e-15)
    assert cols["earth_share"][0] == pytest.approx(1.0)
    assert lc.info["earthshine"]["epochs_computed"] == 1


def _blocked_reference(cap, n_grid=40):
    """Independent: the Earth-facing unit plate's mean irradiance with the half-plane blocker
    z = 1, x in [-50, 0], |y| <= 50, counted analytically node by node on a grid of points."""
    g = (np.arange(n_grid) + 0.5) / n_grid - 0.5
    px, py = np.meshgrid(g, g, indexing="ij")
    d, w = cap.directions, cap.weights
    cos = np.clip(d @ NADIR, 0.0, None)
    t = 1.0 / np.where(d[:, 2] > 0, d[:, 2], np.inf)
    hx = px.reshape(-1, 1) + t * d[:, 0]
    hy = py.reshape(-1, 1) + t * d[:, 1]
    blocked = (d[:, 2] > 0) & (hx >= -50) & (hx <= 0) & (np.abs(hy) <= 50)
    return float(np.mean(((~blocked) * (w * cos)).sum(axis=1)))


def test_self_shadowing_toward_the_earth():
    """A large plate between the target plate and half of the Earth: the earthshine S0 drops
    to the analytically counted unblocked irradiance (within 4 standard errors of the shadow
    rays plus the quadrature error)."""
    target = plate([0, 0, 0], [1, 0, 0], [0, 1, 0], 4)
    blocker = plate([-25, 0, 1], [0, 100, 0], [50, 0, 0], 1, material=0)  # normal −Z
    scene = merge([target, blocker], [WHITE])
    lc = light_curve(scene, KS, KV, nadir=[NADIR], distance_km=[R],
                     options=_opts(pixels_across=64))
    cap = earth_cap(NADIR, R, KS[0], 0.3, n_theta=32, n_phi=64)
    want = 0.9 / math.pi * _blocked_reference(cap) * 0.8
    free = 0.9 / math.pi * float(cap.irradiance(NADIR)) * 0.8
    assert want < 0.8 * free  # the blocker matters
    err = float(lc.earth_error[0])
    assert abs(lc.S_earth[0, 0] - want) <= 4.0 * err + 1e-3 * want
    assert err < 0.05 * want  # and the error estimate is informative


def _shadowed_scene():
    target = plate([0, 0, 0], [1, 0, 0], [0, 1, 0], 4)
    blocker = plate([-25, 0, 1], [0, 100, 0], [50, 0, 0], 1, material=0)  # normal −Z
    return merge([target, blocker], [WHITE])


def test_shadow_rays_stop_at_their_error_target():
    """Shadow rays come in rounds, each casting what the blocked share found so far needs,
    until their standard error is within half of earthshine_error × S0: a loose target stops
    after the first round (fewer rays than samples), a tighter one after two or three rounds
    (the second planned from the first: rounds doubling the rays took four), one out of reach
    (planned for half the cap blocked) casts all ``earthshine_rays`` per sample at once, as
    does a ray error target of 0; the error reported shrinks with the rays (~1/√M)."""
    scene = _shadowed_scene()
    runs = {}
    for target, rays, ray_error in ((0.5, 16, None), (0.05, 16, None), (1e-9, 16, None),
                                    (0.5, 8, 0.0)):
        lc = light_curve(scene, KS, KV, nadir=[NADIR], distance_km=[R],
                         options=_opts(pixels_across=64, samples=32, earthshine_rays=rays,
                                       earthshine_error=target, earthshine_ray_error=ray_error,
                                       earthshine_nodes=(8, 16)))
        runs[target, rays] = lc.info["earthshine"], float(lc.earth_error[0])
    (loose, err_loose), (strict, err_strict) = runs[0.5, 16], runs[1e-9, 16]
    mid, every = runs[0.05, 16][0], runs[0.5, 8][0]
    assert loose["max_shadow_rounds"] == 1 and loose["max_shadow_rays_per_sample_cast"] < 1
    assert 2 <= mid["max_shadow_rounds"] <= 3 and loose["rays"] < mid["rays"] < strict["rays"]
    assert strict["max_shadow_rays_per_sample_cast"] == 16 and strict["max_shadow_rounds"] == 1
    assert every["max_shadow_rays_per_sample_cast"] == 8 and every["max_shadow_rounds"] == 1
    assert strict["rays"] == 2 * every["rays"]  # all the samples, 16 and 8 rays each
    shadow_loose = loose["max_shadow_ray_error_of_total_s0"]
    shadow_strict = strict["max_shadow_ray_error_of_total_s0"]
    expected = math.sqrt(loose["rays"] / strict["rays"])
    assert 0.6 * expected < shadow_strict / shadow_loose < 1.6 * expected
    assert err_strict < err_loose
    # no sample sees the cap (a plate facing away from the Earth, seen from above): the
    # rounds end all the same, with nothing cast
    away = merge([plate([0, 0, 0], [0, 1, 0], [1, 0, 0], 2)], [WHITE])  # normal −Z
    lc = light_curve(away, -KS, -KV, nadir=[NADIR], distance_km=[R],
                     options=_opts(earthshine_rays=8, earthshine_ray_error=0.0))
    assert lc.info["earthshine"]["rays"] == 0 and lc.S_earth[0, 0] == 0.0
    with pytest.raises(LeopolError, match="earthshine_ray_error"):
        LightCurveOptions(earthshine="on", earthshine_ray_error=-1.0)


GLOSSY = SurfaceOptics("glossy", 1.5, 0.0, 0.1, 0.0)  # a dielectric: polarizes


def _tilted_targets(blocker: bool):
    """Three plates tilted 0 and ±35° about y (three groups; the flat one glossy, mirroring
    the Earth toward KV), under the half-plane blocker z = 2, y > 0.5 (or without it)."""
    parts = []
    for i, (a, x0) in enumerate(((0.0, 0.0), (35.0, -6.0), (-35.0, 6.0))):
        c, s = math.cos(math.radians(a)), math.sin(math.radians(a))
        parts.append(plate([x0, 0, 0], [2 * c, 0, -2 * s], [0, 4, 0], 4,
                           material=int(i == 0)))
    if blocker:  # beside the plates as the observer sees them, over part of their cap
        parts.append(plate([0, 50.5, 2], [0, 100, 0], [60, 0, 0], 1, material=0))
    return merge(parts, [WHITE, GLOSSY])


def test_shadow_rays_are_unbiased_and_leave_an_unblocked_cap_exact():
    """The shadow rays are drawn by each sample's share of the earthshine (a few hundred for
    the whole target, fewer than one per sample): over 32 seeds their mean S0 and S1 agree
    with all rays cast (64 per sample) to 4 standard errors of the mean, with groups of
    different tilts, materials and blocked shares, and their reported standard error is the
    spread of what they take away (the same seed's samples without them) to within 0.7–4×
    (0.85× here, 0.93× over 160 seeds: the rounds stop on the estimate, and this target
    falls at the first round's error, so the runs that stop early report a little less than
    they spread); where nothing
    blocks the cap the estimate is exactly the unshadowed Stokes vector (no sampling noise
    on S1..S3)."""
    kw = dict(nadir=[NADIR], distance_km=[R])
    base = dict(pixels_across=64, samples=16, earthshine_nodes=(8, 16),
                pbrdf=PBRDFOptions(diffuse=True))
    scene = _tilted_targets(True)
    ref = light_curve(scene, KS, KV, **kw, options=_opts(earthshine_rays=64,
                                                         earthshine_ray_error=0.0, **base))
    ref_se = float(ref.info["earthshine"]["max_shadow_ray_error_of_total_s0"] * ref.S[0, 0])
    got, se, per_sample, blocked = [], [], [], []
    for seed in range(32):
        opts = dict(seed=seed, earthshine_error=0.1, **base)
        lc = light_curve(scene, KS, KV, **kw, options=_opts(**opts))
        got.append(lc.S_earth[0, :3])
        se.append(lc.info["earthshine"]["max_shadow_ray_error_of_total_s0"] * lc.S[0, 0])
        per_sample.append(lc.info["earthshine"]["max_shadow_rays_per_sample_cast"])
        # the same seed's samples without shadow rays: what they took away alone
        unshadowed = light_curve(scene, KS, KV, **kw, options=_opts(shadows=False, **opts))
        blocked.append(float(unshadowed.S_earth[0, 0] - lc.S_earth[0, 0]))
    got = np.array(got)
    assert max(per_sample) < 1.0
    # the reported standard error against the shadow rays' own spread over the seeds
    spread = float(np.std(blocked, ddof=1))
    assert spread > 0 and 0.7 * spread <= float(np.mean(se)) <= 4.0 * spread
    free = light_curve(scene, KS, KV, **kw, options=_opts(shadows=False, **base)).S_earth[0]
    assert ref.S_earth[0, 0] < 0.85 * free[0] and abs(free[1]) > 0.02 * free[0]
    tol = 4.0 * (float(np.mean(se)) / math.sqrt(len(got)) + ref_se)
    assert np.all(np.abs(got.mean(axis=0) - ref.S_earth[0, :3]) <= tol)
    assert float(np.std(got[:, 0], ddof=1)) > 0  # the seeds do differ
    open_scene = _tilted_targets(False)
    lc = light_curve(open_scene, KS, KV, **kw, options=_opts(**base))
    free = light_curve(open_scene, KS, KV, **kw, options=_opts(shadows=False, **base))
    assert lc.info["earthshine"]["rays"] > 0
    np.testing.assert_allclose(lc.S_earth, free.S_earth, rtol=1e-12, atol=1e-15)


def test_shadow_ray_error_estimate_covers_the_spread_over_seeds():
    """The shadow rays' reported standard error (one ray per sample: the loosest round) is
    no smaller than the actual spread of the earthshine S0 over 24 independent seeds (to the
    sampling error of a standard deviation from 24 runs), and not wildly larger."""
    scene = _shadowed_scene()
    s0, se = [], []
    for seed in range(24):
        lc = light_curve(scene, KS, KV, nadir=[NADIR], distance_km=[R],
                         options=_opts(pixels_across=16, earthshine_rays=1, seed=seed,
                                       earthshine_nodes=(8, 16)))
        s0.append(float(lc.S_earth[0, 0]))
        total = float(lc.S[0, 0])
        se.append(lc.info["earthshine"]["max_shadow_ray_error_of_total_s0"] * total)
    spread = float(np.std(s0, ddof=1))
    assert spread > 0
    assert 0.7 * spread <= float(np.mean(se)) <= 4.0 * spread


def test_coplanar_faces_of_float32_vertices_are_one_group(monkeypatch):
    """A glossy plate of 128 triangles whose float32 vertices make their normals differ by
    ~1e-7: its earthshine is one evaluation at the mean normal (GROUP_DECIMALS), equal to
    one evaluation per face (every normal its own group) to 1e-9."""
    import dataclasses

    from leopol_addon.imaging import sources

    glossy = SurfaceOptics("Al", 1.2, 7.0, 0.05)
    part = plate([0.3, -0.2, 0.1], [1, 0, 0], [0, 1, 0], 8)
    c, s = math.cos(0.05), math.sin(0.05)  # tilted a little: not exact in float32
    tilt = np.array([[1.0, 0.0, 0.0], [0.0, c, -s], [0.0, s, c]])
    v = (part.vertices @ tilt.T).astype(np.float32)
    scene = merge([dataclasses.replace(part, vertices=v.astype(float))], [glossy])
    spread = np.ptp(scene.face_normals, axis=0).max()
    assert 1e-9 < spread < 1e-6
    groups = []
    real = sources.es.earthshine_stokes_views

    def spy(caps, normals, *a, **k):
        groups.append(len(normals))
        return real(caps, normals, *a, **k)
    monkeypatch.setattr(sources.es, "earthshine_stokes_views", spy)
    kv = np.array([[0.3, 0.0, 0.954]])
    kv /= np.linalg.norm(kv)
    opts = _opts(pbrdf=PBRDFOptions(shadowing="smith"), shadows=False,
                 earthshine_nodes=(16, 32), earthshine_error=1.0)  # one rule for both
    grouped = light_curve(scene, KS, kv, nadir=[NADIR], distance_km=[R], options=opts)
    assert max(groups) == 1
    groups.clear()
    monkeypatch.setattr(sources, "GROUP_DECIMALS", 15)
    per_face = light_curve(scene, KS, kv, nadir=[NADIR], distance_km=[R], options=opts)
    assert max(groups) > 2  # float32 normals: a few distinct values
    np.testing.assert_allclose(grouped.S_earth, per_face.S_earth, rtol=1e-9, atol=0)
    assert grouped.S_earth[0, 0] > 0


def test_shadows_off_ignores_the_blocker():
    target = plate([0, 0, 0], [1, 0, 0], [0, 1, 0], 2)
    blocker = plate([-25, 0, 1], [0, 100, 0], [50, 0, 0], 1)
    scene = merge([target, blocker], [WHITE])
    lc = light_curve(scene, KS, KV, nadir=[NADIR], distance_km=[R],
                     options=_opts(shadows=False))
    cap = earth_cap(NADIR, R, KS[0], 0.3, n_theta=32, n_phi=64)
    assert lc.S_earth[0, 0] == pytest.approx(0.9 / math.pi * float(cap.irradiance(NADIR))
                                             * 0.8, rel=1e-9)


def test_auto_skips_a_negligible_earthshine():
    """A plate facing the Sun and the observer, edge-on to the Earth: earthshine's share is
    tiny; "auto" skips it (reported), a zero tolerance computes it."""
    scene = merge([plate([0, 0, 0], [0, 1, 0], [0, 0, 1], 2)], [WHITE])  # normal +X
    ks = np.array([[1.0, 0.0, -0.2]]) / math.hypot(1.0, 0.2)
    kv = np.array([[1.0, 0.0, 0.0]])
    lc = light_curve(scene, ks, kv, nadir=[NADIR], distance_km=[R],
                     options=_opts(earthshine="auto", earthshine_tolerance=0.2))
    assert bool(lc.earth_skipped[0]) and lc.S_earth[0, 0] == 0.0
    info = lc.info["earthshine"]
    assert info["epochs_skipped"] == 1 and 0 < info["max_share_of_skipped"] < 0.2
    lc0 = light_curve(scene, ks, kv, nadir=[NADIR], distance_km=[R],
                      options=_opts(earthshine="auto", earthshine_tolerance=0.0))
    assert not lc0.earth_skipped[0] and lc0.S_earth[0, 0] > 0


def test_band_light_curve_magnitudes_and_extinction():
    """A band light curve reports the band, its magnitudes per source and the extincted total
    separately from the exo-atmospheric one."""
    gold = SurfaceOptics("Au", 0.4, 2.5, 0.3, 0.0)  # named like the library: takes Au's n, k(λ)
    scene = merge([plate([0, 0, 0], [0, 1, 0], [0, 0, 1], 2)], [gold])  # normal +X
    ks = np.array([[0.7, 0.0, -0.7]])  # above the satellite's horizon: the Earth below is lit
    kv = np.array([[0.7, 0.1, 0.7]])  # the observer below
    lc = light_curve(scene, ks / np.linalg.norm(ks), kv / np.linalg.norm(kv),
                     nadir=[NADIR], distance_km=[R], range_km=[800.0], elevation_deg=[40.0],
                     options=LightCurveOptions(band="V", earthshine="on"))
    assert lc.info["band"]["band"] == "V" and lc.info["band"]["wavelengths"] >= 1
    cols = lc.columns()
    m = cols["mag_V"][0]
    assert m == pytest.approx(float(apparent_magnitude(lc.S[0, 0], 800.0, "V")))
    assert cols["mag_V_sun"][0] > m and cols["mag_V_earth"][0] > m
    assert cols["mag_V_observed"][0] == pytest.approx(
        m + get_band("V").extinction * float(airmass_kasten_young(40.0)), rel=1e-9)


def test_bad_input_is_refused():
    scene = merge([plate([0, 0, 0], [1, 0, 0], [0, 1, 0], 1)], [WHITE])
    with pytest.raises(LeopolError, match="earthshine needs nadir"):
        light_curve(scene, KS, KV, options=_opts())
    with pytest.raises(LeopolError, match="albedo must be in"):
        LightCurveOptions(earthshine="on", earthshine_albedo=1.5)
    with pytest.raises(LeopolError, match="earthshine needs the light-curve method"):
        LightCurveOptions(earthshine="on", method="grid")
    al = SurfaceOptics("Al", 1.0, 6.6, 0.2)
    with pytest.raises(LeopolError, match="outside the data of material 'Al'"):
        light_curve(merge([plate([0, 0, 0], [1, 0, 0], [0, 1, 0], 1)], [al]), KS, KV,
                    options=LightCurveOptions(band="U"))


def test_pieces_concatenate_to_the_whole():
    """A curve computed epoch by epoch (as the Blender operator does) equals the whole one,
    columns and earthshine summary included."""
    from leopol_addon.imaging.lightcurve import LightCurve

    scene = merge([plate([0, 0, 0], [0, 1, 0], [0, 0, 1], 2)], [WHITE])  # normal +X
    ks = np.array([[0.7, 0.0, -0.7], [0.6, 0.0, -0.8]])
    kv = np.array([[0.7, 0.1, 0.7], [0.8, 0.1, 0.6]])
    kv /= np.linalg.norm(kv, axis=1)[:, None]
    ks /= np.linalg.norm(ks, axis=1)[:, None]
    kw = dict(nadir=[NADIR, NADIR], distance_km=[R, R], range_km=[700.0, 800.0])
    opts = _opts(earthshine="auto", earthshine_tolerance=0.0)
    whole = light_curve(scene, ks, kv, options=opts, **kw)
    parts = [light_curve(scene, ks[i:i + 1], kv[i:i + 1], options=opts, first_epoch=i,
                         **{k: v[i:i + 1] for k, v in kw.items()}) for i in range(2)]
    joined = LightCurve.concatenate(parts)
    np.testing.assert_allclose(joined.S, whole.S, rtol=1e-12)
    assert joined.info["earthshine"]["epochs_computed"] == 2
    for key, col in whole.columns().items():
        np.testing.assert_allclose(joined.columns()[key].astype(float), col.astype(float),
                                   rtol=1e-12, err_msg=key)


def test_cap_refines_for_a_glossy_plate():
    """A smooth dielectric plate (σ = 0.02) mirroring the lit Earth: a 12 × 24 cap cannot
    resolve the lobe; the automatic refinement from the default start reaches the 96 × 192
    result within the tolerance's share of S0, and reports the nodes it used."""
    from leopol_addon.orbit.earthshine import earthshine_stokes

    glossy = SurfaceOptics("glossy", 1.5, 0.0, 0.02, 0.0)
    scene = merge([plate([0, 0, 0], [1, 0, 0], [0, 1, 0], 1)], [glossy])  # +Z: the Earth
    kv = np.array([[0.5, 0.2, 0.84]])
    kv /= np.linalg.norm(kv)
    ks = np.array([[0.3, 0.0, -0.95]])
    ks /= np.linalg.norm(ks)
    lc = light_curve(scene, ks, kv, nadir=[NADIR], distance_km=[R], options=LightCurveOptions(
        earthshine="on", earthshine_error=1e-4, shadows=False))
    cap = earth_cap(NADIR, R, ks[0], 0.3, n_theta=96, n_phi=192)
    # S0 = Σ f cos θ W · A cos θr (unit area; the camera basis does not matter for S0)
    ref = earthshine_stokes(cap, [NADIR], kv[0], 1.5, 0.0, 0.02, 0.0)[0, 0] * float(
        NADIR @ kv[0])
    assert lc.info["earthshine"]["max_nodes_used"][0] > 12
    assert lc.S_earth[0, 0] == pytest.approx(ref, rel=1e-3)
    coarse = earth_cap(NADIR, R, ks[0], 0.3, n_theta=12, n_phi=24)
    start = earthshine_stokes(coarse, [NADIR], kv[0], 1.5, 0.0, 0.02, 0.0)[0, 0] * float(
        NADIR @ kv[0])
    assert abs(start / ref - 1.0) > 1e-3  # the refinement was needed


def _honesty_scene():
    """Plates of a glossy dielectric, rough gold and white paint at several tilts from the
    Earth-facing direction (+Z here: the Earth is at body +Z), each seen by the observer."""
    from leopol_addon.optics.materials import get_material

    glossy = SurfaceOptics("glossy", 1.5, 0.0, 0.05, 0.0)
    gold = get_material("Au").optics(550.0, sigma=0.15)
    parts = []
    for k, tilt in enumerate((0.0, 35.0, 70.0, 100.0)):
        t = math.radians(tilt)
        u = np.array([math.cos(t), 0.0, -math.sin(t)])  # normal u × v = (sin t, 0, cos t)
        for m in range(3):
            parts.append(plate([3.0 * k, 3.0 * m, 0.0], u, [0.0, 1.0, 0.0], material=m))
    return merge(parts, [glossy, gold, WHITE])


@pytest.mark.parametrize("target", [1e-2, 1e-3])
@pytest.mark.parametrize("sun_deg", [0.0, 60.0, 95.0, 110.0])
def test_cap_error_estimate_bounds_the_actual_error(sun_deg, target):
    """The light curve's estimated cap error (sum over groups of area × |rule − half rule|,
    at the rule the automatic refinement chose for ``earthshine_error``) is at least the
    actual error against a 96 × 192 rule, for glossy, metallic and diffuse plates at four
    tilts and the terminator at four places (the Sun 0–110° from the sub-satellite zenith),
    and within the target."""
    scene = _honesty_scene()
    s = math.radians(sun_deg)
    ks = np.array([[math.sin(s), 0.3, -math.cos(s)]])
    ks /= np.linalg.norm(ks)
    kv = np.array([[0.3, -0.4, 0.87]])
    kv /= np.linalg.norm(kv)
    common = dict(pbrdf=PBRDFOptions(shadowing="smith", diffuse=True), earthshine="on",
                  shadows=False, pixels_across=32)
    auto = light_curve(scene, ks, kv, nadir=[NADIR], distance_km=[R],
                       options=LightCurveOptions(earthshine_error=target, **common))
    ref = light_curve(scene, ks, kv, nadir=[NADIR], distance_km=[R], options=LightCurveOptions(
        earthshine_nodes=(96, 192), earthshine_error=1.0, **common))
    est = float(auto.earth_error[0])
    actual = abs(float(auto.S_earth[0, 0] - ref.S_earth[0, 0]))
    assert ref.S_earth[0, 0] > 0
    assert est >= actual, (sun_deg, est, actual, auto.info["earthshine"]["max_nodes_used"])
    assert est <= target * float(auto.S[0, 0]) * 1.02  # S: shadows off, the unshadowed S0


def test_unique_rows_equals_numpy_unique():
    """The faces' (normal, material) grouping equals np.unique(axis=0) (first index, groups),
    with repeated rows, one row, and rows that differ in one column only."""
    from leopol_addon.imaging.sources import unique_rows

    rng = np.random.default_rng(5)
    for size in (1, 2, 17, 400):
        n = np.round(rng.normal(size=(size, 3)), 1)
        key = np.column_stack([n, rng.integers(0, 3, size)])
        key[size // 2:] = key[: size - size // 2]  # repeats
        _, first, group = np.unique(key, axis=0, return_index=True, return_inverse=True)
        got_first, got_group = unique_rows(key)
        assert np.array_equal(got_first, first)
        assert np.array_equal(got_group, group.reshape(-1))


def test_normal_groups_equal_the_rounded_rows_groups():
    """normal_groups' packed integer key gives the groups of unique_rows over the rounded
    normals and the material (and a block column first): unit normals that differ below, at
    and above the rounding, -0.0 against 0.0, the poles, repeats, many materials, and the
    fallback (a key too wide)."""
    from leopol_addon.imaging.sources import normal_groups, unique_rows

    rng = np.random.default_rng(11)
    for size, materials, decimals in ((1, 1, 5), (50, 3, 5), (3000, 7, 5), (500, 900, 5),
                                      (400, 3, 2), (200, 2, 7)):
        n = rng.normal(size=(size, 3))
        n /= np.linalg.norm(n, axis=1)[:, None]
        n[size // 3: size // 2] = n[: size // 2 - size // 3] + rng.normal(
            scale=10.0 ** -(decimals + 1), size=(size // 2 - size // 3, 3))  # near repeats
        n[-min(size, 4):] = [[0.0, 0.0, 1.0], [-0.0, 0.0, 1.0], [0.0, -0.0, -1.0],
                             [0.0, 0.0, -1.0]][:min(size, 4)]
        mi = rng.integers(0, materials, size)
        want = unique_rows(np.column_stack([np.round(n, decimals), mi]))
        got = normal_groups(n, mi, decimals)
        assert np.array_equal(got[0], want[0]) and np.array_equal(got[1], want[1])
        block = np.sort(rng.integers(0, 16, size))  # with the epoch as the first column
        want = unique_rows(np.column_stack([block, np.round(n, decimals), mi]))
        got = normal_groups(n, mi, decimals, block=block)
        assert np.array_equal(got[0], want[0]) and np.array_equal(got[1], want[1])


def test_light_curve_over_the_night_side_and_a_bad_node_pair():
    """The Sun behind the Earth (the visible cap all night side): earthshine "on" gives a zero
    Earth part (finite), "auto" skips it; a starting cap that is not a pair is a clear error."""
    scene = merge([plate([0, 0, 0], [1, 0, 0], [0, 1, 0], 2)], [WHITE])
    ks = np.array([[math.sin(math.radians(37.0)), 0.0, math.cos(math.radians(37.0))]])
    on = light_curve(scene, ks, KV, nadir=[NADIR], distance_km=[R],
                     options=_opts(earthshine_nodes=(4, 8)))
    assert np.all(on.S_earth == 0) and np.all(np.isfinite(on.S)) and on.S[0, 0] > 0
    auto = light_curve(scene, ks, KV, nadir=[NADIR], distance_km=[R],
                       options=_opts(earthshine="auto", earthshine_nodes=(4, 8)))
    assert auto.info["earthshine"]["epochs_computed"] == 0
    np.testing.assert_array_equal(auto.S, on.S)
    with pytest.raises(LeopolError, match=r"earthshine_nodes must be \(n_theta, n_phi\)"):
        _opts(earthshine_nodes=None)


def _block_scene():
    """A white Earth-facing plate, a glossy tilted one (its cap is refined) and a wing above
    them on a hinge (its shadow toward the Earth moves with the hinge angle): every epoch
    has its own pose, caster and shadow rays."""
    from leopol_addon.imaging.lightcurve import ArticulatedGeometry, Hinge

    glossy = SurfaceOptics("Al", 1.2, 7.0, 0.05)
    c, s = math.cos(0.3), math.sin(0.3)
    parts = [plate([0, 0, 0], [1, 0, 0], [0, 1, 0], 2),
             plate([2.0, 0, 0], [c, 0, -s], [0, 1, 0], 2, material=1),
             plate([0.5, 0, 0.8], [1.2, 0, 0], [0, 1.2, 0], 1)]
    base = merge(parts, [WHITE, glossy])
    wing = np.arange(len(base.vertices) - 4, len(base.vertices))  # the last part's vertices
    return ArticulatedGeometry(base, (Hinge("wing", wing, [0.5, -0.6, 0.8], [0, 1, 0]),))


def test_a_block_of_epochs_gives_each_epochs_own_result(monkeypatch):
    """The earthshine of a block of epochs is evaluated together (one optics call per stage,
    the caps in one evaluation, each epoch's shadow rays with its own caster and random
    stream): the light curve equals the one evaluated epoch by epoch, in every column,
    with an epoch in the Earth's shadow, one that "auto" skips (the Sun behind the Earth),
    one that sees only back faces, refined caps and a moving wing, whatever bounds the blocks
    (epochs, face samples, the casters' triangles kept alive); progress comes once per epoch,
    in order."""
    from leopol_addon.imaging import sources

    art = _block_scene()
    n = 8
    t = np.linspace(0.0, 1.0, n)
    ks = np.stack([0.5 * np.sin(t), 0.2 * t, -np.cos(t)], axis=1)
    ks[4] = [math.sin(math.radians(37.0)), 0.0, math.cos(math.radians(37.0))]  # night cap
    ks /= np.linalg.norm(ks, axis=1)[:, None]
    kv = np.stack([0.6 - 0.3 * t, 0.1 * t, np.full(n, 0.8)], axis=1)
    kv[5] = [0.0, 0.0, -1.0]  # from above: every face turned away
    kv /= np.linalg.norm(kv, axis=1)[:, None]
    lit = np.ones(n)
    lit[2] = 0.0  # in the Earth's umbra
    kw = dict(sunlit_fraction=lit, hinge_angles=np.linspace(-0.4, 0.5, n)[:, None],
              nadir=np.tile(NADIR, (n, 1)), distance_km=np.full(n, R),
              options=_opts(earthshine="auto", earthshine_nodes=(4, 8), earthshine_rays=64,
                            pbrdf=PBRDFOptions(shadowing="smith", diffuse=True)))

    def run(block: int, points: int = sources.EARTH_BLOCK_POINTS,
            triangles: int = sources.EARTH_BLOCK_TRIANGLES):
        monkeypatch.setattr(sources, "EARTH_BLOCK_EPOCHS", block)
        monkeypatch.setattr(sources, "EARTH_BLOCK_POINTS", points)
        monkeypatch.setattr(sources, "EARTH_BLOCK_TRIANGLES", triangles)
        blocks.clear()
        calls = []
        lc = light_curve(art, ks, kv, progress=lambda i, m, text: calls.append((i, m, text)),
                         **kw)
        return lc, calls

    blocks: list[int] = []
    real = sources.earthshine_epochs

    def spy(epochs, *a, **k):
        blocks.append(len(epochs))
        return real(epochs, *a, **k)
    monkeypatch.setattr(sources, "earthshine_epochs", spy)
    alone, alone_calls = run(1)
    assert blocks == [1] * (n - 2)  # the umbra and the unseen epochs have no earthshine
    info = alone.info["earthshine"]
    assert info["epochs_skipped"] == 1 and bool(alone.earth_skipped[4])
    assert info["max_groups_refined"] >= 1 and info["max_shadow_rounds"] >= 2
    assert np.all(alone.S[[2, 5]] == 0.0) and np.all(alone.S_earth[[0, 1, 3, 6, 7], 0] > 0)
    n_tri = art.base.n_triangles
    for block, points, triangles, sizes in (
            (16, sources.EARTH_BLOCK_POINTS, sources.EARTH_BLOCK_TRIANGLES, [n - 2]),
            (3, sources.EARTH_BLOCK_POINTS, sources.EARTH_BLOCK_TRIANGLES, [3, 3]),
            (16, 100, sources.EARTH_BLOCK_TRIANGLES, [1] * (n - 2)),  # the points' bound
            (16, sources.EARTH_BLOCK_POINTS, 2 * n_tri, [2, 2, 2])):  # two casters kept
        together, calls = run(block, points, triangles)
        case = f"block {block}, points {points}, triangles {triangles}"
        assert blocks == sizes, case
        for key, col in alone.columns().items():
            np.testing.assert_allclose(together.columns()[key].astype(float),
                                       col.astype(float), rtol=1e-12, atol=1e-300,
                                       err_msg=f"{key} ({case})")
        np.testing.assert_array_equal(together.rays, alone.rays)
        assert together.info["earthshine"] == info
        assert [c[:2] for c in calls] == [(i + 1, n) for i in range(n)]
        assert calls == alone_calls and calls[2][2] == "in the Earth's shadow"
