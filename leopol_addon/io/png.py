"""A minimal PNG writer: 8-bit grey or RGB(A) from a numpy array, zlib + struct only.

Why not Pillow: Debian's Blender 3.4 runs the system Python, which has no PIL (the legacy zip
brings one in ``_vendor``, the bpy module has its own); one writer with no dependency serves
every Blender. Rows are stored with filter type 0 (none) or 2 ("up", the default: smaller files
for flat regions at the same speed). Text chunks (``tEXt``, Latin-1) carry metadata. Written
atomically (:func:`.atomic.atomic_write`). ``tests/test_previews.py`` reads the files back with
Pillow.
"""

from __future__ import annotations

import os
import struct
import zlib
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike

from ..errors import LeopolError
from .atomic import atomic_write

_SIGNATURE = b"\x89PNG\r\n\x1a\n"
_COLOUR_TYPE = {1: 0, 3: 2, 4: 6}  # channels -> PNG colour type (grey, RGB, RGBA)


def _chunk(kind: bytes, data: bytes) -> bytes:
    return (struct.pack(">I", len(data)) + kind + data
            + struct.pack(">I", zlib.crc32(kind + data) & 0xFFFFFFFF))


def encode_png(pixels: ArrayLike, *, text: dict[str, str] | None = None, level: int = 6,
               up_filter: bool = True) -> bytes:
    """The PNG file bytes of ``pixels``: (H, W) grey or (H, W, 1|3|4) uint8 (row 0 = top).
    ``level``: zlib level 0–9; ``text``: {keyword: value} tEXt chunks."""
    a = np.asarray(pixels)
    if a.dtype != np.uint8:
        raise LeopolError(f"PNG pixels must be uint8 (got {a.dtype})")
    if a.ndim == 2:
        a = a[:, :, None]
    if a.ndim != 3 or a.shape[2] not in _COLOUR_TYPE or a.shape[0] < 1 or a.shape[1] < 1:
        raise LeopolError(f"PNG pixels must be (H, W) or (H, W, 1|3|4) (got {a.shape})")
    h, w, c = a.shape
    rows = np.ascontiguousarray(a).reshape(h, w * c)
    raw = np.empty((h, w * c + 1), dtype=np.uint8)
    if up_filter:  # filter 2: each byte minus the byte above (mod 256); the first row as is
        raw[:, 0] = 2
        raw[0, 1:] = rows[0]
        np.subtract(rows[1:], rows[:-1], out=raw[1:, 1:])
    else:
        raw[:, 0] = 0
        raw[:, 1:] = rows
    header = struct.pack(">IIBBBBB", w, h, 8, _COLOUR_TYPE[c], 0, 0, 0)
    parts = [_SIGNATURE, _chunk(b"IHDR", header)]
    for key, value in (text or {}).items():
        parts.append(_chunk(b"tEXt", key.encode("latin-1", "replace")[:79] + b"\0"
                            + str(value).encode("latin-1", "replace")))
    parts.append(_chunk(b"IDAT", zlib.compress(raw.tobytes(), level)))
    parts.append(_chunk(b"IEND", b""))
    return b"".join(parts)


def write_png(path: str | os.PathLike[str], pixels: ArrayLike, *,
              text: dict[str, str] | None = None, level: int = 6) -> Path:
    """Write ``pixels`` (see :func:`encode_png`) to ``path`` atomically; return the path.
    LeopolError naming the file if it cannot be written."""
    data = encode_png(pixels, text=text, level=level)
    target = Path(path)
    try:
        with atomic_write(target) as tmp:
            tmp.write_bytes(data)
    except OSError as err:
        raise LeopolError(f"cannot write the PNG {str(target)!r}: {err}") from None
    return target
