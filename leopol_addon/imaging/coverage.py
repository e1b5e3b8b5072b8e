"""Where the target is on the image: rays are cast only there.

The *window* is the target's projected bounding box plus one pixel, grown to whole
``TILE``×``TILE`` tiles; inside it, only the tiles touched by the projected bounding box of some
triangle are *covered*. Both are conservative: every pixel a triangle can reach is in a covered
tile (samples lie strictly inside pixels; 1e-6 px of slack for rounding). When part of the
target is behind a perspective camera no box can be drawn: then every pixel is covered.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..errors import LeopolError
from .camera import Camera
from .tables import SceneTables

#: Side (pixels) of the coverage tiles.
TILE = 8
_SLACK = 1e-6


@dataclass(frozen=True)
class Coverage:
    """``window`` (r0, r1, c0, c1): half-open pixel rows and columns, tile-aligned where the
    image allows; ``tiles`` (th, tw) bool: the covered tiles of the window; ``u``, ``v``
    (V,) pixel coordinates of the scene's vertices (u right, v down; None when some vertex is
    behind a perspective camera)."""

    window: tuple[int, int, int, int]
    tiles: NDArray[np.bool_]
    u: NDArray[np.float64] | None
    v: NDArray[np.float64] | None

    def pixels(self) -> tuple[NDArray[np.int64], NDArray[np.int64]]:
        """(rows, cols) image coordinates of the pixels of the covered tiles inside the
        image, row-major by tile then inside each tile."""
        r0, r1, c0, c1 = self.window
        tr, tc = np.nonzero(self.tiles)
        dy, dx = np.divmod(np.arange(TILE * TILE), TILE)
        rows = (r0 + tr[:, None] * TILE + dy).ravel()
        cols = (c0 + tc[:, None] * TILE + dx).ravel()
        inside = (rows < r1) & (cols < c1)
        return rows[inside], cols[inside]


def coverage(tables: SceneTables, camera: Camera) -> Coverage:
    """The :class:`Coverage` of ``tables``' scene seen by ``camera``; LeopolError when the
    target is behind the camera or outside the field of view."""
    H, W = camera.height, camera.width
    scene = tables.scene
    u, v, depth = camera.project(scene.vertices)
    used = tables.used
    if not np.any(depth[used] > 0):
        raise LeopolError("the target is behind the camera")
    if not camera.is_orthographic and depth[used].min() <= 1e-9 * tables.radius:
        th, tw = -(-H // TILE), -(-W // TILE)
        return Coverage((0, H, 0, W), np.ones((th, tw), bool), None, None)
    tri = scene.triangles
    tu, tv = u[tri], v[tri]  # (T, 3)
    box = np.stack([tu.min(axis=1), tu.max(axis=1), tv.min(axis=1), tv.max(axis=1)])
    c0 = max(int(math.floor(box[0].min())) - 1, 0)
    c1 = min(int(math.ceil(box[1].max())) + 1, W)
    r0 = max(int(math.floor(box[2].min())) - 1, 0)
    r1 = min(int(math.ceil(box[3].max())) + 1, H)
    if c0 >= c1 or r0 >= r1:
        raise LeopolError("the target is outside the camera's field of view (its projected "
                          "bounding box does not overlap the image)")
    r0, r1 = _tile_aligned(r0, r1, H)
    c0, c1 = _tile_aligned(c0, c1, W)
    th, tw = -(-(r1 - r0) // TILE), -(-(c1 - c0) // TILE)
    return Coverage((r0, r1, c0, c1), _paint(box, r0, c0, th, tw), u, v)


def _tile_aligned(lo: int, hi: int, limit: int) -> tuple[int, int]:
    """Grow [lo, hi) to a whole number of tiles inside [0, limit) where the image allows."""
    n = -(-(hi - lo) // TILE) * TILE
    hi = min(lo + n, limit)
    return max(hi - n, 0), hi


def _paint(box: NDArray, r0: int, c0: int, th: int, tw: int) -> NDArray[np.bool_]:
    """Tiles (th, tw) touched by the boxes (4, K) (u min, u max, v min, v max in pixels), by
    a 2-D difference array: +1 at each box's first tile corner, −1 past its last."""
    t = np.empty_like(box)
    t[0] = np.floor((box[0] - _SLACK - c0) / TILE)
    t[1] = np.floor((box[1] + _SLACK - c0) / TILE)
    t[2] = np.floor((box[2] - _SLACK - r0) / TILE)
    t[3] = np.floor((box[3] + _SLACK - r0) / TILE)
    keep = (t[1] >= 0) & (t[0] < tw) & (t[3] >= 0) & (t[2] < th)
    t = t[:, keep]
    ca, cb = np.clip(t[0], 0, tw - 1).astype(np.intp), np.clip(t[1], 0, tw - 1).astype(np.intp)
    ra, rb = np.clip(t[2], 0, th - 1).astype(np.intp), np.clip(t[3], 0, th - 1).astype(np.intp)
    size, w1 = (th + 1) * (tw + 1), tw + 1
    plus = np.bincount(np.concatenate([ra * w1 + ca, (rb + 1) * w1 + cb + 1]), minlength=size)
    minus = np.bincount(np.concatenate([ra * w1 + cb + 1, (rb + 1) * w1 + ca]), minlength=size)
    diff = (plus - minus).reshape(th + 1, tw + 1)
    return np.cumsum(np.cumsum(diff, axis=0), axis=1)[:th, :tw] > 0
