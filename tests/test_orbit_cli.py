"""The ``pass`` command through ``leopol_addon.cli.main``: JSON records, table, passes, and exit
status 2 with a one-line message for bad input."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
from conftest import run_cli as run

from leopol_addon.orbit.passes import get_observatory, pass_geometry
from leopol_addon.orbit.tle import load_tle_file, select_tle

ROOT = Path(__file__).resolve().parents[1]
TLE_FILE = str(ROOT / "sample_scenes" / "tles" / "leo_2024-10.tle")
BASE = ["pass", "--tle", TLE_FILE, "--name", "ISS (ZARYA)", "--site", "Siding Spring",
        "--start", "2024-10-07T18:43:00Z", "--end", "2024-10-07T18:55:00Z", "--step-s", "30"]
FIELDS = {"time", "az_deg", "el_deg", "range_km", "range_rate_km_s", "sun_az_deg", "sun_el_deg",
          "phase_angle_deg", "sunlit_fraction", "twilight", "visible", "k_s", "k_v",
          "wing_angle_deg"}


def test_pass_json_records(capsys: pytest.CaptureFixture[str]) -> None:
    rc, out, err = run(capsys, *BASE, "--dut1", "0.06", "--json")
    assert rc == 0, err
    rows = json.loads(out)
    assert isinstance(rows, list) and len(rows) == 25  # 12 min at 30 s, both ends included
    assert all(set(r) == FIELDS for r in rows)
    assert rows[0]["time"] == "2024-10-07T18:43:00.000Z"
    assert rows[-1]["time"] == "2024-10-07T18:55:00.000Z"
    for r in rows:
        assert len(r["k_s"]) == 3 and len(r["k_v"]) == 3
        assert np.linalg.norm(r["k_s"]) == pytest.approx(1.0, abs=1e-8)
        assert np.dot(r["k_s"], r["k_v"]) == pytest.approx(
            np.cos(np.deg2rad(r["phase_angle_deg"])), abs=1e-8)
        assert 0.0 <= r["sunlit_fraction"] <= 1.0
    # the same numbers as a direct call of the core
    tle = select_tle(load_tle_file(TLE_FILE), "ISS (ZARYA)")
    g = pass_geometry(tle, get_observatory("Siding Spring"), [rows[7]["time"]], dut1_s=0.06)
    assert rows[7]["el_deg"] == pytest.approx(g.el_deg[0], abs=1e-6)
    assert rows[7]["range_km"] == pytest.approx(g.range_km[0], abs=1e-6)
    assert any(r["visible"] for r in rows)


def test_pass_lat_lon_sun_pointing_and_visible_only(capsys: pytest.CaptureFixture[str]) -> None:
    argv = [a for a in BASE if a not in ("--site", "Siding Spring")]
    rc, out, err = run(capsys, *argv, "--lat", "-31.273361", "--lon", "149.061194",
                       "--height-m", "1149", "--attitude", "sun_pointing", "--visible-only",
                       "--json")
    assert rc == 0, err
    rows = json.loads(out)
    assert rows and all(r["visible"] for r in rows)
    assert all(isinstance(r["wing_angle_deg"], float) for r in rows)


def test_pass_table_and_passes_list(capsys: pytest.CaptureFixture[str]) -> None:
    rc, out, err = run(capsys, *BASE)
    assert rc == 0, err
    lines = out.splitlines()
    assert lines[0].startswith("# 'ISS (ZARYA)' (#25544) from Siding Spring")
    assert "az" in lines[1] and "phase" in lines[1]
    assert len(lines) == 2 + 25
    rc, out, err = run(capsys, *BASE[:-6], "--start", "2024-10-07T12:00:00Z",
                       "--end", "2024-10-08T00:00:00Z", "--step-s", "30", "--passes", "--json")
    assert rc == 0, err
    passes = json.loads(out)
    assert passes and all(p["rise"] < p["culmination"] < p["set"] for p in passes)
    assert max(p["max_el_deg"] for p in passes) > 80  # the 18:49 UTC pass


def test_inertial_needs_a_quaternion(capsys: pytest.CaptureFixture[str]) -> None:
    rc, out, err = run(capsys, *BASE, "--attitude", "inertial", "--quaternion", "1,0,0,0",
                       "--json")
    assert rc == 0, err
    rc, out, err = run(capsys, *BASE, "--attitude", "inertial")
    assert rc == 2 and "--quaternion" in err


@pytest.mark.parametrize("extra, needle", [
    (["--start", "2024-10-07T19:00:00Z"], "is before start"),
    (["--step-s", "-5"], "--step-s must be in [0.001, 1e+09] s (got -5.0)"),
    (["--step-s", "0"], "--step-s must be in [0.001, 1e+09] s"),
    # 1e308 was an OverflowError traceback
    (["--step-s", "1e308"], "--step-s must be in [0.001, 1e+09] s (got 1e+308)"),
    (["--step-s", "nan"], "--step-s must be in"),
    (["--min-el", "nan"], "--min-el must be in [-90, 90] deg (got nan)"),
    (["--min-el", "inf"], "--min-el must be in [-90, 90] deg (got inf)"),
    (["--min-el", "-91"], "--min-el must be in [-90, 90] deg"),
    (["--min-el", "100"], "--min-el must be in [-90, 90] deg"),
    (["--max-sun-el", "nan"], "--max-sun-el must be in [-90, 90] deg"),
    (["--max-sun-el", "100"], "--max-sun-el must be in [-90, 90] deg"),
    # NaN compared false against every age and so disabled the epoch check
    (["--max-epoch-age-days", "nan"], "--max-epoch-age-days must be in (0, 36525] days"),
    (["--max-epoch-age-days", "0"], "--max-epoch-age-days must be in (0, 36525] days"),
    (["--dut1", "nan"], "--dut1 must be a finite number in s"),
    (["--site", "Atlantis"], "unknown observatory 'Atlantis'"),
    (["--lat", "10"], "either --site NAME or --lat"),
    (["--dut1", "3"], "dut1"),
    (["--name", "HUBBLE"], "no satellite 'HUBBLE'"),
    (["--start", "2025-03-01T00:00:00Z", "--end", "2025-03-01T00:10:00Z"], "days from the"),
    (["--start", "tomorrow"], "'tomorrow' is not an ISO 8601 time"),
])
def test_bad_input_exit_2_one_line(capsys: pytest.CaptureFixture[str], extra: list[str],
                                   needle: str) -> None:
    argv = list(BASE)
    for i in range(0, len(extra), 2):  # replace or append the option
        if extra[i] in argv:
            argv[argv.index(extra[i]) + 1] = extra[i + 1]
        else:
            argv += extra[i:i + 2]
    rc, out, err = run(capsys, *argv)
    assert rc == 2
    assert out == ""
    assert err.startswith("leopol: error: ") and needle in err
    assert err.count("\n") == 1


def test_min_el_and_max_sun_el_bounds_are_inclusive(capsys: pytest.CaptureFixture[str]) -> None:
    """The ends of the stated ranges are accepted and act: nothing is visible above 90 deg of
    elevation, and everything sunlit above the horizon is 'visible' with the Sun below 90 deg."""
    rc, out, err = run(capsys, *BASE, "--min-el", "90", "--json")
    assert rc == 0, err
    assert not any(r["visible"] for r in json.loads(out))
    rc, out, err = run(capsys, *BASE, "--max-sun-el", "90", "--json")
    assert rc == 0, err
    rows = json.loads(out)
    assert all(r["visible"] == (r["el_deg"] > 0 and r["sunlit_fraction"] > 0) for r in rows)


def test_huge_one_line_tle_gives_a_bounded_message(capsys: pytest.CaptureFixture[str],
                                                   tmp_path: Path) -> None:
    """A 5 MB one-line 'TLE' (taken as a name line without element lines) is refused with a
    message of bounded length (it echoed the whole line twice)."""
    big = tmp_path / "big.tle"
    big.write_text("X" * 5_000_000 + "\n")
    argv = list(BASE)
    argv[argv.index("--tle") + 1] = str(big)
    rc, out, err = run(capsys, *argv)
    assert rc == 2 and out == ""
    assert err.startswith("leopol: error: ") and err.count("\n") == 1
    assert "not followed by TLE lines" in err and "5000000 characters" in err
    assert len(err) < 400


def test_bad_tle_file_exit_2(capsys: pytest.CaptureFixture[str], tmp_path: Path) -> None:
    lines = Path(TLE_FILE).read_text().splitlines()
    lines[3] = lines[3][:68] + str((int(lines[3][68]) + 1) % 10)  # ISS line 2 checksum
    bad = tmp_path / "bad.tle"
    bad.write_text("\n".join(lines) + "\n")
    argv = list(BASE)
    argv[argv.index("--tle") + 1] = str(bad)
    rc, out, err = run(capsys, *argv)
    assert rc == 2
    assert "'ISS (ZARYA)' (#25544) line 2" in err and f"{bad}:4" in err and "checksum" in err
    argv[argv.index("--tle") + 1] = str(tmp_path / "missing.tle")
    rc, out, err = run(capsys, *argv)
    assert rc == 2 and "does not exist" in err


@pytest.mark.parametrize("kwargs", [{"min_el_deg": float("nan")}, {"max_sun_el_deg": 100.0},
                                    {"max_epoch_age_days": float("nan")},
                                    {"max_epoch_age_days": -1.0}])
def test_core_pass_geometry_refuses_non_finite_or_out_of_range_thresholds(kwargs):
    """The core checks its own thresholds (not only the CLI): NaN must not switch off the
    epoch check or the visibility test."""
    from leopol_addon.errors import LeopolError

    tle = select_tle(load_tle_file(TLE_FILE), "ISS (ZARYA)")
    site = get_observatory("Siding Spring")
    name = next(iter(kwargs))
    with pytest.raises(LeopolError, match=name):
        pass_geometry(tle, site, ["2024-10-07T18:50:00Z"], **kwargs)
    # Far from the epoch: a NaN age limit used to let this through as "visible".
    with pytest.raises(LeopolError):
        pass_geometry(tle, site, ["1990-01-01T00:00:00Z"], max_epoch_age_days=float("nan"))
