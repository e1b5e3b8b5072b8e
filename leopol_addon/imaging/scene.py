"""The scene as the core sees it: world-space triangles with per-face optics.

Blender types stop at ``operators/``: its adapter turns the evaluated depsgraph into a
:class:`SceneGeometry`; tests and benchmarks build one directly with numpy.
"""

from __future__ import annotations

from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from ..errors import LeopolError
from ..optics.spec import SurfaceOptics


@dataclass(frozen=True)
class SceneGeometry:
    """Triangles in world space (metres).

    vertices: (V, 3) float; triangles: (T, 3) int indices into ``vertices`` (counter-clockwise
    seen from the outside, so the geometric normal is ``(v1-v0)×(v2-v0)``); material_index: (T,)
    int indices into ``materials``; face_index: (T,) int id of the source polygon (Blender's
    polygon index, reported in the ``FaceIndex`` channel); object_index: (T,) int index into
    ``object_names``; smooth_normals: optional (T, 3, 3) per-corner shading normals.
    """

    vertices: NDArray[np.float64]
    triangles: NDArray[np.int64]
    material_index: NDArray[np.int64]
    materials: tuple[SurfaceOptics, ...]
    face_index: NDArray[np.int64] | None = None
    object_index: NDArray[np.int64] | None = None
    object_names: tuple[str, ...] = ()
    smooth_normals: NDArray[np.float64] | None = None
    _normals: NDArray[np.float64] | None = field(default=None, repr=False, compare=False)

    def __post_init__(self) -> None:
        v = np.ascontiguousarray(self.vertices, dtype=float)
        t = np.ascontiguousarray(self.triangles, dtype=np.int64)
        m = np.ascontiguousarray(self.material_index, dtype=np.int64)
        if v.ndim != 2 or v.shape[1] != 3:
            raise LeopolError(f"vertices must be (V, 3) (got {v.shape})")
        if t.ndim != 2 or t.shape[1] != 3:
            raise LeopolError(f"triangles must be (T, 3) (got {t.shape})")
        if len(t) and (t.min() < 0 or t.max() >= len(v)):
            raise LeopolError("triangles index vertices out of range")
        if m.shape != (len(t),):
            raise LeopolError(f"material_index must be (T,) = ({len(t)},) (got {m.shape})")
        if len(t) and (m.min() < 0 or m.max() >= len(self.materials)):
            raise LeopolError("material_index refers to a material that is not in materials")
        if not np.all(np.isfinite(v)):
            raise LeopolError("vertices must be finite")
        fi = np.arange(len(t)) if self.face_index is None else np.asarray(self.face_index)
        oi = np.zeros(len(t), np.int64) if self.object_index is None else np.asarray(
            self.object_index)
        object.__setattr__(self, "vertices", v)
        object.__setattr__(self, "triangles", t)
        object.__setattr__(self, "material_index", m)
        object.__setattr__(self, "face_index", np.ascontiguousarray(fi, dtype=np.int64))
        object.__setattr__(self, "object_index", np.ascontiguousarray(oi, dtype=np.int64))
        object.__setattr__(self, "materials", tuple(self.materials))

    @property
    def n_triangles(self) -> int:
        return len(self.triangles)

    def corners(self) -> NDArray[np.float64]:
        """(T, 3, 3) triangle corner positions."""
        return self.vertices[self.triangles]

    @property
    def face_normals(self) -> NDArray[np.float64]:
        """(T, 3) unit geometric normals (zero for degenerate triangles)."""
        if self._normals is None:
            c = self.corners()
            nrm = np.cross(c[:, 1] - c[:, 0], c[:, 2] - c[:, 0])
            length = np.linalg.norm(nrm, axis=1)
            nrm = nrm / np.where(length > 0, length, 1.0)[:, None]
            object.__setattr__(self, "_normals", nrm)
        return self._normals  # type: ignore[return-value]

    @property
    def face_areas(self) -> NDArray[np.float64]:
        """(T,) triangle areas, m²."""
        c = self.corners()
        return 0.5 * np.linalg.norm(np.cross(c[:, 1] - c[:, 0], c[:, 2] - c[:, 0]), axis=1)

    def bounds(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """Axis-aligned bounding box (min, max) of the vertices the triangles use, world
        metres; O(V + T) (a boolean mask of the referenced vertices, no sort)."""
        if not len(self.triangles):
            raise LeopolError("the scene has no triangles")
        used = np.zeros(len(self.vertices), bool)
        used[self.triangles.ravel()] = True
        v = self.vertices if used.all() else self.vertices[used]
        # Column by column: a reduction over the long axis of an (N, 3) array is slow.
        return (np.array([v[:, j].min() for j in range(3)]),
                np.array([v[:, j].max() for j in range(3)]))
