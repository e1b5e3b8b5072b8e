"""Ray-cast Stokes images: ``render_stokes(scene, camera, light, options) -> StokesImage``.

Pipeline (architecture.md): rays only inside the target's projected bounding box → nearest hit
(primary rays) → visibility and self-shadow tests (shadow rays toward the light) → Stokes per
sample ``S = f · cos θi · E · (1, 0, 0, 0)`` in the camera basis (physics.md §6) → pixel value
= mean over the pixel's samples (misses and unlit samples contribute 0).

Sampling: ``samples = n`` gives an n×n stratified pattern per pixel (n = 1: the pixel centre).
``adaptive=True`` casts the pixel centre first and the n×n pattern only in *edge* pixels —
pixels whose centre sample differs from one of its 8 neighbours' in (polygon, lit/unlit,
hit/miss) — so interior pixels cost one ray; features thinner than the pixel spacing that no
centre sample sees are missed (use uniform sampling for those).

Fidelity (architecture.md "Model no more than a scene needs"):
* ``per_face`` evaluates the pBRDF once per hit triangle with k_s and k_v taken at the
  triangle's centroid (exact for a directional Sun and an orthographic camera, where both are
  constant) and gathers by triangle index;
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

Memory: before anything is allocated the request is estimated (``RenderStats``-independent:
image and output buffers per pixel, rays per chunk, per-triangle tables) and refused with a
:class:`LeopolError` stating the need when it exceeds ``memory_limit_mb``.
"""

from __future__ import annotations

import math
import os
import time
from dataclasses import asdict, dataclass, field
from typing import Any, Literal

import numpy as np
from numpy.typing import NDArray

from .. import __version__
from ..errors import LeopolError
from ..optics.pbrdf import PAPER_MODE, PBRDFOptions, pbrdf_stokes_unpolarized
from .camera import Camera, stratified_offsets
from .image import StokesImage
from .lights import DirectionalLight, PointLight
from .raycast import BACKENDS, RayCaster, make_caster
from .scene import SceneGeometry

Fidelity = Literal["auto", "per_face", "per_sample"]

#: Bytes per image pixel: the StokesImage (S float32 ×4, mask, two int32 index planes = 28)
#: plus the EXR/preview products and their float64 temporaries (~56).
BYTES_PER_PIXEL = 28 + 56
#: Bytes per ray in flight (origins, directions, hits, shading temporaries).
BYTES_PER_RAY = 200
#: Bytes per triangle (per-face tables, caster copy, acceleration structure).
BYTES_PER_TRIANGLE = 300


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
    requests (None: :func:`default_memory_limit_mb`); chunk_rays: rays per batch.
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
    chunk_rays: int = 1 << 18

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

    timings keys: ``build`` (caster; 0 when a built caster was passed in), ``raygen`` (primary
    and shadow ray generation), ``cast_primary``, ``cast_shadow`` (inside the caster),
    ``shade`` (pBRDF evaluation, gathering, accumulation, adaptive edge detection),
    ``output`` (assembling the StokesImage). ``window`` = (row0, row1, col0, col1), half-open.
    """

    backend: str
    fidelity: str
    fidelity_reason: str
    k_s_spread_deg: float
    k_v_spread_deg: float
    samples: int
    adaptive: bool
    window: tuple[int, int, int, int]
    rays_primary: int = 0
    rays_shadow: int = 0
    edge_pixels: int = 0
    faces_evaluated: int = 0
    timings: dict[str, float] = field(default_factory=dict)

    @property
    def rays_total(self) -> int:
        return self.rays_primary + self.rays_shadow

    @property
    def cast_seconds(self) -> float:
        return self.timings.get("cast_primary", 0.0) + self.timings.get("cast_shadow", 0.0)

    @property
    def total_seconds(self) -> float:
        return float(sum(self.timings.values()))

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
    return int(pixels * BYTES_PER_PIXEL + options.chunk_rays * BYTES_PER_RAY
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
class _Renderer:
    def __init__(self, scene: SceneGeometry, camera: Camera, light: DirectionalLight | PointLight,
                 options: RenderOptions, caster: RayCaster | None) -> None:
        self.scene, self.camera, self.light, self.opt = scene, camera, light, options
        self.timings = {"build": 0.0, "raygen": 0.0, "cast_primary": 0.0, "cast_shadow": 0.0,
                        "shade": 0.0, "output": 0.0}
        self._validate()
        lo, hi = scene.bounds()
        self.lo, self.hi = lo, hi
        self.center = 0.5 * (lo + hi)
        self.radius = max(0.5 * float(np.linalg.norm(hi - lo)), 1e-12)
        self.window = self._window()
        self.fidelity, self.reason, self.ks_spread, self.kv_spread = self._choose_fidelity()
        if caster is None:
            start = time.perf_counter()
            caster = make_caster(scene, options.backend)
            self.timings["build"] = time.perf_counter() - start
        elif caster.n_triangles != scene.n_triangles:
            raise LeopolError("the caster was built for another scene (triangle counts differ)")
        self.caster = caster
        self.stats = RenderStats(caster.name, self.fidelity, self.reason,
                                 math.degrees(self.ks_spread), math.degrees(self.kv_spread),
                                 options.samples, options.adaptive, self.window)
        self._prepare_tables()

    # ------------------------------------------------------------------ checks and setup
    def _validate(self) -> None:
        scene, cam = self.scene, self.camera
        if not isinstance(scene, SceneGeometry):
            raise LeopolError("scene must be a SceneGeometry")
        if not isinstance(cam, Camera):
            raise LeopolError("no camera: camera must be a Camera")
        if not isinstance(self.light, DirectionalLight | PointLight):
            raise LeopolError("no light: light must be a DirectionalLight (the Sun) or a "
                              "PointLight")
        if scene.n_triangles == 0 or not np.any(scene.face_areas > 0):
            raise LeopolError("the scene is empty: no (non-degenerate) triangles to render")
        _check_memory(cam, scene, self.opt)
        lo, hi = scene.bounds()
        if np.all(cam.position >= lo) and np.all(cam.position <= hi):
            raise LeopolError(
                f"the camera at {np.round(cam.position, 4).tolist()} m is inside the target's "
                f"bounding box {np.round(lo, 4).tolist()}..{np.round(hi, 4).tolist()} m: leopol "
                "renders the target from outside; move the camera out")
        if self.opt.smooth_shading and scene.smooth_normals is None:
            raise LeopolError("smooth_shading needs the scene's smooth_normals (none given)")
        if isinstance(self.light, PointLight) and np.all(self.light.position >= lo) and \
                np.all(self.light.position <= hi):
            raise LeopolError("the point light is inside the target's bounding box")

    def _window(self) -> tuple[int, int, int, int]:
        cam = self.camera
        used = self.scene.vertices[np.unique(self.scene.triangles)]
        u, v, depth = cam.project(used)
        if not np.any(depth > 0):
            raise LeopolError("the target is behind the camera")
        if not cam.is_orthographic and np.any(depth <= 1e-9 * self.radius):
            return (0, cam.height, 0, cam.width)  # part of it behind: no projected box
        c0 = max(int(math.floor(np.min(u))) - 1, 0)
        c1 = min(int(math.ceil(np.max(u))) + 1, cam.width)
        r0 = max(int(math.floor(np.min(v))) - 1, 0)
        r1 = min(int(math.ceil(np.max(v))) + 1, cam.height)
        if c0 >= c1 or r0 >= r1:
            raise LeopolError("the target is outside the camera's field of view (its projected "
                              "bounding box does not overlap the image)")
        return (r0, r1, c0, c1)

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

    def _prepare_tables(self) -> None:
        scene, cam = self.scene, self.camera
        origin = self.caster.origin
        self.normals = scene.face_normals
        mats = scene.materials
        self.mat_n = np.array([m.n for m in mats], dtype=float)
        self.mat_k = np.array([m.k for m in mats], dtype=float)
        self.mat_sigma = np.array([m.sigma for m in mats], dtype=float)
        self.mat_rho = np.array([m.diffuse_albedo for m in mats], dtype=float)
        self.eps = 1e-5 * 2.0 * self.radius
        x_cam, y_cam, z_cam = cam.axes
        self.x_cam, self.y_cam, self.z_cam = x_cam, y_cam, z_cam
        if cam.is_orthographic:
            # Rays start a little before the target's nearest bounding-box corner.
            corners = np.array([[a, b, c] for a in (self.lo[0], self.hi[0])
                                for b in (self.lo[1], self.hi[1])
                                for c in (self.lo[2], self.hi[2])])
            depth = (self.camera.position - corners) @ z_cam
            self.t0 = max(0.0, float(depth.min()) - 0.01 * self.radius)
            self.base = cam.position - self.t0 * z_cam - origin
            self.dir_const = -z_cam
        else:
            dist = _aabb_distance(cam.position, self.lo, self.hi)
            # Far field: start rays near the target (float32 precision in the caster).
            self.t0 = max(0.0, dist - 0.01 * self.radius) if dist > 100 * self.radius else 0.0
            self.base = cam.position - origin
            self.dir_const = None
        self.T = scene.n_triangles
        if self.fidelity == "per_face":
            self.table = np.zeros((self.T + 1, 4))  # row T: zero (miss / unlit)
            self.known = np.zeros(self.T, bool)
            cen = scene.corners().mean(axis=1)
            self.centroids = cen
            self.kv_face = cam.direction_to_camera(cen)
            self.cosv_face = np.einsum("ij,ij->i", self.normals, self.kv_face)
            if self.light.is_distant:
                ks = self.light.direction_to_light
                self.ks_face = np.broadcast_to(ks, (self.T, 3))
                self.e_face = np.full(self.T, self.light.irradiance)
                self.cosi_face = self.normals @ ks
            else:
                self.ks_face, self.e_face, _ = self.light.illumination(cen)
                self.cosi_face = np.einsum("ij,ij->i", self.normals, self.ks_face)
            self.candidate_face = (self.cosv_face > 0) & (self.cosi_face > 0)

    # ------------------------------------------------------------------ one batch of samples
    def _rays(self, pr: NDArray, pc: NDArray, off: NDArray):
        """Local float32 origins and directions (and float64 plane coordinates) for pixels
        (pr, pc) (P,) × sub-pixel offsets (s, 2); sample order pixel-major."""
        cam = self.camera
        u = (pc[:, None] + off[None, :, 0]).ravel()
        v = (pr[:, None] + off[None, :, 1]).ravel()
        x, y = cam.plane_coordinates(u, v)
        n = len(x)
        xc, yc = self.x_cam, self.y_cam
        if cam.is_orthographic:
            o = np.empty((n, 3), np.float32)
            for i in range(3):
                o[:, i] = self.base[i] + x * xc[i] + y * yc[i]
            d = np.broadcast_to(self.dir_const.astype(np.float32), (n, 3))
            return o, d
        inv = 1.0 / np.sqrt(x * x + y * y + 1.0)
        xs, ys = x * inv, y * inv
        d = np.empty((n, 3), np.float32)
        zc = self.z_cam
        for i in range(3):
            d[:, i] = xs * xc[i] + ys * yc[i] - inv * zc[i]
        if self.t0 > 0:
            o = np.empty((n, 3), np.float32)
            for i in range(3):
                o[:, i] = self.base[i] + self.t0 * d[:, i]
        else:
            o = np.broadcast_to(self.base.astype(np.float32), (n, 3))
        return o, d

    def _samples(self, pr: NDArray, pc: NDArray, off: NDArray):
        """Cast and shade the samples of pixels (pr, pc) (P,) at offsets (s, 2).

        Returns values (P·s, 4) float64 (S per sample), hit (P·s,) bool, tri (P·s,) int64,
        lit (P·s,) bool.
        """
        tm = self.timings
        t_a = time.perf_counter()
        o, d = self._rays(pr, pc, off)
        t_b = time.perf_counter()
        hits = self.caster.cast(o, d, relative=True)
        t_c = time.perf_counter()
        tm["raygen"] += t_b - t_a
        tm["cast_primary"] += t_c - t_b
        self.stats.rays_primary += len(o)
        tri, hit = hits.triangle, hits.mask
        if self.fidelity == "per_face":
            return self._shade_per_face(o, d, hits, tri, hit)
        return self._shade_per_sample(o, d, hits, tri, hit)

    def _shadow(self, p: NDArray, ks: NDArray, nrm: NDArray, dist: NDArray | None
                ) -> NDArray[np.bool_]:
        """True where the light is blocked (p local float64 hit points (C, 3))."""
        tm = self.timings
        t_a = time.perf_counter()
        so = p + self.eps * nrm
        tmax = np.inf if dist is None else np.maximum(dist - 2.0 * self.eps, 0.0)
        t_b = time.perf_counter()
        blocked = self.caster.any_hit(so.astype(np.float32), ks, tmax, relative=True)
        t_c = time.perf_counter()
        tm["raygen"] += t_b - t_a
        tm["cast_shadow"] += t_c - t_b
        self.stats.rays_shadow += len(so)
        return blocked

    def _shade_per_face(self, o, d, hits, tri, hit):
        t_a = time.perf_counter()
        safe = np.where(hit, tri, 0)
        cand = hit & self.candidate_face[safe]
        idx = np.flatnonzero(cand)
        self.timings["shade"] += time.perf_counter() - t_a
        if self.opt.shadows and len(idx):
            ct = tri[idx]
            p = o[idx] + hits.t[idx, None] * (d[idx] if d.strides[0] else d[:1])
            if self.light.is_distant:
                ks = np.broadcast_to(self.light.direction_to_light.astype(np.float32),
                                     (len(idx), 3))
                dist = None
            else:
                ks_w, _, dist = self.light.illumination(p + self.caster.origin)
                ks = ks_w.astype(np.float32)
            blocked = self._shadow(p, ks, self.normals[ct], dist)
            cand[idx[blocked]] = False
        t_a = time.perf_counter()
        lit = cand
        code = np.where(lit, tri, self.T)
        self._ensure_faces(code)
        values = self.table[code]
        self.timings["shade"] += time.perf_counter() - t_a
        return values, hit, tri, lit

    def _ensure_faces(self, code: NDArray) -> None:
        """Evaluate the per-face table for lit triangles not seen before."""
        seen = np.zeros(self.T + 1, bool)
        seen[code] = True
        new = np.flatnonzero(seen[:-1] & ~self.known)
        if not len(new):
            return
        self.known[new] = True
        self.stats.faces_evaluated += len(new)
        mi = self.scene.material_index[new]
        kv = self.kv_face[new]
        basis = self.camera.stokes_basis(kv)
        s = pbrdf_stokes_unpolarized(
            self.ks_face[new], kv, self.normals[new], self.mat_n[mi], self.mat_k[mi],
            self.mat_sigma[mi], diffuse_albedo=self.mat_rho[mi], options=self.opt.pbrdf,
            out_basis=basis)
        self.table[new] = s * (self.cosi_face[new] * self.e_face[new])[:, None]

    def _shade_per_sample(self, o, d, hits, tri, hit):
        t_a = time.perf_counter()
        hidx = np.flatnonzero(hit)
        ht = tri[hidx]
        dd = (d[hidx] if d.strides[0] else np.broadcast_to(d[0], (len(hidx), 3))).astype(float)
        p = o[hidx].astype(float) + hits.t[hidx, None] * dd
        kv = -dd
        geo_n = self.normals[ht]
        cos_v = np.einsum("ij,ij->i", geo_n, kv)
        ks, e, dist = self.light.illumination(p + self.caster.origin)
        cos_i = np.einsum("ij,ij->i", geo_n, ks)
        ok = (cos_v > 0) & (cos_i > 0)
        self.timings["shade"] += time.perf_counter() - t_a
        if self.opt.shadows and np.any(ok):
            sel = np.flatnonzero(ok)
            blocked = self._shadow(p[sel], np.ascontiguousarray(ks[sel], dtype=np.float32),
                                   geo_n[sel], None if self.light.is_distant else dist[sel])
            ok[sel[blocked]] = False
        t_a = time.perf_counter()
        sel = np.flatnonzero(ok)
        values = np.zeros((len(tri), 4))
        if len(sel):
            st = ht[sel]
            mi = self.scene.material_index[st]
            shade_n = geo_n[sel]
            if self.opt.smooth_shading:
                shade_n = self._smooth_normals(st, p[sel])
            basis = self.camera.stokes_basis(kv[sel])
            s = pbrdf_stokes_unpolarized(
                ks[sel], kv[sel], shade_n, self.mat_n[mi], self.mat_k[mi], self.mat_sigma[mi],
                diffuse_albedo=self.mat_rho[mi], options=self.opt.pbrdf, out_basis=basis)
            values[hidx[sel]] = s * (cos_i[sel] * e[sel])[:, None]
        lit = np.zeros(len(tri), bool)
        lit[hidx[sel]] = True
        self.timings["shade"] += time.perf_counter() - t_a
        return values, hit, tri, lit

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
    def _pixel_chunks(self, n_samples: int):
        """Row blocks of the window, ~chunk_rays samples each: yields (rows, pr, pc)."""
        r0, r1, c0, c1 = self.window
        w = c1 - c0
        rows_per = max(1, self.opt.chunk_rays // max(w * n_samples, 1))
        cols = np.arange(c0, c1)
        for a in range(r0, r1, rows_per):
            rows = np.arange(a, min(a + rows_per, r1))
            pr = np.repeat(rows, w)
            pc = np.tile(cols, len(rows))
            yield rows, pr, pc

    def run(self) -> StokesImage:
        cam, opt = self.camera, self.opt
        H, W = cam.height, cam.width
        r0, r1, c0, c1 = self.window
        h, w = r1 - r0, c1 - c0
        S = np.zeros((H, W, 4), np.float32)
        mask = np.zeros((H, W), np.float32)
        mat = np.full((H, W), -1, np.int32)
        face = np.full((H, W), -1, np.int32)
        n = opt.samples
        uniform_off = stratified_offsets(n)
        first_pass_off = stratified_offsets(1) if opt.adaptive else uniform_off
        s = len(first_pass_off)
        centre = (n // 2) * n + n // 2 if not opt.adaptive else 0
        keys = np.zeros((h, w), np.int64) if opt.adaptive and n > 1 else None
        fidx = self.scene.face_index
        midx = self.scene.material_index
        for rows, pr, pc in self._pixel_chunks(s):
            values, hit, tri, lit = self._samples(pr, pc, first_pass_off)
            t_a = time.perf_counter()
            P = len(pr)
            sl = (slice(rows[0], rows[-1] + 1), slice(c0, c1))
            if s == 1:
                S[sl] = values.reshape(len(rows), w, 4)
                mask[sl] = hit.reshape(len(rows), w)
                ct, chit, clit = tri, hit, lit
            else:
                S[sl] = values.reshape(P, s, 4).mean(axis=1).reshape(len(rows), w, 4)
                mask[sl] = hit.reshape(P, s).mean(axis=1).reshape(len(rows), w)
                ct = tri.reshape(P, s)[:, centre]
                chit = hit.reshape(P, s)[:, centre]
                clit = lit.reshape(P, s)[:, centre]
            safe = np.where(chit, ct, 0)
            mat[sl] = np.where(chit, midx[safe], -1).reshape(len(rows), w)
            face[sl] = np.where(chit, fidx[safe], -1).reshape(len(rows), w)
            if keys is not None:
                k = np.where(chit, (fidx[safe] + 1) * 2 + clit, 0)
                keys[rows[0] - r0:rows[-1] + 1 - r0] = k.reshape(len(rows), w)
            self.timings["shade"] += time.perf_counter() - t_a
        if keys is not None:
            self._refine_edges(keys, S, mask, uniform_off)
        t_a = time.perf_counter()
        image = StokesImage(S, mask, mat, face, self._metadata(), self.stats)
        self.timings["output"] += time.perf_counter() - t_a
        self.stats.timings = dict(self.timings)
        image.metadata["render"]["timings_s"] = dict(self.timings)
        image.metadata["render"]["rays_primary"] = self.stats.rays_primary
        image.metadata["render"]["rays_shadow"] = self.stats.rays_shadow
        image.metadata["render"]["edge_pixels"] = self.stats.edge_pixels
        return image

    def _refine_edges(self, keys: NDArray, S: NDArray, mask: NDArray, off: NDArray) -> None:
        """Adaptive pass: the n×n pattern in pixels whose centre key differs from a
        neighbour's (8-neighbourhood; outside the window counts as a miss)."""
        t_a = time.perf_counter()
        r0, r1, c0, c1 = self.window
        k = np.pad(keys, 1, constant_values=0)
        edge = np.zeros(k.shape, bool)
        for dr, dc in ((0, 1), (1, 0), (1, 1), (1, -1)):
            a = k[1:-1, 1:-1]
            b = k[1 + dr:k.shape[0] - 1 + dr, 1 + dc:k.shape[1] - 1 + dc]
            diff = a != b
            edge[1:-1, 1:-1] |= diff
            edge[1 + dr:k.shape[0] - 1 + dr, 1 + dc:k.shape[1] - 1 + dc] |= diff
        edge = edge[1:-1, 1:-1]
        er, ec = np.nonzero(edge)
        self.stats.edge_pixels = len(er)
        self.timings["shade"] += time.perf_counter() - t_a
        s = len(off)
        per = max(1, self.opt.chunk_rays // s)
        for a in range(0, len(er), per):
            pr = er[a:a + per] + r0
            pc = ec[a:a + per] + c0
            values, hit, _, _ = self._samples(pr, pc, off)
            t_b = time.perf_counter()
            P = len(pr)
            S[pr, pc] = values.reshape(P, s, 4).mean(axis=1)
            mask[pr, pc] = hit.reshape(P, s).mean(axis=1)
            self.timings["shade"] += time.perf_counter() - t_b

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
                       "n_triangles": self.scene.n_triangles},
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
    opt = options or RenderOptions()
    if not isinstance(opt, RenderOptions):
        raise LeopolError("options must be a RenderOptions")
    image = _Renderer(scene, camera, light, opt, caster).run()
    if metadata:
        image.metadata.update(metadata)
    return image
