"""Satellite look angles against skyfield, an independent implementation (offline timescale).

Both sides use the same SGP4 (the ``sgp4`` package) and the same ΔUT1: skyfield's built-in
IERS table gives ``t.dut1`` and we pass it to :func:`pass_geometry`; neither applies polar
motion (skyfield's built-in timescale has no polar-motion table), so the comparison isolates
the time scales, GMST, TEME -> ECEF, WGS84 geodesy and the topocentric frame.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import sgp4
from conftest import require

from leopol_addon.orbit.passes import Observatory, find_passes, pass_geometry
from leopol_addon.orbit.tle import TLE, load_tle_file, parse_tle

ROOT = Path(__file__).resolve().parents[1]
SITES = [
    Observatory("Greenwich", 51.477811, -0.001475, 46.0),
    Observatory("Paranal", -24.62743941, -70.40498688, 2669.0),
    Observatory("Xinglong", 40.393333, 117.575, 950.0),
    Observatory("Svalbard", 78.2306, 15.3894, 500.0),
]


def _tles() -> list[TLE]:
    out = load_tle_file(ROOT / "sample_scenes" / "tles" / "leo_2024-10.tle")
    # skyfield's own test TLE (ISS, 2018-07-03), and a Molniya orbit from SGP4-VER.TLE
    out.append(parse_tle("1 25544U 98067A   18184.80969102  .00001614  00000-0  31745-4 0  9993",
                         "2 25544  51.6414 295.8524 0003435 262.6267 204.2868 15.54005638121106",
                         "ISS 2018"))
    ver = (Path(sgp4.__file__).parent / "SGP4-VER.TLE").read_text().splitlines()
    i = next(k for k, line in enumerate(ver) if line.startswith("1 08195"))
    out.append(parse_tle(ver[i][:69], ver[i + 1][:69], "MOLNIYA 2-14"))
    return out


def _skyfield_time(ts, t: np.datetime64):  # noqa: ANN001, ANN202
    iso = np.datetime_as_string(t, unit="us")
    return ts.utc(int(iso[:4]), int(iso[5:7]), int(iso[8:10]), int(iso[11:13]),
                  int(iso[14:16]), float(iso[17:]))


def _los(az_deg: np.ndarray, el_deg: np.ndarray) -> np.ndarray:
    az, el = np.deg2rad(az_deg), np.deg2rad(el_deg)
    return np.stack([np.sin(az) * np.cos(el), np.cos(az) * np.cos(el), np.sin(el)], axis=-1)


def test_az_el_range_rate_against_skyfield() -> None:
    api = require("skyfield.api")
    ts = api.load.timescale(builtin=True)
    rng = np.random.default_rng(7)
    worst = dict(sep=0.0, el=0.0, az=0.0, range_m=0.0, rate_mm_s=0.0)
    count = 0
    for tle in _tles():
        sat = api.EarthSatellite(tle.line1, tle.line2, tle.name, ts)
        for site in SITES:
            topos = api.wgs84.latlon(site.lat_deg, site.lon_deg, elevation_m=site.height_m)
            for sec in rng.uniform(-86400.0, 86400.0, 5):
                t = tle.epoch + np.timedelta64(int(sec * 1e9), "ns")
                st = _skyfield_time(ts, t)
                alt, az, dist, _, _, rate = (sat - topos).at(st).frame_latlon_and_rates(topos)
                g = pass_geometry(tle, site, [t], dut1_s=float(st.dut1), max_epoch_age_days=2)
                sep = np.degrees(np.arccos(np.clip(
                    _los(g.az_deg, g.el_deg)[0] @ _los(az.degrees, alt.degrees), -1, 1)))
                worst["sep"] = max(worst["sep"], float(sep))
                worst["el"] = max(worst["el"], abs(g.el_deg[0] - alt.degrees))
                if alt.degrees < 85.0:
                    daz = (g.az_deg[0] - az.degrees + 180.0) % 360.0 - 180.0
                    worst["az"] = max(worst["az"], abs(daz))
                worst["range_m"] = max(worst["range_m"], abs(g.range_km[0] - dist.km) * 1e3)
                worst["rate_mm_s"] = max(worst["rate_mm_s"],
                                         abs(g.range_rate_km_s[0] - rate.km_per_s) * 1e6)
                count += 1
    print(f"\nskyfield comparison over {count} cases, worst: {worst}")
    assert count == 5 * 4 * 5
    assert worst["sep"] < 1e-3 and worst["el"] < 1e-3 and worst["az"] < 1e-3  # degrees
    assert worst["range_m"] < 10.0
    assert worst["rate_mm_s"] < 10.0  # 1 cm/s


def test_dut1_matters_and_is_used() -> None:
    """A ΔUT1 of 0.5 s rotates the Earth by 7.5"; the satellite's direction from the site moves
    by a measurable amount, so passing skyfield's ΔUT1 is what makes the comparison tight."""
    tle = _tles()[0]
    site = SITES[0]
    t = [tle.epoch]
    a = pass_geometry(tle, site, t, dut1_s=0.0)
    b = pass_geometry(tle, site, t, dut1_s=0.5)
    sep = np.degrees(np.arccos(np.clip(_los(a.az_deg, a.el_deg)[0] @ _los(b.az_deg, b.el_deg)[0],
                                       -1, 1)))
    assert 1e-4 < sep < 0.05


def test_pass_finder_events_against_skyfield_elevations() -> None:
    api = require("skyfield.api")
    ts = api.load.timescale(builtin=True)
    tle = _tles()[0]
    sat = api.EarthSatellite(tle.line1, tle.line2, tle.name, ts)
    site = SITES[0]
    topos = api.wgs84.latlon(site.lat_deg, site.lon_deg, elevation_m=site.height_m)
    dut1 = float(_skyfield_time(ts, tle.epoch).dut1)
    passes = find_passes(tle, site, "2024-10-07T12:00:00Z", "2024-10-08T12:00:00Z",
                         dut1_s=dut1, min_el_deg=0.0)
    # skyfield's own event finder sees the same number of rises
    t, events = sat.find_events(topos, ts.utc(2024, 10, 7, 12), ts.utc(2024, 10, 8, 12), 0.0)
    assert len(passes) == int(np.sum(events == 0)) >= 4
    for p in passes:
        assert p.rise is not None and p.set is not None
        for when in (p.rise, p.set):
            alt = (sat - topos).at(_skyfield_time(ts, when)).altaz()[0].degrees
            assert abs(alt) < 1e-3
        st = _skyfield_time(ts, p.culmination)
        peak = (sat - topos).at(st).altaz()[0].degrees
        assert peak == pytest.approx(p.max_el_deg, abs=1e-3)
        for dt in (-2.0, 2.0):  # it is a maximum
            near = (sat - topos).at(ts.tt_jd(st.tt + dt / 86400)).altaz()[0].degrees
            assert near < peak
