"""Per-scene tables: what the renderer derives from a :class:`SceneGeometry` whatever the
camera and the light — bounds, normals, material constants per index, lookups for the index
planes, the face groups of the per-face shading and the edges of the adaptive refinement.

Built once per scene (:meth:`SceneTables.of` keeps the last few, keyed by the scene object), so
repeated renders of one scene — passes, light curves, benchmarks — do not redo the O(T) work.
"""

from __future__ import annotations

import threading
import weakref
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..errors import LeopolError
from .scene import SceneGeometry


@dataclass(frozen=True)
class FaceGroups:
    """Triangles grouped by (normal rounded to 1e-12, material): under a distant light and an
    orthographic camera every triangle of a group has the same Stokes vector.
    ``of_triangle`` (T,) int64 group of each triangle; ``normals`` (G, 3) unit (zero for
    degenerate triangles); ``material`` (G,) int64."""

    of_triangle: NDArray[np.int64]
    normals: NDArray[np.float64]
    material: NDArray[np.int64]


@dataclass(frozen=True)
class Edges:
    """Unique mesh edges after welding vertices at equal positions. ``a``, ``b`` (E,) vertex
    indices (into the scene's vertices) of the end points; ``face0``, ``face1`` (E,) the first
    two adjacent triangles (``face1`` = −1 on a boundary); ``count`` (E,) adjacent triangles."""

    a: NDArray[np.int64]
    b: NDArray[np.int64]
    face0: NDArray[np.int64]
    face1: NDArray[np.int64]
    count: NDArray[np.int64]


class SceneTables:
    """Camera- and light-independent arrays of one scene (module docstring).

    ``lo``, ``hi`` (3,) bounding box of the used vertices, world m; ``center``, ``radius`` of
    its bounding sphere; ``eps``: shadow-ray offset along the normal, 1e-5 × the diagonal (m);
    ``normals`` (T, 3) unit geometric normals; ``mat_n``, ``mat_k``, ``mat_sigma``,
    ``mat_rho`` (M,) constants per material; ``used`` (V,) bool: vertices of some
    triangle; ``face_ext``, ``material_ext`` (T + 1,) int32 face
    and material index per triangle, then −1 for a miss (index −1).
    """

    def __init__(self, scene: SceneGeometry) -> None:
        if scene.n_triangles == 0:
            raise LeopolError("the scene is empty: no triangles to render")
        self.scene = scene
        self.lo, self.hi = scene.bounds()
        self.center = 0.5 * (self.lo + self.hi)
        self.radius = max(0.5 * float(np.linalg.norm(self.hi - self.lo)), 1e-12)
        self.eps = 1e-5 * 2.0 * self.radius
        self.normals = scene.face_normals
        if not np.any(self.normals):
            raise LeopolError("the scene is empty: all its triangles are degenerate (zero area)")
        mats = scene.materials
        self.mat_n = np.array([m.n for m in mats], dtype=float)
        self.mat_k = np.array([m.k for m in mats], dtype=float)
        self.mat_sigma = np.array([m.sigma for m in mats], dtype=float)
        self.mat_rho = np.array([m.diffuse_albedo for m in mats], dtype=float)
        self.used = np.zeros(len(scene.vertices), bool)  # vertices some triangle uses
        self.used[scene.triangles.ravel()] = True
        self.face_ext = np.append(scene.face_index, -1).astype(np.int32)
        self.material_ext = np.append(scene.material_index, -1).astype(np.int32)
        self._centroids: NDArray | None = None
        self._groups: FaceGroups | None = None
        self._edges: Edges | None = None

    @property
    def centroids(self) -> NDArray[np.float64]:
        """(T, 3) triangle centroids, world metres."""
        if self._centroids is None:
            self._centroids = self.scene.corners().mean(axis=1)
        return self._centroids

    @property
    def groups(self) -> FaceGroups:
        """:class:`FaceGroups` of the scene (O(T log T), once)."""
        if self._groups is None:
            key = np.column_stack([np.round(self.normals, 12),
                                   self.scene.material_index.astype(float)])
            uniq, inverse = np.unique(key, axis=0, return_inverse=True)
            self._groups = FaceGroups(inverse.reshape(-1).astype(np.int64), uniq[:, :3],
                                      uniq[:, 3].astype(np.int64))
        return self._groups

    @property
    def edges(self) -> Edges:
        """:class:`Edges` of the scene (O(T log T), once)."""
        if self._edges is None:
            self._edges = _edges(self.scene)
        return self._edges

    # ------------------------------------------------------------------ cache
    _cache: dict[int, tuple[weakref.ref, SceneTables]] = {}
    _lock = threading.Lock()

    @classmethod
    def of(cls, scene: SceneGeometry) -> tuple[SceneTables, bool]:
        """(tables of ``scene``, whether they were built now). Kept while the scene lives."""
        key = id(scene)
        with cls._lock:
            hit = cls._cache.get(key)
            if hit is not None and hit[0]() is scene:
                return hit[1], False
        tables = cls(scene)
        with cls._lock:
            cls._cache[key] = (weakref.ref(scene, lambda _r, k=key: cls._cache.pop(k, None)),
                               tables)
        return tables, True


def _edges(scene: SceneGeometry) -> Edges:
    """Unique edges of the welded mesh with their first two adjacent triangles."""
    # Weld vertices at bit-identical positions (meshes split per material or per flat face
    # would otherwise show every edge as a boundary).
    _, weld = np.unique(scene.vertices, axis=0, return_inverse=True)
    weld = weld.reshape(-1)
    tri = weld[scene.triangles]
    T = len(tri)
    a = np.concatenate([tri[:, 0], tri[:, 1], tri[:, 2]])
    b = np.concatenate([tri[:, 1], tri[:, 2], tri[:, 0]])
    face = np.tile(np.arange(T), 3)
    lo, hi = np.minimum(a, b), np.maximum(a, b)
    keep = lo != hi  # collapsed edges of degenerate triangles
    lo, hi, face = lo[keep], hi[keep], face[keep]
    order = np.lexsort((face, hi, lo))
    lo, hi, face = lo[order], hi[order], face[order]
    start = np.ones(len(lo), bool)
    start[1:] = (lo[1:] != lo[:-1]) | (hi[1:] != hi[:-1])
    first = np.flatnonzero(start)
    count = np.diff(np.append(first, len(lo)))
    second = np.where(count > 1, face[np.minimum(first + 1, len(lo) - 1)], -1)
    # End points as original vertex indices (any of the welded copies: same position).
    rep = np.empty(weld.max() + 1, np.int64)
    rep[weld] = np.arange(len(weld))
    return Edges(rep[lo[first]], rep[hi[first]], face[first], second, count)
