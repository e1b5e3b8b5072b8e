"""Atomic file writes: write to a temporary name in the target folder, then ``os.replace``.

A reader never sees a half-written file, and a failed write leaves the previous file (or no
file) in place::

    with atomic_write(out_dir / "table.csv") as tmp:
        np.savetxt(tmp, data, delimiter=",")

The temporary name keeps the target's suffix (``.name.XXXX.tmp.png``), so libraries that pick a
format from the extension (matplotlib, ``np.savez``) behave as for the final name.
"""

from __future__ import annotations

import os
import tempfile
from collections.abc import Iterator
from contextlib import contextmanager, suppress
from pathlib import Path


def _current_umask() -> int:
    mask = os.umask(0o022)
    os.umask(mask)
    return mask


# Read once at import: os.umask can only be queried by setting it.
_UMASK = _current_umask()


@contextmanager
def atomic_write(path: str | os.PathLike[str]) -> Iterator[Path]:
    """Yield a temporary path next to ``path``; on success move it onto ``path``.

    The parent folder is created if needed. If the body raises, the temporary file is removed
    and the exception propagates; ``path`` is left untouched. The final file gets the usual
    permissions (0o666 minus the umask), not mkstemp's 0o600.
    """
    target = Path(path)
    target.parent.mkdir(parents=True, exist_ok=True)
    fd, tmp_name = tempfile.mkstemp(
        prefix=f".{target.stem}.", suffix=f".tmp{target.suffix}", dir=target.parent
    )
    os.close(fd)
    tmp = Path(tmp_name)
    try:
        yield tmp
        if not tmp.exists():
            raise FileNotFoundError(f"atomic_write: the body did not write {tmp}")
        os.chmod(tmp, 0o666 & ~_UMASK)
        os.replace(tmp, target)
    except BaseException:
        with suppress(FileNotFoundError):
            tmp.unlink()
        raise


def atomic_write_text(path: str | os.PathLike[str], text: str, encoding: str = "utf-8") -> Path:
    """Write ``text`` to ``path`` atomically; return the final path."""
    target = Path(path)
    with atomic_write(target) as tmp:
        tmp.write_text(text, encoding=encoding)
    return target


def atomic_write_bytes(path: str | os.PathLike[str], data: bytes) -> Path:
    """Write ``data`` to ``path`` atomically; return the final path."""
    target = Path(path)
    with atomic_write(target) as tmp:
        tmp.write_bytes(data)
    return target
