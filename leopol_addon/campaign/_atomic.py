"""Write-then-rename for campaign files (a reader never sees half a file).

The temporary file starts with ``.`` in the target's folder, so Parquet dataset readers
(which skip names starting with ``.`` or ``_``) never pick it up, and it is fsync'ed before
the rename so a crashed node leaves either the old file, the new one, or a stray ``.…tmp``.
"""

from __future__ import annotations

import os
import uuid
from collections.abc import Callable, Iterator
from contextlib import contextmanager, suppress
from pathlib import Path

TMP_SUFFIX = ".tmp"


@contextmanager
def atomic_path(target: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary path next to ``target``; after the body, fsync it and move it onto
    ``target`` (``os.replace``, atomic on POSIX). On an exception the temporary is removed."""
    target = Path(target)
    target.parent.mkdir(parents=True, exist_ok=True)
    tmp = target.with_name(f".{target.name}.{uuid.uuid4().hex[:12]}{TMP_SUFFIX}")
    try:
        yield tmp
        with open(tmp, "rb+") as fh:
            os.fsync(fh.fileno())
        os.replace(tmp, target)
    except BaseException:
        with suppress(FileNotFoundError):
            tmp.unlink()
        raise


def write_atomic(target: str | os.PathLike[str], write: Callable[[Path], None]) -> Path:
    """``write(tmp)`` then rename onto ``target``; returns ``target``."""
    with atomic_path(target) as tmp:
        write(tmp)
    return Path(target)


def write_text_atomic(target: str | os.PathLike[str], text: str) -> Path:
    return write_atomic(target, lambda p: p.write_text(text, encoding="utf-8"))


def remove_stale_temporaries(folder: str | os.PathLike[str]) -> int:
    """Delete ``.*.tmp`` files left by killed writers in ``folder``; returns how many."""
    n = 0
    folder = Path(folder)
    if folder.is_dir():
        for p in folder.glob(f".*{TMP_SUFFIX}"):
            with suppress(FileNotFoundError):
                p.unlink()
                n += 1
    return n
