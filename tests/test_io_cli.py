"""The analysis and polarimetry commands write through the output transaction: a bad --out or
name is one line and exit 2 before any work, a full disk or an interrupt leaves nothing
visible, a SIGKILL leaves only a hidden staging folder that the next run removes."""

from __future__ import annotations

import errno
import shutil
import signal
import subprocess
import sys
import time
from pathlib import Path

import numpy as np
import pytest
from conftest import run_cli

from leopol_addon.io.transaction import STAGING_PREFIX

ROOT = Path(__file__).resolve().parents[1]
FAST_HEMI = ["--material", "Al", "--theta-i", "30", "--n-theta", "10", "--n-phi", "13"]


def leopol(*argv: str, **kw) -> subprocess.CompletedProcess:
    return subprocess.run([sys.executable, "-m", "leopol_addon", *argv], cwd=ROOT,
                          capture_output=True, text=True, timeout=300, **kw)


def visible(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if not p.name.startswith("."))


def staging(folder: Path) -> list[Path]:
    return [p for p in folder.iterdir() if p.name.startswith(STAGING_PREFIX)]


@pytest.fixture(scope="module")
def frames(tmp_path_factory) -> list[str]:
    folder = tmp_path_factory.mktemp("frames")
    rng = np.random.default_rng(3)
    paths = []
    for a in (0, 45, 90, 135):
        p = folder / f"i{a}.npy"
        np.save(p, 1.0 + 0.2 * np.cos(np.radians(2 * a)) + 0.01 * rng.random((12, 16)))
        paths.append(str(p))
    return paths


def _commands(frames: list[str]) -> dict[str, list[str]]:
    return {"hemisphere": ["hemisphere", *FAST_HEMI], "contrast": ["contrast"],
            "paper": ["paper"], "polarimetry": ["polarimetry", "--frames", *frames]}


def _bad_outs(tmp: Path) -> dict[str, tuple[Path, str]]:
    (tmp / "afile").write_text("x")
    return {"file": (tmp / "afile", "is a file, not a folder"),
            "below_file": (tmp / "afile" / "out", "afile' is a file, not a folder"),
            "uncreatable": (Path("/proc/leopol_out/x"), "cannot be created")}


@pytest.mark.parametrize("command", ["hemisphere", "contrast", "paper", "polarimetry"])
def test_unusable_out_is_one_line_exit_2_before_any_work(tmp_path, frames, command):
    argv = _commands(frames)[command]
    for kind, (out, message) in _bad_outs(tmp_path).items():
        run = leopol(*argv, "--out", str(out))
        assert run.returncode == 2, (kind, run.stderr)
        lines = run.stderr.splitlines()
        assert len(lines) == 1 and lines[0].startswith("leopol: error: --out "), (kind, lines)
        assert message in lines[0] and "Traceback" not in run.stderr
        assert run.stdout == ""
    assert sorted(p.name for p in tmp_path.rglob("*")) == ["afile"]


@pytest.mark.parametrize("command,flag", [("hemisphere", "--prefix"), ("contrast", "--prefix"),
                                          ("polarimetry", "--stem")])
@pytest.mark.parametrize("name", ["../../x", "/tmp/abs", "", ".hidden"])
def test_names_cannot_leave_the_output_folder(tmp_path, frames, capsys, command, flag, name):
    out = tmp_path / "a" / "b" / "out"
    argv = [*_commands(frames)[command], "--out", str(out), flag, name]
    rc, stdout, err = run_cli(capsys, *argv)
    assert rc == 2 and err.startswith(f"leopol: error: {flag} ") and err.count("\n") == 1
    assert stdout == "" and list(tmp_path.rglob("*")) == []


def test_full_disk_mid_job_leaves_nothing_visible(tmp_path, capsys, monkeypatch):
    """ENOSPC on the NPZ, after the PNGs and the CSV are written: no file of the job stays,
    and an earlier run's files are untouched."""
    out = tmp_path / "out"
    rc, _, _ = run_cli(capsys, "hemisphere", *FAST_HEMI, "--out", str(out))
    assert rc == 0
    before = {p.name: p.read_bytes() for p in out.iterdir()}
    assert "hemisphere_Al_dop.png" in before and not staging(out)

    def full(*_a, **_k):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(np, "savez_compressed", full)
    rc, stdout, err = run_cli(capsys, "hemisphere", *FAST_HEMI, "--theta-i", "60",
                              "--out", str(out))
    assert rc == 2 and err.count("\n") == 1 and "No space left on device" in err
    assert {p.name: p.read_bytes() for p in out.iterdir()} == before  # incl. no staging
    new = tmp_path / "new"
    rc, _, err = run_cli(capsys, "contrast", "--out", str(new / "deeper"))
    assert rc == 0  # contrast writes no NPZ
    from leopol_addon.io import reports

    monkeypatch.setattr(reports, "write_json", lambda *a, **k: full())  # after EXR + PNGs
    rc, _, err = run_cli(capsys, "polarimetry", "--frames", *_frames_for(tmp_path),
                         "--out", str(tmp_path / "pol"))
    assert rc == 2 and "No space left on device" in err and err.count("\n") == 1
    assert not (tmp_path / "pol").exists()


def _frames_for(tmp: Path) -> list[str]:
    paths = []
    for a in (0, 45, 90, 135):
        p = tmp / f"f{a}.npy"
        np.save(p, np.full((4, 5), 1.0 + 0.1 * np.cos(np.radians(2 * a))))
        paths.append(str(p))
    return paths


def _start_and_wait_for_staging(out: Path, n_theta: int = 90) -> subprocess.Popen:
    """A hemisphere job large enough that its writing takes a while; returns once its
    staging folder exists (it is writing)."""
    proc = subprocess.Popen(
        [sys.executable, "-m", "leopol_addon", "hemisphere", "--material", "Al", "Si", "Au",
         "Ti", "--n-theta", str(n_theta), "--n-phi", str(2 * n_theta + 1), "--out", str(out)],
        cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    deadline = time.monotonic() + 120
    while time.monotonic() < deadline:
        if out.is_dir() and staging(out):
            return proc
        if proc.poll() is not None:
            break
        time.sleep(0.02)
    proc.kill()
    raise AssertionError(f"no staging folder appeared: {proc.communicate()}")


def _signal_while_writing(out: Path, sig: int) -> tuple[subprocess.Popen, str, str]:
    """Send ``sig`` to a job that is writing its files. A job that finished normally before
    the signal arrived (a race on a busy machine, exit 0 with its files) is run again twice
    as large, up to three times; a job that ignores the signal ends with 0 every time and
    the caller's assertions fail."""
    for n_theta in (90, 180, 360):
        shutil.rmtree(out, ignore_errors=True)
        proc = _start_and_wait_for_staging(out, n_theta)
        proc.send_signal(sig)
        stdout, stderr = proc.communicate(timeout=300)
        if proc.returncode != 0:
            break
    return proc, stdout, stderr


def test_sigint_is_one_line_exit_130_and_nothing_visible(tmp_path):
    out = tmp_path / "out"
    proc, stdout, stderr = _signal_while_writing(out, signal.SIGINT)
    assert proc.returncode == 130, stderr
    assert stderr == "leopol: interrupted\n" and stdout == ""
    assert not out.exists()  # the job created the folder, and removed it again


def test_sigkill_leaves_only_hidden_staging_which_the_next_run_removes(tmp_path):
    out = tmp_path / "out"
    proc, _, _ = _signal_while_writing(out, signal.SIGKILL)
    assert proc.returncode == -signal.SIGKILL
    assert visible(out) == [] and len(staging(out)) == 1
    run = leopol("hemisphere", *FAST_HEMI, "--out", str(out))
    assert run.returncode == 0, run.stderr
    assert not staging(out) and "hemisphere.csv" in visible(out)
