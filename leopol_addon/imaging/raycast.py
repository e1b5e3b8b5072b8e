"""Ray casting behind one small interface, with three interchangeable backends.

``RayCaster.cast(origins (R, 3), directions (R, 3), t_max) -> Hits(mask, t, triangle)`` finds
the nearest hit of each ray with ``0 < t <= t_max`` (directions unit, so ``t`` is in metres);
``any_hit`` answers only whether something lies within ``t_max`` (shadow rays). Triangles are
two-sided (no back-face culling): the renderer decides what a back-face hit means.

Backends
--------
* :class:`EmbreeCaster` — PyPI ``embreex`` (Embree 4), batched in C: several million rays per
  second per core; queries release the GIL. Chosen automatically when importable.
* :class:`BVHTreeCaster` — Blender's ``mathutils.bvhtree.BVHTree`` (always present inside
  Blender; outside it, importing the ``bpy`` module registers ``mathutils``). One Python
  call per ray.
* :class:`NumpyCaster` — vectorised brute-force Möller–Trumbore in float64 over rays ×
  triangles: an independent reference for small test scenes (O(R·T)).

Precision: Embree and BVHTree work in float32. Every caster stores the scene relative to
``caster.origin`` (the centre of the scene's bounding box) so coordinates stay small, and
accepts ray origins either in world coordinates or (``relative=True``) already relative to
``caster.origin`` — the renderer's fast path. ``t`` is then accurate to ~1e-7 of
(|origin − caster.origin| + t); the renderer starts rays at the target's bounding box.

Ties: a ray through an edge (or vertex) shared by two triangles hits both at the same t; which
one a backend reports is its own business (Embree and BVHTree may differ; :class:`NumpyCaster`
reports the lowest triangle index). Tests compare hit faces away from such ties, or accept a
difference where both triangles are hit at the same t.
"""

from __future__ import annotations

import itertools
import operator
import time
from abc import ABC, abstractmethod
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import LeopolError
from .scene import SceneGeometry

#: Distance passed for "no limit" to backends that want a finite float.
_FAR = 1.0e30


@dataclass(frozen=True)
class Hits:
    """Nearest hits of R rays: ``mask`` (R,) bool, ``t`` (R,) float64 metres (inf on a miss),
    ``triangle`` (R,) int64 index into the scene's triangles (−1 on a miss)."""

    mask: NDArray[np.bool_]
    t: NDArray[np.float64]
    triangle: NDArray[np.int64]


class RayCaster(ABC):
    """Nearest-hit and any-hit queries against one :class:`SceneGeometry` (module docstring).

    Attributes: ``name`` (backend), ``origin`` (3,) world offset of the caster's frame,
    ``build_seconds`` (acceleration-structure build time), ``n_triangles``, and
    ``releases_gil``: queries release the GIL and may run in several threads at once (the
    renderer then casts batches in two threads).
    """

    name: str = "abstract"
    releases_gil: bool = False

    def __init__(self, scene: SceneGeometry) -> None:
        if scene.n_triangles == 0:
            raise LeopolError("the scene has no triangles: nothing to ray cast")
        lo, hi = scene.bounds()
        self.origin = 0.5 * (lo + hi)
        self.n_triangles = scene.n_triangles
        self.scene = scene
        self._local_vertices = scene.vertices - self.origin
        start = time.perf_counter()
        self._build(scene)
        self.build_seconds = time.perf_counter() - start

    @abstractmethod
    def _build(self, scene: SceneGeometry) -> None: ...

    def built_for(self, scene: SceneGeometry) -> bool:
        """True if this caster holds ``scene``'s triangles (the same object, or equal
        vertex and triangle arrays)."""
        if scene is self.scene:
            return True
        return (scene.n_triangles == self.n_triangles
                and np.array_equal(scene.triangles, self.scene.triangles)
                and np.array_equal(scene.vertices, self.scene.vertices))

    @abstractmethod
    def _cast(self, o: NDArray, d: NDArray, t_max: NDArray | float) -> tuple[NDArray, NDArray]:
        """(triangle (R,) int64 with −1 for misses, t (R,) float64) for local origins."""

    @abstractmethod
    def _occluded(self, o: NDArray, d: NDArray, t_max: NDArray | float) -> NDArray[np.bool_]:
        ...

    def _prepare(self, origins: ArrayLike, directions: ArrayLike, t_max: ArrayLike,
                 relative: bool) -> tuple[NDArray, NDArray, NDArray | float]:
        o = np.asarray(origins)
        d = np.asarray(directions)
        if o.ndim != 2 or o.shape[1] != 3 or d.shape != o.shape:
            raise LeopolError(f"origins and directions must both be (R, 3) (got {o.shape}, "
                              f"{d.shape})")
        if not relative:
            o = np.asarray(o, dtype=float) - self.origin
        tm = np.asarray(t_max, dtype=float)
        if tm.ndim == 0:
            tm_out: NDArray | float = float(tm)
        elif tm.shape == (len(o),):
            tm_out = tm
        else:
            raise LeopolError(f"t_max must be a scalar or (R,) = ({len(o)},) (got {tm.shape})")
        return o, d, tm_out

    def cast(self, origins: ArrayLike, directions: ArrayLike, t_max: ArrayLike = np.inf, *,
             relative: bool = False) -> Hits:
        """Nearest hit of each ray (unit directions) with t in (0, t_max]."""
        o, d, tm = self._prepare(origins, directions, t_max, relative)
        if len(o) == 0:
            return Hits(np.zeros(0, bool), np.zeros(0), np.zeros(0, np.int64))
        tri, t = self._cast(o, d, tm)
        tri = np.asarray(tri, dtype=np.int64)
        mask = tri >= 0
        return Hits(mask, np.where(mask, t, np.inf), np.where(mask, tri, -1))

    def any_hit(self, origins: ArrayLike, directions: ArrayLike, t_max: ArrayLike = np.inf, *,
                relative: bool = False) -> NDArray[np.bool_]:
        """(R,) True where a ray meets any triangle with t in (0, t_max] (shadow rays)."""
        o, d, tm = self._prepare(origins, directions, t_max, relative)
        if len(o) == 0:
            return np.zeros(0, bool)
        return self._occluded(o, d, tm)

    # Lean paths for the renderer: relative float32 origins, no validation or conversion.
    def cast_raw(self, o: NDArray, d: NDArray, need_t: bool = True
                 ) -> tuple[NDArray, NDArray | None]:
        """(triangle (R,) int32/int64 with −1 for misses, t (R,) or None) for relative
        origins; backends may skip t when ``need_t`` is False."""
        return self._cast(o, d, np.inf)

    def occluded_raw(self, o: NDArray, d: NDArray, t_max: NDArray | float = np.inf
                     ) -> NDArray[np.bool_]:
        """:meth:`any_hit` for relative origins, without validation."""
        return self._occluded(o, d, t_max if isinstance(t_max, np.ndarray) else float(t_max))


# --------------------------------------------------------------------------- Embree
class EmbreeCaster(RayCaster):
    """Embree 4 from PyPI ``embreex`` (``EmbreeScene.run``): batched, float32; queries
    release the GIL and are thread-safe."""

    name = "embree"
    releases_gil = True

    def _build(self, scene: SceneGeometry) -> None:
        try:
            mesh_construction, rtcore_scene = _import_embreex()
        except ImportError as err:
            raise LeopolError(f"the embree backend needs the embreex package: {err}") from None
        self._scene = rtcore_scene.EmbreeScene()
        self._mesh = mesh_construction.TriangleMesh(
            self._scene, np.ascontiguousarray(self._local_vertices, dtype=np.float32),
            np.ascontiguousarray(scene.triangles, dtype=np.int32))
        # Commit now (the first run() would), so build_seconds includes the BVH build.
        self._scene.run(np.zeros((1, 3), np.float32), np.array([[0, 0, 1]], np.float32))

    @staticmethod
    def _f32(a: NDArray) -> NDArray:
        if a.dtype == np.float32 and a.strides[-1] == 4 and (
                a.flags.c_contiguous or a.strides[0] == 0):
            return a  # contiguous, or a stride-0 broadcast of one row (embreex reads both)
        return np.ascontiguousarray(a, dtype=np.float32)

    def _dists(self, t_max: NDArray | float, n: int) -> NDArray | None:
        if isinstance(t_max, float):
            return None if not np.isfinite(t_max) else np.full(n, t_max, np.float32)
        return np.ascontiguousarray(np.minimum(t_max, _FAR), dtype=np.float32)

    def _cast(self, o, d, t_max):
        dists = self._dists(t_max, len(o))
        res = self._scene.run(self._f32(o), self._f32(d), dists=dists, output=1)
        return res["primID"], res["tfar"].astype(np.float64)

    def cast_raw(self, o, d, need_t=True):
        if need_t:
            res = self._scene.run(self._f32(o), self._f32(d), output=1)
            return res["primID"], res["tfar"]
        return self._scene.run(self._f32(o), self._f32(d)), None

    def _occluded(self, o, d, t_max):
        dists = self._dists(t_max, len(o))
        res = self._scene.run(self._f32(o), self._f32(d), dists=dists, query="OCCLUDED")
        return np.asarray(res) != -1


# --------------------------------------------------------------------------- mathutils
class BVHTreeCaster(RayCaster):
    """Blender's ``mathutils.bvhtree.BVHTree.FromPolygons`` (float32); one ``ray_cast`` call
    per ray from Python. ``mathutils`` is imported here, lazily (inside Blender it is always
    there; with the ``bpy`` module, import that first)."""

    name = "bvh"

    def _build(self, scene: SceneGeometry) -> None:
        try:
            from mathutils.bvhtree import BVHTree
        except ImportError as err:
            raise LeopolError("the bvh backend needs mathutils (run inside Blender, or load "
                              f"the bpy module first outside Blender): {err}") from None
        self._tree = BVHTree.FromPolygons(self._local_vertices.tolist(),
                                          scene.triangles.tolist(), all_triangles=True)

    def _loop(self, o: NDArray, d: NDArray, t_max: NDArray | float) -> list:
        rc = self._tree.ray_cast
        if isinstance(t_max, float):
            dist = itertools.repeat(t_max if np.isfinite(t_max) else _FAR)
        else:
            dist = np.minimum(t_max, _FAR).tolist()
        # A constant origin (perspective) or direction (orthographic) is converted once;
        # varying ones go as lazily zipped column lists (faster than ndarray.tolist()).
        oc = _constant_row(o)
        dc = _constant_row(d)
        ol = itertools.repeat(oc) if oc is not None else _rows(o)
        dl = itertools.repeat(dc) if dc is not None else _rows(d)
        return list(map(rc, ol, dl, dist))

    def _cast(self, o, d, t_max):
        res = self._loop(o, d, t_max)
        # None (a miss) becomes NaN in a float array.
        tri = np.array(list(map(_INDEX, res)), dtype=float)
        t = np.array(list(map(_DISTANCE, res)), dtype=float)
        miss = np.isnan(tri)
        return np.where(miss, -1, tri).astype(np.int64), np.where(miss, np.inf, t)

    def _occluded(self, o, d, t_max):
        res = self._loop(o, d, t_max)
        return ~np.isnan(np.array(list(map(_INDEX, res)), dtype=float))


_INDEX = operator.itemgetter(2)
_DISTANCE = operator.itemgetter(3)


def _rows(a: NDArray):
    """Rows of an (R, 3) array as tuples of Python floats, lazily."""
    c = np.asarray(a, dtype=np.float64).T
    return zip(c[0].tolist(), c[1].tolist(), c[2].tolist(), strict=True)


def _constant_row(a: NDArray) -> tuple[float, float, float] | None:
    """The common row of a stride-0 broadcast (R, 3) array (``np.broadcast_to(v, (R, 3))``:
    the renderer passes constant origins or directions that way), else None."""
    if len(a) and a.strides[0] == 0:
        return (float(a[0, 0]), float(a[0, 1]), float(a[0, 2]))
    return None


# --------------------------------------------------------------------------- numpy reference
class NumpyCaster(RayCaster):
    """Brute-force Möller–Trumbore in float64, vectorised over rays × triangles in chunks.
    Closed triangles (edges included); ties at equal t go to the lowest triangle index."""

    name = "numpy"
    #: Rays × triangles evaluated per chunk.
    chunk_elements = 1 << 21

    def _build(self, scene: SceneGeometry) -> None:
        c = self._local_vertices[scene.triangles]
        self._v0 = c[:, 0]
        self._e1 = c[:, 1] - c[:, 0]
        self._e2 = c[:, 2] - c[:, 0]

    def _nearest(self, o: NDArray, d: NDArray, t_max: NDArray | float, any_only: bool):
        o = np.asarray(o, dtype=float)
        d = np.asarray(d, dtype=float)
        tm = np.broadcast_to(np.asarray(t_max, dtype=float), (len(o),))
        n_tri = len(self._v0)
        step = max(1, self.chunk_elements // max(n_tri, 1))
        tri_out = np.full(len(o), -1, np.int64)
        t_out = np.full(len(o), np.inf)
        e1, e2, v0 = self._e1[None], self._e2[None], self._v0[None]
        for a in range(0, len(o), step):
            oc, dc = o[a:a + step, None, :], d[a:a + step, None, :]
            p = np.cross(dc, e2)
            det = np.einsum("rtk,rtk->rt", np.broadcast_to(e1, p.shape), p)
            ok = np.abs(det) > 1e-300
            inv = np.where(ok, 1.0 / np.where(ok, det, 1.0), 0.0)
            s = oc - v0
            u = np.einsum("rtk,rtk->rt", s, p) * inv
            q = np.cross(s, np.broadcast_to(e1, s.shape))
            v = np.einsum("rtk,rtk->rt", np.broadcast_to(dc, q.shape), q) * inv
            t = np.einsum("rtk,rtk->rt", np.broadcast_to(e2, q.shape), q) * inv
            hit = ok & (u >= 0) & (v >= 0) & (u + v <= 1) & (t > 0) & (t <= tm[a:a + step, None])
            tt = np.where(hit, t, np.inf)
            best = np.argmin(tt, axis=1)
            tbest = tt[np.arange(len(tt)), best]
            found = np.isfinite(tbest)
            tri_out[a:a + step] = np.where(found, best, -1)
            t_out[a:a + step] = tbest
        return tri_out, t_out

    def _cast(self, o, d, t_max):
        return self._nearest(o, d, t_max, False)

    def _occluded(self, o, d, t_max):
        return self._nearest(o, d, t_max, True)[0] >= 0


# --------------------------------------------------------------------------- factory
BACKENDS = ("auto", "embree", "bvh", "numpy")


def _import_embreex():
    """``(embreex.mesh_construction, embreex.rtcore_scene)``; ImportError if absent.

    Embree 3 and Embree 4 export the same unversioned symbols (``rtcIntersect1`` ...). Debian's
    Blender 3.4 links ``libembree3``, which sits in the process's global symbol scope, so
    embreex's modules would bind to Embree 3 and crash in the first query (measured: SIGSEGV
    in ``EmbreeScene.run``). Where an Embree library other than embreex's own is mapped (a
    distribution's Blender links it), the modules are loaded with ``RTLD_DEEPBIND`` so they
    resolve against their own ``libembree4`` first."""
    import os
    import sys

    flags = sys.getdlopenflags() if hasattr(sys, "getdlopenflags") else None
    deep = getattr(os, "RTLD_DEEPBIND", 0)
    if flags is not None and deep and "embreex.rtcore_scene" not in sys.modules:
        try:
            with open("/proc/self/maps", encoding="utf-8", errors="replace") as fh:
                other = any("libembree" in line and "embreex.libs" not in line for line in fh)
        except OSError:
            other = False
        if other:
            sys.setdlopenflags(flags | deep)
            try:
                from embreex import mesh_construction, rtcore_scene
            finally:
                sys.setdlopenflags(flags)
            return mesh_construction, rtcore_scene
    from embreex import mesh_construction, rtcore_scene
    return mesh_construction, rtcore_scene


def embree_available() -> bool:
    """True if ``embreex`` imports."""
    try:
        _import_embreex()
    except ImportError:
        return False
    return True


def make_caster(scene: SceneGeometry, backend: str = "auto") -> RayCaster:
    """A built caster for ``scene``: "embree", "bvh", "numpy", or "auto" (embree when
    ``embreex`` imports, else Blender's BVHTree)."""
    if backend not in BACKENDS:
        raise LeopolError(f"backend must be one of {', '.join(BACKENDS)} (got {backend!r})")
    if backend == "auto":
        backend = "embree" if embree_available() else "bvh"
    cls = {"embree": EmbreeCaster, "bvh": BVHTreeCaster, "numpy": NumpyCaster}[backend]
    return cls(scene)
