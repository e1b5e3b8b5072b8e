"""The output transaction: all files of a job or none, staging cleanup, names, folders."""

import errno
import json
import os
import subprocess
import sys
import time
from pathlib import Path

import pytest

from leopol_addon.errors import LeopolError
from leopol_addon.io import transaction as tr
from leopol_addon.io.transaction import (
    STAGING_PREFIX,
    OutputTransaction,
    check_name,
    check_output_dir,
    clean_stale_staging,
)


def visible(folder: Path) -> list[str]:
    return sorted(p.name for p in folder.iterdir() if not p.name.startswith("."))


def everything(folder: Path) -> list[str]:
    return sorted(str(p.relative_to(folder)) for p in folder.rglob("*"))


def test_files_appear_together_on_success(tmp_path):
    out = tmp_path / "a" / "b"
    with OutputTransaction(out, kind="test") as tx:
        tx.path("x.csv").write_text("1\n")
        (tx.folder("frames") / "f1.exr").write_bytes(b"e")
        assert visible(out) == []  # nothing visible before the commit
        assert len([p for p in out.iterdir() if p.name.startswith(STAGING_PREFIX)]) == 1
    assert everything(out) == ["frames", "frames/f1.exr", "x.csv"]  # no staging left
    assert tx.files == [out / "frames", out / "x.csv"]
    assert tx.final("x.csv") == out / "x.csv"


@pytest.mark.parametrize("failure", [
    OSError(errno.ENOSPC, "No space left on device"), KeyboardInterrupt(),
    LeopolError("bad input"), RuntimeError("bug")])
def test_nothing_visible_after_any_failure(tmp_path, failure):
    out = tmp_path / "new" / "out"
    (tmp_path / "keep").mkdir()
    before = everything(tmp_path)
    with pytest.raises((LeopolError, KeyboardInterrupt, RuntimeError)) as info:
        with OutputTransaction(out) as tx:
            tx.path("a.csv").write_text("written\n")
            raise failure
    assert everything(tmp_path) == before  # the folders the job created are gone too
    if isinstance(failure, OSError):  # ENOSPC: one line naming the cause
        message = str(info.value)
        assert info.type is LeopolError and "\n" not in message
        assert "No space left on device" in message and "nothing was written" in message


def test_enospc_inside_a_real_writer_leaves_nothing(tmp_path, monkeypatch):
    """A writer that fails half-way (the disk fills on its second file): no file visible."""
    from leopol_addon.io import atomic

    out = tmp_path / "out"
    out.mkdir()
    (out / "old.txt").write_text("previous run")
    calls = []
    real = Path.write_text

    def full_disk(self, *a, **k):
        calls.append(self.name)
        if len(calls) == 2:
            raise OSError(errno.ENOSPC, "No space left on device")
        return real(self, *a, **k)

    monkeypatch.setattr(Path, "write_text", full_disk)
    with pytest.raises(LeopolError, match="No space left on device"):
        with OutputTransaction(out) as tx:
            atomic.atomic_write_text(tx.path("one.csv"), "1")
            atomic.atomic_write_text(tx.path("two.csv"), "2")
    monkeypatch.undo()
    assert everything(out) == ["old.txt"] and (out / "old.txt").read_text() == "previous run"


def test_overwrite_replaces_together_and_failed_commit_restores(tmp_path, monkeypatch):
    out = tmp_path / "out"
    with OutputTransaction(out) as tx:
        tx.path("a.txt").write_text("1")
        tx.path("b.txt").write_text("1")
    with OutputTransaction(out) as tx:
        tx.path("a.txt").write_text("2")
        tx.path("b.txt").write_text("2")
    assert [(out / n).read_text() for n in ("a.txt", "b.txt")] == ["2", "2"]
    # the second rename of a commit fails: the first file is put back, the old ones restored
    real = os.replace
    moves = []

    def flaky(src, dst):
        moves.append(Path(dst))
        if Path(dst) == out / "b.txt" and moves.count(out / "b.txt") == 1:
            raise OSError(errno.EIO, "Input/output error")
        return real(src, dst)

    monkeypatch.setattr(os, "replace", flaky)
    with pytest.raises(LeopolError, match="Input/output error"):
        with OutputTransaction(out) as tx:
            tx.path("a.txt").write_text("3")
            tx.path("b.txt").write_text("3")
    monkeypatch.undo()
    assert everything(out) == ["a.txt", "b.txt"]
    assert [(out / n).read_text() for n in ("a.txt", "b.txt")] == ["2", "2"]


def test_unique_stem_counts_and_no_overwrite_commit_refuses(tmp_path):
    out = tmp_path
    suffixes = (".exr", "_dop.png")
    stems = []
    for _ in range(3):
        with OutputTransaction(out, overwrite=False) as tx:
            stem = tx.unique_stem("render", suffixes)
            for s in suffixes:
                tx.path(stem + s).write_text(stem)
        stems.append(stem)
    assert stems == ["render", "render_0001", "render_0002"]
    assert len(visible(out)) == 6
    (out / "render_0003_dop.png").write_text("someone else's")  # any suffix taken: skip
    with OutputTransaction(out, overwrite=False) as tx:
        assert tx.unique_stem("render", suffixes) == "render_0004"
        tx.path("render.exr").write_text("clash")  # a name that appeared meanwhile
        with pytest.raises(LeopolError, match="already exist"):
            tx.commit()
    assert (out / "render.exr").read_text() == "render"
    with OutputTransaction(out, overwrite=True) as tx:
        assert tx.unique_stem("render", suffixes) == "render"


@pytest.mark.parametrize("name", ["../../x", "/etc/passwd", "a/b", "a\\b", "", " ", ".hidden",
                                  "..", "x\ny", "a" * 300])
def test_names_that_escape_or_hide_are_refused(tmp_path, name):
    with pytest.raises(LeopolError, match="^--prefix ") as info:
        check_name(name, "--prefix")
    assert "\n" not in str(info.value)
    with OutputTransaction(tmp_path) as tx, pytest.raises(LeopolError, match="^--stem "):
        tx.unique_stem(name, (".csv",), param="--stem")
    assert everything(tmp_path) == []


def test_plain_names_pass():
    for name in ("render", "hemisphere_Al_dop.png", "lc-2024.10.07", "ÅØ"):
        assert check_name(name, "--stem") == name


def test_output_folder_checks(tmp_path, monkeypatch):
    f = tmp_path / "file"
    f.write_text("x")
    with pytest.raises(LeopolError, match=r"^--out .* is not writable: it is a file, not a folder"):
        check_output_dir(f)
    with pytest.raises(LeopolError, match=r"is not writable: '.*file' is a file, not a folder"):
        check_output_dir(f / "sub" / "out")
    with pytest.raises(LeopolError, match="must not be empty"):
        check_output_dir("  ")
    target = tmp_path / "missing" / "deeper"
    assert check_output_dir(target) == target and not (tmp_path / "missing").exists()
    assert everything(tmp_path) == ["file"]  # the probe leaves nothing
    # a folder where creating fails (read-only: simulated, the tests may run as root)
    real = tr.tempfile.mkdtemp

    def read_only(*a, **k):
        raise OSError(errno.EROFS, "Read-only file system")

    monkeypatch.setattr(tr.tempfile, "mkdtemp", read_only)
    with pytest.raises(LeopolError, match=r"^output_dir .* is not writable: Read-only file"):
        check_output_dir(tmp_path, "output_dir")
    with pytest.raises(LeopolError, match=r"cannot be created in .*Read-only file"):
        check_output_dir(tmp_path / "new", "output_dir")
    monkeypatch.setattr(tr.tempfile, "mkdtemp", real)
    # a real one: /proc takes no new folders, even for root
    if Path("/proc/self").is_dir():
        with pytest.raises(LeopolError, match="cannot be created"):
            check_output_dir("/proc/leopol_out/x")


def _dead_pid() -> int:
    p = subprocess.Popen([sys.executable, "-c", "pass"])
    p.wait()
    return p.pid


def test_stale_staging_of_killed_runs_is_cleaned_live_ones_kept(tmp_path):
    dead = tmp_path / f"{STAGING_PREFIX}render-{_dead_pid()}-abc"
    dead.mkdir()
    (dead / "render.exr").write_bytes(b"half")
    no_owner_alive = tmp_path / f"{STAGING_PREFIX}render-1-xyz"  # pid 1 is alive
    no_owner_alive.mkdir()
    reused = tmp_path / f"{STAGING_PREFIX}render-{os.getppid()}-r"
    reused.mkdir()  # a live pid, but another process start time: the pid was reused
    (reused / tr.OWNER_FILE).write_text(json.dumps(
        {"pid": os.getppid(), "host": tr.socket.gethostname(), "start": "-1"}))
    old = tmp_path / f"{STAGING_PREFIX}job-1-old"
    old.mkdir()
    (old / tr.OWNER_FILE).write_text(json.dumps({"pid": 1, "host": "elsewhere"}))
    t = time.time() - tr.STALE_AGE_S - 10
    os.utime(old, (t, t))
    other_host = tmp_path / f"{STAGING_PREFIX}job-1-host"
    other_host.mkdir()
    (other_host / tr.OWNER_FILE).write_text(json.dumps({"pid": 1, "host": "elsewhere"}))
    removed = clean_stale_staging(tmp_path)
    assert sorted(p.name for p in removed) == sorted([dead.name, reused.name, old.name])
    assert no_owner_alive.exists() and other_host.exists()
    # the next transaction in the folder does the same, and keeps its own staging
    dead2 = tmp_path / f"{STAGING_PREFIX}render-{_dead_pid()}-def"
    dead2.mkdir()
    with OutputTransaction(tmp_path) as tx:
        assert tx.removed_stale == [dead2]
        assert clean_stale_staging(tmp_path) == [] and tx.staging.exists()
        tx.path("z.txt").write_text("z")
    assert (tmp_path / "z.txt").exists()


def test_nested_transaction_joins_the_outer(tmp_path):
    with pytest.raises(KeyboardInterrupt):
        with OutputTransaction(tmp_path / "out") as outer:
            with OutputTransaction(outer.staging) as inner:
                assert inner.nested and inner.staging == outer.staging
                inner.path("part1.csv").write_text("1")
            assert not (tmp_path / "out" / "part1.csv").exists()
            raise KeyboardInterrupt
    assert everything(tmp_path) == []


def _interrupted_job(out: Path, key: str) -> Path:
    """A job with a checkpoint, interrupted (SIGINT): its hidden staging folder stays."""
    import numpy as np

    with pytest.raises(KeyboardInterrupt):
        with OutputTransaction(out, kind="lc", resume_key=key) as tx:
            (tx.folder("frames") / "f1.exr").write_bytes(b"frame 1")
            (tx.staging / "frames" / ".f2.abcd.tmp.exr").write_bytes(b"half")  # unfinished
            tx.save_checkpoint({"S": np.arange(8.0).reshape(2, 4)}, {"epochs": 2})
            raise KeyboardInterrupt
    (kept,) = [p for p in out.iterdir()]
    assert kept.name.startswith(STAGING_PREFIX) and visible(out) == []
    return kept


def test_resume_adopts_the_same_jobs_checkpoint_only(tmp_path):
    import numpy as np

    out = tmp_path / "out"
    _interrupted_job(out, "key-A")
    with OutputTransaction(out, kind="lc", resume_key="key-A") as tx:
        assert tx.resumed
        arrays, info = tx.load_checkpoint()
        np.testing.assert_array_equal(arrays["S"], np.arange(8.0).reshape(2, 4))
        assert info == {"epochs": 2}
        assert everything(tx.staging / "frames") == ["f1.exr"]  # the temp file is gone
        tx.path("done.csv").write_text("ok")
    assert visible(out) == ["done.csv", "frames"] and len(list(out.iterdir())) == 2
    # another job's key: the interrupted folder is cleaned, not adopted
    other = tmp_path / "other"
    _interrupted_job(other, "key-A")
    with OutputTransaction(other, kind="lc", resume_key="key-B") as tx:
        assert not tx.resumed and tx.load_checkpoint() is None and len(tx.removed_stale) == 1
    assert list(other.iterdir()) == []
    # a checkpoint that does not read back: load_checkpoint None, reset empties the folder
    bad = tmp_path / "bad"
    kept = _interrupted_job(bad, "key-C")
    (kept / tr.CHECKPOINT_FILE).write_bytes(b"not an npz")
    with OutputTransaction(bad, kind="lc", resume_key="key-C") as tx:
        assert tx.resumed and tx.load_checkpoint() is None
        tx.reset()
        assert everything(tx.staging) == [tr.OWNER_FILE] and not tx.resumed
    assert list(bad.iterdir()) == []
