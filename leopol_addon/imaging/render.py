"""Ray-cast Stokes images: ``render_stokes(scene, camera, light, options) -> StokesImage``.

Pipeline (architecture.md): rays only inside the target's projected bounding box, and there
only in the 8×8-pixel tiles touched by the projected bounds of some triangle (of clusters of
neighbouring triangles above 4096 triangles) → nearest hit (primary rays) → visibility and
self-shadow tests (shadow rays toward the light) → Stokes per sample
``S = f · cos θi · E · (1, 0, 0, 0)`` in the camera basis (physics.md §6) → pixel value = mean
over the pixel's samples (misses and unlit samples contribute 0). Rays go in batches of
``chunk_rays``; with embree (which releases the GIL, as numpy's array operations do) two
threads — the caller's and a worker — take batches in turn and each generates, casts, shades
and writes its own (``pipeline``; batches cover disjoint tiles, table rows are evaluated under
a lock). The caller casts its first batch, then sets up the shading tables (the worker waits
for them before shading) and allocates the full-size outputs (the worker waits for them before
writing). With the optional ``numba`` package the per-face work between the caster's calls
(ray origins, codes, shadow-ray origins, output planes), the per-face table rows and the
coverage test run as compiled kernels (:mod:`.kernels`), the numpy path's operations in the
same order; and where the embree caster calls Embree from those kernels (``caster.direct``,
:mod:`.embree_direct`) a per-face batch of the LEO case (orthographic camera, distant Sun,
shadows, one sample per pixel, whole tiles) runs as three compiled calls — origins and primary
hits; once the codes exist, shadow rays; once the rows and the outputs exist, the planes (so
the worker casts its shadow rays while the caller evaluates rows and allocates) — with the
same rays and the same results, bit for bit.

Sampling: ``samples = n`` gives an n×n stratified pattern per pixel (n = 1: the pixel centre).
``adaptive=True`` casts the pixel centre first and the n×n pattern only in *edge* pixels —
pixels whose centre sample differs from one of its 8 neighbours' in (polygon, lit/unlit,
hit/miss) — so interior pixels cost one ray; features thinner than the pixel spacing that no
centre sample sees are missed (use uniform sampling for those).

Fidelity (architecture.md "Model no more than a scene needs"):
* ``per_face`` evaluates the pBRDF once per lit, hit triangle with k_s and k_v taken at the
  triangle's centroid (exact for a directional Sun and an orthographic camera, where both are
  constant — then once per group of coplanar triangles of one material, or of triangles with
  bit-identical normal and material) and gathers by triangle (or group) index;
* ``per_sample`` evaluates it at every lit sample (near field: a lamp or a close perspective
  camera; and smooth shading, which interpolates per-corner normals);
* ``auto`` picks per_face when the angular spreads of k_s and k_v across the target — the
  half-angle its bounding sphere subtends from the light and from the camera (0 for a
  directional light / an orthographic camera) — are both <= ``fidelity_tolerance_deg``
  (default 0.005° ≈ 8.7e-5 rad: DOP errors of order 1e-4, S0 errors of order tan α/σ² ×
  spread; a 10 m target qualifies beyond ~57 km). The choice and the reason are recorded.

Visibility: a sample contributes only where the geometric normal faces both the camera and the
light (physics.md §1) and, with ``shadows=True``, its shadow ray reaches the light unblocked.
Shadow rays start ``1e-5 × scene diagonal`` off the surface (along the normal).

Mask = fraction of the pixel's samples that hit the target (lit or not). MaterialIndex and
FaceIndex (the scene's ``face_index``, i.e. the source polygon) come from the sample nearest the
pixel centre (the centre sample for odd n and in adaptive mode), −1 for background.

Memory: before anything is allocated the request is estimated (image and output buffers per
pixel, rays per batch, per-triangle tables: :func:`estimate_memory_bytes`) and refused with a
:class:`LeopolError` stating the need when it exceeds ``memory_limit_mb``.

For callers that render one scene many times (benchmarks, passes, the Mitsuba comparison):
build the caster once (:func:`~leopol_addon.imaging.raycast.make_caster`) and pass it as
``caster=``; the per-scene tables are cached on it, so later renders report ``build = 0``.
"""

from __future__ import annotations

import functools
import math
import os
import threading
import time
from concurrent.futures import ThreadPoolExecutor
from dataclasses import asdict, dataclass, field
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from .. import __version__
from ..errors import LeopolError
from ..optics.pbrdf import (
    PAPER_MODE,
    OneBetaTerms,
    PBRDFOptions,
    _check_constants,
    _stokes_unpolarized_trusted,
    one_beta_terms,
    pbrdf_stokes_unpolarized,
)
from . import kernels
from .camera import Camera, stratified_offsets
from .image import StokesImage
from .lights import DirectionalLight, PointLight
from .raycast import BACKENDS, RayCaster, make_caster
from .scene import SceneGeometry

Fidelity = Literal["auto", "per_face", "per_sample"]

#: Bytes per image pixel: the StokesImage (S float32 ×4, mask, two int32 index planes = 28)
#: plus the 14 float32 EXR channels (56).
BYTES_PER_PIXEL = 28 + 56
#: Side (pixels) of the tiles of the coverage test: rays are cast only in tiles touched by
#: some triangle's projected bounding box.
TILE = 8
#: Above this many triangles the coverage test bounds clusters of triangles, not each one.
MAX_CLUSTERS = 4096
#: With two threads, images of at least this many covered tiles go in two or more batches
#: (so that both threads have work); smaller ones in one. From twice as many on, in at least
#: four: the calling thread sets up the tables and outputs after its first batch, and smaller
#: batches let the worker take a larger share meanwhile (256²: ~0.1 ms of ~2.7 ms).
MIN_TILES_TO_SPLIT = 64
#: Bytes per ray in flight (origins, directions, hits, shading temporaries).
BYTES_PER_RAY = 200
#: Bytes per triangle (per-face tables, caster copy, acceleration structure).
BYTES_PER_TRIANGLE = 300
#: Per-face tables: one pBRDF call costs about as much as evaluating this many rows, so all
#: candidate rows are evaluated at once when there are fewer than this many per batch.
ROWS_PER_CALL = 1500


_POOL: ThreadPoolExecutor | None = None
_POOL_LOCK = threading.Lock()


def _worker_pool() -> ThreadPoolExecutor:
    """The renders' shared worker threads (created once: starting a thread per render would
    cost more than a small render's shading). Two, so that renders in different threads
    rarely wait for each other's worker."""
    global _POOL
    with _POOL_LOCK:
        if _POOL is None:
            _POOL = ThreadPoolExecutor(max_workers=2, thread_name_prefix="leopol-render")
        return _POOL


@functools.cache
def _offsets(n: int) -> NDArray[np.float64]:
    """:func:`stratified_offsets` of ``n``, read-only, made once per n."""
    off = stratified_offsets(n)
    off.setflags(write=False)
    return off


@functools.cache
def default_memory_limit_mb() -> float:
    """min(8 GiB, half the physical memory) in MiB (8 GiB where it cannot be read)."""
    try:
        phys = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES") / 2**20
    except (ValueError, OSError, AttributeError):
        return 8192.0
    return float(min(8192.0, 0.5 * phys))


@dataclass(frozen=True)
class RenderOptions:
    """Render settings (module docstring).

    samples: n for an n×n stratified pattern per pixel (>= 1); adaptive: n×n only in edge
    pixels; fidelity: "auto" | "per_face" | "per_sample"; fidelity_tolerance_deg: the spread
    below which auto picks per_face; shadows: cast shadow rays toward the light; pbrdf: model
    options (Smith shadowing, diffuse term); backend: caster for :func:`make_caster` when no
    caster is passed; smooth_shading: interpolate the scene's per-corner normals (forces
    per_sample; the geometric normal still decides visibility); memory_limit_mb: refuse larger
    requests (None: :func:`default_memory_limit_mb`); chunk_rays: rays per batch; pipeline:
    with a caster that releases the GIL (embree), process the batches in two threads, the
    calling one and a worker, each generating, casting, shading and writing whole batches
    (False: everything in the calling thread, as with BVHTree, which holds the GIL).
    """

    samples: int = 1
    adaptive: bool = False
    fidelity: Fidelity = "auto"
    fidelity_tolerance_deg: float = 0.005
    shadows: bool = True
    pbrdf: PBRDFOptions = PAPER_MODE
    backend: str = "auto"
    smooth_shading: bool = False
    memory_limit_mb: float | None = None
    chunk_rays: int = 1 << 15
    pipeline: bool = True

    def __post_init__(self) -> None:
        if int(self.samples) != self.samples or self.samples < 1:
            raise LeopolError(f"samples (per pixel side) must be a whole number >= 1 "
                              f"(got {self.samples})")
        if self.samples > 64:
            raise LeopolError(f"samples must be <= 64 per pixel side (got {self.samples})")
        if self.fidelity not in ("auto", "per_face", "per_sample"):
            raise LeopolError("fidelity must be 'auto', 'per_face' or 'per_sample' "
                              f"(got {self.fidelity!r})")
        if not (math.isfinite(self.fidelity_tolerance_deg) and self.fidelity_tolerance_deg >= 0):
            raise LeopolError(f"fidelity_tolerance_deg must be >= 0 (got "
                              f"{self.fidelity_tolerance_deg})")
        if self.backend not in BACKENDS:
            raise LeopolError(f"backend must be one of {', '.join(BACKENDS)} "
                              f"(got {self.backend!r})")
        if not isinstance(self.pbrdf, PBRDFOptions):
            raise LeopolError("pbrdf must be a PBRDFOptions")
        if self.memory_limit_mb is not None and not self.memory_limit_mb > 0:
            raise LeopolError(f"memory_limit_mb must be > 0 (got {self.memory_limit_mb})")
        if int(self.chunk_rays) != self.chunk_rays or self.chunk_rays < 1024:
            raise LeopolError(f"chunk_rays must be a whole number >= 1024 (got "
                              f"{self.chunk_rays})")


@dataclass
class RenderStats:
    """What the renderer did: fidelity and why, rays, the pixel window, timings (seconds).

    timings keys: ``build`` (caster and per-scene tables; 0 when a caster that already
    rendered this scene was passed in), ``raygen`` (window, coverage, primary
    and shadow ray generation), ``cast_primary``, ``cast_shadow`` (inside the caster),
    ``shade`` (pBRDF evaluation, gathering, accumulation, adaptive edge detection),
    ``output`` (assembling the StokesImage). ``window`` = (row0, row1, col0, col1), half-open;
    ``pixels_cast``: pixels of the first pass (those in covered tiles of the window).
    ``pipelined``: the batches ran in two threads (the stage times are sums over both, so
    they add up to more than ``wall_seconds``).
    """

    backend: str
    fidelity: str
    fidelity_reason: str
    k_s_spread_deg: float
    k_v_spread_deg: float
    samples: int
    adaptive: bool
    window: tuple[int, int, int, int]
    pixels_cast: int = 0
    rays_primary: int = 0
    rays_shadow: int = 0
    edge_pixels: int = 0
    faces_evaluated: int = 0
    pipelined: bool = False
    wall_seconds: float = 0.0
    timings: dict[str, float] = field(default_factory=dict)

    @property
    def rays_total(self) -> int:
        return self.rays_primary + self.rays_shadow

    @property
    def cast_seconds(self) -> float:
        return self.timings.get("cast_primary", 0.0) + self.timings.get("cast_shadow", 0.0)

    @property
    def total_seconds(self) -> float:
        """Wall time of the render (the stage times overlap when ``pipelined``)."""
        return self.wall_seconds or float(sum(self.timings.values()))

    def as_dict(self) -> dict[str, Any]:
        d = asdict(self)
        d["window"] = list(self.window)
        d["rays_total"] = self.rays_total
        d["total_seconds"] = self.total_seconds
        return d


def estimate_memory_bytes(camera: Camera, scene: SceneGeometry,
                          options: RenderOptions) -> int:
    """Peak memory (bytes) a render and its outputs need, estimated before allocation."""
    pixels = camera.width * camera.height
    in_flight = 2 if options.pipeline else 1  # batches in flight: one per thread
    return int(pixels * BYTES_PER_PIXEL + in_flight * options.chunk_rays * BYTES_PER_RAY
               + scene.n_triangles * BYTES_PER_TRIANGLE + (pixels * 16 if options.adaptive
                                                          else 0))


def _check_memory(camera: Camera, scene: SceneGeometry, options: RenderOptions) -> None:
    need = estimate_memory_bytes(camera, scene, options)
    limit_mb = options.memory_limit_mb or default_memory_limit_mb()
    if need > limit_mb * 2**20:
        raise LeopolError(
            f"a {camera.width}x{camera.height} render needs about {need / 1e9:.1f} GB "
            f"({BYTES_PER_PIXEL} bytes per pixel for the image and its outputs, plus rays and "
            f"per-face tables), more than the memory limit of {limit_mb / 1024:.1f} GiB "
            f"(RenderOptions.memory_limit_mb): render fewer pixels or raise the limit")


def _aabb_distance(p: NDArray, lo: NDArray, hi: NDArray) -> float:
    return float(np.linalg.norm(np.maximum(np.maximum(lo - p, 0.0), p - hi)))


# --------------------------------------------------------------------------- the renderer
def scene_bounds(scene: SceneGeometry) -> tuple[NDArray, NDArray]:
    """(min, max) corners of the used vertices (:meth:`SceneGeometry.bounds`)."""
    if scene.n_triangles == 0:
        raise LeopolError("the scene is empty: no triangles to render")
    return scene.bounds()


def _morton3(x: NDArray, y: NDArray, z: NDArray) -> NDArray:
    """Interleaved bits of three 10-bit unsigned integer arrays (Morton / Z order)."""
    def spread(v: NDArray) -> NDArray:
        v = v & np.uint64(0x3FF)
        v = (v | (v << np.uint64(16))) & np.uint64(0x030000FF)
        v = (v | (v << np.uint64(8))) & np.uint64(0x0300F00F)
        v = (v | (v << np.uint64(4))) & np.uint64(0x030C30C3)
        return (v | (v << np.uint64(2))) & np.uint64(0x09249249)
    return spread(x) | (spread(y) << np.uint64(1)) | (spread(z) << np.uint64(2))


class SceneTables:
    """Per-scene arrays the renderer needs whatever the camera and light: bounds, normals,
    lookup tables with a trailing "miss" entry (index −1), plane offsets in the caster's
    frame. Built once per caster (cached in ``caster.cache``), so repeated renders of one
    scene — benchmarks, passes, the Mitsuba comparison — do not redo O(T) work."""

    def __init__(self, scene: SceneGeometry, origin: NDArray) -> None:
        self.lo, self.hi = scene_bounds(scene)
        self.lo_list, self.hi_list = self.lo.tolist(), self.hi.tolist()
        self.center = 0.5 * (self.lo + self.hi)
        self.radius = max(0.5 * float(np.linalg.norm(self.hi - self.lo)), 1e-12)
        self.normals = scene.face_normals
        self.nondegenerate = bool(np.any(self.normals))
        # Every non-zero normal unit to 1e-12 (as the pBRDF's own check computes it): then
        # any set of rows passes that check unchanged, and the renderer may skip it.
        self.unit_normals = _unit_rows(self.normals, nonzero_only=True)
        self.eps = 1e-5 * 2.0 * self.radius  # shadow-ray offset, metres
        tri = scene.triangles
        self.corner_index = tuple(np.ascontiguousarray(tri[:, i]) for i in range(3))
        self.fidx_ext = np.append(scene.face_index, -1).astype(np.int32)
        self.midx_ext = np.append(scene.material_index, -1).astype(np.int32)
        mats = scene.materials
        self.mat_n = np.array([m.n for m in mats], dtype=float)
        self.mat_k = np.array([m.k for m in mats], dtype=float)
        self.mat_sigma = np.array([m.sigma for m in mats], dtype=float)
        self.mat_rho = np.array([m.diffuse_albedo for m in mats], dtype=float)
        self._constants_ok: bool | None = None
        v0 = scene.vertices[self.corner_index[0]] - origin
        # One 32-byte float32 row per triangle for the shadow-ray origins (a single gather):
        # unit normal (3), plane offset n·v0 in the caster's frame, eps·normal (3), padding.
        geo = np.zeros((len(tri), 8), np.float32)
        geo[:, :3] = self.normals
        geo[:, 3] = np.einsum("ij,ij->i", self.normals, v0)
        geo[:, 4:7] = self.eps * self.normals
        self.geo_rows = geo.view(np.dtype((np.void, 32))).reshape(-1)
        self._scene = scene
        self._centroids: NDArray | None = None
        self._groups: tuple[NDArray, NDArray, NDArray] | None = None
        self._group_ext: NDArray | None = None
        self._exact: tuple[NDArray, NDArray, NDArray] | None = None
        self.bound_points = self._bound_points(scene)

    @staticmethod
    def _bound_points(scene: SceneGeometry) -> NDArray:
        """Points (K, P, 3) whose projections bound the projected triangles, for the
        coverage test: the corners of each triangle (P = 3) up to :data:`MAX_CLUSTERS`
        triangles; beyond, the 8 corners of the bounding boxes of clusters of triangles that
        share an octree cell (Morton code prefix of their centroids), at most MAX_CLUSTERS."""
        c = scene.corners()
        n = len(c)
        if n <= MAX_CLUSTERS:
            return c
        cen = c.mean(axis=1)
        lo, hi = cen.min(axis=0), cen.max(axis=0)
        q = ((cen - lo) / np.where(hi > lo, hi - lo, 1.0) * 1023).astype(np.uint64)
        code = _morton3(q[:, 0], q[:, 1], q[:, 2])
        order = np.argsort(code, kind="stable")
        code = code[order]
        # Clusters = the cells of the finest octree level with at most MAX_CLUSTERS
        # non-empty cells (compact, unlike fixed-size runs of the Morton order).
        starts = np.zeros(1, np.int64)
        for level in range(1, 11):
            cell = code >> np.uint64(3 * (10 - level))
            s_l = np.flatnonzero(np.concatenate([[True], cell[1:] != cell[:-1]]))
            if len(s_l) > MAX_CLUSTERS:
                break
            starts = s_l
        tri_lo, tri_hi = c.min(axis=1)[order], c.max(axis=1)[order]
        box_lo = np.minimum.reduceat(tri_lo, starts, axis=0)
        box_hi = np.maximum.reduceat(tri_hi, starts, axis=0)
        sel = np.array([[i, j, k] for i in (0, 1) for j in (0, 1) for k in (0, 1)], bool)
        return np.where(sel[None], box_hi[:, None, :], box_lo[:, None, :])

    @property
    def centroids(self) -> NDArray:
        """(T, 3) triangle centroids, world metres."""
        if self._centroids is None:
            v = self._scene.vertices
            a, b, c = self.corner_index
            self._centroids = (v[a] + v[b] + v[c]) / 3.0
        return self._centroids

    @property
    def normal_groups(self) -> tuple[NDArray, NDArray, NDArray]:
        """Triangles grouped by (normal rounded to 1e-12, material): (group of each triangle
        (T,) int64, group normals (G, 3), group materials (G,)). Under a distant Sun and an
        orthographic camera all triangles of a group have the same Stokes vector."""
        if self._groups is None:
            key = np.column_stack([np.round(self.normals, 12),
                                   self._scene.material_index.astype(float)])
            uniq, inverse = np.unique(key, axis=0, return_inverse=True)
            self._groups = (inverse.reshape(-1), uniq[:, :3], uniq[:, 3].astype(np.int64))
        return self._groups

    @property
    def group_ext(self) -> NDArray[np.int32]:
        """(T + 1,) int32 group of each triangle (:attr:`normal_groups`), then G for index −1
        (a miss), so that ``group_ext[triangle]`` maps caster output to group rows."""
        if self._group_ext is None:
            gid, g_normals, _ = self.normal_groups
            self._group_ext = np.append(gid, len(g_normals)).astype(np.int32)
        return self._group_ext

    @property
    def exact_groups(self) -> tuple[NDArray, NDArray, NDArray]:
        """Triangles grouped by bit-identical (normal, material): (group of each triangle then
        G for index −1, (T + 1,) int32; group normals (G, 3) (copies of a member's); group
        materials (G,)). Every input of a per-face evaluation under a distant Sun and
        an orthographic camera is then bitwise the same across a group, so one evaluation
        per group gives exactly the per-triangle values. O(T log T) once per scene."""
        if self._exact is None:
            T = len(self.normals)
            key = np.empty((T, 4), np.int64)  # bit patterns: no -0.0 == 0.0 merging
            key[:, :3] = np.ascontiguousarray(self.normals, dtype=np.float64).view(np.int64)
            key[:, 3] = self._scene.material_index
            order = np.lexsort(key.T[::-1])
            k = key[order]
            start = np.ones(T, bool)
            start[1:] = np.any(k[1:] != k[:-1], axis=1)
            gid_sorted = np.cumsum(start) - 1
            gid = np.empty(T + 1, np.int32)
            gid[order] = gid_sorted
            gid[T] = int(gid_sorted[-1]) + 1
            rep = order[start]
            self._exact = (gid, self.normals[rep], self._scene.material_index[rep].astype(np.int64))
        return self._exact

    @property
    def constants_ok(self) -> bool:
        """Whether the materials' optical constants pass the pBRDF's input check (once)."""
        if self._constants_ok is None:
            try:
                _check_constants(self.mat_n, self.mat_k, self.mat_sigma, self.mat_rho)
                self._constants_ok = True
            except LeopolError:
                self._constants_ok = False
        return self._constants_ok

    @staticmethod
    def cached(scene: SceneGeometry, caster: RayCaster) -> SceneTables | None:
        tables = caster.cache.get("render_tables")
        return tables if tables is not None and tables._scene is scene else None

    @classmethod
    def of(cls, scene: SceneGeometry, caster: RayCaster) -> SceneTables:
        """The tables of ``scene``, cached on ``caster``."""
        tables = cls.cached(scene, caster)
        if tables is None:
            tables = cls(scene, caster.origin)
            caster.cache["render_tables"] = tables
        return tables


def _unit_rows(v: NDArray, nonzero_only: bool = False) -> bool:
    """True when every (non-zero, with ``nonzero_only``) row of the float64 (..., 3) array
    ``v`` has a norm within 1e-12 of 1, computed as the pBRDF's input check computes it (then
    it uses the rows as given)."""
    v = np.asarray(v, dtype=float)
    x, y, z = v[..., 0], v[..., 1], v[..., 2]
    norm = np.sqrt(x * x + y * y + z * z)
    if nonzero_only:
        norm = norm[norm != 0]
    return bool(np.all(np.isfinite(norm)) and np.all(np.abs(norm - 1.0) < 1e-12))


def _unit_row(v: NDArray) -> bool:
    """:func:`_unit_rows` of one float64 3-vector, in Python floats (the same IEEE
    operations, in the same order)."""
    x, y, z = np.asarray(v, dtype=float).reshape(3).tolist()
    norm = math.sqrt(x * x + y * y + z * z)
    return math.isfinite(norm) and abs(norm - 1.0) < 1e-12


def _dot3(v: NDArray, k: NDArray) -> NDArray:
    """(N,) v·k of float64 rows (N, 3) and one 3-vector, summed ((v0 k0 + v1 k1) + v2 k2) —
    as :func:`kernels.group_setup` does (a BLAS product may round differently)."""
    k0, k1, k2 = np.asarray(k, dtype=float).reshape(3).tolist()
    out = np.multiply(v[:, 0], k0)
    out += v[:, 1] * k1
    out += v[:, 2] * k2
    return out


def _stokes_basis1(y_cam: NDArray, k_v: NDArray) -> tuple[NDArray, NDArray]:
    """:meth:`Camera.stokes_basis` of one float64 k_v row as (1, 3) arrays, in Python floats
    (the same IEEE operations in the same order as its np.cross / np.linalg.norm: bitwise
    the same values, without the array calls' fixed cost)."""
    a0, a1, a2 = np.asarray(y_cam, dtype=float).reshape(3).tolist()
    b0, b1, b2 = np.asarray(k_v, dtype=float).reshape(3).tolist()
    x0, x1, x2 = a1 * b2 - a2 * b1, a2 * b0 - a0 * b2, a0 * b1 - a1 * b0
    norm = math.sqrt(x0 * x0 + x1 * x1 + x2 * x2)
    x0, x1, x2 = x0 / norm, x1 / norm, x2 / norm
    return (np.array([[x0, x1, x2]]),
            np.array([[b1 * x2 - b2 * x1, b2 * x0 - b0 * x2, b0 * x1 - b1 * x0]]))


def _tile_aligned(lo: int, hi: int, limit: int) -> tuple[int, int]:
    """Grow [lo, hi) to a whole number of tiles inside [0, limit) where the image allows."""
    n = -(-(hi - lo) // TILE) * TILE
    hi = min(lo + n, limit)
    return max(hi - n, 0), hi


def _box_bounds(u: NDArray, v: NDArray) -> NDArray:
    """Rows u min, u max, v min, v max (4, K) of K point sets (K, P), column by column over
    the P points (a reduction along a short axis is many times slower in numpy)."""
    box = np.empty((4, u.shape[0]))
    for row, a in ((0, u), (2, v)):
        lo, hi = box[row], box[row + 1]
        np.minimum(a[:, 0], a[:, 1], out=lo)
        np.maximum(a[:, 0], a[:, 1], out=hi)
        for k in range(2, a.shape[1]):
            np.minimum(lo, a[:, k], out=lo)
            np.maximum(hi, a[:, k], out=hi)
    return box


def _tile_view(a: NDArray, window: tuple[int, int, int, int]) -> NDArray:
    """(th, TILE, tw, TILE) view of the tile-aligned ``window`` (r0, r1, c0, c1) of a 2-D
    array (never a copy: setting ``shape`` raises if a view is impossible)."""
    r0, r1, c0, c1 = window
    v = a[r0:r1, c0:c1].view()
    v.shape = ((r1 - r0) // TILE, TILE, (c1 - c0) // TILE, TILE)
    return v


def _rows_cols(mask: NDArray[np.bool_]) -> tuple[NDArray, NDArray]:
    """(rows, cols) of the True entries of a 2-D mask, row-major (faster than np.nonzero)."""
    h, w = mask.shape
    rows = np.repeat(np.arange(h), np.count_nonzero(mask, axis=1))
    return rows, np.flatnonzero(mask) - rows * w


#: The (empty) row flags passed to a kernel that is not collecting rows.
_NO_ROWS = np.zeros(1, bool)
_TIMING_KEYS = ("build", "raygen", "cast_primary", "cast_shadow", "shade", "output")
_COUNT_KEYS = ("rays_primary", "rays_shadow", "pixels_cast", "faces_evaluated")


class _Tally:
    """One thread's stage times (seconds) and ray / pixel counts."""

    __slots__ = ("timings", "counts")

    def __init__(self) -> None:
        self.timings = dict.fromkeys(_TIMING_KEYS, 0.0)
        self.counts = dict.fromkeys(_COUNT_KEYS, 0)


class _Renderer:
    def __init__(self, scene: SceneGeometry, camera: Camera, light: DirectionalLight | PointLight,
                 options: RenderOptions, caster: RayCaster | None) -> None:
        self.scene, self.camera, self.light, self.opt = scene, camera, light, options
        # Stage times and counts per thread (summed at the end of run), table rows under a
        # lock: the batches may run in two threads (_process).
        self._tls = threading.local()
        self._tallies: list[_Tally] = []
        self._rows_lock = threading.Lock()
        self.kernel_rows = False  # rows by kernels.table_rows (set when used)
        self._validate_inputs()
        start = time.perf_counter()
        built = caster is None
        if caster is None:
            caster = make_caster(scene, options.backend)
        elif not caster.built_for(scene):
            raise LeopolError("the caster was built for another scene (pass the caster made "
                              "from this SceneGeometry)")
        self.caster = caster
        built |= SceneTables.cached(scene, caster) is None
        self.tab = SceneTables.of(scene, caster)
        # Building the caster and the per-scene tables; 0 when both came ready-made.
        self.timings["build"] = time.perf_counter() - start if built else 0.0
        t_a = time.perf_counter()
        self._validate_geometry()
        self.lo, self.hi = self.tab.lo, self.tab.hi
        self.center, self.radius, self.eps = self.tab.center, self.tab.radius, self.tab.eps
        self.window, self.cover = self._window_and_coverage()
        self.fidelity, self.reason, self.ks_spread, self.kv_spread = self._choose_fidelity()
        self.timings["raygen"] += time.perf_counter() - t_a
        self.stats = RenderStats(caster.name, self.fidelity, self.reason,
                                 math.degrees(self.ks_spread), math.degrees(self.kv_spread),
                                 options.samples, options.adaptive, self.window)
        self._prepare_rays()

    def _tally(self) -> _Tally:
        try:
            return self._tls.tally
        except AttributeError:
            tally = self._tls.tally = _Tally()
            self._tallies.append(tally)
            return tally

    @property
    def timings(self) -> dict[str, float]:
        """This thread's stage times (seconds)."""
        return self._tally().timings

    @property
    def counts(self) -> dict[str, int]:
        """This thread's ray and pixel counts."""
        return self._tally().counts

    # ------------------------------------------------------------------ checks and setup
    def _validate_inputs(self) -> None:
        scene, cam = self.scene, self.camera
        if not isinstance(scene, SceneGeometry):
            raise LeopolError("scene must be a SceneGeometry")
        if not isinstance(cam, Camera):
            raise LeopolError("no camera: camera must be a Camera")
        if not isinstance(self.light, DirectionalLight | PointLight):
            raise LeopolError("no light: light must be a DirectionalLight (the Sun) or a "
                              "PointLight")
        if scene.n_triangles == 0:
            raise LeopolError("the scene is empty: no triangles to render")
        _check_memory(cam, scene, self.opt)
        if self.opt.smooth_shading and scene.smooth_normals is None:
            raise LeopolError("smooth_shading needs the scene's smooth_normals (none given)")

    def _validate_geometry(self) -> None:
        cam, lo, hi = self.camera, self.tab.lo, self.tab.hi
        if not self.tab.nondegenerate:
            raise LeopolError("the scene is empty: all its triangles are degenerate (zero area)")
        if all(a <= p <= b for a, p, b in zip(self.tab.lo_list, cam.position.tolist(),
                                              self.tab.hi_list, strict=True)):
            raise LeopolError(
                f"the camera at {np.round(cam.position, 4).tolist()} m is inside the target's "
                f"bounding box {np.round(lo, 4).tolist()}..{np.round(hi, 4).tolist()} m: leopol "
                "renders the target from outside; move the camera out")
        if isinstance(self.light, PointLight) and np.all(self.light.position >= lo) and \
                np.all(self.light.position <= hi):
            raise LeopolError("the point light is inside the target's bounding box")

    def _window_and_coverage(self) -> tuple[tuple[int, int, int, int], NDArray | None]:
        """The pixel window (projected bounding box + 1 pixel) and, over it, the TILE×TILE
        pixel tiles touched by some triangle's projected bounding box (th, tw) bool: rays are
        cast only there. None when part of the target is behind a perspective camera (then
        every pixel of the image)."""
        cam = self.camera
        H, W = cam.height, cam.width
        pts = self.tab.bound_points  # (K, P, 3)
        fast = kernels.enabled()
        if cam.is_orthographic:
            # Camera.project's affine map as a (3, 3) matrix a and offsets: u, v in pixels,
            # minus the depth (exact to rounding; the tiles below keep 1e-6 px of slack).
            pix, sx, sy = cam._plane
            rot = cam.rotation
            a = rot * np.array([1.0 / pix, -1.0 / pix, 1.0])
            b = cam.position @ a
            off_u, off_v = 0.5 * W - sx - b[0], 0.5 * H + sy - b[1]
            if fast:  # projection and boxes in one compiled pass, the same sums
                box, dmin = kernels.project_bounds(pts, a, off_u, off_v)
            else:
                # ((x a0j + y a1j) + z a2j) column by column (explicit sums, not a BLAS
                # product, so that the kernel reproduces them).
                x, y, z = pts[..., 0], pts[..., 1], pts[..., 2]
                u, v, d = (x * a[0, j] + y * a[1, j] + z * a[2, j] for j in range(3))
                u += off_u
                v += off_v
                dmin = float(d.min())
                box = _box_bounds(u, v)
            if not dmin < b[2]:  # every point at depth >= 0 behind the camera
                raise LeopolError("the target is behind the camera")
        else:
            u, v, depth = (a.reshape(pts.shape[:2]) for a in cam.project(pts.reshape(-1, 3)))
            if not np.any(depth > 0):
                raise LeopolError("the target is behind the camera")
            if depth.min() <= 1e-9 * self.radius:
                return (0, H, 0, W), None  # part of it behind the camera: no projected box
            # Each bound's box: rows u min, u max, v min, v max.
            box = kernels.box_bounds(u, v) if fast else _box_bounds(u, v)
        c0 = max(int(math.floor(box[0].min())) - 1, 0)
        c1 = min(int(math.ceil(box[1].max())) + 1, W)
        r0 = max(int(math.floor(box[2].min())) - 1, 0)
        r1 = min(int(math.ceil(box[3].max())) + 1, H)
        if c0 >= c1 or r0 >= r1:
            raise LeopolError("the target is outside the camera's field of view (its projected "
                              "bounding box does not overlap the image)")
        r0, r1 = _tile_aligned(r0, r1, H)
        c0, c1 = _tile_aligned(c0, c1, W)
        h, w = r1 - r0, c1 - c0
        th, tw = -(-h // TILE), -(-w // TILE)
        # Pixel ranges (inclusive) of each box — samples lie strictly inside pixels; 1e-6 px
        # slack for rounding — as tile ranges [t0, t1) (floor(y)//TILE = floor(y/TILE); a
        # box overlaps the window where floor(max) >= window start and floor(min) < end),
        # painted onto the TILE×TILE-pixel tiles with a 2-D difference array.
        slack = 1e-6
        if fast:
            return (r0, r1, c0, c1), kernels.paint_tiles(box, c0, c1, r0, r1, th, tw, slack,
                                                         TILE)
        keep = (box[1] >= c0 - slack) & (box[0] < c1 + slack) & (box[3] >= r0 - slack) & \
            (box[2] < r1 + slack)
        rel = box if keep.all() else box[:, keep]  # all, unless the image clips the window
        for row, shift in enumerate((-slack - c0, slack - c0, -slack - r0, slack - r0)):
            rel[row] += shift
        rel *= 1.0 / TILE
        np.floor(rel, out=rel)
        np.maximum(rel, 0.0, out=rel)
        np.minimum(rel[:2], tw - 1, out=rel[:2])
        np.minimum(rel[2:], th - 1, out=rel[2:])
        # Corners of each tile range [t0, t1) as flat indices of the (th + 1, tw + 1) array
        # (small whole numbers: exact in float64).
        rel[1] += 1.0
        rel[3] += 1.0
        rel[2:] *= tw + 1
        size = (th + 1) * (tw + 1)
        plus = np.bincount(np.concatenate([rel[2] + rel[0], rel[3] + rel[1]]).astype(np.intp),
                           minlength=size)
        minus = np.bincount(np.concatenate([rel[2] + rel[1], rel[3] + rel[0]]).astype(np.intp),
                            minlength=size)
        count = (plus - minus).reshape(th + 1, tw + 1)
        np.cumsum(count, axis=0, out=count)
        np.cumsum(count, axis=1, out=count)
        return (r0, r1, c0, c1), count[:th, :tw] > 0

    def _choose_fidelity(self) -> tuple[str, str, float, float]:
        opt, cam = self.opt, self.camera
        ks = self.light.angular_spread(self.center, self.radius)
        if cam.is_orthographic:
            kv = 0.0
        else:
            dist = float(np.linalg.norm(cam.position - self.center))
            kv = math.pi if dist <= self.radius else math.asin(self.radius / dist)
        tol = math.radians(opt.fidelity_tolerance_deg)
        spread = (f"k_s spread {math.degrees(ks):.4g} deg "
                  f"({'directional light' if self.light.is_distant else 'point light'}), "
                  f"k_v spread {math.degrees(kv):.4g} deg "
                  f"({'orthographic' if cam.is_orthographic else 'perspective'} camera)")
        if opt.smooth_shading:
            if opt.fidelity == "per_face":
                raise LeopolError("smooth_shading needs fidelity 'per_sample' or 'auto'")
            return "per_sample", f"smooth shading (per-corner normals); {spread}", ks, kv
        if opt.fidelity != "auto":
            return opt.fidelity, f"set by the user; {spread}", ks, kv
        if ks <= tol and kv <= tol:
            return "per_face", (f"auto: {spread} <= tolerance {opt.fidelity_tolerance_deg:g} "
                                "deg"), ks, kv
        return "per_sample", (f"auto: {spread} > tolerance {opt.fidelity_tolerance_deg:g} deg"),\
            ks, kv

    def _prepare_rays(self) -> None:
        """Camera-dependent ray setup (the ray start) and the per-scene arrays in use."""
        cam, tab = self.camera, self.tab
        origin = self.caster.origin
        self.normals = tab.normals
        self.mat_n, self.mat_k = tab.mat_n, tab.mat_k
        self.mat_sigma, self.mat_rho = tab.mat_sigma, tab.mat_rho
        self.T = self.scene.n_triangles
        self.fidx_ext, self.midx_ext = tab.fidx_ext, tab.midx_ext
        self.x_cam, self.y_cam, self.z_cam = cam.axes
        if cam.is_orthographic:
            # Rays start a little before the target's nearest bounding-box corner.
            corners = np.array([[a, b, c] for a in (self.lo[0], self.hi[0])
                                for b in (self.lo[1], self.hi[1])
                                for c in (self.lo[2], self.hi[2])])
            depth = (cam.position - corners) @ self.z_cam
            self.t0 = max(0.0, float(depth.min()) - 0.01 * self.radius)
            self.base = cam.position - self.t0 * self.z_cam - origin
            self.dir32 = (-self.z_cam).astype(np.float32)
        else:
            dist = _aabb_distance(cam.position, self.lo, self.hi)
            # Far field: start rays near the target (float32 precision in the caster).
            self.t0 = max(0.0, dist - 0.01 * self.radius) if dist > 100 * self.radius else 0.0
            self.base = cam.position - origin
            self.dir32 = None
        self.base32 = self.base.astype(np.float32)

    def _prepare_tables(self) -> None:
        """Camera- and light-dependent shading setup (per face): candidate test and table.
        With two threads this runs once the calling thread has cast its first batch, while
        the worker casts its own (:meth:`_in_threads`)."""
        cam, tab = self.camera, self.tab
        if self.fidelity != "per_face":
            return
        # Shading tables are indexed by a per-ray *code*: the triangle (per-triangle tables) or
        # its (normal, material) group (``code_of[triangle]``); the last row (code −1) is a
        # miss or an unlit sample. Rows are evaluated for the codes of lit hits only
        # (lazily, batch by batch) or, when few rows are candidates, all at once
        # (:meth:`_evaluate_candidates`).
        self.code_of: NDArray | None = None
        self.table_complete = False
        self.defer = False  # single thread: rows of lit codes collected, evaluated once
        self._trusted: bool | None = None  # pBRDF inputs validated once (_inputs_trusted)
        self._basis1: tuple[NDArray, NDArray] | None = None  # the Stokes basis of one k_v
        self._terms: OneBetaTerms | bool | None = None  # the pBRDF's one-row terms
        if cam.is_orthographic and self.light.is_distant:
            if self._group_tables():
                return
            self._exact_group_tables()
            return
        # Per-triangle rows: normal, material, k_s, k_v, cos θi and irradiance of each.
        self.row_normals = self.normals
        self.row_mat = self.scene.material_index
        if cam.is_orthographic:
            self.row_kv = self.z_cam  # one row for all
            cosv = self.normals @ self.z_cam
            self.ndot_code = (-cosv).astype(np.float32)
        else:
            self.row_kv = cam.direction_to_camera(tab.centroids)
            cosv = np.einsum("ij,ij->i", self.normals, self.row_kv)
        if self.light.is_distant:
            ks = self.light.direction_to_light
            self.row_ks = ks
            self.row_e = self.light.irradiance
            self.row_cosi = self.normals @ ks
            self.ks32 = ks.astype(np.float32)
        else:
            self.row_ks, self.row_e, _ = self.light.illumination(tab.centroids)
            self.row_cosi = np.einsum("ij,ij->i", self.normals, self.row_ks)
        self._new_table(self.T, np.append((cosv > 0) & (self.row_cosi > 0), False))

    def _new_table(self, rows: int, cand_ext: NDArray) -> None:
        """An all-zero table of ``rows`` + 1 rows (the last: miss / unlit), none evaluated;
        ``cand_ext`` (rows + 1,): rows whose normal faces both the camera and the light,
        then False."""
        self.table32 = np.zeros((rows + 1, 4), np.float32)
        # The same memory as one complex128 per row: 1-D gathers are much faster.
        self.table_c = self.table32.view(np.complex128).reshape(-1)
        self.known = np.zeros(rows, bool)
        self.cand_ext = cand_ext

    def _exact_group_tables(self) -> None:
        """Distant Sun and orthographic camera, too few coplanar triangles for
        :meth:`_group_tables`: rows per group of bit-identical (normal, material)
        (:attr:`SceneTables.exact_groups`) — the same values as per-triangle rows, one
        evaluation per group, tables of G + 1 rows."""
        gid, g_normals, g_mat = self.tab.exact_groups
        ks = self.light.direction_to_light
        self.code_of = gid
        self.row_normals, self.row_mat = g_normals, g_mat
        self.row_kv, self.row_ks, self.row_e = self.z_cam, ks, self.light.irradiance
        self.ks32 = ks.astype(np.float32)
        g = len(g_normals)
        if kernels.enabled():  # one compiled pass over the G normals, the same sums
            self.row_cosi, self.ndot_code, cand_ext = kernels.group_setup(g_normals,
                                                                          self.z_cam, ks)
            self._new_table(g, cand_ext)
            return
        # n·k as ((n0 k0 + n1 k1) + n2 k2), column by column (as the kernel sums them).
        cosv = _dot3(g_normals, self.z_cam)
        self.row_cosi = _dot3(g_normals, ks)
        self.ndot_code = (-cosv).astype(np.float32)
        self._new_table(g, np.append((cosv > 0) & (self.row_cosi > 0), False))

    def _evaluate_candidates(self, batches: int) -> None:
        """Evaluate every candidate row now when that costs less than the lazy evaluation's
        per-batch calls and bookkeeping would (each pBRDF call costs about as much as
        :data:`ROWS_PER_CALL` rows): at most that many rows per batch."""
        if self.fidelity != "per_face" or self.table_complete:
            return
        cand = np.flatnonzero(self.cand_ext[:-1])
        if len(cand) <= max(batches, 1) * ROWS_PER_CALL:
            self._evaluate_rows(cand)
            self.table_complete = True

    def _group_tables(self) -> bool:
        """Distant Sun and orthographic camera: k_s and k_v are the same everywhere, so the
        Stokes vector depends on (normal, material) only. When the mesh has many coplanar
        triangles (subdivided or flat-shaded: at most T/4 groups) evaluate each group once
        and expand the tables by triangle; else False (per-triangle tables, lazily)."""
        T = self.T
        _, g_normals, g_mat = self.tab.normal_groups
        g = len(g_normals)
        if g > T // 4:
            return False
        cam, ks, kv = self.camera, self.light.direction_to_light, self.z_cam
        self.counts["faces_evaluated"] += g
        cosv = g_normals @ kv
        cosi = g_normals @ ks
        cand = (cosv > 0) & (cosi > 0)  # false for degenerate triangles (zero normal)
        g_normals = np.where(np.any(g_normals, axis=1)[:, None], g_normals, [0.0, 0.0, 1.0])
        s = pbrdf_stokes_unpolarized(
            np.broadcast_to(ks, (g, 3)), np.broadcast_to(kv, (g, 3)), g_normals,
            self.mat_n[g_mat], self.mat_k[g_mat], self.mat_sigma[g_mat],
            diffuse_albedo=self.mat_rho[g_mat], options=self.opt.pbrdf,
            out_basis=tuple(np.broadcast_to(b, (g, 3)) for b in cam.stokes_basis(kv[None])))
        g_table = np.zeros((g + 1, 4), np.float32)  # row g: miss / unlit
        g_table[:g] = s * np.where(cand, cosi * self.light.irradiance, 0.0)[:, None]
        # Tables per group (G + 1 rows, cache-resident), reached through code_of[triangle].
        self.code_of = self.tab.group_ext
        self.table32 = g_table
        self.table_c = g_table.view(np.complex128).reshape(-1)
        self.cand_ext = np.append(cand, False)
        self.ndot_code = (-cosv).astype(np.float32)
        self.ks32 = ks.astype(np.float32)
        self.table_complete = True
        return True

    # ------------------------------------------------------------------ rays
    def _luts(self, off: NDArray, size: tuple[int, int] | None = None):
        """Per-column and per-row parts of the rays for sub-pixel offsets (s, 2) over the
        window (or ``size`` = (rows, cols) from its corner, for whole tiles): orthographic
        origins X (w, s, 3) + Y (h, s, 3); perspective plane coordinates x (w, s), y (h, s)."""
        r0, r1, c0, c1 = self.window
        h, w = size or (r1 - r0, c1 - c0)
        cam = self.camera
        x, _ = cam.plane_coordinates(np.arange(c0, c0 + w)[:, None] + off[None, :, 0], 0.0)
        _, y = cam.plane_coordinates(0.0, np.arange(r0, r0 + h)[:, None] + off[None, :, 1])
        if cam.is_orthographic:
            return ((x[..., None] * self.x_cam).astype(np.float32),
                    (self.base + y[..., None] * self.y_cam).astype(np.float32), len(off))
        return x.astype(np.float32), y.astype(np.float32), len(off)

    def _directions(self, xs: NDArray, ys: NDArray) -> NDArray:
        """Unit float32 directions (n, 3) of perspective view-plane coordinates (n,)."""
        inv = 1.0 / np.sqrt(xs * xs + ys * ys + np.float32(1.0))
        d = np.empty((len(xs), 3), np.float32)
        xc, yc, zc = (a.astype(np.float32) for a in (self.x_cam, self.y_cam, self.z_cam))
        for i in range(3):
            d[:, i] = (xs * xc[i] + ys * yc[i] - zc[i]) * inv
        return d

    def _origins(self, d: NDArray) -> NDArray:
        if self.t0 > 0:
            return self.base32 + np.float32(self.t0) * d
        return np.broadcast_to(self.base32, d.shape)

    def _rays(self, pr: NDArray, pc: NDArray, luts) -> tuple[NDArray, NDArray]:
        """Relative float32 origins and directions (P·s, 3), pixel-major, for window pixels
        (pr, pc)."""
        xl, yl, s = luts
        n = len(pr) * s
        if self.camera.is_orthographic:
            o = np.take(xl, pc, axis=0)
            o += np.take(yl, pr, axis=0)
            return o.reshape(n, 3), np.broadcast_to(self.dir32, (n, 3))
        d = self._directions(np.take(xl, pc, axis=0).reshape(n),
                             np.take(yl, pr, axis=0).reshape(n))
        return self._origins(d), d

    def _tile_luts(self, off: NDArray, th: int, tw: int):
        """:meth:`_luts` over whole tiles from the window's corner, laid out for
        :meth:`_tile_rays`: orthographic (X (tw, TILE·s·3) per tile column, Y (th, TILE,
        TILE·s·3) per tile row, repeated over the tile's columns, so that one add with a long
        inner loop makes a tile's origins); perspective as :meth:`_luts`."""
        xl, yl, s = self._luts(off, (th * TILE, tw * TILE))
        if not self.camera.is_orthographic:
            return xl, yl, s
        yrep = np.repeat(yl.reshape(th * TILE, 1, s * 3), TILE, axis=1)
        return xl.reshape(tw, TILE * s * 3), yrep.reshape(th, TILE, TILE * s * 3), s

    def _tile_rays(self, tr: NDArray, tc: NDArray, luts) -> tuple[NDArray, NDArray]:
        """Rays of whole tiles (tile rows tr, tile columns tc): (Nt·TILE²·s, 3), tile-major,
        row-major inside a tile, pixel-major over samples."""
        xl, yl, s = luts
        nt = len(tr)
        n = nt * TILE * TILE * s
        if self.camera.is_orthographic:
            o = np.take(yl, tr, axis=0)  # (Nt, TILE, TILE·s·3)
            o += np.take(xl, tc, axis=0)[:, None, :]
            return o.reshape(n, 3), np.broadcast_to(self.dir32, (n, 3))
        xt = np.take(xl.reshape(-1, TILE, s), tc, axis=0)
        yt = np.take(yl.reshape(-1, TILE, s), tr, axis=0)
        xs, ys = np.broadcast_arrays(xt[:, None, :, :], yt[:, :, None, :])
        d = self._directions(xs.reshape(n), ys.reshape(n))
        return self._origins(d), d

    def _tile_rays_compiled(self, tr: NDArray, tc: NDArray, luts) -> tuple[NDArray, NDArray]:
        """:meth:`_tile_rays` for an orthographic camera at one sample per pixel, by
        :func:`kernels.tile_origins` from the window's per-column and per-row origin parts
        (``luts``: X (tw·TILE, 3), Y (th·TILE, 3))."""
        o = kernels.tile_origins(tr, tc, luts[0], luts[1], TILE)
        return o, np.broadcast_to(self.dir32, o.shape)

    def _cast(self, make_rays, *args):
        """Generate rays (``make_rays(*args)``) and cast them: (o, d, tri, t, seconds
        generating, seconds casting). Touches no shared state, so it can run in a worker
        thread while the previous batch is shaded."""
        t_a = time.perf_counter()
        o, d = make_rays(*args)
        t_b = time.perf_counter()
        tri, t = self.caster.cast_raw(o, d, need_t=self.fidelity == "per_sample")
        return o, d, tri, t, t_b - t_a, time.perf_counter() - t_b

    def _shade(self, cast) -> tuple[NDArray, NDArray, NDArray]:
        """Shade one cast batch: returns (tri (R,), values (R,) complex128 views of float32
        Stokes quadruples, lit (R,))."""
        o, d, tri, t, t_gen, t_cast = cast
        self.timings["raygen"] += t_gen
        self.timings["cast_primary"] += t_cast
        self.counts["rays_primary"] += len(o)
        if self.fidelity == "per_face":
            values, lit = self._shade_per_face(o, d, tri)
        else:
            values, lit = self._shade_per_sample(o, d, tri, t)
        return tri, values, lit

    def _pipelines(self, batches: int) -> bool:
        """Whether :meth:`_process` runs ``batches`` batches in two threads."""
        return bool(self.opt.pipeline and getattr(self.caster, "releases_gil", False)
                    and batches > 1)

    def _process(self, make_rays, arg_list: list[tuple], consume, before=None,
                 then=None) -> None:
        """Generate, cast and shade the batch of each argument tuple and hand it to
        ``consume(args, (tri, values, lit))`` — in two threads when :meth:`_pipelines`
        (``consume`` must then write disjoint outputs). ``before()`` runs once before the
        first batch is shaded, ``then()`` after it, before the first batch is consumed (in two
        threads: while the worker casts or shades its first batch, :meth:`_in_threads`)."""

        def step(args, wait) -> None:
            cast = self._cast(make_rays, *args)
            if wait():
                shaded = self._shade(cast)
                if wait(True):
                    consume(args, shaded)

        self._in_threads(arg_list, step, before, then)

    def _in_threads(self, items: list, step, before=None, then=None) -> None:
        """``step(item, wait)`` for each item; ``wait()`` blocks until ``before()`` has run,
        ``wait(True)`` until ``then()`` has run too; both return False once the render has
        failed. With a GIL-releasing caster (embree; numpy's array operations release the GIL
        too) two threads — this one and a worker — take the items in turn, each running the
        whole step on its own; this thread runs ``before()`` and ``then()`` at its first
        ``wait()`` (after the cast of its first batch, so that the worker, woken meanwhile, is
        not kept waiting for the GIL), and the worker may go on once ``before()`` is done."""
        if not self._pipelines(len(items)):
            for fn in (before, then):
                if fn is not None:
                    fn()
            for item in items:
                step(item, lambda full=False: True)
            return
        self.stats.pipelined = True
        queue = iter(items)
        take = threading.Lock()
        ready = threading.Event()  # set once before() has run
        done = threading.Event()  # set once then() has run too
        failed = threading.Event()
        caller = threading.get_ident()
        if before is None and then is None:
            ready.set()
            done.set()

        def run_setup() -> None:  # in this (the calling) thread only
            if not done.is_set():
                if not ready.is_set():
                    if before is not None:
                        before()
                    ready.set()
                if then is not None:
                    then()
                done.set()

        def wait(full: bool = False) -> bool:
            if threading.get_ident() == caller:
                run_setup()
            (done if full else ready).wait()
            return not failed.is_set()

        def work() -> None:
            try:
                while not failed.is_set():
                    with take:
                        item = next(queue, None)
                    if item is None:
                        return
                    step(item, wait)
            except BaseException:
                failed.set()
                raise

        other = _worker_pool().submit(work)
        try:
            work()
            run_setup()  # when this thread took no item
        except BaseException:
            failed.set()
            ready.set()
            done.set()
            other.exception()  # wait for the worker; this thread's error is reported
            raise
        other.result()

    def _occluded(self, so: NDArray, ks: NDArray, tmax) -> NDArray[np.bool_]:
        t_a = time.perf_counter()
        blocked = self.caster.occluded_raw(so, ks, tmax)
        self.timings["cast_shadow"] += time.perf_counter() - t_a
        self.counts["rays_shadow"] += len(so)
        return blocked

    # ------------------------------------------------------------------ shading
    def _shade_per_face(self, o: NDArray, d: NDArray, tri: NDArray):
        t_a = time.perf_counter()
        if self.kernel_prep:
            # One compiled pass: codes, candidate hits and their shadow origins (kernels).
            code, idx, so = kernels.shadow_prep(tri, self.code_of, self.cand_ext, o,
                                                self.geo32, self.ndot_code, self.dir32)
            cand = None
        else:
            code = tri if self.code_of is None else np.take(self.code_of, tri)
            cand = np.take(self.cand_ext, code)
            idx = np.flatnonzero(cand)
        if len(idx):
            lit_idx = idx
            if self.opt.shadows:
                t_s = time.perf_counter()
                if not self.kernel_prep:
                    so = self._shadow_origins(o, d, idx, np.take(tri, idx),
                                              None if code is tri else code)
                if self.light.is_distant:
                    ks = np.broadcast_to(self.ks32, so.shape)
                    tmax = np.inf
                else:
                    ks64, _, dist = self.light.illumination(so + self.caster.origin)
                    ks = ks64.astype(np.float32)
                    tmax = np.maximum(dist - 2.0 * self.eps, 0.0)
                self.timings["raygen"] += time.perf_counter() - t_s
                self.timings["shade"] += t_s - t_a
                blocked = self._occluded(so, ks, tmax)
                t_a = time.perf_counter()
                blocked_idx = idx[blocked]
                if len(blocked_idx):
                    if code is tri:
                        code = tri.copy()
                    code[blocked_idx] = -1  # the table's last row: unlit
                    lit_idx = idx[~blocked]
            if self.defer:
                self.wanted[np.take(code, lit_idx)] = True
            elif not self.table_complete:
                self._ensure_rows(np.take(code, lit_idx))
        # Deferred (run) or written by a kernel: the codes stand in for the values.
        values = code if self.defer or self.kernel_write else np.take(self.table_c, code)
        lit = (cand & (code >= 0)) if self.need_lit else None
        self.timings["shade"] += time.perf_counter() - t_a
        return values, lit

    def _shadow_origins(self, o: NDArray, d: NDArray, idx: NDArray, ti: NDArray,
                        code: NDArray) -> NDArray:
        """float32 (k, 3) shadow-ray origins of the primary rays ``idx`` (hitting triangles
        ``ti``): the hit point from the triangle's plane (t is not asked of the caster), moved
        ``eps`` along the normal. Column by column, from one gather of the triangles' rows."""
        oi = np.take(o, idx, axis=0) if o.strides[0] else o[:1]
        g = np.take(self.tab.geo_rows, ti).view(np.float32).reshape(-1, 8)
        if self.camera.is_orthographic:
            di = self.dir32
            ndot = np.take(self.ndot_code, ti if code is None else np.take(code, idx))
        else:
            di = np.take(d, idx, axis=0)
            ndot = np.einsum("ij,ij->i", g[:, :3], di)
        dot = g[:, 0] * oi[:, 0]
        dot += g[:, 1] * oi[:, 1]
        dot += g[:, 2] * oi[:, 2]
        t = np.subtract(g[:, 3], dot, out=dot)
        t /= ndot
        so = np.empty((len(idx), 3), np.float32)
        for j in range(3):
            c = so[:, j]
            np.multiply(t, di[j] if di.ndim == 1 else di[:, j], out=c)
            c += oi[:, j]
            c += g[:, 4 + j]
        return so

    def _ensure_rows(self, codes: NDArray) -> None:
        """Evaluate the table rows of ``codes`` (codes of lit hits) not evaluated before.
        Thread-safe: a row is marked known only once it is written."""
        c = codes[~np.take(self.known, codes)]
        if not len(c):
            return
        with self._rows_lock:
            c = c[~np.take(self.known, c)]  # rows another thread evaluated meanwhile
            if not len(c):
                return
            if len(c) * 16 > len(self.known):
                seen = np.zeros(len(self.known), bool)
                seen[c] = True
                new = np.flatnonzero(seen)
            else:
                new = np.unique(c)
            self._evaluate_rows(new)

    def _inputs_trusted(self) -> bool:
        """Whether the per-face rows may skip the pBRDF's per-call input validation: a k_s and
        k_v common to all rows, unit to 1e-12, unit normals (:attr:`SceneTables.unit_normals`)
        and materials whose constants pass the model's check — exactly the conditions under
        which the public function would use the inputs as given (so the results are bitwise
        the same). Else (or when a check fails, which the public call then reports) False."""
        if self._trusted is None:
            ok = (self.row_ks.ndim == 1 and self.row_kv.ndim == 1 and self.tab.unit_normals
                  and _unit_row(self.row_ks) and _unit_row(self.row_kv)
                  and self.tab.constants_ok)
            self._trusted = bool(ok)
        return self._trusted

    def _evaluate_rows(self, new: NDArray) -> None:
        """Table rows ``new``: pBRDF Stokes vector × cos θi × E of each row (then marked
        known)."""
        self.counts["faces_evaluated"] += len(new)
        if not len(new):
            return

        def rows(a: NDArray) -> NDArray:
            # A direction common to all rows goes in as one (1, 3) row: the model then
            # validates it (and a constant basis) once; it broadcasts to the same values.
            return a[None] if a.ndim == 1 else a[new]

        kv = rows(self.row_kv)
        if self.row_kv.ndim == 1:
            if self._basis1 is None:
                self._basis1 = _stokes_basis1(self.camera.rotation[:, 1], self.row_kv)
            basis = self._basis1
        else:
            basis = self.camera.stokes_basis(kv)
        trusted = self._inputs_trusted()
        if trusted and self._terms is None:
            # One k_s and one k_v (_inputs_trusted): the pBRDF's one-row terms once per render.
            self._terms = one_beta_terms(self.row_ks, self.row_kv, basis[0], self.mat_n,
                                         self.mat_k) or False
        if trusted and self._terms:
            if np.ndim(self.row_e) == 0 and kernels.enabled():
                # The rows in one compiled pass (pbrdf._stokes_one_beta's steps).
                self.kernel_rows = True
                kernels.table_rows(new, self.row_normals, self.row_mat, self.mat_sigma,
                                   self.mat_rho, self._terms,
                                   self.opt.pbrdf.shadowing == "smith", self.opt.pbrdf.diffuse,
                                   self.row_cosi, self.row_e, self.table32, self.known)
                return
        mi = self.row_mat[new]
        e = self.row_e if np.ndim(self.row_e) == 0 else self.row_e[new]
        if trusted:
            # Validated once per render (_inputs_trusted): no per-call checks.
            s = _stokes_unpolarized_trusted(
                rows(self.row_ks), kv, self.row_normals[new], self.mat_n, self.mat_k,
                self.mat_sigma[mi], self.mat_rho[mi], self.opt.pbrdf, basis, nk_index=mi,
                terms=self._terms or None)
        else:
            s = pbrdf_stokes_unpolarized(
                rows(self.row_ks), kv, self.row_normals[new], self.mat_n[mi], self.mat_k[mi],
                self.mat_sigma[mi], diffuse_albedo=self.mat_rho[mi], options=self.opt.pbrdf,
                out_basis=basis)
        # float64 products rounded to float32 once, scattered as 16-byte rows.
        rows32 = np.multiply(s, (self.row_cosi[new] * e)[:, None]).astype(np.float32, order="C")
        self.table_c[new] = rows32.view(np.complex128).reshape(-1)
        self.known[new] = True

    def _shade_per_sample(self, o: NDArray, d: NDArray, tri: NDArray, t: NDArray):
        t_a = time.perf_counter()
        hidx = np.flatnonzero(tri >= 0)
        ht = tri[hidx]
        dd = (d[hidx] if d.strides[0] else np.broadcast_to(d[0], (len(hidx), 3))).astype(float)
        p = o[hidx].astype(float) + np.asarray(t, dtype=float)[hidx, None] * dd
        kv = -dd
        geo_n = self.normals[ht]
        cos_v = np.einsum("ij,ij->i", geo_n, kv)
        ks, e, dist = self.light.illumination(p + self.caster.origin)
        cos_i = np.einsum("ij,ij->i", geo_n, ks)
        ok = (cos_v > 0) & (cos_i > 0)
        if self.opt.shadows and np.any(ok):
            sel = np.flatnonzero(ok)
            so = (p[sel] + self.eps * geo_n[sel]).astype(np.float32)
            tmax = np.inf if self.light.is_distant else np.maximum(dist[sel] - 2 * self.eps, 0)
            self.timings["shade"] += time.perf_counter() - t_a
            blocked = self._occluded(so, np.ascontiguousarray(ks[sel], dtype=np.float32), tmax)
            t_a = time.perf_counter()
            ok[sel[blocked]] = False
        sel = np.flatnonzero(ok)
        values = np.zeros((len(tri), 4), np.float32)
        if len(sel):
            st = ht[sel]
            mi = self.scene.material_index[st]
            shade_n = geo_n[sel]
            cos_shade = cos_i[sel]
            if self.opt.smooth_shading:
                # The shading normal drives the BRDF and the cosine; the geometric normal
                # decided visibility above.
                shade_n = self._smooth_normals(st, p[sel])
                cos_shade = np.maximum(np.einsum("ij,ij->i", shade_n, ks[sel]), 0.0)
            basis = self.camera.stokes_basis(kv[sel])
            s = pbrdf_stokes_unpolarized(
                ks[sel], kv[sel], shade_n, self.mat_n[mi], self.mat_k[mi], self.mat_sigma[mi],
                diffuse_albedo=self.mat_rho[mi], options=self.opt.pbrdf, out_basis=basis)
            values[hidx[sel]] = s * (cos_shade * e[sel])[:, None]
        lit = np.zeros(len(tri), bool)
        lit[hidx[sel]] = True
        self.timings["shade"] += time.perf_counter() - t_a
        return values.view(np.complex128).reshape(-1), lit

    def _smooth_normals(self, tris: NDArray, p_local: NDArray) -> NDArray:
        """Barycentric interpolation of the per-corner normals at local hit points."""
        c = self.scene.corners()[tris] - self.caster.origin
        e1, e2 = c[:, 1] - c[:, 0], c[:, 2] - c[:, 0]
        w = p_local - c[:, 0]
        d11 = np.einsum("ij,ij->i", e1, e1)
        d12 = np.einsum("ij,ij->i", e1, e2)
        d22 = np.einsum("ij,ij->i", e2, e2)
        w1 = np.einsum("ij,ij->i", w, e1)
        w2 = np.einsum("ij,ij->i", w, e2)
        den = d11 * d22 - d12 * d12
        den = np.where(den != 0, den, 1.0)
        b1 = (d22 * w1 - d12 * w2) / den
        b2 = (d11 * w2 - d12 * w1) / den
        sn = self.scene.smooth_normals[tris]  # type: ignore[index]
        n = (1 - b1 - b2)[:, None] * sn[:, 0] + b1[:, None] * sn[:, 1] + b2[:, None] * sn[:, 2]
        norm = np.linalg.norm(n, axis=1, keepdims=True)
        return np.where(norm > 0, n / np.where(norm > 0, norm, 1.0), self.normals[tris])

    # ------------------------------------------------------------------ passes
    def run(self) -> StokesImage:
        opt = self.opt
        r0, r1, c0, c1 = self.window
        h, w = r1 - r0, c1 - c0
        t_a = time.perf_counter()
        n = opt.samples
        adaptive = opt.adaptive and n > 1
        self.need_lit = adaptive
        uniform_off = _offsets(n)
        first_off = _offsets(1) if adaptive else uniform_off
        s = len(first_off)
        centre = 0 if adaptive else (n // 2) * n + n // 2
        keys = np.zeros(h * w, np.int32) if adaptive else None
        tiles = self.cover if self.cover is not None else \
            np.ones((-(-h // TILE), -(-w // TILE)), bool)
        th, tw = tiles.shape
        tr_all, tc_all = np.nonzero(tiles)
        partial = th * TILE != h or tw * TILE != w
        # Orthographic, one sample per pixel: a tile's origins by a compiled pass from the
        # per-column and per-row parts (the same float32 sums as _tile_rays).
        kernel_rays = kernels.enabled() and self.camera.is_orthographic and s == 1
        if kernel_rays:  # (the per-column and per-row parts in one compiled pass)
            xl, yl = kernels.ortho_luts(c0, r0, tw * TILE, th * TILE, self.camera.width,
                                        self.camera.height, self.camera._plane,
                                        first_off[0], self.x_cam, self.y_cam, self.base)
            luts = (xl, yl, s)
        else:
            luts = self._tile_luts(first_off, th, tw)
        out: dict[str, NDArray] = {}
        views: list[NDArray] = []
        # Compiled kernels (numba, when installed) for the per-face LEO case: codes and
        # shadow origins in one pass (orthographic camera, distant light, grouped tables,
        # shadows, no adaptive keys), and the planes of whole tiles in one pass.
        per_face = self.fidelity == "per_face"
        # (Orthographic camera and distant light: rows per group, _prepare_tables.)
        self.kernel_prep = bool(
            kernels.enabled() and per_face and self.camera.is_orthographic
            and self.light.is_distant and opt.shadows and not self.need_lit)
        self.kernel_write = bool(kernels.enabled() and per_face and s == 1 and not partial
                                 and keys is None)
        if self.kernel_prep:
            self.geo32 = self.tab.geo_rows.view(np.float32).reshape(-1, 8)
        # ... and with Embree called from the kernels (caster.direct), a batch in two compiled
        # calls: its origins and primary hits; then codes, shadow rays and planes.
        direct = getattr(self.caster, "direct", None)
        fused = self.kernel_fused = bool(self.kernel_prep and self.kernel_write and kernel_rays
                                         and direct is not None
                                         and kernels.embree_batches_enabled())

        def allocate() -> None:
            self._allocate_outputs(out)
            if not partial:
                views.extend(_tile_view(out[k], self.window) for k in ("s_c", "mask", "mat",
                                                                        "face"))
                if keys is not None:
                    views.append(keys.reshape(th, TILE, tw, TILE))

        per = max(1, opt.chunk_rays // (TILE * TILE * s))
        if len(tr_all) >= MIN_TILES_TO_SPLIT and self._pipelines(2):
            # Two threads: an even number of batches (at least two; four from 2 ×
            # MIN_TILES_TO_SPLIT tiles on), so that neither thread is left with the last batch
            # alone.
            nb = max(-(-len(tr_all) // per), 4 if len(tr_all) >= 2 * MIN_TILES_TO_SPLIT else 2)
            per = -(-len(tr_all) // (nb + nb % 2))
        jobs = [(tr_all[a:a + per], tc_all[a:a + per], luts) for a in range(0, len(tr_all), per)]
        self.timings["raygen"] += time.perf_counter() - t_a
        deferred: list[tuple] | None = None

        def tables() -> None:
            """The per-face codes and candidate flags (all a batch's shadow rays need)."""
            t_a = time.perf_counter()
            self._prepare_tables()
            self.timings["shade"] += time.perf_counter() - t_a

        def rows() -> None:
            """The candidate rows now, or how the others will be evaluated."""
            nonlocal deferred
            t_a = time.perf_counter()
            self._evaluate_candidates(len(jobs))
            # Per-face rows still to evaluate, one sample per pixel: collect the codes of lit
            # hits over all batches (threads only ever set flags) and evaluate their rows in
            # one pBRDF call (one call's fixed cost instead of one per batch); the batches are
            # written afterwards.
            if per_face and not self.table_complete and s == 1 and (len(jobs) > 1 or fused):
                self.defer, deferred = True, []
                self.wanted = np.zeros(len(self.known), bool)
            self.timings["shade"] += time.perf_counter() - t_a

        def setup() -> None:
            """Shading tables and candidate rows: before any batch is shaded (with two
            threads, while the worker casts its first batch)."""
            tables()
            rows()

        def rows_and_outputs() -> None:
            rows()
            allocate()

        def write(tr, tc, tri, values, lit) -> None:
            """The batch's planes; its Stokes values later (write_values) when None."""
            P = len(tr) * TILE * TILE
            # The hit fraction as float32 before the scatter (a casting scatter costs ~5x).
            if s == 1:
                hit, ct, clit = (tri >= 0).astype(np.float32), tri, lit
            else:
                values = values.view(np.float32).reshape(P, s, 4).mean(axis=1).view(
                    np.complex128).reshape(-1)
                hit = (tri >= 0).reshape(P, s).mean(axis=1).astype(np.float32)
                ct = tri.reshape(P, s)[:, centre]
                clit = lit.reshape(P, s)[:, centre] if lit is not None else None
            face_v = np.take(self.fidx_ext, ct)
            if not partial:
                # Whole tiles straight into (tile row, row, tile column, column) views of the
                # window: misses write the background values, no index arrays.
                shape = (len(tr), TILE, TILE)
                if values is not None:
                    views[0][tr, :, tc] = values.reshape(shape)
                views[1][tr, :, tc] = hit.reshape(shape)
                views[2][tr, :, tc] = np.take(self.midx_ext, ct).reshape(shape)
                views[3][tr, :, tc] = face_v.reshape(shape)
                if keys is not None:
                    views[4][tr, :, tc] = ((face_v + 1) * 2 + clit).reshape(shape)
                self.counts["pixels_cast"] += P
            else:  # tiles overhanging the image border: flat indices of the pixels inside
                self._write_flat(out, tr, tc, values, hit, ct, face_v, clit, keys)

        def write_values(tr, tc, values) -> None:
            if not partial:
                views[0][tr, :, tc] = values.reshape(len(tr), TILE, TILE)
            else:
                ok, _, _, flat = self._flat_index(tr, tc)
                out["s_c"].reshape(-1)[flat] = values[ok]

        def consume(args, shaded) -> None:
            t_a = time.perf_counter()
            if self.kernel_write:
                tri, code, _ = shaded
                kernels.write_tiles(args[0], args[1], tri, code, self.table32, self.fidx_ext,
                                    self.midx_ext, out, r0, c0, TILE, deferred is None)
                self.counts["pixels_cast"] += len(tri)
                if deferred is not None:
                    deferred.append((args[0], args[1], code))
            elif deferred is not None:
                # Every plane but the Stokes values now, while the batch is in cache; the
                # values (the codes stand in for them) once their rows are evaluated.
                tri, code, lit = shaded
                write(args[0], args[1], tri, None, lit)
                deferred.append((args[0], args[1], code))
            else:
                write(args[0], args[1], *shaded)
            self.timings["shade"] += time.perf_counter() - t_a

        # A caster wrapper that watches the rays (the benchmark's floor) sees a fused batch's.
        record = getattr(self.caster, "record", None) if fused else None

        def fused_step(args, wait) -> None:
            """One batch by the Embree kernels: origins and primary hits; once the codes
            exist (wait()) its shadow rays; once the rows and outputs do (wait(True)) the
            planes."""
            tr, tc, _ = args
            times = np.zeros(4)
            o, tri = kernels.cast_tiles(direct.handle, tr, tc, luts[0], luts[1], TILE,
                                        self.dir32, times)
            if record is not None:
                record("primary", o, np.broadcast_to(self.dir32, o.shape), False)
            if not wait():
                return
            code, so = kernels.shade_tiles(direct.handle, tri, o, self.code_of, self.cand_ext,
                                           self.geo32, self.ndot_code, self.dir32, self.ks32,
                                           times)
            if record is not None:
                record("shadow", so, np.broadcast_to(self.ks32, so.shape), np.inf)
            if not wait(True):
                return
            kernels.finish_tiles(tri, code, self.cand_ext, self.defer,
                                 self.wanted if self.defer else _NO_ROWS, self.table32,
                                 self.fidx_ext, self.midx_ext, out, r0, c0, tr, tc, TILE,
                                 deferred is None, times)
            if deferred is not None:
                deferred.append((tr, tc, code))
            timings, counts = self.timings, self.counts
            timings["raygen"] += times[0]
            timings["cast_primary"] += times[1]
            timings["shade"] += times[2]
            timings["cast_shadow"] += times[3]
            counts["rays_primary"] += len(tri)
            counts["rays_shadow"] += len(so)
            counts["pixels_cast"] += len(tri)

        # The outputs are allocated after the setup: the worker shades its first batch
        # meanwhile.
        if fused:
            # The worker's shadow rays need the codes only: the rows and the outputs come
            # meanwhile (262k triangles at 1024²: 28 MB of outputs, ~3 ms).
            self._in_threads(jobs, fused_step, tables, rows_and_outputs)
        else:
            self._process(self._tile_rays_compiled if kernel_rays else self._tile_rays, jobs,
                          consume, setup, allocate)
        if deferred is not None:
            t_a = time.perf_counter()
            self.defer = False
            wanted = np.flatnonzero(self.wanted)
            # In two threads (disjoint rows) when there are enough to share.
            halves = [wanted[:len(wanted) // 2], wanted[len(wanted) // 2:]] \
                if len(wanted) >= 2 * ROWS_PER_CALL else [wanted]
            self.timings["shade"] += time.perf_counter() - t_a

            def evaluate(rows, _wait) -> None:
                t_b = time.perf_counter()
                self._evaluate_rows(rows)
                self.timings["shade"] += time.perf_counter() - t_b

            self._in_threads(halves, evaluate)

            def write_deferred(item, _wait) -> None:
                t_b = time.perf_counter()
                tr, tc, code = item
                if self.kernel_write:
                    kernels.write_values(tr, tc, code, self.table32, self.fidx_ext,
                                         self.midx_ext, out, r0, c0, TILE)
                else:
                    write_values(tr, tc, np.take(self.table_c, code))
                self.timings["shade"] += time.perf_counter() - t_b

            self._in_threads(deferred, write_deferred)
        s_flat, m_flat = out["s_c"].reshape(-1), out["mask"].reshape(-1)
        if keys is not None:
            self._refine_edges(keys.reshape(h, w), s_flat, m_flat, uniform_off)
        t_a = time.perf_counter()
        image = StokesImage(out["S"], out["mask"], out["mat"], out["face"], self._metadata(),
                            self.stats)
        self.timings["output"] += time.perf_counter() - t_a
        # Stage times and counts summed over the threads that rendered.
        timings = {k: sum(t.timings[k] for t in self._tallies) for k in _TIMING_KEYS}
        for k in _COUNT_KEYS:
            setattr(self.stats, k, sum(t.counts[k] for t in self._tallies))
        self.stats.timings = timings
        image.metadata["render"]["timings_s"] = dict(timings)
        image.metadata["render"]["rays_primary"] = self.stats.rays_primary
        image.metadata["render"]["rays_shadow"] = self.stats.rays_shadow
        image.metadata["render"]["edge_pixels"] = self.stats.edge_pixels
        return image

    def _allocate_outputs(self, out: dict[str, NDArray]) -> None:
        """The full-size outputs (background 0, 0, −1, −1) into ``out``. With two threads
        this runs while the worker casts its first batch."""
        t_b = time.perf_counter()
        H, W = self.camera.height, self.camera.width
        out["S"] = np.zeros((H, W, 4), np.float32)
        out["mask"] = np.zeros((H, W), np.float32)
        out["mat"] = np.full((H, W), -1, np.int32)
        out["face"] = np.full((H, W), -1, np.int32)
        # One complex128 = one Stokes quadruple: 16-byte elements for the writes.
        out["s_c"] = out["S"].view(np.complex128)[..., 0]
        self.timings["output"] += time.perf_counter() - t_b

    def _flat_index(self, tr: NDArray, tc: NDArray) -> tuple[NDArray, NDArray, NDArray, NDArray]:
        """The pixels of tiles (tr, tc) inside the window: their positions in the tiles'
        pixel order, window rows and columns, and flat image indices."""
        W = self.camera.width
        r0, r1, c0, c1 = self.window
        h, w = r1 - r0, c1 - c0
        dy, dx = np.divmod(np.arange(TILE * TILE), TILE)
        pr = (tr[:, None] * TILE + dy).ravel()
        pc = (tc[:, None] * TILE + dx).ravel()
        ok = np.flatnonzero((pr < h) & (pc < w))
        pr, pc = pr[ok], pc[ok]
        return ok, pr, pc, (pr + r0) * W + pc + c0

    def _write_flat(self, out: dict[str, NDArray], tr: NDArray, tc: NDArray,
                    values: NDArray | None,
                    hit: NDArray, ct: NDArray, face_v: NDArray, clit: NDArray | None,
                    keys: NDArray | None) -> None:
        """Write the pixels of tiles (tr, tc) that lie inside the window (flat indices); the
        Stokes values unless ``values`` is None."""
        ok, pr, pc, flat = self._flat_index(tr, tc)
        w = self.window[3] - self.window[2]
        if values is not None:
            out["s_c"].reshape(-1)[flat] = values[ok]
        out["mask"].reshape(-1)[flat] = hit[ok]
        out["mat"].reshape(-1)[flat] = np.take(self.midx_ext, ct[ok])
        out["face"].reshape(-1)[flat] = face_v[ok]
        if keys is not None:
            keys[pr * w + pc] = (face_v[ok] + 1) * 2 + clit[ok]  # type: ignore[index]
        self.counts["pixels_cast"] += len(flat)

    def _refine_edges(self, keys: NDArray, s_flat: NDArray, m_flat: NDArray,
                      off: NDArray) -> None:
        """Adaptive pass: the n×n pattern in pixels whose centre key differs from a
        neighbour's (8-neighbourhood; outside the window counts as a miss)."""
        t_a = time.perf_counter()
        r0, r1, c0, c1 = self.window
        h, w = keys.shape
        k = np.pad(keys, 1, constant_values=0)
        edge = np.zeros(k.shape, bool)
        for dr, dc in ((0, 1), (1, 0), (1, 1), (1, -1)):
            a = k[1:-1, 1:-1]
            b = k[1 + dr:k.shape[0] - 1 + dr, 1 + dc:k.shape[1] - 1 + dc]
            diff = a != b
            edge[1:-1, 1:-1] |= diff
            edge[1 + dr:k.shape[0] - 1 + dr, 1 + dc:k.shape[1] - 1 + dc] |= diff
        edge = edge[1:-1, 1:-1]
        pr_all, pc_all = _rows_cols(edge)
        self.stats.edge_pixels = len(pr_all)
        s = len(off)
        luts = self._luts(off)
        self.timings["shade"] += time.perf_counter() - t_a
        W = self.camera.width
        per = max(1, self.opt.chunk_rays // s)
        jobs = [(pr_all[a:a + per], pc_all[a:a + per], luts) for a in range(0, len(pr_all), per)]

        def consume(args, shaded) -> None:
            t_b = time.perf_counter()
            pr, pc, _ = args
            tri, values, _ = shaded
            P = len(pr)
            flat = (pr + r0) * W + (pc + c0)
            quads = values.view(np.float32).reshape(P, s, 4)
            s_flat[flat] = quads.mean(axis=1).view(np.complex128).reshape(-1)
            m_flat[flat] = (tri >= 0).reshape(P, s).mean(axis=1).astype(np.float32)
            self.timings["shade"] += time.perf_counter() - t_b

        self._process(self._rays, jobs, consume)

    def _metadata(self) -> dict[str, Any]:
        opt = self.opt
        return {
            "leopol_version": __version__,
            "stokes_basis": "camera: x = image right, y = image up, propagation toward the "
                            "camera (physics.md section 6); row 0 = top",
            "units": "S: radiance per unit irradiance of the light (sr^-1) times its "
                     "irradiance; AoP: degrees counter-clockwise from image right",
            "camera": self.camera.describe(),
            "light": self.light.describe(),
            "materials": [{"name": m.name, "n": m.n, "k": m.k, "sigma": m.sigma,
                           "diffuse_albedo": m.diffuse_albedo} for m in self.scene.materials],
            "model": {"brdf": "Priest-Meier polarimetric microfacet (seed Eqs. 1-2)",
                      "shadowing": opt.pbrdf.shadowing, "diffuse": opt.pbrdf.diffuse},
            "render": {"samples_per_pixel_side": opt.samples, "adaptive": opt.adaptive,
                       "fidelity": self.fidelity, "fidelity_reason": self.reason,
                       "fidelity_tolerance_deg": opt.fidelity_tolerance_deg,
                       "shadows": opt.shadows, "backend": self.caster.name,
                       "window_rows_cols": list(self.window),
                       "n_triangles": self.scene.n_triangles,
                       "threads": 2 if self.stats.pipelined else 1,
                       "compiled_kernels": kernels.enabled()},
            "target_bounds_m": [self.lo.tolist(), self.hi.tolist()],
        }


def render_stokes(scene: SceneGeometry, camera: Camera, light: DirectionalLight | PointLight,
                  options: RenderOptions | None = None, *, caster: RayCaster | None = None,
                  metadata: dict[str, Any] | None = None) -> StokesImage:
    """Render the Stokes image of ``scene`` seen by ``camera`` under ``light``.

    ``caster``: a prebuilt :class:`RayCaster` for this scene (its build is then not timed; else
    one is built with ``options.backend``). ``metadata``: extra JSON-able entries (e.g.
    ``wavelength_nm``, ``time_utc``, the TLE) merged into the image's metadata.
    The result's ``stats`` (:class:`RenderStats`) holds the fidelity chosen and why, the rays
    cast and the timings.
    """
    start = time.perf_counter()
    opt = options or RenderOptions()
    if not isinstance(opt, RenderOptions):
        raise LeopolError("options must be a RenderOptions")
    image = _Renderer(scene, camera, light, opt, caster).run()
    image.stats.wall_seconds = time.perf_counter() - start
    image.metadata["render"]["wall_s"] = image.stats.wall_seconds
    image.metadata["render"]["pipelined"] = image.stats.pipelined
    if metadata:
        image.metadata.update(metadata)
    return image
