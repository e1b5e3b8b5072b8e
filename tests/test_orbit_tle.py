"""TLE parsing/validation and the SGP4 wiring (orbit core, no bpy)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest
import sgp4

from leopol_addon.errors import LeopolError
from leopol_addon.orbit.tle import (
    TLE,
    load_tle_file,
    parse_tle,
    parse_tle_text,
    propagate_teme,
    select_tle,
    tle_checksum,
)

ROOT = Path(__file__).resolve().parents[1]
SAMPLE = ROOT / "sample_scenes" / "tles" / "leo_2024-10.tle"
SGP4_DIR = Path(sgp4.__file__).parent

ISS1 = "1 25544U 98067A   24281.94613913  .00060656  00000+0  10827-2 0  9995"
ISS2 = "2 25544  51.6396 116.8808 0009356  47.4323  95.8615 15.49426003476038"
# Space-Track style with explicit '+' signs and leading zeros (skyfield's test data).
ST1 = "1 29273U 06033B   18081.29838594 -.00000056 +00000-0 +00000-0 0  9993"
ST2 = "2 29273 000.0189 154.5198 0004980 202.4902 284.9321 01.00271755042548"


def _with_checksum(line: str) -> str:
    return line[:68] + str(tle_checksum(line))


def test_checksum_of_known_lines() -> None:
    for line in (ISS1, ISS2, ST1, ST2):
        assert tle_checksum(line) == int(line[68])


def test_sample_file_parses_with_names_epochs_and_line_numbers() -> None:
    tles = load_tle_file(SAMPLE)
    assert [t.name for t in tles] == ["ISS (ZARYA)", "LANDSAT 8", "LANDSAT 9"]
    assert [t.satnum for t in tles] == ["25544", "39084", "49260"]
    iss = tles[0]
    # 24281.94613913 = 2024 day 281 (7 October) + 0.94613913 d = 22:42:26.420832
    assert iss.epoch == np.datetime64("2024-10-07T22:42:26.420832", "ns")
    assert iss.line_numbers == (3, 4)  # line 1 is the file's 3rd line (after header + name)
    assert iss.satrec.jdsatepoch + iss.satrec.jdsatepochF == pytest.approx(2460591.44613913,
                                                                          abs=1e-9)


def test_two_line_three_line_zero_prefix_comments_and_blank_lines() -> None:
    text = f"""
# a comment
{ST1}
{ST2}

0 ISS (ZARYA)
{ISS1}
{ISS2}
"""
    tles = parse_tle_text(text)
    assert [t.name for t in tles] == [None, "ISS (ZARYA)"]
    assert tles[0].label == "#29273"
    assert tles[1].label == "'ISS (ZARYA)' (#25544)"
    assert select_tle(tles, "iss").satnum == "25544"
    assert select_tle(tles, "29273").name is None
    assert select_tle(tles, "#25544").name == "ISS (ZARYA)"


def test_select_errors_name_the_candidates() -> None:
    tles = load_tle_file(SAMPLE)
    with pytest.raises(LeopolError, match="holds 3 satellites.*LANDSAT 8"):
        select_tle(tles)
    with pytest.raises(LeopolError, match="matches 2 satellites"):
        select_tle(tles, "landsat")
    with pytest.raises(LeopolError, match="no satellite 'HUBBLE'"):
        select_tle(tles, "HUBBLE")


def _write(tmp_path: Path, l1: str, l2: str, name: str = "TESTSAT") -> Path:
    p = tmp_path / "bad.tle"
    p.write_text(f"# header\n{name}\n{l1}\n{l2}\n")
    return p


def test_bad_checksum_names_satellite_line_file_line_and_digits(tmp_path: Path) -> None:
    bad = ISS2[:68] + str((int(ISS2[68]) + 3) % 10)
    p = _write(tmp_path, ISS1, bad, "ISS (ZARYA)")
    with pytest.raises(LeopolError) as err:
        load_tle_file(p)
    msg = str(err.value)
    assert "'ISS (ZARYA)' (#25544)" in msg
    assert "line 2" in msg and f"{p}:4" in msg
    assert f"expected {ISS2[68]}, found {bad[68]}" in msg


def test_bad_length(tmp_path: Path) -> None:
    short = ISS1[:40] + ISS1[41:]  # one character dropped: 68 columns
    with pytest.raises(LeopolError, match=r"'ISS' \(#25544\) line 1 \(.*:3\): wrong length: 68"):
        load_tle_file(_write(tmp_path, short, ISS2, "ISS"))


def test_mismatched_satellite_numbers(tmp_path: Path) -> None:
    other = _with_checksum(ISS2.replace("25544", "25545", 1))
    with pytest.raises(LeopolError, match=r"'ISS' \(#25544\) line 2 .*25545 does not match "
                                          r"line 1's 25544"):
        load_tle_file(_write(tmp_path, ISS1, other, "ISS"))


def test_bad_numeric_column_even_with_a_valid_checksum() -> None:
    broken = _with_checksum(ISS2[:8] + " 51.6x96" + ISS2[16:])
    with pytest.raises(LeopolError, match=r"line 2: columns 9-16 \(inclination"):
        parse_tle(ISS1, broken, "ISS")
    shifted = _with_checksum(ISS1[:17] + "X" + ISS1[18:])  # column 18 must be blank
    with pytest.raises(LeopolError, match="line 1: column 18 should be blank"):
        parse_tle(shifted, ISS2)
    bad_exp = _with_checksum(ISS1[:53] + " 1082.-2" + ISS1[61:])
    with pytest.raises(LeopolError, match=r"columns 54-61 \(BSTAR"):
        parse_tle(bad_exp, ISS2)


def test_structure_errors_in_multi_set_text() -> None:
    with pytest.raises(LeopolError, match="without a preceding line 1"):
        parse_tle_text(f"NAME\n{ISS2}\n")
    with pytest.raises(LeopolError, match="not line 2"):
        parse_tle_text(f"{ISS1}\nSOMETHING ELSE\n")
    with pytest.raises(LeopolError, match="no TLE found"):
        parse_tle_text("# only a comment\n")


def test_stale_epoch_is_refused_with_satellite_and_line_1() -> None:
    tle = parse_tle(ISS1, ISS2, "ISS (ZARYA)")
    with pytest.raises(LeopolError) as err:
        propagate_teme(tle, ["2024-12-01T00:00:00Z"])
    msg = str(err.value)
    assert "'ISS (ZARYA)' (#25544) line 1" in msg
    assert "54.1 days" in msg and "limit 30 days" in msg
    # the limit is a parameter
    r, _ = propagate_teme(tle, ["2024-12-01T00:00:00Z"], max_epoch_age_days=60)
    assert np.all(np.isfinite(r))


def _sgp4_ver_sets() -> dict[str, tuple[str, str]]:
    """Sets of the sgp4 package's verification file (columns beyond 69 hold time ranges)."""
    lines = (SGP4_DIR / "SGP4-VER.TLE").read_text().splitlines()
    out = {}
    for i, line in enumerate(lines):
        if line.startswith("1 "):
            out[line[2:7]] = (line[:69], lines[i + 1][:69])
    return out


def test_decayed_orbit_raises_translated_sgp4_error() -> None:
    # SGP4-VER.TLE: "SL-14 DEB, last stage of decay - lost in under 420 min" (tcppver.out
    # stops there with error 6).
    l1, l2 = _sgp4_ver_sets()["29141"]
    tle = parse_tle(l1, l2, "SL-14 DEB")
    times = tle.epoch + np.arange(0, 480, 20) * np.timedelta64(60, "s")
    with pytest.raises(LeopolError) as err:
        propagate_teme(tle, times, max_epoch_age_days=None)
    msg = str(err.value)
    assert "'SL-14 DEB' (#29141)" in msg and "lines 1-2" in msg
    assert "SGP4 error 6" in msg and "decayed" in msg


def _tcppver() -> dict[str, np.ndarray]:
    """Verification states of tcppver.out: {satnum: rows (tsince min, r km, v km/s)}."""
    out: dict[str, list[list[float]]] = {}
    key = None
    for line in (SGP4_DIR / "tcppver.out").read_text().splitlines():
        parts = line.split()
        if len(parts) == 2 and parts[1] == "xx":
            key = f"{int(parts[0]):05d}"
            out[key] = []
        elif key and len(parts) >= 7:
            out[key].append([float(x) for x in parts[:7]])
    return {k: np.array(v) for k, v in out.items()}


@pytest.mark.parametrize("satnum", ["00005", "06251", "28057", "22312"])
def test_sgp4_against_the_packages_verification_vectors(satnum: str) -> None:
    """TEME states from our wiring (UTC datetimes -> Julian dates -> sgp4_array) against
    Vallado's tcppver.out, to 1 cm and 1e-8 km/s."""
    l1, l2 = _sgp4_ver_sets()[satnum]
    tle = parse_tle(l1, l2)
    ref = _tcppver()[satnum]
    # Reconstruct UTC instants: epoch (from the TLE epoch field) + tsince.
    times = tle.epoch + np.round(ref[:, 0] * 60e9).astype(np.int64).astype("m8[ns]")
    r, v = propagate_teme(tle, times, max_epoch_age_days=None)
    assert np.abs(r - ref[:, 1:4]).max() < 1e-5
    assert np.abs(v - ref[:, 4:7]).max() < 1e-8


def test_tle_object_is_immutable_and_reports_location() -> None:
    tle = load_tle_file(SAMPLE)[1]
    assert isinstance(tle, TLE)
    assert tle.where(2).endswith("leo_2024-10.tle:7)")
    with pytest.raises(AttributeError):
        tle.name = "x"  # type: ignore[misc]
