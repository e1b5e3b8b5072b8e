"""Generated test meshes: boxes, plates and a simple satellite (bus + two solar wings).

For tests, benchmarks and the Mitsuba comparison (one mesh, exported to both renderers).
Every quad face is split into ``k × k`` cells of two triangles (``subdivisions = k``), wound
counter-clockwise seen from outside (outward geometric normals). ``face_index`` numbers the
source quads (one per box side, like Blender polygons before subdivision), so FaceIndex images
show the six sides of a box.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import LeopolError
from ..optics.spec import SurfaceOptics
from .scene import SceneGeometry

# Box sides: (outward normal axis, sign); the quad's corner order is chosen so that
# (c1 - c0) × (c3 - c0) points outward.
_SIDES = ((0, +1), (0, -1), (1, +1), (1, -1), (2, +1), (2, -1))


@dataclass
class MeshPart:
    """Triangles of one part: vertices (V, 3), triangles (T, 3), face_index (T,) (polygon id
    local to the part), material (one index into the scene's material list), name."""

    vertices: NDArray[np.float64]
    triangles: NDArray[np.int64]
    face_index: NDArray[np.int64]
    material: int = 0
    name: str = "part"


def _grid_quad(c0: NDArray, eu: NDArray, ev: NDArray, k: int) -> tuple[NDArray, NDArray]:
    """A quad c0 + a·eu + b·ev, a, b ∈ [0, 1], as k×k cells: (vertices, triangles)
    wound so that eu × ev is the normal."""
    g = np.linspace(0.0, 1.0, k + 1)
    a, b = np.meshgrid(g, g, indexing="ij")
    verts = c0 + a.reshape(-1, 1) * eu + b.reshape(-1, 1) * ev
    idx = np.arange((k + 1) ** 2).reshape(k + 1, k + 1)
    p00, p10 = idx[:-1, :-1].ravel(), idx[1:, :-1].ravel()
    p11, p01 = idx[1:, 1:].ravel(), idx[:-1, 1:].ravel()
    tris = np.concatenate([np.column_stack([p00, p10, p11]), np.column_stack([p00, p11, p01])])
    return verts, tris


def box(center: ArrayLike = (0, 0, 0), size: ArrayLike = (1, 1, 1),
        rotation: ArrayLike | None = None, subdivisions: int = 1, material: int = 0,
        name: str = "box") -> MeshPart:
    """An oriented box: ``size`` (3,) edge lengths along the columns of ``rotation`` (3, 3)
    (world-from-box, default identity). Sides are polygons 0..5 in the order +x, −x, +y, −y,
    +z, −z of the box frame."""
    if subdivisions < 1:
        raise LeopolError(f"subdivisions must be >= 1 (got {subdivisions})")
    c = np.asarray(center, dtype=float)
    half = 0.5 * np.asarray(size, dtype=float)
    if np.any(half <= 0):
        raise LeopolError(f"box size must be > 0 (got {size})")
    r = np.eye(3) if rotation is None else np.asarray(rotation, dtype=float)
    verts, tris, faces = [], [], []
    offset = 0
    for face_id, (axis, sign) in enumerate(_SIDES):
        u_ax, v_ax = (axis + 1) % 3, (axis + 2) % 3
        n = np.zeros(3)
        n[axis] = sign
        eu = np.zeros(3)
        eu[u_ax] = 2 * half[u_ax]
        ev = np.zeros(3)
        ev[v_ax] = 2 * half[v_ax]
        if sign < 0:
            eu, ev = ev, eu  # keep eu × ev along the outward normal
        c0 = n * half - 0.5 * eu - 0.5 * ev
        v, t = _grid_quad(c0, eu, ev, subdivisions)
        verts.append(c + v @ r.T)
        tris.append(t + offset)
        faces.append(np.full(len(t), face_id))
        offset += len(v)
    return MeshPart(np.concatenate(verts), np.concatenate(tris), np.concatenate(faces),
                    material, name)


def plate(center: ArrayLike, edge_u: ArrayLike, edge_v: ArrayLike, subdivisions: int = 1,
          material: int = 0, name: str = "plate") -> MeshPart:
    """A one-sided rectangle centred at ``center`` with edges ``edge_u``, ``edge_v`` (3,);
    normal along ``edge_u × edge_v`` (seen from behind it renders dark, as any back face)."""
    eu = np.asarray(edge_u, dtype=float)
    ev = np.asarray(edge_v, dtype=float)
    c0 = np.asarray(center, dtype=float) - 0.5 * eu - 0.5 * ev
    v, t = _grid_quad(c0, eu, ev, subdivisions)
    return MeshPart(v, t, np.zeros(len(t), np.int64), material, name)


def merge(parts: list[MeshPart], materials: list[SurfaceOptics] | tuple[SurfaceOptics, ...]
          ) -> SceneGeometry:
    """One :class:`SceneGeometry` from parts: face indices are made unique across parts
    (offset by the previous parts' polygon counts), object_index = part order."""
    verts, tris, faces, mats, objs = [], [], [], [], []
    v_off = f_off = 0
    for i, p in enumerate(parts):
        verts.append(p.vertices)
        tris.append(p.triangles + v_off)
        faces.append(p.face_index + f_off)
        mats.append(np.full(len(p.triangles), p.material))
        objs.append(np.full(len(p.triangles), i))
        v_off += len(p.vertices)
        f_off += int(p.face_index.max()) + 1 if len(p.face_index) else 0
    return SceneGeometry(np.concatenate(verts), np.concatenate(tris), np.concatenate(mats),
                         tuple(materials), face_index=np.concatenate(faces),
                         object_index=np.concatenate(objs),
                         object_names=tuple(p.name for p in parts))


def satellite(subdivisions: int = 1, body: SurfaceOptics | None = None,
              panel: SurfaceOptics | None = None) -> SceneGeometry:
    """A satellite-like test target (metres): a 1.6 × 1.6 × 2.4 m bus (material 0, default
    Al at 550 nm, σ 0.2), two 4 × 1.4 × 0.04 m solar wings along ±y on 0.6 m booms
    (material 1, default Si at 550 nm, σ 0.05), and a 0.6 m antenna box on the +z face.
    ``subdivisions = k`` gives 72·k² triangles (six boxes): k = 1 → 72, k = 59 → 250,632."""
    body = body or SurfaceOptics("Al", 1.015, 6.627, 0.2)
    panel = panel or SurfaceOptics("Si", 4.077, 0.028, 0.05)
    k = subdivisions
    parts = [
        box((0, 0, 0), (1.6, 1.6, 2.4), subdivisions=k, material=0, name="bus"),
        box((0, 3.4, 0.3), (1.4, 4.0, 0.04), subdivisions=k, material=1, name="wing+y"),
        box((0, -3.4, 0.3), (1.4, 4.0, 0.04), subdivisions=k, material=1, name="wing-y"),
        box((0, 1.1, 0.3), (0.08, 0.6, 0.08), subdivisions=k, material=0, name="boom+y"),
        box((0, -1.1, 0.3), (0.08, 0.6, 0.08), subdivisions=k, material=0, name="boom-y"),
    ]
    tilt = np.array([[1, 0, 0], [0, np.cos(0.5), -np.sin(0.5)], [0, np.sin(0.5), np.cos(0.5)]])
    parts.append(box((0.3, 0.2, 1.55), (0.6, 0.6, 0.6), rotation=tilt, subdivisions=k,
                     material=0, name="antenna"))
    return merge(parts, (body, panel))
