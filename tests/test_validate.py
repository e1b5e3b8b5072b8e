"""The validation layer (leopol_addon/validate.py): what each helper accepts and refuses, the
messages (parameter, range, unit, bounded echo), and the allocation estimates of the optics
commands as upper bounds of the memory the work really takes (tracemalloc)."""

from __future__ import annotations

import math
import subprocess
import sys
import tracemalloc
from pathlib import Path

import numpy as np
import pytest

from leopol_addon.errors import LeopolError
from leopol_addon.validate import (
    ECHO_LIMIT,
    MESSAGE_LIMIT,
    bounded_message,
    bounded_text,
    check_allocation,
    default_memory_limit_bytes,
    finite,
    format_bytes,
    in_range,
    integer_in,
    non_negative,
    positive,
)


@pytest.mark.parametrize("value", [0.0, -1e300, 1e300, 5e-324, 3, np.float32(2.5), "1.5"])
def test_finite_accepts_finite_numbers(value):
    assert finite("x", value) == float(value)


@pytest.mark.parametrize("value", [math.nan, math.inf, -math.inf, "nan", "abc", None, 10**400])
def test_finite_refuses_non_finite(value):
    with pytest.raises(LeopolError, match=r"^--x must be a (finite )?number"):
        finite("--x", value, "s")


def test_in_range_ends_and_messages():
    assert in_range("--min-el", -90, -90.0, 90.0, "deg") == -90.0
    assert in_range("--min-el", 90, -90.0, 90.0, "deg") == 90.0
    with pytest.raises(LeopolError) as e:
        in_range("--min-el", -90.0000001, -90.0, 90.0, "deg")
    assert str(e.value) == "--min-el must be in [-90, 90] deg (got -90.0000001)"
    with pytest.raises(LeopolError, match=r"\[0, 90\) deg \(got 90\)"):
        in_range("theta", 90, 0.0, 90.0, "deg", inclusive=(True, False))
    for bad in (math.nan, math.inf, -math.inf):  # NaN compares false with everything
        with pytest.raises(LeopolError, match="must be in"):
            in_range("a", bad, None, None)
    assert in_range("a", -1e308, None, None) == -1e308


def test_positive_and_non_negative():
    assert positive("s", 5e-324) == 5e-324
    for bad in (0.0, -0.0, -1.0, math.nan, math.inf):
        with pytest.raises(LeopolError, match=r"^s must be in \(0, inf\) m"):
            positive("s", bad, "m")
    with pytest.raises(LeopolError, match=r"\(0, 10\]"):
        positive("s", 10.5, maximum=10.0)
    assert non_negative("r", 0.0) == 0.0
    with pytest.raises(LeopolError, match=r"\[0, inf\)"):
        non_negative("r", -1e-300)


def test_integer_in():
    assert integer_in("--spp", 16, 1, 16) == 16
    assert integer_in("--spp", 4.0, 1, 16) == 4
    assert integer_in("--seed", np.int64(7), 0, None) == 7
    for bad, pattern in ((0, r"in \[1, 16\]"), (17, r"in \[1, 16\]"), (2.5, "an integer"),
                         (math.nan, "an integer"), (True, "an integer"), ("x", "a number")):
        with pytest.raises(LeopolError, match=pattern):
            integer_in("--spp", bad, 1, 16)


def test_bounded_text_cuts_huge_input():
    huge = "X" * 50_000_000
    text = bounded_text(huge)
    assert len(text) < ECHO_LIMIT + 30 and text.endswith("... (50000000 characters)")
    assert bounded_text("ISS (ZARYA)") == "'ISS (ZARYA)'"
    assert bounded_text(1.5) == "1.5"
    with pytest.raises(LeopolError) as e:
        finite("--name", huge)
    assert len(str(e.value)) < 200


def test_bounded_message_is_one_bounded_line():
    assert bounded_message("a\nb") == "a b"
    cut = bounded_message("y" * 10 * MESSAGE_LIMIT)
    assert len(cut) <= MESSAGE_LIMIT
    assert cut.endswith(f"(message cut at {MESSAGE_LIMIT} characters)")


def test_check_allocation_states_need_and_limit():
    assert check_allocation("grid", 1000, 8, limit_bytes=8000) == 8000
    with pytest.raises(LeopolError) as e:
        check_allocation("grid", 1001, 8, limit_bytes=8000)
    assert str(e.value) == ("grid: 1,001 elements would need ~7.82 KiB of memory, more than "
                            "the limit of 7.81 KiB: ask for fewer")
    with pytest.raises(LeopolError, match="more than 1e30 bytes"):
        check_allocation("grid", math.inf, 8)
    with pytest.raises(LeopolError, match=r"min\(8 GiB, half the physical memory\)"):
        check_allocation("grid", 2**40, 8)
    assert 0 < default_memory_limit_bytes() <= 8 * 2**30


def test_format_bytes():
    assert format_bytes(10) == "10 bytes"
    assert format_bytes(3 * 2**30) == "3 GiB"
    assert format_bytes(1.5 * 2**40) == "1.5 TiB"


# --------------------------------------------------------------------------- estimates
def _peak_bytes(fn) -> int:
    fn()  # warm caches (material tables, imports) outside the measurement
    tracemalloc.start()
    try:
        fn()
        return tracemalloc.get_traced_memory()[1]
    finally:
        tracemalloc.stop()


def test_hemisphere_estimate_bounds_the_memory_used():
    """The per-point estimate of the hemisphere command is at least what hemisphere_map
    allocates (peak, numpy arrays included) plus what its kept maps hold."""
    from leopol_addon.optics import cli
    from leopol_addon.optics.analysis import hemisphere_map
    from leopol_addon.optics.materials import get_material

    optics = get_material("Al").optics(550.0)
    n_theta, n_phi = 120, 181
    maps = []
    peak = _peak_bytes(lambda: maps.append(hemisphere_map(optics, 30.0, n_theta=n_theta,
                                                          n_phi=n_phi)))
    per_point = peak / (n_theta * n_phi)
    assert per_point <= cli.HEMISPHERE_BYTES_PER_POINT + cli.HEMISPHERE_BYTES_PER_POINT_PER_MAP
    assert per_point > 0.5 * cli.HEMISPHERE_BYTES_PER_POINT  # an estimate, not a guess


def test_contrast_estimate_bounds_the_memory_used():
    from leopol_addon.optics import cli
    from leopol_addon.optics.analysis import material_contrast
    from leopol_addon.optics.materials import get_material

    optics = [get_material(m).optics(550.0) for m in ("Al", "Mg", "Ti")]
    theta = np.linspace(0.0, 85.0, 50_000)
    peak = _peak_bytes(lambda: material_contrast(optics, "Al", theta_i_deg=theta))
    per_sample = peak / theta.size
    bound = cli.CONTRAST_BYTES_PER_SAMPLE + cli.CONTRAST_BYTES_PER_SAMPLE_PER_MATERIAL * 3
    assert per_sample <= bound
    assert per_sample > 0.5 * bound


# --------------------------------------------------------------------------- the real entry point
ROOT = Path(__file__).resolve().parents[1]
TLE = str(ROOT / "sample_scenes" / "tles" / "leo_2024-10.tle")


@pytest.mark.parametrize("argv, message", [
    (["pass", "--tle", TLE, "--name", "ISS", "--site", "Greenwich", "--start",
      "2024-10-07T13:06:00Z", "--end", "2024-10-07T13:19:00Z", "--step-s", "1e308"],
     "--step-s must be in [0.001, 1e+09] s (got 1e+308)"),
    (["contrast", "--theta-i-step", "1e-9", "--out", "{out}"],
     "TiB of memory, more than the limit of"),
    (["polarimetry", "--frames", "a.npy", "b.npy", "c.npy", "d.npy", "--photons", "inf",
      "--out", "{out}"], "--photons must be in (0, 1e+12] electrons (got inf)"),
])
def test_python_m_leopol_addon_one_line_exit_2(tmp_path, argv, message):
    """``python -m leopol_addon``: exit 2, one line on stderr, no traceback, no output folder."""
    out = tmp_path / "out"
    proc = subprocess.run([sys.executable, "-m", "leopol_addon",
                           *[a.replace("{out}", str(out)) for a in argv]],
                          cwd=ROOT, capture_output=True, text=True, timeout=120)
    assert proc.returncode == 2 and proc.stdout == ""
    lines = proc.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("leopol: error: ") and message in lines[0]
    assert not out.exists()
