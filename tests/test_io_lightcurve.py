"""Light-curve files all together or none: a full disk in the core writer, and real runs of
``tools/leopol_bpy.py lightcurve`` killed with SIGINT and SIGKILL after their first progress
line (exit status 130 and one line; nothing visible, only a hidden staging folder with a
checkpoint); the rerun of the same job resumes from it to the same files as an uninterrupted
run, any other job removes it and starts clean."""

from __future__ import annotations

import errno
import json
import os
import re
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import require

from leopol_addon.errors import LeopolError
from leopol_addon.imaging.lightcurve import LightCurveOptions, light_curve
from leopol_addon.imaging.scene import SceneGeometry
from leopol_addon.io import plots
from leopol_addon.io.lightcurve import write_light_curve
from leopol_addon.io.transaction import STAGING_PREFIX
from leopol_addon.optics.spec import SurfaceOptics

ROOT = Path(__file__).resolve().parents[1]
TOOL = ROOT / "tools" / "leopol_bpy.py"
BLEND = ROOT / "sample_scenes" / "sample_satellite.blend"
TLE = ROOT / "sample_scenes" / "tles" / "leo_2024-10.tle"
PASS = ["--tle", str(TLE), "--name", "ISS (ZARYA)", "--site", "Siding Spring"]
#: The numpy path: what is tested is the interrupt, not the kernels (whose first compile
#: would take most of the run).
ENV = {**os.environ, "LEOPOL_NUMBA": "0"}


def _plate_curve():
    v = np.array([[-0.5, -0.5, 0], [0.5, -0.5, 0], [0.5, 0.5, 0], [-0.5, 0.5, 0]], float)
    g = SceneGeometry(v, np.array([[0, 1, 2], [0, 2, 3]]), np.zeros(2, np.int32),
                      [SurfaceOptics(name="Al", n=1.0, k=6.0, sigma=0.2)])
    ks = np.array([[0.3, 0.0, 0.95], [0.2, 0.1, 0.97]])
    kv = np.array([[-0.3, 0.1, 0.95], [-0.2, 0.0, 0.98]])
    ks /= np.linalg.norm(ks, axis=1, keepdims=True)
    kv /= np.linalg.norm(kv, axis=1, keepdims=True)
    return light_curve(g, ks, kv, options=LightCurveOptions(pixels_across=8))


def test_full_disk_on_the_plot_leaves_no_csv(tmp_path, monkeypatch):
    """The QA case: ENOSPC while saving the PNG used to leave lightcurve.csv alone."""
    lc = _plate_curve()
    out = tmp_path / "out"

    def full(*_a, **_k):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(plots, "save_figure", full)
    with pytest.raises(LeopolError, match="No space left on device") as info:
        write_light_curve(lc, out, plots=True)
    assert "\n" not in str(info.value)
    assert not out.exists()
    monkeypatch.undo()
    paths = write_light_curve(lc, out, plots=True)
    assert sorted(p.name for p in out.iterdir()) == ["lightcurve.csv", "lightcurve.json",
                                                    "lightcurve.png"]
    assert set(paths) == {"csv", "json", "png"} and all(p.parent == out for p in
                                                        paths.values())
    with pytest.raises(LeopolError, match="stem must be a plain file name"):
        write_light_curve(lc, out, stem="../../x", plots=False)


def _tool(out: Path, start: str, end: str, step: str, *extra: str) -> list[str]:
    return [sys.executable, str(TOOL), "lightcurve", "--blend", str(BLEND), *PASS,
            "--start", start, "--end", end, "--step-s", step, "--pixels", "24", "--exr",
            "--out", str(out), *extra]


def _kill_after(out: Path, sig: int, epoch: int, end: str = "2024-10-07T18:58:00Z"
                ) -> tuple[int, str, str]:
    """Run a sunlit pass from 18:46:00 (1 s steps, frame EXRs on) and send ``sig`` once the
    progress line of ``epoch`` is out."""
    proc = subprocess.Popen(_tool(out, "2024-10-07T18:46:00Z", end, "1"),
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True, env=ENV)
    seen = []
    deadline = time.monotonic() + 240
    for line in proc.stdout:
        seen.append(line)
        if f"leopol: lightcurve [{epoch}/" in line or time.monotonic() > deadline:
            break
    assert any(f"leopol: lightcurve [{epoch}/" in line for line in seen), "".join(seen)[-2000:]
    assert proc.poll() is None, "the run ended before the signal"
    proc.send_signal(sig)
    stdout, stderr = proc.communicate(timeout=240)
    return proc.returncode, "".join(seen) + stdout, stderr


@pytest.fixture(scope="module")
def bpy_available():
    require("bpy")


def test_sigint_is_one_line_exit_130_and_another_job_starts_clean(tmp_path, bpy_available):
    out = tmp_path / "pass"
    rc, stdout, stderr = _kill_after(out, signal.SIGINT, 40)
    assert rc == 130, stderr[-3000:]
    assert stderr == "leopol: interrupted\n"  # no KeyboardInterrupt traceback
    assert "Traceback" not in stdout
    # nothing visible; the hidden staging folder keeps its checkpoint for a rerun
    entries = list(out.iterdir())
    assert len(entries) == 1 and entries[0].name.startswith(STAGING_PREFIX)
    assert (entries[0] / ".leopol-checkpoint.npz").is_file()
    # another job (a different pass) in the folder: the old staging is removed, clean start
    run = subprocess.run(_tool(out, "2024-10-07T18:46:00Z", "2024-10-07T18:46:10Z", "5"),
                         cwd=ROOT, capture_output=True, text=True, timeout=300, env=ENV)
    assert run.returncode == 0, run.stderr[-3000:]
    assert "resumed" not in run.stdout
    assert sorted(p.name for p in out.iterdir()) == [
        "lightcurve.csv", "lightcurve.json", "lightcurve.png", "lightcurve_frames"]
    frames = sorted(p.name for p in (out / "lightcurve_frames").iterdir())
    assert len(frames) == 3 and all(f.endswith(".exr") for f in frames)  # this run's only
    assert len((out / "lightcurve.csv").read_text().splitlines()) == 1 + 3


def test_sigkill_leaves_only_staging_and_the_rerun_resumes_to_the_same_files(
        tmp_path, bpy_available):
    end = "2024-10-07T18:47:40Z"  # 101 epochs
    out = tmp_path / "pass"
    rc, _, _ = _kill_after(out, signal.SIGKILL, 50, end)
    assert rc == -signal.SIGKILL
    entries = list(out.iterdir())
    assert len(entries) == 1 and entries[0].name.startswith(STAGING_PREFIX)  # hidden only
    assert len(list(entries[0].rglob("*.exr"))) >= 48  # frames up to the last checkpoint
    resumed = subprocess.run(_tool(out, "2024-10-07T18:46:00Z", end, "1"), cwd=ROOT,
                             capture_output=True, text=True, timeout=300, env=ENV)
    assert resumed.returncode == 0, resumed.stderr[-3000:]
    found = re.search(r"resumed (\d+) of 101 epochs", resumed.stdout)
    assert found, resumed.stdout[-3000:]
    k = int(found.group(1))  # the last checkpoint before the kill (every 16 epochs)
    assert k >= 48 and k % 16 == 0
    assert f"leopol: lightcurve [{k + 1}/102] 2024" in resumed.stdout  # the rest computed,
    assert f"leopol: lightcurve [{k}/102] 2024" not in resumed.stdout  # 1..k not again
    clean = tmp_path / "clean"
    run = subprocess.run(_tool(clean, "2024-10-07T18:46:00Z", end, "1"), cwd=ROOT,
                         capture_output=True, text=True, timeout=300, env=ENV)
    assert run.returncode == 0, run.stderr[-3000:]
    assert sorted(p.name for p in out.iterdir()) == sorted(p.name for p in clean.iterdir())
    assert (out / "lightcurve.csv").read_text() == (clean / "lightcurve.csv").read_text()
    frames = sorted(p.name for p in (out / "lightcurve_frames").iterdir())
    assert frames == sorted(p.name for p in (clean / "lightcurve_frames").iterdir())
    assert len(frames) == 101
    meta = json.loads((out / "lightcurve.json").read_text())
    assert meta["resumed_epochs"] == k and meta["epochs"] == 101


def test_bad_stem_or_out_is_one_line_exit_2_and_writes_nothing(tmp_path, bpy_available):
    (tmp_path / "afile").write_text("x")
    cases = [(["--stem", "../../x"], tmp_path / "out", "stem must be a plain file name"),
             ([], tmp_path / "afile" / "sub", "is a file, not a folder")]
    for extra, out, message in cases:
        run = subprocess.run(_tool(out, "2024-10-07T18:46:00Z", "2024-10-07T18:46:10Z", "5",
                                   *extra), cwd=ROOT, capture_output=True, text=True,
                             timeout=300, env=ENV)
        assert run.returncode == 2 and run.stderr.count("\n") == 1, run.stderr[-2000:]
        assert message in run.stderr and "Traceback" not in run.stderr + run.stdout
    assert sorted(p.name for p in tmp_path.rglob("*")) == ["afile"]
