"""The Sun (against ERFA), the Earth's shadow (against independent geometry) and twilight."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
from conftest import require

from leopol_addon.orbit.frames import WGS84_A_KM, WGS84_B_KM
from leopol_addon.orbit.passes import Observatory, pass_geometry
from leopol_addon.orbit.sun import (
    AU_KM,
    SUN_RADIUS_KM,
    phase_angle,
    sun_position_teme,
    sun_position_tod,
    sunlit_fraction,
    twilight,
)
from leopol_addon.orbit.timescales import Epochs
from leopol_addon.orbit.tle import load_tle_file, select_tle

ROOT = Path(__file__).resolve().parents[1]
C_AU_PER_DAY = 299792.458 * 86400.0 / AU_KM


def _erfa_apparent_sun(erfa, ep: Epochs) -> tuple[np.ndarray, np.ndarray]:  # noqa: ANN001
    """Apparent geocentric Sun from ERFA: epv00 (VSOP2000-based, ~µas-level here), light time,
    annual aberration (erfa.ab), then bias-precession-nutation IAU 2006/2000A -> true equator and
    equinox of date. Returns (unit vectors TOD, distance AU). TDB ≈ TT (< 2 ms)."""
    w, f = ep.jd_tt
    pvh, pvb = erfa.epv00(w, f)
    earth_p, earth_v = pvb["p"], pvb["v"]
    sun_p, sun_v = pvb["p"] - pvh["p"], pvb["v"] - pvh["v"]
    tau = np.linalg.norm(sun_p - earth_p, axis=1) / C_AU_PER_DAY
    p = sun_p - sun_v * tau[:, None] - earth_p
    dist = np.linalg.norm(p, axis=1)
    v = earth_v / C_AU_PER_DAY
    ppr = erfa.ab(p / dist[:, None], v, dist, np.sqrt(1.0 - np.sum(v * v, axis=1)))
    return np.einsum("nij,nj->ni", erfa.pnm06a(w, f), ppr), dist


def _angle_deg(a: np.ndarray, b: np.ndarray) -> np.ndarray:
    a = a / np.linalg.norm(a, axis=-1, keepdims=True)
    b = b / np.linalg.norm(b, axis=-1, keepdims=True)
    return np.degrees(np.arctan2(np.linalg.norm(np.cross(a, b), axis=-1), np.sum(a * b, axis=-1)))


def test_sun_direction_against_erfa_1990_2050() -> None:
    erfa = require("erfa")
    rng = np.random.default_rng(1990)
    t0 = np.datetime64("1990-01-01T00:00:00", "ns")
    span = (np.datetime64("2050-01-01T00:00:00", "ns") - t0).astype(np.int64)
    utc = t0 + (rng.uniform(0, 1, 1500) * span).astype(np.int64).astype("m8[ns]")
    ep = Epochs(utc)
    ref, dist = _erfa_apparent_sun(erfa, ep)
    err_tod = _angle_deg(sun_position_tod(ep), ref)
    # TEME = TOD rotated by the equation of the equinoxes (ERFA's eqeq94)
    q = erfa.eqeq94(*ep.jd_tt)
    c, s = np.cos(q), np.sin(q)
    ref_teme = np.stack([c * ref[:, 0] + s * ref[:, 1], -s * ref[:, 0] + c * ref[:, 1],
                         ref[:, 2]], axis=1)
    err_teme = _angle_deg(sun_position_teme(ep), ref_teme)
    print(f"\nSun vs ERFA over 1990-2050 ({len(utc)} dates): TOD max {err_tod.max():.5f} deg, "
          f"rms {np.sqrt(np.mean(err_tod**2)):.5f} deg; TEME max {err_teme.max():.5f} deg")
    assert err_tod.max() < 0.02 and err_teme.max() < 0.02
    r_au = np.linalg.norm(sun_position_tod(ep), axis=1) / AU_KM
    assert np.abs(r_au - dist).max() < 2e-4


def test_sun_teme_and_tod_differ_by_the_equation_of_the_equinoxes() -> None:
    erfa = require("erfa")
    ep = Epochs.from_utc(["2000-01-01T12:00:00Z", "2010-06-01T00:00:00Z", "2024-10-07T20:00:00Z"])
    a, b = sun_position_tod(ep), sun_position_teme(ep)
    ra_a = np.arctan2(a[:, 1], a[:, 0])
    ra_b = np.arctan2(b[:, 1], b[:, 0])
    assert np.allclose(np.angle(np.exp(1j * (ra_a - ra_b))), erfa.eqeq94(*ep.jd_tt),
                       atol=2.5e-6)  # abridged nutation: 0.5"


# --------------------------------------------------------------------------- shadow
def _fraction_by_rays(r_sat: np.ndarray, r_sun: np.ndarray, semi_b: float,
                      n: int = 501) -> float:
    """Independent: the fraction of a uniform solar disc (perpendicular to the line of sight,
    radius R_sun) from which a straight ray reaches the satellite without crossing the
    ellipsoid (x² + y²)/a² + z²/semi_b² = 1. Cartesian grid of n×n points over the disc."""
    d = r_sun - r_sat
    dist = np.linalg.norm(d)
    w = d / dist
    u = np.cross(w, [0.0, 0.0, 1.0])
    u /= np.linalg.norm(u)
    v = np.cross(w, u)
    g = (np.arange(n) + 0.5) / n * 2 - 1
    gx, gy = np.meshgrid(g, g)
    inside = gx**2 + gy**2 <= 1
    pts = r_sun + SUN_RADIUS_KM * (gx[inside, None] * u + gy[inside, None] * v)
    # ray r_sat + t (pts - r_sat), t in [0, 1]; scale z so the ellipsoid is a unit-radius sphere
    scale = np.array([1 / WGS84_A_KM, 1 / WGS84_A_KM, 1 / semi_b])
    o = r_sat * scale
    dirs = (pts - r_sat) * scale
    aa = np.sum(dirs * dirs, axis=1)
    bb = 2 * dirs @ o
    cc = o @ o - 1
    disc = bb * bb - 4 * aa * cc
    t_hit = (-bb - np.sqrt(np.clip(disc, 0, None))) / (2 * aa)
    blocked = (disc > 0) & (t_hit > 0) & (t_hit < 1)
    return float(1 - blocked.mean())


@pytest.mark.parametrize("oblate", [False, True])
def test_sunlit_fraction_against_ray_sampling_of_the_solar_disc(oblate: bool) -> None:
    rng = np.random.default_rng(11)
    sun = np.array([AU_KM * 0.99, 0.0, AU_KM * 0.12])
    s_hat = sun / np.linalg.norm(sun)
    semi_b = WGS84_B_KM if oblate else WGS84_A_KM
    errors = []
    partial = 0
    for _ in range(14):
        # satellites 1500-3000 km behind the Earth, across the penumbra (half-width ≈ ξ·R_S/AU)
        perp = np.cross(s_hat, rng.normal(size=3))
        perp /= np.linalg.norm(perp)
        xi = rng.uniform(1500, 3000)
        # the Earth's silhouette radius in direction perp: the ellipsoid's support function
        edge = np.sqrt(WGS84_A_KM**2 * (1 - perp[2] ** 2) + semi_b**2 * perp[2] ** 2)
        r = -xi * s_hat + (edge + rng.uniform(-1.2, 1.2) * xi * 0.00466) * perp
        ours = float(sunlit_fraction(r[None], sun[None], oblate=oblate)[0])
        ref = _fraction_by_rays(r, sun, semi_b)
        errors.append(abs(ours - ref))
        partial += 0.02 < ref < 0.98
    assert partial >= 5  # most samples are genuinely in the penumbra
    assert len(errors) == 14 and max(errors) < 5e-4, errors


def _cone_state(r: np.ndarray, sun: np.ndarray) -> np.ndarray:
    """Independent conical shadow for spheres (Sun radius R_S, Earth radius R_E):
    2 = sunlit, 1 = penumbra, 0 = umbra, from the two common tangent cones."""
    d = np.linalg.norm(sun, axis=1)
    s_hat = sun / d[:, None]
    xi = -np.sum(r * s_hat, axis=1)  # distance behind the Earth along the anti-Sun axis
    eta = np.linalg.norm(r + xi[:, None] * s_hat, axis=1)  # distance from the axis
    re, rs = WGS84_A_KM, SUN_RADIUS_KM
    ap = np.arcsin((rs + re) / d)  # penumbra cone half-angle; apex in front of the Earth
    au = np.arcsin((rs - re) / d)  # umbra cone half-angle; apex behind the Earth
    xp = re * d / (rs + re)
    xu = re * d / (rs - re)
    pen = (xi > 0) & (eta < (xp + xi) * np.tan(ap))
    umb = (xi > 0) & (eta < (xu - xi) * np.tan(au))
    return np.where(umb, 0, np.where(pen, 1, 2))


def test_shadow_entry_and_exit_times_match_the_cone_geometry() -> None:
    tle = select_tle(load_tle_file(ROOT / "sample_scenes" / "tles" / "leo_2024-10.tle"), "ISS")
    t = tle.epoch + np.arange(0, 2 * 5600 * 4) * np.timedelta64(250, "ms")  # 2 orbits, 0.25 s
    r, _ = tle.propagate(t)
    sun = sun_position_teme(Epochs(t))
    frac = sunlit_fraction(r, sun, oblate=False)
    ours = np.where(frac == 0, 0, np.where(frac < 1, 1, 2))
    ref = _cone_state(r, sun)
    changes_ref = np.flatnonzero(np.diff(ref))
    changes_ours = np.flatnonzero(np.diff(ours))
    assert len(changes_ref) == 8  # 2 × (penumbra in, umbra in, umbra out, penumbra out)
    assert len(changes_ours) == len(changes_ref)
    assert np.abs(changes_ours - changes_ref).max() <= 1  # within one 0.25 s sample
    assert np.count_nonzero(ours != ref) <= len(changes_ref)  # only at transition samples
    # ISS penumbra crossing lasts a few seconds
    pen_s = np.diff(changes_ref)[0] * 0.25
    assert 3 < pen_s < 20
    # monotonic through the penumbra: non-increasing at entry, non-decreasing at exit
    a, b, c, d = changes_ref[:4]
    assert np.all(np.diff(frac[a:b + 2]) <= 1e-12)
    assert np.all(np.diff(frac[c:d + 2]) >= -1e-12)
    assert frac.min() == 0 and frac.max() == 1


def test_sunlit_fraction_range_and_limits() -> None:
    rng = np.random.default_rng(3)
    r = rng.normal(size=(5000, 3))
    r *= (rng.uniform(6500, 45000, 5000) / np.linalg.norm(r, axis=1))[:, None]
    sun = np.tile([AU_KM, 0.0, 0.0], (5000, 1))
    f = sunlit_fraction(r, sun)
    assert np.all((f >= 0) & (f <= 1))
    assert f[r[:, 0] > 0].min() == 1.0  # day side is always lit
    assert sunlit_fraction(np.array([[-7000.0, 0, 0]]), sun[:1])[0] == 0.0  # on the axis


def test_twilight_classes() -> None:
    assert list(twilight(np.array([10, -0.5, -3, -8, -15, -30]))) == [
        "day", "day", "civil", "nautical", "astronomical", "night"]


def test_phase_angle_and_site_sun_elevation() -> None:
    ks = np.array([[1.0, 0, 0], [1.0, 0, 0], [0, 1.0, 0]])
    kv = np.array([[1.0, 0, 0], [-1.0, 0, 0], [1.0, 0, 0]])
    assert np.allclose(np.degrees(phase_angle(ks, kv)), [0, 180, 90])
    tle = select_tle(load_tle_file(ROOT / "sample_scenes" / "tles" / "leo_2024-10.tle"), "ISS")
    # Greenwich, 2024-10-07: local noon near 11:48 UTC, Sun elevation ≈ 90 - 51.48 - 5.6 ≈ 33°
    site = Observatory("Greenwich", 51.477811, -0.001475, 46.0)
    g = pass_geometry(tle, site, ["2024-10-07T11:48:00Z", "2024-10-07T23:48:00Z"])
    assert g.sun_el_deg[0] == pytest.approx(90 - 51.478 - 5.6, abs=0.5)
    assert g.sun_az_deg[0] == pytest.approx(180, abs=1.0)
    assert g.sun_el_deg[1] == pytest.approx(-(90 - 51.478 + 5.6), abs=0.5)
    assert list(g.twilight) == ["day", "night"]
