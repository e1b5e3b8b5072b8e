"""No leak in one bpy process (issue 16, item 6): the resident memory after 50 renders is within
10 % of that after 5, rendering through the operator ``leopol.render_polarization``, and
likewise over 50 disable/enable cycles of the add-on with a render in each.

Each render goes to a new output folder (``tools/leopol_bpy.py render --attitude all`` and a
user trying settings do this): every result is loaded as a new Blender image, and before the
fix each kept its pixel buffers (~3.5 MB at 256², ~14 MB at 512²; 45 renders at 256² grow
the process by ~160 MB, over 10 % of its ~670 MB). The sample scene renders at 50 % (256²)
so that such a leak exceeds the 10 % bound. RSS from ``/proc/self/statm`` after
``gc.collect()``, in a fresh subprocess (the bpy module's own state stays out of the suite).

The images loaded earlier keep their data blocks and files: one of them, asked for its passes
again (what the Image Editor or a compositor node does), reads its file back.
"""

from __future__ import annotations

import json
import os
import subprocess
import sys
from pathlib import Path

import pytest
from conftest import ROOT, check_env, missing

pytestmark = [pytest.mark.bpy, pytest.mark.slow]

N_FIRST, N_TOTAL = 5, 50
SCALE_PERCENT = 50.0  # of the sample scene's 512² -> 256²
TOLERANCE = 0.10

SCRIPT = r"""
import gc, json, os, sys, tempfile
sys.path[:0] = [os.environ["LEOPOL_TESTS"], os.environ["LEOPOL_ROOT"]]
import bpy
import addon_env

mode, n_first, n_total, scale = sys.argv[1], int(sys.argv[2]), int(sys.argv[3]), float(sys.argv[4])
page = os.sysconf("SC_PAGE_SIZE")


def rss_mb():
    gc.collect()
    with open("/proc/self/statm") as f:
        return int(f.read().split()[1]) * page / 2**20


bpy.ops.wm.open_mainfile(filepath=os.environ["LEOPOL_BLEND"])
addon_env.enable(bpy)
base = tempfile.mkdtemp(prefix="leopol_mem_")
rss = {}
for i in range(1, n_total + 1):
    if mode == "cycles" and i > 1:
        addon_env.disable(bpy)
        addon_env.enable(bpy)
    out = os.path.join(base, f"r{i:03d}")
    status = bpy.ops.leopol.render_polarization(output_dir=out, resolution_scale=scale,
                                                samples=1)
    assert status == {'FINISHED'}, (i, status)
    if i in (n_first, n_total):
        rss[i] = rss_mb()
ops = addon_env.submodule("operators.render_ops")
images = [im for im in bpy.data.images if im.get(ops.SUMMARY_KEY)]
first, last = images[0], images[-1]
first_before = first.has_data
passes_first, passes_last = ops.image_passes(first), ops.image_passes(last)
print("LEOPOL_RESULT " + json.dumps({
    "rss": rss, "images": len(images), "first_has_data_before": first_before,
    "first_has_data_after": first.has_data, "last_has_data": last.has_data,
    "passes_first": passes_first, "passes_last": passes_last,
    "size": list(last.size)}))
addon_env.disable(bpy)
addon_env.remove_repo(bpy)
"""


def _run(mode: str) -> dict:
    bpy_probe = check_env.probe("bpy")
    if not bpy_probe.ok:
        missing(bpy_probe.reason)
    env = dict(os.environ, LEOPOL_TESTS=str(ROOT / "tests"), LEOPOL_ROOT=str(ROOT),
               LEOPOL_BLEND=str(ROOT / "sample_scenes" / "sample_satellite.blend"))
    run = subprocess.run([sys.executable, "-c", SCRIPT, mode, str(N_FIRST), str(N_TOTAL),
                          str(SCALE_PERCENT)], capture_output=True, text=True, timeout=1500,
                         env=env, cwd=Path(ROOT))
    lines = [ln for ln in run.stdout.splitlines() if ln.startswith("LEOPOL_RESULT ")]
    assert run.returncode == 0 and lines, (run.stdout[-3000:], run.stderr[-3000:])
    return json.loads(lines[-1].split(" ", 1)[1])


def _check(result: dict) -> None:
    rss_first, rss_total = result["rss"][str(N_FIRST)], result["rss"][str(N_TOTAL)]
    print(f"RSS {rss_first:.1f} MB after {N_FIRST} renders, {rss_total:.1f} MB after {N_TOTAL}")
    assert rss_total <= (1 + TOLERANCE) * rss_first, (
        f"RSS {rss_first:.0f} MB after {N_FIRST} renders, {rss_total:.0f} MB after {N_TOTAL}")
    # Every render's image is still listed, only the newest holds pixels; an earlier one reads
    # its file back when asked for its passes (the same layers as the newest).
    assert result["images"] == N_TOTAL
    assert result["last_has_data"] and not result["first_has_data_before"]
    assert result["first_has_data_after"]
    assert "Stokes" in result["passes_last"][""]
    assert result["passes_first"] == result["passes_last"]


def test_rss_after_50_renders_into_new_folders_within_10_percent_of_after_5():
    _check(_run("renders"))


def test_rss_after_50_disable_enable_cycles_with_renders_within_10_percent_of_after_5():
    _check(_run("cycles"))
