"""A generated satellite-like mesh for the Mitsuba comparison and the speed–accuracy benchmark.

Box bus (Al) with a dish-like antenna (Au, a faceted paraboloid opening along +x) and two solar
wings (Si cells on the front, Kapton on the back) on booms along ±y, each wing tilted about its
own long axis. Triangles are counter-clockwise seen from outside (normals point out); every
closed part is a closed surface, so the renderers agree about which side they see.
Units: metres, body frame = world frame (the bus centred on the origin).
"""

from __future__ import annotations

import numpy as np
from numpy.typing import NDArray

from leopol_addon.imaging.scene import SceneGeometry
from leopol_addon.optics.spec import SurfaceOptics

#: n + ik at 550 nm (physics.md §8) and σ; no diffuse term (the Mitsuba reference has none).
SATELLITE_MATERIALS = (
    SurfaceOptics("Al", 1.015, 6.627, 0.3),
    SurfaceOptics("Si", 4.077, 0.0280, 0.15),
    SurfaceOptics("Au", 0.424, 2.472, 0.3),
    SurfaceOptics("Kapton", 1.830, 0.0, 0.3),
)
AL, SI, AU, KAPTON = range(4)


def _box(lo, hi) -> tuple[NDArray, NDArray]:
    """8 vertices, 12 outward-facing triangles of an axis-aligned box."""
    lo, hi = np.asarray(lo, float), np.asarray(hi, float)
    v = np.array([[lo[0] if i & 1 == 0 else hi[0], lo[1] if i & 2 == 0 else hi[1],
                   lo[2] if i & 4 == 0 else hi[2]] for i in range(8)])
    quads = [(0, 2, 3, 1), (4, 5, 7, 6),  # -z, +z
             (0, 1, 5, 4), (2, 6, 7, 3),  # -y, +y
             (0, 4, 6, 2), (1, 3, 7, 5)]  # -x, +x
    t = []
    for a, b, c, d in quads:
        t += [(a, b, c), (a, c, d)]
    return v, np.array(t)


def _subdivide_grid(v: NDArray, t: NDArray, n: int) -> tuple[NDArray, NDArray]:
    """Split each triangle into n² congruent ones (same plane, same orientation)."""
    if n <= 1:
        return v, t
    ij = [(i, j) for i in range(n + 1) for j in range(n + 1 - i)]
    index = {p: q for q, p in enumerate(ij)}
    w = np.array(ij, float) / n  # barycentric weights of b and c
    local = []
    for i in range(n):
        for j in range(n - i):
            local.append((index[(i, j)], index[(i + 1, j)], index[(i, j + 1)]))
            if j < n - i - 1:
                local.append((index[(i + 1, j)], index[(i + 1, j + 1)], index[(i, j + 1)]))
    local = np.array(local)
    a, b, c = (v[t[:, q]] for q in range(3))
    pts = (a[:, None] + (b - a)[:, None] * w[None, :, :1] + (c - a)[:, None] * w[None, :, 1:])
    tris = local[None] + (np.arange(len(t)) * len(ij))[:, None, None]
    return pts.reshape(-1, 3), tris.reshape(-1, 3)


def _rot(axis: str, angle_deg: float) -> NDArray:
    a = np.radians(angle_deg)
    c, s = np.cos(a), np.sin(a)
    if axis == "x":
        return np.array([[1, 0, 0], [0, c, -s], [0, s, c]])
    if axis == "y":
        return np.array([[c, 0, s], [0, 1, 0], [-s, 0, c]])
    return np.array([[c, -s, 0], [s, c, 0], [0, 0, 1]])


def _dish(x0: float, radius: float, depth: float, n_rings: int, n_seg: int
          ) -> tuple[NDArray, NDArray]:
    """A faceted paraboloid bowl on the x axis, apex at x0, opening toward +x (the concave side
    faces +x), closed behind by a cone to a point at x0 − depth/2."""
    phi = np.linspace(0.0, 2 * np.pi, n_seg, endpoint=False)
    pts = [np.array([x0, 0.0, 0.0])]
    for ri in np.linspace(0.0, radius, n_rings + 1)[1:]:
        x = x0 + depth * (ri / radius) ** 2
        pts += [np.array([x, ri * np.cos(p), ri * np.sin(p)]) for p in phi]
    back = len(pts)
    pts.append(np.array([x0 - 0.5 * depth, 0.0, 0.0]))

    def ring(k: int, j: int) -> int:
        return 1 + k * n_seg + (j % n_seg)

    t = [(0, ring(0, j), ring(0, j + 1)) for j in range(n_seg)]
    for k in range(n_rings - 1):
        for j in range(n_seg):
            a, b = ring(k, j), ring(k, j + 1)
            c, d = ring(k + 1, j + 1), ring(k + 1, j)
            t += [(a, d, c), (a, c, b)]
    t += [(back, ring(n_rings - 1, j + 1), ring(n_rings - 1, j)) for j in range(n_seg)]
    return np.array(pts), np.array(t)


def satellite_scene(*, wing_tilt_deg: float = 25.0, dish: bool = True, subdivide: int = 1,
                    rotation: NDArray | None = None) -> SceneGeometry:
    """The generated satellite (module docstring); ``subdivide`` splits every box triangle into
    ``subdivide²`` (a heavier mesh, same shape); ``rotation`` (3×3) turns the whole body."""
    parts_v, parts_t, parts_m = [], [], []

    def add(v, t, mat):
        parts_t.append(t + sum(len(p) for p in parts_v))
        parts_v.append(v)
        parts_m.append(np.full(len(t), mat) if np.ndim(mat) == 0 else np.asarray(mat))

    v, t = _subdivide_grid(*_box([-1.0, -0.75, -0.75], [1.0, 0.75, 0.75]), subdivide)
    add(v, t, AL)
    # Booms (small Al boxes) and wings: thin boxes, Si on the face that is +z before the tilt.
    for side in (+1, -1):
        y0, y1 = sorted([side * 0.75, side * 1.3])
        v, t = _box([-0.05, y0, -0.05], [0.05, y1, 0.05])
        add(v, t, AL)
        v, t = _subdivide_grid(*_box([-0.9, -1.5, -0.02], [0.9, 1.5, 0.02]), subdivide)
        nrm = np.cross(v[t[:, 1]] - v[t[:, 0]], v[t[:, 2]] - v[t[:, 0]])
        mats = np.where(nrm[:, 2] > 0.5 * np.linalg.norm(nrm, axis=1), SI, KAPTON)
        v = v @ _rot("y", side * wing_tilt_deg).T + np.array([0.0, side * 2.8, 0.0])
        add(v, t, mats)
    if dish:
        v, t = _dish(1.2, 0.6, 0.25, 3, 10)
        add(v, t, AU)
    verts = np.concatenate(parts_v)
    if rotation is not None:
        verts = verts @ np.asarray(rotation, float).T
    return SceneGeometry(vertices=verts, triangles=np.concatenate(parts_t),
                         material_index=np.concatenate(parts_m).astype(np.int64),
                         materials=SATELLITE_MATERIALS)
