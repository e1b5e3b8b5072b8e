"""Earthshine (issue 13 item 2): the cap quadrature against the closed-form view factor of a
uniformly lit sphere, the terminator case against an independent surface integration, and the
pBRDF contribution against a direct sum."""

from __future__ import annotations

import math

import numpy as np
import pytest

from leopol_addon.errors import LeopolError
from leopol_addon.optics.pbrdf import PBRDFOptions, pbrdf_stokes_unpolarized
from leopol_addon.orbit.earthshine import (
    R_EARTH_KM,
    cap_frames,
    direction_cdf,
    draw_nodes,
    earth_cap,
    earth_caps,
    earthshine_stokes,
    view_factor_sphere,
)

TILTS_DEG = (0.0, 15.0, 30.0, 45.0, 60.0, 75.0, 90.0, 105.0, 120.0, 135.0, 150.0)


def _plate(tilt_deg: float, azimuth_deg: float = 0.0) -> np.ndarray:
    """Plate normal tilted by ``tilt`` from nadir (−Z) toward azimuth ``azimuth``."""
    t, a = math.radians(tilt_deg), math.radians(azimuth_deg)
    return np.array([math.sin(t) * math.cos(a), math.sin(t) * math.sin(a), -math.cos(t)])


@pytest.mark.parametrize("altitude_km", [400.0, 800.0, 5000.0])
def test_uniform_sphere_matches_closed_form_view_factor(altitude_km):
    """E = a · F(H, φ) for a uniformly lit Lambertian sphere, to 1e-4 relative (1e-7 absolute
    where F is nearly 0), plates tilted 0–150°."""
    r = R_EARTH_KM + altitude_km
    cap = earth_cap([0.0, 0.0, -1.0], r, None, 1.0, n_theta=128, n_phi=256)
    for tilt in TILTS_DEG:
        got = float(cap.irradiance(_plate(tilt, 37.0)))
        want = float(view_factor_sphere(r / R_EARTH_KM, math.radians(tilt)))
        assert abs(got - want) <= max(1e-4 * want, 1e-7), (tilt, got, want)


def test_albedo_scales_and_error_estimate_bounds_error():
    r = R_EARTH_KM + 500.0
    cap = earth_cap([0.0, 0.0, -1.0], r, None, 0.3)
    for tilt in (0.0, 60.0, 90.0):
        n = _plate(tilt)
        want = 0.3 * float(view_factor_sphere(r / R_EARTH_KM, math.radians(tilt)))
        got = float(cap.irradiance(n))
        assert abs(got - want) <= 2.0 * float(cap.irradiance_error(n)) + 1e-12


def _surface_integral(r_km, k_sun, normals, albedo, n=1200):
    """Independent: midpoint rule over the Earth's surface (angle α from the sub-satellite
    point, azimuth ψ) of L cos θ_P cos θ_plate / d² dA over the visible cap."""
    R = R_EARTH_KM
    amax = math.acos(R / r_km)
    a = (np.arange(n) + 0.5) * amax / n
    p = (np.arange(2 * n) + 0.5) * math.pi / n
    A, P = np.meshgrid(a, p, indexing="ij")
    n_p = np.stack([np.sin(A) * np.cos(P), np.sin(A) * np.sin(P), np.cos(A)], -1)  # +Z up
    sat = np.array([0.0, 0.0, r_km])
    v = sat - R * n_p
    d = np.linalg.norm(v, axis=-1)
    cos_p = np.einsum("ijk,ijk->ij", n_p, v) / d
    omega = -v / d[..., None]  # from the satellite toward the point
    L = albedo / math.pi * np.clip(n_p @ k_sun, 0.0, None)
    dA = R * R * np.sin(A) * (amax / n) * (math.pi / n)
    g = (L * cos_p * dA / (d * d)).reshape(-1)  # km² / km²
    om = omega.reshape(-1, 3)
    return [float(g @ np.clip(om @ nrm, 0.0, None)) for nrm in normals]


@pytest.mark.parametrize("sun_angle_deg", [0.0, 60.0, 90.0, 110.0, 150.0])
def test_terminator_matches_independent_surface_integration(sun_angle_deg):
    """Sunlit cap with the terminator (Sun at ``sun_angle`` from the zenith of the
    sub-satellite point) vs a surface integral over the Earth in other coordinates."""
    r = R_EARTH_KM + 600.0
    s = math.radians(sun_angle_deg)
    k_sun = np.array([math.sin(s), 0.0, math.cos(s)])
    cap = earth_cap([0.0, 0.0, -1.0], r, k_sun, 0.3, n_theta=96, n_phi=192)
    plates = [_plate(t, a) for t, a in ((0.0, 0.0), (45.0, 0.0), (80.0, 180.0), (100.0, 90.0))]
    for tilt, nrm, want in zip((0, 45, 80, 100), plates,
                               _surface_integral(r, k_sun, plates, 0.3), strict=True):
        got = float(cap.irradiance(nrm))
        assert abs(got - want) <= 2e-4 * max(want, 1e-3), (sun_angle_deg, tilt, got, want)


def test_night_side_gives_nothing():
    cap = earth_cap([0.0, 0.0, -1.0], R_EARTH_KM + 500.0, [0.0, 0.0, -1.0])
    assert float(cap.irradiance(_plate(0.0))) == 0.0


def test_pbrdf_contribution_equals_direct_sum():
    """earthshine_stokes = Σ_j f(ω_j) cos θ_j W_j evaluated node by node."""
    cap = earth_cap([0.0, 0.0, -1.0], R_EARTH_KM + 500.0, [0.6, 0.0, 0.8], 0.3,
                    n_theta=8, n_phi=16)
    nrm = np.array([_plate(20.0, 10.0), _plate(70.0, 200.0)])
    kv = np.array([0.3, 0.1, -0.95]) / np.linalg.norm([0.3, 0.1, -0.95])
    opts = PBRDFOptions(shadowing="smith", diffuse=True)
    got = earthshine_stokes(cap, nrm, kv, 1.2, 6.0, 0.2, 0.1, options=opts, max_pairs=7)
    for f in range(2):
        want = np.zeros(4)
        for d, w in zip(cap.directions, cap.weights, strict=True):
            c = float(nrm[f] @ d)
            if c > 0 and w > 0 and float(nrm[f] @ kv) > 0:
                want += pbrdf_stokes_unpolarized(d, kv, nrm[f], 1.2, 6.0, 0.2,
                                                 diffuse_albedo=0.1, options=opts) * c * w
        assert np.allclose(got[f], want, rtol=1e-12, atol=1e-18)
    # a white Lambertian face (diffuse only) reflects E/π
    lam = earthshine_stokes(cap, nrm, kv, 1.0, 0.0, 0.2, 1.0,
                            options=PBRDFOptions(diffuse=True))
    # n = 1, k = 0: no Fresnel reflection, so only the diffuse ρ/π · E remains
    assert np.allclose(lam[:, 0], cap.irradiance(nrm) / math.pi, rtol=1e-12)
    # several caps in one call: each as alone
    other = cap.with_nodes(3, 5)
    both = earthshine_stokes([other, cap], nrm, kv, 1.2, 6.0, 0.2, 0.1, options=opts,
                             max_pairs=5)
    assert both.shape == (2, 2, 4)
    assert np.allclose(both[1], got, rtol=1e-12, atol=1e-18)
    assert np.allclose(both[0], earthshine_stokes(other, nrm, kv, 1.2, 6.0, 0.2, 0.1,
                                                  options=opts), rtol=1e-12, atol=1e-18)


def test_sunlit_arc_rule_matches_the_surface_integral_with_few_nodes():
    """The cap over the sunlit arcs only, split at the ring where the terminator's kind
    changes: with the terminator across the disc, 16 × 32 nodes already give the plate
    irradiance of the independent surface integral to 1e-3 (the Sun 60–110° from the
    sub-satellite zenith; the 96 × 192 rule of the test above is held to 2e-4; what remains
    is the tilted plate's own horizon crossing the disc)."""
    r = R_EARTH_KM + 600.0
    plates = [_plate(t, a) for t, a in ((0.0, 0.0), (45.0, 0.0), (80.0, 180.0))]
    for sun in (60.0, 90.0, 110.0):
        s = math.radians(sun)
        k_sun = np.array([math.sin(s), 0.0, math.cos(s)])
        cap = earth_cap([0.0, 0.0, -1.0], r, k_sun, 0.3, n_theta=16, n_phi=32)
        assert np.all(cap.weights[cap.weights != 0] > 0)
        for nrm, want in zip(plates, _surface_integral(r, k_sun, plates, 0.3), strict=True):
            got = float(cap.irradiance(nrm))
            assert abs(got - want) <= 1e-3 * max(want, 1e-3), (sun, got, want)


@pytest.mark.parametrize("kwargs, match", [
    ({"albedo": 1.2}, "albedo must be in"),
    ({"albedo": -0.1}, "albedo must be in"),
    ({"distance_km": 6000.0}, "geocentric distance"),
    ({"n_theta": 1}, "n_theta"),
    ({"nadir": [0, 0, 0]}, "nadir must be a finite non-zero"),
    ({"nadir": [0, np.nan, 1]}, "nadir must be a finite non-zero"),
    ({"k_sun": [np.inf, 0, 1]}, "k_sun must be a finite non-zero"),
])
def test_bad_input(kwargs, match):
    args = {"nadir": [0, 0, -1], "distance_km": R_EARTH_KM + 500.0, "k_sun": [0, 0, 1]}
    args.update(kwargs)
    with pytest.raises(LeopolError, match=match):
        earth_cap(**args)


def test_directions_of_any_finite_length():
    """Nadir and Sun directions are unit-scaled first: a 1e200-long nadir (whose square
    overflows) gives the same cap as the unit one."""
    unit = earth_cap([0, 0.6, -0.8], R_EARTH_KM + 500.0, [0.8, 0.0, 0.6])
    huge = earth_cap([0, 0.6e200, -0.8e200], R_EARTH_KM + 500.0, [8e-300, 0.0, 6e-300])
    np.testing.assert_allclose(huge.directions, unit.directions, rtol=0, atol=1e-15)
    np.testing.assert_allclose(huge.weights, unit.weights, rtol=1e-14, atol=0)


def test_caps_of_many_epochs_are_each_epochs_own_cap():
    """earth_caps over a block of epochs (a light curve's) gives each epoch the cap it has
    alone — a lit disc, a terminator across it, the Sun behind the Earth (one dark ring), a
    uniformly lit Earth —, with its half rule; mismatched inputs are refused."""
    rng = np.random.default_rng(3)
    nadir = rng.normal(size=(9, 3))
    k_sun = rng.normal(size=(9, 3))
    k_sun[0] = -nadir[0]  # the Sun at the sub-satellite zenith
    k_sun[1] = nadir[1]  # the Sun behind the Earth: the visible disc all night side
    k_sun[2] = np.cross(nadir[2], [0.0, 0.0, 1.0])  # the terminator through the disc
    r = R_EARTH_KM + rng.uniform(300.0, 36000.0, 9)
    caps = earth_caps(nadir, r, k_sun, 0.25, n_theta=6, n_phi=10)
    assert len(caps) == 9 and not np.any(caps[1].lit) and np.all(caps[0].lit)
    assert len(caps[1].weights) == 10  # one dark ring
    down = nadir[2] / np.linalg.norm(nadir[2])
    lit_all = earth_cap(nadir[2], r[2], None, 0.25, n_theta=6, n_phi=10)
    assert 0 < float(caps[2].irradiance(down)) < 0.6 * float(lit_all.irradiance(down))
    for e, cap in enumerate(caps):
        alone = earth_cap(nadir[e], r[e], k_sun[e], 0.25, n_theta=6, n_phi=10)
        for a, b in ((cap, alone), (cap.coarse, alone.coarse)):
            np.testing.assert_array_equal(a.directions, b.directions)
            np.testing.assert_array_equal(a.weights, b.weights)
            assert a.distance_km == b.distance_km and a.half_angle_rad == b.half_angle_rad
    uniform = earth_caps(nadir[:3], r[:3], None, 1.0, n_theta=8, n_phi=8)
    for e, cap in enumerate(uniform):
        h = r[e] / R_EARTH_KM
        assert float(cap.irradiance(nadir[e] / np.linalg.norm(nadir[e]))) == pytest.approx(
            float(view_factor_sphere(h, 0.0)), rel=1e-4)
    # the frames of the block, computed once and taken for a subset, give the same caps at
    # every rule (a light curve's stages share them)
    frames = cap_frames(nadir, r, k_sun)
    rows = [7, 2, 1, 4]
    for n_theta, n_phi in ((2, 4), (6, 10), (16, 32)):
        fresh = earth_caps(nadir[rows], r[rows], k_sun[rows], 0.25, n_theta=n_theta,
                           n_phi=n_phi)
        shared = earth_caps(None, None, None, 0.25, n_theta=n_theta, n_phi=n_phi,
                            frames=frames.take(rows))
        for a, b in zip(shared, fresh, strict=True):
            for x, y in ((a, b), (a.coarse, b.coarse)):
                np.testing.assert_array_equal(x.directions, y.directions)
                np.testing.assert_array_equal(x.weights, y.weights)
    with pytest.raises(LeopolError, match="k_sun needs one direction per nadir"):
        earth_caps(nadir, r, k_sun[:2])
    with pytest.raises(LeopolError, match="distance_km needs one value per nadir"):
        earth_caps(nadir, r[:2], k_sun)


def test_direction_tables_per_plate_and_padding_leave_the_distributions_unchanged():
    """direction_cdf with a table of nodes per plate (a block's epochs, each with its own cap,
    padded with nodes of weight 0 to the widest) gives each plate the distribution and total
    it has with its own cap alone, and draw_nodes over the padded rows never draws a pad."""
    rng = np.random.default_rng(5)
    caps = [earth_cap(_plate(t), R_EARTH_KM + 550.0, -_plate(t + 40.0), 0.3, n_theta=n,
                      n_phi=2 * n) for t, n in ((0.0, 4), (50.0, 8), (100.0, 6))]
    caps = [(c.directions[c.weights > 0], c.weights[c.weights > 0]) for c in caps]
    width = max(len(w) for _, w in caps)
    normals = rng.normal(size=(3, 5, 3))
    normals /= np.linalg.norm(normals, axis=2)[..., None]
    d_pad = np.zeros((3, width, 3))
    w_pad = np.zeros((3, width))
    for e, (d, w) in enumerate(caps):
        d_pad[e, :len(w)], w_pad[e, :len(w)] = d, w
    epoch = np.repeat(np.arange(3), 5)
    cum, total = direction_cdf(normals.reshape(-1, 3), d_pad[epoch], w_pad[epoch])
    for e, (d, w) in enumerate(caps):
        alone, alone_total = direction_cdf(normals[e], d, w)
        p = np.clip(normals[e] @ d.T, 0.0, None) * w  # the irradiance per node, directly
        np.testing.assert_allclose(alone_total, p.sum(axis=1), rtol=1e-13)
        np.testing.assert_array_equal(total[epoch == e], alone_total)
        lit = alone_total > 0  # (an unlit plate casts no rays: its row is not drawn from)
        assert lit.any()
        np.testing.assert_array_equal(cum[epoch == e][lit, :len(w)], alone[lit])
        assert np.all(cum[epoch == e][lit, len(w) - 1:] == 1.0)
    u = rng.random(20000)
    rows = rng.integers(0, len(cum), len(u))
    j = draw_nodes(cum, rows, u)
    lit = total[rows] > 0
    assert np.all(j[lit] < np.array([len(caps[e][1]) for e in epoch])[rows[lit]])
    # the draws follow each plate's distribution (the lit plates, frequency against p)
    for r in np.flatnonzero(total > 0)[:4]:
        e = epoch[r]
        d, w = caps[e]
        p = np.clip(normals.reshape(-1, 3)[r] @ d.T, 0.0, None) * w
        freq = np.bincount(draw_nodes(cum, np.full(40000, r), rng.random(40000)),
                           minlength=width)[:len(w)] / 40000
        np.testing.assert_allclose(freq, p / p.sum(), atol=0.012)
