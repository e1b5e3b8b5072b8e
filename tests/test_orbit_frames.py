"""Time scales, sidereal time, geodesy and topocentric frames against closed forms and ERFA."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import require

from leopol_addon.errors import LeopolError
from leopol_addon.orbit.frames import (
    WGS84_A_KM,
    WGS84_B_KM,
    ecef_to_geodetic,
    ecef_to_teme,
    enu_matrix,
    geodetic_to_ecef,
    gmst82,
    paper_R,
    sez_matrix,
    teme_to_ecef,
    topocentric,
)
from leopol_addon.orbit.timescales import (
    Epochs,
    format_utc,
    jd_parts,
    parse_utc,
    tai_minus_utc,
    time_grid,
)

RNG = np.random.default_rng(20240301)


# --------------------------------------------------------------------------- time
def test_parse_and_format_iso_utc() -> None:
    a = parse_utc("2024-03-01T12:00:00Z")
    assert a == parse_utc("2024-03-01T12:00:00") == parse_utc("2024-03-01 13:00:00+01:00")
    assert parse_utc("2024-03-01") == np.datetime64("2024-03-01T00:00:00", "ns")
    assert format_utc(parse_utc("2024-03-01T12:00:00.25Z")) == "2024-03-01T12:00:00.250Z"
    for bad in ("", "yesterday", "2024-13-01T00:00:00Z", "2016-12-31T23:59:60Z"):
        with pytest.raises(LeopolError, match="start"):
            parse_utc(bad, "start")


def test_time_grid_inclusive_and_validated() -> None:
    g = time_grid("2024-01-01T00:00:00Z", "2024-01-01T00:01:00Z", 15)
    assert len(g) == 5 and g[-1] == np.datetime64("2024-01-01T00:01:00", "ns")
    assert len(time_grid("2024-01-01T00:00:00Z", "2024-01-01T00:01:00Z", 7)) == 9
    with pytest.raises(LeopolError, match="step_s must be > 0"):
        time_grid("2024-01-01", "2024-01-02", 0)
    with pytest.raises(LeopolError, match="is before start"):
        time_grid("2024-01-02", "2024-01-01", 1)


@pytest.mark.filterwarnings("ignore:ERFA function")  # "dubious year": dates past the table
def test_julian_dates_and_scales_against_erfa() -> None:
    erfa = require("erfa")
    t = np.datetime64("1975-01-01", "ns") + (RNG.uniform(0, 55 * 365.25, 300) * 86400e9).astype(
        np.int64).astype("m8[ns]")
    whole, frac = jd_parts(t)
    iso = np.datetime_as_string(t, unit="us")
    y, mo, d = (np.array([int(s[a:b]) for s in iso]) for a, b in ((0, 4), (5, 7), (8, 10)))
    h, mi = (np.array([int(s[a:b]) for s in iso]) for a, b in ((11, 13), (14, 16)))
    sec = np.array([float(s[17:]) for s in iso])
    e1, e2 = erfa.dtf2d("UTC", y, mo, d, h, mi, sec)
    # ERFA's UTC "quasi-JD" stretches a leap-second day to 86401 s; elsewhere they agree.
    y2, mo2, d2, _ = erfa.jd2cal(whole + 1.0, 0.0)  # the next day
    plain = erfa.dat(y, mo, d, 0.0) == erfa.dat(y2, mo2, d2, 0.0)
    assert plain.sum() > 250
    assert np.abs((whole - e1) + (frac - e2))[plain].max() * 86400 < 1e-6
    # Leap seconds: our table against ERFA's (both IERS Bulletin C).
    assert np.array_equal(tai_minus_utc(t), erfa.dat(y, mo, d, 0.0))
    # TT = UTC + (TAI-UTC) + 32.184 s
    ep = Epochs(t, dut1_s=0.3)
    tai1, tai2 = erfa.utctai(e1, e2)
    tt1, tt2 = erfa.taitt(tai1, tai2)
    assert np.abs((ep.jd_tt[0] - tt1) + (ep.jd_tt[1] - tt2)).max() * 86400 < 1e-6
    ut1a, ut1b = erfa.utcut1(e1, e2, 0.3)
    assert np.abs((ep.jd_ut1[0] - ut1a) + (ep.jd_ut1[1] - ut1b)).max() * 86400 < 1e-6


def test_tai_utc_is_37_s_since_2017_and_dut1_is_validated() -> None:
    assert tai_minus_utc(np.array(["2016-12-31T23:59:59", "2017-01-01T00:00:00",
                                   "2030-01-01"], dtype="datetime64[ns]")).tolist() == [36, 37, 37]
    with pytest.raises(LeopolError, match="dut1"):
        Epochs.from_utc("2024-01-01T00:00:00Z", dut1_s=1.5)


def test_gmst82_against_erfa() -> None:
    erfa = require("erfa")
    whole = 2447000.5 + np.floor(RNG.uniform(0, 22000, 200))
    frac = RNG.uniform(0, 1, 200)
    theta, rate = gmst82((whole, frac))
    ref = erfa.gmst82(whole, frac)
    d = np.angle(np.exp(1j * (theta - ref)))
    assert np.abs(d).max() < 1e-11
    # rate: one sidereal day = 86164.0905 s of UT1
    assert 2 * np.pi / rate == pytest.approx(86164.0905, abs=1e-3)


def test_teme_ecef_round_trip_and_velocity_transport() -> None:
    jd = (np.full(4, 2460590.5), np.array([0.1, 0.3, 0.6, 0.9]))
    r = RNG.normal(size=(4, 3)) * 7000
    v = RNG.normal(size=(4, 3)) * 7
    r_e, v_e = teme_to_ecef(r, v, jd)
    assert np.allclose(ecef_to_teme(r_e, jd), r, atol=1e-9)
    # a point fixed on Earth has zero ECEF velocity: v_TEME = ω × r_TEME
    _, rate = gmst82(jd)
    fixed = np.cross(np.array([0, 0, 1.0]) * rate[:, None], r)
    _, v0 = teme_to_ecef(r, fixed, jd)
    assert np.abs(v0).max() < 1e-12
    # polar motion is a small rotation: |Δr| ≈ |r| · 0.3" at most
    r_pm, _ = teme_to_ecef(r, v, jd, xp_arcsec=0.2, yp_arcsec=0.3)
    shift = np.linalg.norm(r_pm - r_e, axis=1) / np.linalg.norm(r, axis=1)
    assert np.all(shift < np.deg2rad(0.37 / 3600)) and np.all(shift > 0)


# --------------------------------------------------------------------------- geodesy
def test_geodetic_to_ecef_closed_forms() -> None:
    assert np.allclose(geodetic_to_ecef(0.0, 0.0, 0.0), [WGS84_A_KM, 0, 0], atol=1e-12)
    assert np.allclose(geodetic_to_ecef(0.0, np.pi / 2, 1.0), [0, WGS84_A_KM + 1, 0], atol=1e-9)
    assert np.allclose(geodetic_to_ecef(np.pi / 2, 0.3, 2.0), [0, 0, WGS84_B_KM + 2], atol=1e-9)
    assert np.allclose(geodetic_to_ecef(-np.pi / 2, 0.0, 0.0), [0, 0, -WGS84_B_KM], atol=1e-9)
    # 45°: the ellipse point (p, z) satisfies p²/a² + z²/b² = 1 and the normal is at 45°
    p = geodetic_to_ecef(np.pi / 4, 0.0, 0.0)
    assert (p[0] / WGS84_A_KM) ** 2 + (p[2] / WGS84_B_KM) ** 2 == pytest.approx(1.0, abs=1e-14)
    h = geodetic_to_ecef(np.pi / 4, 0.0, 1.0) - p  # 1 km along the normal
    assert np.allclose(h, [np.sqrt(0.5), 0, np.sqrt(0.5)], atol=1e-12)


def test_geodetic_against_erfa_and_round_trip() -> None:
    erfa = require("erfa")
    n = 500
    lat = np.arcsin(RNG.uniform(-1, 1, n))
    lat[:4] = [np.pi / 2, -np.pi / 2, 0.0, 1e-9]
    lon = RNG.uniform(-np.pi, np.pi, n)
    h = RNG.uniform(-0.5, 2000.0, n)  # km: ground to high LEO
    xyz = geodetic_to_ecef(lat, lon, h)
    ref = erfa.gd2gc(1, lon, lat, h * 1000.0) / 1000.0  # 1 = WGS84
    assert np.abs(xyz - ref).max() < 1e-9  # km
    lat2, lon2, h2 = ecef_to_geodetic(xyz)
    assert np.abs(lat2 - lat).max() < 1e-12
    dl = np.angle(np.exp(1j * (lon2 - lon)))[np.abs(lat) < np.pi / 2 - 1e-9]
    assert np.abs(dl).max() < 1e-12
    assert np.abs(h2 - h).max() < 1e-9  # km (1 µm)


# --------------------------------------------------------------------------- ENU / paper Eq. 12
@pytest.mark.parametrize("lat_deg, lon_deg", [(40.3933, 117.575), (-24.6274, -70.405),
                                              (0.0, 0.0), (89.9, 10.0)])
def test_enu_is_the_paper_R_inverse_and_sez_relation(lat_deg: float, lon_deg: float) -> None:
    lat, lon = np.deg2rad(lat_deg), np.deg2rad(lon_deg)
    m = enu_matrix(lat, lon)
    assert np.allclose(m @ m.T, np.eye(3), atol=1e-15)
    assert np.linalg.det(m) == pytest.approx(1.0)
    assert np.allclose(np.cross(m[0], m[1]), m[2], atol=1e-15)  # E × N = U
    # Up is the ellipsoid normal: the direction of d(ECEF)/dh
    up = geodetic_to_ecef(lat, lon, 1.0) - geodetic_to_ecef(lat, lon, 0.0)
    assert np.allclose(m[2], up / np.linalg.norm(up), atol=1e-12)
    # North is d/dlat, East is d/dlon (normalised)
    dn = geodetic_to_ecef(lat + 1e-7, lon, 0.0) - geodetic_to_ecef(lat - 1e-7, lon, 0.0)
    de = geodetic_to_ecef(lat, lon + 1e-7, 0.0) - geodetic_to_ecef(lat, lon - 1e-7, 0.0)
    assert np.allclose(m[1], dn / np.linalg.norm(dn), atol=1e-8)
    assert np.allclose(m[0], de / np.linalg.norm(de), atol=1e-8)
    # The paper's Eq. 12: R's columns are (E, N, U); without its last factor, (S, E, U).
    assert np.allclose(paper_R(lat, lon), m.T, atol=1e-15)
    p = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    assert np.allclose(paper_R(lat, lon) @ p.T, sez_matrix(lat, lon).T, atol=1e-15)


def test_topocentric_look_angles_closed_form() -> None:
    lat, lon = np.deg2rad(-31.2734), np.deg2rad(149.0612)
    site = geodetic_to_ecef(lat, lon, 1.149)
    e, n, u = enu_matrix(lat, lon)
    az = RNG.uniform(0, 2 * np.pi, 200)
    el = RNG.uniform(-np.pi / 2 + 0.01, np.pi / 2 - 0.01, 200)
    rng = RNG.uniform(300, 3000, 200)
    los = (np.sin(az) * np.cos(el))[:, None] * e + (np.cos(az) * np.cos(el))[:, None] * n \
        + np.sin(el)[:, None] * u
    target = site + rng[:, None] * los
    vel = RNG.normal(size=(200, 3))
    look = topocentric(target, vel, site, lat, lon)
    assert np.abs(np.angle(np.exp(1j * (look.az - az)))).max() < 1e-10
    assert np.abs(look.el - el).max() < 1e-10
    assert np.abs(look.range_km - rng).max() < 1e-9
    assert np.allclose(look.range_rate_km_s, np.einsum("ij,ij->i", los, vel), atol=1e-12)
    # cardinal points: due north on the horizon -> az 0, due east -> 90°, zenith -> el 90°
    card = topocentric(site + np.array([n, e, u]) * 100, None, site, lat, lon)
    assert np.allclose(np.rad2deg(card.az[:2]), [0.0, 90.0], atol=1e-9)
    assert np.rad2deg(card.el[2]) == pytest.approx(90.0)
    assert np.all(np.isnan(card.range_rate_km_s))
