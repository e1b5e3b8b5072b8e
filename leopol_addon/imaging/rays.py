"""Primary rays: float32 origins and unit directions of the samples of given pixels.

Rays are expressed in the caster's frame (world minus ``caster.origin``) so that float32
coordinates stay small, and start close to the target (orthographic: just before the nearest
corner of its bounding box; perspective far field: 1 % of its radius before its bounding box)
so that the hit distances t are small too. Sample order is pixel-major: the s = n² samples of
pixel 0 (in :func:`~.camera.stratified_offsets` order), then those of pixel 1, ...
"""

from __future__ import annotations

import functools

import numpy as np
from numpy.typing import NDArray

from .camera import Camera, stratified_offsets
from .tables import SceneTables


@functools.cache
def offsets(n: int) -> NDArray[np.float64]:
    """(n², 2) sub-pixel offsets (du, dv) of the n×n pattern (read-only, made once per n)."""
    off = stratified_offsets(n)
    off.setflags(write=False)
    return off


class RayGenerator:
    """Rays of one camera toward one scene (module docstring); ``origin`` (3,): the caster's
    frame origin in world metres."""

    def __init__(self, camera: Camera, tables: SceneTables, origin: NDArray) -> None:
        self.camera = camera
        self.x_cam, self.y_cam, self.z_cam = camera.axes
        lo, hi, radius = tables.lo, tables.hi, tables.radius
        if camera.is_orthographic:
            corners = np.array([[a, b, c] for a in (lo[0], hi[0]) for b in (lo[1], hi[1])
                                for c in (lo[2], hi[2])])
            depth = (camera.position - corners) @ self.z_cam
            self.t0 = max(0.0, float(depth.min()) - 0.01 * radius)
            self.base = camera.position - self.t0 * self.z_cam - origin
            self.dir32 = (-self.z_cam).astype(np.float32)
        else:
            gap = np.maximum(np.maximum(lo - camera.position, 0.0), camera.position - hi)
            dist = float(np.linalg.norm(gap))
            self.t0 = max(0.0, dist - 0.01 * radius) if dist > 100 * radius else 0.0
            self.base = camera.position - origin
        self.base32 = self.base.astype(np.float32)
        self._luts: dict[int, tuple[NDArray, NDArray]] = {}

    def _lut(self, off: NDArray) -> tuple[NDArray, NDArray]:
        """Orthographic: float32 origin parts per image column (W, s, 3) and per image row
        (H, s, 3), summed per ray (one float32 add each; made once per offset pattern)."""
        key = id(off)
        if key not in self._luts:
            cam = self.camera
            x, _ = cam.plane_coordinates(np.arange(cam.width)[:, None] + off[None, :, 0], 0.0)
            _, y = cam.plane_coordinates(0.0, np.arange(cam.height)[:, None] + off[None, :, 1])
            self._luts[key] = ((x[..., None] * self.x_cam).astype(np.float32),
                               (self.base + y[..., None] * self.y_cam).astype(np.float32))
        return self._luts[key]

    def rays(self, rows: NDArray, cols: NDArray, off: NDArray
             ) -> tuple[NDArray[np.float32], NDArray[np.float32]]:
        """(origins, directions), each (P·s, 3) float32, for image pixels (rows, cols) (P,)
        and sub-pixel offsets ``off`` (s, 2). Directions may be a stride-0 broadcast."""
        cam = self.camera
        n = len(rows) * len(off)
        if cam.is_orthographic:
            xl, yl = self._lut(off)
            o = np.take(xl, cols, axis=0)
            o += np.take(yl, rows, axis=0)
            return o.reshape(n, 3), np.broadcast_to(self.dir32, (n, 3))
        x, _ = cam.plane_coordinates(cols[:, None] + off[None, :, 0], 0.0)
        _, y = cam.plane_coordinates(0.0, rows[:, None] + off[None, :, 1])
        xs, ys = x.astype(np.float32).reshape(n), y.astype(np.float32).reshape(n)
        inv = 1.0 / np.sqrt(xs * xs + ys * ys + np.float32(1.0))
        d = np.empty((n, 3), np.float32)
        xc, yc, zc = (a.astype(np.float32) for a in (self.x_cam, self.y_cam, self.z_cam))
        for i in range(3):
            d[:, i] = (xs * xc[i] + ys * yc[i] - zc[i]) * inv
        if self.t0 > 0:
            return self.base32 + np.float32(self.t0) * d, d
        return np.broadcast_to(self.base32, d.shape), d
