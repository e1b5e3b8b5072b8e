"""The output transaction: every leopol job that writes files writes them through one of these.

A job (a render: EXR + previews + report; a light curve: CSV + JSON + PNG + frame EXRs; a
hemisphere, contrast or paper analysis; a polarimetry run) writes its files into a hidden
staging folder inside the output folder, then :meth:`OutputTransaction.commit` moves them into
place together. So **all files of a job appear together or none do**::

    check_output_dir(args.out, "--out")          # before any work: one clear LeopolError
    ...compute...
    with OutputTransaction(args.out, param="--out", kind="hemisphere") as tx:
        write_something(tx.path("table.csv"))     # or any writer given tx.staging as folder
    tx.files                                      # the final paths, after the commit

Rules:

* On any exception in the body — a full disk (``OSError(ENOSPC)``), a LeopolError, a
  ``KeyboardInterrupt`` — the staging folder is removed, output folders the job created are
  removed again, and the exception propagates (an ``OSError`` as one-line
  :class:`~..errors.LeopolError`). Nothing of the job is left visible. (One exception: a
  ``KeyboardInterrupt`` of a resumable job with a checkpoint keeps its hidden staging folder,
  see "Resuming".)
* The commit moves each visible top-level entry of the staging folder (files and sub-folders
  such as ``<stem>_frames``) with ``os.replace``. A file it replaces is first moved into the
  staging folder, so a failed commit puts every earlier file back. Only a SIGKILL inside the
  commit itself (a few renames) can leave part of a job visible.
* Staging folders are named ``.leopol-staging-<kind>-<pid>-<random>`` and hold an owner file
  (pid, host, process start time). A killed run leaves one behind; the next transaction in the
  same output folder removes every staging folder whose process is gone (same host: pid not
  alive, or alive with a different start time — a reused pid), or that is older than
  :data:`STALE_AGE_S` (another host).
* Names (:func:`check_name`) are plain visible file names: no folder separator, not absolute,
  not empty, not hidden (``.x``), at most :data:`MAX_NAME_BYTES` bytes. A bad name is a
  LeopolError naming the parameter (``--prefix``, ``--stem``).
* Output folders (:func:`check_output_dir`): a file-shaped, read-only, unwritable, or missing
  and uncreatable folder is one LeopolError before any work starts; nothing is created.
* Resuming (``resume_key``: a fingerprint of the job's inputs): the job may store its
  progress with :meth:`OutputTransaction.save_checkpoint`. A SIGINT then keeps the (hidden)
  staging folder instead of removing it, and the next transaction with the same key in the same
  folder adopts the stale folder of the killed or interrupted run (:attr:`resumed`,
  :meth:`load_checkpoint`) instead of cleaning it; any other key cleans it as above.
* Naming policy: with ``overwrite=False``, :meth:`OutputTransaction.unique_stem` returns
  ``stem``, else ``stem_0001``, ``stem_0002``, ... — the first whose files do not exist yet, so
  repeated renders get distinct names. With ``overwrite=True`` the job's files replace the
  previous ones of the same names (together, as above).

This module imports nothing of leopol but the error type and :mod:`.atomic` (renders and light
curves pass their metadata as plain mappings to :mod:`.metadata`).
"""

from __future__ import annotations

import json
import os
import shutil
import socket
import tempfile
import threading
import time
from collections.abc import Mapping
from pathlib import Path
from types import TracebackType
from typing import Any

from ..errors import LeopolError

#: Prefix of the hidden staging folders inside an output folder.
STAGING_PREFIX = ".leopol-staging-"
#: The owner record inside a staging folder.
OWNER_FILE = ".leopol-owner.json"
#: The checkpoint and its key inside a staging folder (:meth:`OutputTransaction.save_checkpoint`).
CHECKPOINT_FILE = ".leopol-checkpoint.npz"
RESUME_FILE = ".leopol-resume.json"
#: Staging folders older than this (seconds) are stale whatever their owner (other hosts).
STALE_AGE_S = 2 * 24 * 3600.0
#: Longest file name accepted (bytes, UTF-8; most file systems allow 255).
MAX_NAME_BYTES = 200
#: Longest echo of user input in a message (characters).
MAX_ECHO = 120

_ACTIVE: set[str] = set()  # staging folders of this process's open transactions
_LOCK = threading.Lock()  # cleanup vs. a staging folder not yet in _ACTIVE (threads)


def _echo(value: object) -> str:
    text = repr(str(value))
    return text if len(text) <= MAX_ECHO else text[:MAX_ECHO - 4] + "...'"


def _one_line(text: str) -> str:
    return " ".join(str(text).split())


def check_name(name: str, param: str) -> str:
    """``name`` if it is a plain, visible file name (module docstring), else LeopolError
    naming ``param``."""
    if not isinstance(name, str) or not name.strip():
        raise LeopolError(f"{param} must not be empty (it names the output files)")
    if name != name.strip() or any(ord(c) < 32 or c == "\x7f" for c in name):
        raise LeopolError(f"{param} must not contain control characters or leading/trailing "
                          f"spaces (got {_echo(name)})")
    if "/" in name or "\\" in name or os.path.isabs(name):
        raise LeopolError(f"{param} must be a plain file name without folders, so that the "
                          f"files stay in the output folder (got {_echo(name)})")
    if name.startswith("."):
        raise LeopolError(f"{param} must not start with '.' (hidden files; got {_echo(name)})")
    if len(name.encode("utf-8")) > MAX_NAME_BYTES:
        raise LeopolError(f"{param} is longer than {MAX_NAME_BYTES} bytes "
                          f"(got {len(name.encode('utf-8'))})")
    return name


def check_output_dir(path: str | os.PathLike[str], param: str = "--out") -> Path:
    """The absolute output folder if the job can write there, else one LeopolError naming
    ``param``: empty, a file (or below a file), not writable, read-only, or missing and not
    creatable. Probes with a hidden temporary folder (removed again); creates nothing."""
    if not str(path).strip():
        raise LeopolError(f"{param} must not be empty (the output folder)")
    target = Path(path).expanduser().absolute()
    probe = target
    while not probe.exists():
        if probe.is_symlink():
            raise LeopolError(f"{param} {_echo(target)} is not usable ({_echo(probe)} is a "
                              "dangling symbolic link)")
        if probe.parent == probe:
            break
        probe = probe.parent
    if not probe.is_dir():
        where = "it" if probe == target else _echo(probe)
        raise LeopolError(f"{param} {_echo(target)} is not writable: {where} is a file, "
                          "not a folder")
    try:
        os.rmdir(tempfile.mkdtemp(prefix=".leopol-probe-", dir=probe))
    except OSError as err:
        why = _one_line(err.strerror or err)
        if probe != target:
            why = f"it cannot be created in {_echo(probe)} ({why})"
        raise LeopolError(f"{param} {_echo(target)} is not writable: {why}") from None
    return target


def _start_time(pid: int) -> str | None:
    """The process start time (clock ticks since boot, Linux /proc), None elsewhere."""
    try:
        with open(f"/proc/{pid}/stat", encoding="ascii", errors="replace") as fh:
            return fh.read().rsplit(")", 1)[1].split()[19]
    except (OSError, IndexError):
        return None


def _alive(pid: int) -> bool:
    try:
        os.kill(pid, 0)
    except ProcessLookupError:
        return False
    except PermissionError:
        return True
    except OSError:
        return False
    return True


def _is_stale(folder: Path, now: float) -> bool:
    """Whether a staging folder belongs to no live transaction (module docstring)."""
    if str(folder) in _ACTIVE:
        return False
    try:
        age = now - folder.lstat().st_mtime
    except OSError:
        return False
    if age > STALE_AGE_S:
        return True
    try:
        owner = json.loads((folder / OWNER_FILE).read_text(encoding="utf-8"))
        pid, host, start = int(owner["pid"]), str(owner["host"]), owner.get("start")
    except (OSError, ValueError, KeyError, TypeError):
        # killed before the owner file was written: the pid is in the name
        try:
            pid = int(folder.name[len(STAGING_PREFIX):].split("-")[1])
        except (IndexError, ValueError):
            return age > 3600.0
        host, start = socket.gethostname(), None
    if host != socket.gethostname():
        return False
    if pid == os.getpid():
        return True  # ours but not open: an abort that could not remove it
    if not _alive(pid):
        return True
    return start is not None and _start_time(pid) not in (None, start)


def clean_stale_staging(out_dir: str | os.PathLike[str]) -> list[Path]:
    """Remove the stale staging folders (module docstring) in ``out_dir``; return them."""
    folder = Path(out_dir)
    removed: list[Path] = []
    try:
        entries = list(folder.iterdir())
    except OSError:
        return removed
    now = time.time()
    for entry in entries:
        if entry.name.startswith(STAGING_PREFIX) and entry.is_dir() and \
                not entry.is_symlink() and _is_stale(entry, now):
            shutil.rmtree(entry, ignore_errors=True)
            if not entry.exists():
                removed.append(entry)
    return removed


def is_staging(path: str | os.PathLike[str]) -> bool:
    """Whether ``path`` is the staging folder of an open transaction of this process."""
    return str(Path(path).absolute()) in _ACTIVE


class OutputTransaction:
    """Stage a job's files, then move them into ``out_dir`` together (module docstring).

    ``param``: the name of the output-folder parameter in messages (``--out``,
    ``output_dir``). ``overwrite``: whether the job's files may replace existing ones (else
    the commit refuses, and :meth:`unique_stem` picks free names). ``kind``: a word for the
    staging folder's name (``render``, ``lightcurve``...).

    Opened on a folder that is itself the staging folder of an open transaction, it joins
    that one: files go straight into it and the outer transaction commits them.
    """

    def __init__(self, out_dir: str | os.PathLike[str], *, param: str = "--out",
                 overwrite: bool = True, kind: str = "job",
                 resume_key: str | None = None) -> None:
        self.param = param
        self.resume_key = resume_key
        self.resumed = False
        self.overwrite = bool(overwrite)
        self.kind = "".join(c for c in kind if c.isalnum()) or "job"
        self.out_dir = check_output_dir(out_dir, param)
        self.nested = is_staging(self.out_dir)
        self._staging: Path | None = None
        self._staged_at: Path | None = None  # kept after the commit, for final()
        self._created: list[Path] = []
        self.files: list[Path] = []
        self.removed_stale: list[Path] = []
        self._done = False

    # ------------------------------------------------------------------ set-up
    def __enter__(self) -> OutputTransaction:
        if self.nested:
            self._staging = self._staged_at = self.out_dir
            return self
        self._created = [p for p in (self.out_dir, *self.out_dir.parents) if not p.exists()]
        try:
            self.out_dir.mkdir(parents=True, exist_ok=True)
            with _LOCK:
                staging = self._adopt() if self.resume_key else None
                self.removed_stale = clean_stale_staging(self.out_dir)
                if staging is None:
                    staging = Path(tempfile.mkdtemp(prefix=f"{STAGING_PREFIX}{self.kind}-"
                                                    f"{os.getpid()}-", dir=self.out_dir))
                    _ACTIVE.add(str(staging))
                self._staging = self._staged_at = staging
            (staging / OWNER_FILE).write_text(json.dumps(
                {"pid": os.getpid(), "host": socket.gethostname(),
                 "start": _start_time(os.getpid()), "time_unix": time.time(),
                 "kind": self.kind}), encoding="utf-8")
        except BaseException as err:
            self._abort()
            if isinstance(err, OSError):
                raise LeopolError(f"{self.param} {_echo(self.out_dir)}: cannot stage the output "
                                  f"files: {_one_line(err.strerror or err)}") from None
            raise
        return self

    def _adopt(self) -> Path | None:
        """The stale staging folder of an earlier run of the same job (its resume key equals
        ours), renamed to this process's; its unfinished temporary files removed."""
        now = time.time()
        for entry in sorted(self.out_dir.iterdir()):
            if not (entry.name.startswith(f"{STAGING_PREFIX}{self.kind}-") and entry.is_dir()
                    and not entry.is_symlink() and _is_stale(entry, now)):
                continue
            try:
                key = json.loads((entry / RESUME_FILE).read_text(encoding="utf-8"))["key"]
            except (OSError, ValueError, KeyError, TypeError):
                continue
            if key != self.resume_key:
                continue
            target = self.out_dir / (f"{STAGING_PREFIX}{self.kind}-{os.getpid()}-"
                                     f"{os.urandom(4).hex()}")
            try:
                os.rename(entry, target)
            except OSError:
                continue  # another run adopted it first
            _ACTIVE.add(str(target))
            for tmp in target.rglob(".*.tmp*"):  # atomic_write's unfinished files
                if tmp.is_file():
                    tmp.unlink(missing_ok=True)
            self.resumed = True
            return target
        return None

    def save_checkpoint(self, arrays: Mapping[str, Any], info: Mapping[str, Any]) -> None:
        """Store the job's progress (arrays + JSON-able info) in the staging folder,
        atomically, under :attr:`resume_key` (a killed or interrupted job leaves it for the
        next run with the same key, :meth:`load_checkpoint`)."""
        import numpy as np

        from .atomic import atomic_write, atomic_write_text

        if not self.resume_key:
            raise RuntimeError("save_checkpoint needs a resume_key")
        with atomic_write(self.staging / CHECKPOINT_FILE) as tmp:
            np.savez(tmp, __info__=np.array(json.dumps(dict(info), default=str)),
                     __key__=np.array(self.resume_key),
                     **{k: np.asarray(v) for k, v in arrays.items()})
        atomic_write_text(self.staging / RESUME_FILE, json.dumps({"key": self.resume_key}))

    def load_checkpoint(self) -> tuple[dict[str, Any], dict[str, Any]] | None:
        """(arrays, info) of an adopted folder's checkpoint whose key is ours; None if there is
        none or it does not read back (the caller then starts clean: :meth:`reset`)."""
        if not (self.resumed and self.resume_key):
            return None
        import numpy as np

        try:
            with np.load(self.staging / CHECKPOINT_FILE, allow_pickle=False) as z:
                data = {k: z[k] for k in z.files}
            if str(data.pop("__key__")) != self.resume_key:
                return None
            info = json.loads(str(data.pop("__info__")))
        except (OSError, ValueError, KeyError, TypeError, EOFError):
            return None
        return data, info

    def reset(self) -> None:
        """Empty the staging folder (an adopted checkpoint that did not validate)."""
        for entry in self.staging.iterdir():
            if entry.name == OWNER_FILE:
                continue
            if entry.is_dir() and not entry.is_symlink():
                shutil.rmtree(entry, ignore_errors=True)
            else:
                entry.unlink(missing_ok=True)
        self.resumed = False

    @property
    def staging(self) -> Path:
        """The hidden folder the job writes into (give it to writers as their folder)."""
        if self._staging is None:
            raise RuntimeError("OutputTransaction used outside its 'with' block")
        return self._staging

    def path(self, name: str, param: str = "file name") -> Path:
        """The staging path of the final file ``out_dir / name`` (``name`` checked)."""
        return self.staging / check_name(name, param)

    def folder(self, name: str, param: str = "folder name") -> Path:
        """A sub-folder ``name`` of the job (created in the staging folder)."""
        path = self.path(name, param)
        path.mkdir(exist_ok=True)
        return path

    def final(self, staged: str | os.PathLike[str]) -> Path:
        """The final path of a path inside the staging folder (or of a bare name)."""
        p = Path(staged)
        if self._staged_at is None:
            raise RuntimeError("OutputTransaction.final() before the 'with' block")
        rel = p.relative_to(self._staged_at) if p.is_absolute() else p
        return self.out_dir / rel

    def _taken(self, name: str) -> bool:
        return os.path.lexists(self.out_dir / name) or os.path.lexists(self.staging / name)

    def unique_stem(self, stem: str, suffixes: tuple[str, ...] | list[str],
                    param: str = "stem") -> str:
        """``stem`` itself with ``overwrite``; else the first of ``stem``, ``stem_0001``, ...
        for which no ``stem + suffix`` exists in the output folder."""
        check_name(stem, param)
        for s in suffixes:
            check_name(stem + s, param)
        if self.overwrite or self.nested:
            return stem
        for n in range(0, 100000):
            candidate = stem if n == 0 else f"{stem}_{n:04d}"
            if not any(self._taken(candidate + s) for s in suffixes):
                return check_name(candidate, param)
        raise LeopolError(f"{param}: no free name {stem}_NNNN left in {_echo(self.out_dir)}")

    # ------------------------------------------------------------------ end
    def __exit__(self, exc_type: type[BaseException] | None, exc: BaseException | None,
                 tb: TracebackType | None) -> bool:
        if self.nested:
            return False
        if exc_type is None:
            self.commit()
            return False
        if self._done:
            return False
        if exc_type is KeyboardInterrupt and self.resume_key and self._staging is not None \
                and (self._staging / CHECKPOINT_FILE).is_file():
            _ACTIVE.discard(str(self._staging))  # kept, hidden, for a rerun to resume
            self._staging = None
            return False
        self._abort()
        if isinstance(exc, OSError):
            raise LeopolError(self._io_message(exc)) from None
        return False

    def _io_message(self, err: OSError) -> str:
        return (f"cannot write the output files in {_echo(self.out_dir)} "
                f"({self.param}): {_one_line(err.strerror or err)}; nothing was written")

    def commit(self) -> list[Path]:
        """Move every visible staged entry into the output folder (module docstring); return
        the final paths (also in :attr:`files`). Called by the ``with`` block on success."""
        if self.nested:
            return []
        if self._done:
            return self.files
        try:
            return self._commit()
        except OSError as err:
            self._abort()
            raise LeopolError(self._io_message(err)) from None
        except BaseException:
            self._abort()
            raise
        finally:
            self._done = True

    def _commit(self) -> list[Path]:
        staging = self.staging
        entries = sorted((e for e in staging.iterdir() if not e.name.startswith(".")),
                         key=lambda e: e.name)
        if not self.overwrite:
            taken = [e.name for e in entries if os.path.lexists(self.out_dir / e.name)]
            if taken:
                raise LeopolError(f"{self.param}: {', '.join(taken[:3])} already exist(s) in "
                                  f"{_echo(self.out_dir)} (not overwritten; choose another "
                                  "name or allow overwriting)")
        backup = staging / ".replaced"
        moved: list[str] = []
        replaced: list[str] = []
        try:
            for e in entries:
                target = self.out_dir / e.name
                if os.path.lexists(target):
                    backup.mkdir(exist_ok=True)
                    os.replace(target, backup / e.name)
                    replaced.append(e.name)
                os.replace(e, target)
                moved.append(e.name)
        except BaseException:
            for name in reversed(moved):  # put the job back, then what it replaced
                try:
                    os.replace(self.out_dir / name, staging / name)
                except OSError:
                    pass
            for name in replaced:
                try:
                    os.replace(backup / name, self.out_dir / name)
                except OSError:
                    pass
            raise
        self.files = [self.out_dir / name for name in moved]
        self._remove_staging()
        return self.files

    def _remove_staging(self) -> None:
        if self._staging is not None and not self.nested:
            shutil.rmtree(self._staging, ignore_errors=True)
            _ACTIVE.discard(str(self._staging))
            self._staging = None

    def _abort(self) -> None:
        """Remove the staging folder and the output folders this job created."""
        self._remove_staging()
        for folder in self._created:  # innermost first
            try:
                folder.rmdir()
            except OSError:
                break
        self._created = []
