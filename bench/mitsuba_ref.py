"""Mitsuba 3 reference renderer for leopol's Stokes images (tests and benchmarks).

One copy, used by ``tests/test_imaging_mitsuba.py`` (``from bench.mitsuba_ref import ...``; the
repository root is on ``sys.path`` through pytest's ``pythonpath``) and by the ``bench/`` scripts.

Given leopol-style inputs — world-space triangles with per-face (n, k, σ), an orthographic camera
in Blender's convention and a directional light — it builds the equivalent Mitsuba scene:

- one flat-shaded ``mesh`` per material (``face_normals=True``; the geometric normal is
  ``(v1-v0)×(v2-v0)``, the same counter-clockwise rule as :class:`SceneGeometry`), each with a
  polarized ``roughconductor`` (Beckmann, ``alpha = √2·σ``, ``sample_visible=False``, constant
  ``eta = n``, ``k = k``: Mitsuba also uses ``N = n − ik``);
- a ``directional`` emitter of irradiance 1 travelling along ``-direction_to_light``;
- an ``orthographic`` sensor whose ``to_world`` columns are (−right·w/2, up·h/2·W/H, forward,
  origin): Mitsuba's camera space has +X = left, +Y = up, +Z = forward and spans x ∈ [−1, 1],
  y ∈ [−H/W, H/W]; film W×H with a ``box`` reconstruction filter (a sample only reaches its
  own pixel), row 0 at the top;
- ``stokes(aov(direct))`` (or ``path`` with ``max_depth=2``): the AOVs ``depth``,
  ``prim_index``, ``shape_index`` give the hit mask and the hit triangle per pixel;
- a ``stratified`` sampler; with ``jitter=False`` and 1 spp the one sample of each pixel is its
  centre (checked in ``tests/test_imaging_mitsuba.py`` through a ``position`` AOV).

Stokes basis: the ``stokes`` integrator rotates the Stokes vector of each camera ray into the basis
with x = ``forward × up`` (image right) and y = ``propagation × x`` = up, propagation toward the
camera (Mitsuba's bases obey x × y = propagation, as leopol's do). That is physics.md §6's camera
basis, so S0..S3 are returned as Mitsuba computes them; only float32 → float64.

Radiometry: Mitsuba's ``roughconductor.eval`` is ``D·G·M_F/(4 cos θ_v)`` = leopol's paper-mode
``f · cos θ_s`` times the Smith factor ``G = G1(k_s)·G1(k_v)`` of its rational Beckmann fit (see
:func:`mitsuba_smith_g1`); with unit irradiance the pixel is ``G · f · cos θ_s · (1, 0, 0, 0)``
propagated, so dividing S by :func:`mitsuba_smith_factor` of the hit face gives leopol's paper mode.

Variants: ``llvm_ad_mono_polarized`` (fast, needs libLLVM ≥ 16; probed in a subprocess because an
old libLLVM aborts the process; set ``DRJIT_LIBLLVM_PATH`` to e.g.
``/usr/lib/x86_64-linux-gnu/libLLVM-19.so`` if drjit does not find it), otherwise
``scalar_spectral_polarized``, whose spectral-to-sRGB output is calibrated per pixel by rendering
a unit ``constant`` environment through the same sensor and sampler (exact at 1 spp without jitter).
"""

from __future__ import annotations

import functools
import os
import subprocess
import sys
import time
from collections.abc import Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

FAST_VARIANT = "llvm_ad_mono_polarized"
SCALAR_VARIANT = "scalar_spectral_polarized"
#: Leopol's σ floor (``leopol_addon.optics.spec.SIGMA_FLOOR``), repeated so the Mitsuba side clamps
#: the same way (Mitsuba itself clamps alpha to 1e-4).
_SIGMA_FLOOR = 0.005


# --------------------------------------------------------------------------- variant selection
#: The probe: a 4×4 render with the plugins :func:`render_mitsuba` uses (a trivial drjit kernel
#: is not enough: libLLVM 15 runs one, then aborts the process compiling the first render).
_LLVM_PROBE = f"""
import mitsuba as mi, drjit as dr
mi.set_variant({FAST_VARIANT!r})
T = mi.ScalarTransform4f()
scene = mi.load_dict({{
    "type": "scene",
    "integrator": {{"type": "stokes", "integrator": {{"type": "direct"}}}},
    "sensor": {{"type": "orthographic", "sampler": {{"type": "stratified", "sample_count": 1,
               "jitter": False}}, "film": {{"type": "hdrfilm", "width": 4, "height": 4,
               "rfilter": {{"type": "box"}}}}}},
    "light": {{"type": "directional", "direction": [0, 0, 1]}},
    "shape": {{"type": "rectangle", "to_world": T.translate([0, 0, 2]) @ T.rotate([1, 0, 0], 180),
              "bsdf": {{"type": "roughconductor", "distribution": "beckmann", "alpha": 0.3}}}},
}})
img = mi.render(scene, spp=1)
assert dr.max(dr.ravel(img))[0] > 0, "black probe image"
"""


@functools.cache
def llvm_variant_probe() -> tuple[bool, str]:
    """(works, reason): whether ``llvm_ad_mono_polarized`` renders a tiny polarized scene, run in
    a subprocess because an unsupported libLLVM (e.g. Debian's 15) aborts the interpreter
    ("Fatal Python error: Aborted"). ``reason`` is the failure's last line ('' when it works)."""
    try:
        res = subprocess.run([sys.executable, "-c", _LLVM_PROBE], capture_output=True, text=True,
                             timeout=300, env=dict(os.environ))
    except (OSError, subprocess.TimeoutExpired) as err:
        return False, f"Mitsuba's {FAST_VARIANT} probe did not run: {err}"
    if res.returncode == 0:
        return True, ""
    lines = [ln for ln in (res.stderr or res.stdout).splitlines() if ln.strip()]
    last = next((ln for ln in lines if ln.startswith("LLVM ERROR")), None) or \
        next((ln for ln in reversed(lines) if "Error" in ln), lines[-1] if lines else "")
    how = (f"aborted (signal {-res.returncode})" if res.returncode < 0
           else f"exit {res.returncode}")
    return False, (f"Mitsuba's {FAST_VARIANT} variant failed in a subprocess ({how}: "
                   f"{last.strip()[:200]}); it needs libLLVM >= 16 (Debian: libllvm19, or set "
                   "DRJIT_LIBLLVM_PATH)")


def llvm_variant_works() -> bool:
    """True if ``llvm_ad_mono_polarized`` renders (:func:`llvm_variant_probe`)."""
    return llvm_variant_probe()[0]


def pick_variant(prefer: str | None = None) -> str:
    """``prefer`` if given, else the LLVM variant when it works, else the scalar one."""
    if prefer:
        return prefer
    return FAST_VARIANT if llvm_variant_works() else SCALAR_VARIANT


def _mitsuba(variant: str):
    import mitsuba as mi

    if mi.variant() != variant:
        mi.set_variant(variant)
    return mi


# --------------------------------------------------------------------------- inputs and outputs
@dataclass(frozen=True)
class OrthoView:
    """An orthographic camera in Blender's convention.

    position: (3,) m; rotation: (3, 3) world-from-camera (columns: camera +X = image right,
    +Y = image up, +Z = backwards; the camera looks along −Z); width_m, height_m: extent of the
    view in metres; width_px × height_px pixels (square pixels: width_m/width_px ==
    height_m/height_px is not required, each axis is scaled on its own).
    """

    position: NDArray[np.float64]
    rotation: NDArray[np.float64]
    width_m: float
    height_m: float
    width_px: int
    height_px: int

    @property
    def right(self) -> NDArray[np.float64]:
        return np.asarray(self.rotation, float)[:, 0]

    @property
    def up(self) -> NDArray[np.float64]:
        return np.asarray(self.rotation, float)[:, 1]

    @property
    def forward(self) -> NDArray[np.float64]:
        return -np.asarray(self.rotation, float)[:, 2]

    @classmethod
    def from_camera(cls, camera) -> OrthoView:
        """From an orthographic ``leopol_addon.imaging.camera.Camera`` (its pixel size, and
        its lens shift folded into the position)."""
        if not camera.is_orthographic:
            raise ValueError("the Mitsuba reference supports orthographic cameras only")
        cx, cy = camera.plane_coordinates(0.5 * camera.width, 0.5 * camera.height)
        r = np.asarray(camera.rotation, float)
        pos = np.asarray(camera.position, float) + float(cx) * r[:, 0] + float(cy) * r[:, 1]
        pix = float(camera.pixel_size)
        return cls(pos, r, pix * camera.width, pix * camera.height, int(camera.width),
                   int(camera.height))

    def pixel_centres(self) -> NDArray[np.float64]:
        """(H, W, 3) world positions of the pixel centres on the camera plane (row 0 = top)."""
        u = (np.arange(self.width_px) + 0.5) / self.width_px - 0.5
        v = 0.5 - (np.arange(self.height_px) + 0.5) / self.height_px
        pos = np.asarray(self.position, float)
        return (pos + u[None, :, None] * self.width_m * self.right
                + v[:, None, None] * self.height_m * self.up)


@dataclass(frozen=True)
class Material:
    """Optical constants of one surface: n + ik (k ≥ 0) and rms slope σ."""

    n: float
    k: float
    sigma: float


@dataclass
class MitsubaImage:
    """Mitsuba's Stokes image in leopol's camera basis (x = right, y = up, row 0 at the top).

    s0..s3: (H, W) float64, radiance per unit irradiance (sr⁻¹), Mitsuba's Smith factor included;
    hit: (H, W) bool, the pixel's samples hit the mesh (all of them, for spp = 1 its centre);
    triangle: (H, W) int64 index of the hit triangle in the caller's ``triangles`` (−1 = miss;
    meaningful for 1 spp only); depth: (H, W) distance from the camera plane (m, 0 = miss);
    render_seconds: wall time of ``mi.render`` until its image is evaluated (median of
    the repeats after the first, which compiles kernels, when repeats > 1);
    build_seconds: scene construction.
    """

    s0: NDArray[np.float64]
    s1: NDArray[np.float64]
    s2: NDArray[np.float64]
    s3: NDArray[np.float64]
    hit: NDArray[np.bool_]
    triangle: NDArray[np.int64]
    depth: NDArray[np.float64]
    render_seconds: float
    build_seconds: float
    variant: str
    spp: int
    extra: dict = field(default_factory=dict)

    @property
    def stokes(self) -> NDArray[np.float64]:
        """(H, W, 4)."""
        return np.stack([self.s0, self.s1, self.s2, self.s3], axis=-1)


# --------------------------------------------------------------------------- Smith factor
def mitsuba_smith_g1(cos_theta: ArrayLike, sigma: ArrayLike) -> NDArray[np.float64]:
    """Mitsuba 3's Smith G1 for Beckmann (``MicrofacetDistribution::smith_g1`` in
    ``include/mitsuba/render/microfacet.h``), in float64.

    ``a = 1/(α tan θ)`` with ``α = √2 σ``; ``G1 = 1`` for ``a ≥ 1.6``, else the rational fit
    ``(3.535 a + 2.181 a²)/(1 + 2.276 a + 2.577 a²)``; 1 at normal incidence; 0 for cos θ ≤ 0
    (Mitsuba's ``dot(v, m)·cos θ_v ≤ 0`` test, with ``v·h > 0`` for every reflected pair).
    """
    c = np.clip(np.asarray(cos_theta, dtype=float), -1.0, 1.0)
    alpha = np.sqrt(2.0) * np.maximum(np.asarray(sigma, dtype=float), _SIGMA_FLOOR)
    sin2 = np.maximum(1.0 - c * c, 0.0)
    with np.errstate(divide="ignore", invalid="ignore"):
        tan_alpha2 = alpha * alpha * sin2 / (c * c)
        a = 1.0 / np.sqrt(tan_alpha2)
        fit = (3.535 * a + 2.181 * a * a) / (1.0 + 2.276 * a + 2.577 * a * a)
    g = np.where(a >= 1.6, 1.0, fit)
    g = np.where(sin2 == 0.0, 1.0, g)
    return np.where(c > 0.0, g, 0.0)


def mitsuba_smith_factor(k_s: ArrayLike, k_v: ArrayLike, normal: ArrayLike,
                         sigma: ArrayLike) -> NDArray[np.float64]:
    """``G = G1(k_s)·G1(k_v)`` that Mitsuba's roughconductor applies (unit (..., 3) vectors,
    any common frame; ``normal`` = geometric face normal). Divide Mitsuba's S by it to get
    leopol's paper mode (``f·cos θ_s``)."""
    k_s, k_v, normal = (np.asarray(x, dtype=float) for x in (k_s, k_v, normal))
    ci = np.sum(k_s * normal, axis=-1)
    cr = np.sum(k_v * normal, axis=-1)
    return mitsuba_smith_g1(ci, sigma) * mitsuba_smith_g1(cr, sigma)


# --------------------------------------------------------------------------- scene building
def _to_world(view: OrthoView, origin: NDArray[np.float64]) -> NDArray[np.float64]:
    """Mitsuba ``to_world`` (4×4) of an orthographic sensor matching ``view``."""
    aspect = view.width_px / view.height_px
    m = np.eye(4)
    m[:3, 0] = -view.right * (0.5 * view.width_m)
    m[:3, 1] = view.up * (0.5 * view.height_m * aspect)
    m[:3, 2] = view.forward
    m[:3, 3] = origin
    return m


def _check_view(view: OrthoView) -> None:
    r = np.asarray(view.rotation, float)
    if r.shape != (3, 3) or not np.allclose(r.T @ r, np.eye(3), atol=1e-9) or np.linalg.det(r) < 0:
        raise ValueError("rotation must be a proper 3×3 rotation (world from camera)")
    if view.width_m <= 0 or view.height_m <= 0 or view.width_px < 1 or view.height_px < 1:
        raise ValueError("view extent and pixel counts must be positive")


def _mesh(mi, name: str, vertices: NDArray, faces: NDArray, bsdf):
    props = mi.Properties()
    props["face_normals"] = True
    props["bsdf"] = bsdf
    mesh = mi.Mesh(name, len(vertices), len(faces), props=props,
                   has_vertex_normals=False, has_vertex_texcoords=False)
    params = mi.traverse(mesh)
    params["vertex_positions"] = type(params["vertex_positions"])(
        np.ascontiguousarray(vertices, dtype=np.float32).ravel())
    params["faces"] = type(params["faces"])(np.ascontiguousarray(faces, dtype=np.uint32).ravel())
    params.update()
    return mesh


def _shape_key(mi, shape, variant: str, position: int) -> int:
    """The value Mitsuba's ``shape_index`` AOV reports for ``shape``."""
    if variant.startswith("scalar"):
        return position + 1  # index in scene.shapes() + 1 (0 = background)
    import drjit as dr

    return int(dr.reinterpret_array(mi.UInt32, mi.ShapePtr(shape))[0])


def render_mitsuba(
    vertices: ArrayLike,
    triangles: ArrayLike,
    material_index: ArrayLike,
    materials: Sequence[Material],
    view: OrthoView,
    direction_to_light: ArrayLike,
    *,
    spp: int = 1,
    jitter: bool = False,
    sampler: str = "stratified",
    seed: int = 0,
    integrator: str = "direct",
    variant: str | None = None,
    repeats: int = 1,
    extra_aovs: str = "",
) -> MitsubaImage:
    """Render the Stokes image with Mitsuba 3 (module docstring for the scene it builds).

    vertices (V, 3) m, triangles (T, 3) counter-clockwise from outside, material_index (T,) into
    ``materials``; direction_to_light: unit vector toward the Sun (world). ``spp`` samples per
    pixel (``stratified`` rounds to a square), ``jitter=False`` puts them at the strata centres;
    ``repeats``: render that many times and report the median ``render_seconds`` (the first
    render of a scene compiles kernels; it is excluded when repeats > 1). ``extra_aovs``: more
    Mitsuba AOV specs (e.g. ``"pp:position"``), returned in ``extra``.
    """
    _check_view(view)
    variant = pick_variant(variant)
    mi = _mitsuba(variant)
    t_build = time.perf_counter()

    vertices = np.asarray(vertices, dtype=float)
    triangles = np.asarray(triangles, dtype=np.int64)
    material_index = np.asarray(material_index, dtype=np.int64)
    to_light = np.asarray(direction_to_light, dtype=float)
    to_light = to_light / np.linalg.norm(to_light)

    # Orthographic: the image does not depend on the camera's distance along its axis, so move
    # the camera along it to just outside the mesh's bounding sphere: a far one (1000 km) comes
    # in (float32 positions), a near one moves back, so nothing is clipped (as in leopol).
    centre = 0.5 * (vertices.min(axis=0) + vertices.max(axis=0))
    radius = float(np.max(np.linalg.norm(vertices - centre, axis=1))) if len(vertices) else 1.0
    pos = np.asarray(view.position, dtype=float)
    along = float((centre - pos) @ view.forward)
    shift = along - 1.5 * radius - 1.0
    origin = pos + shift * view.forward
    near = 1e-4 * max(radius, 1e-3)
    far = along - shift + 4.0 * radius + 10.0

    shapes: dict[str, object] = {}
    tri_ids: list[NDArray[np.int64]] = []
    for m_idx, mat in enumerate(materials):
        sel = np.nonzero(material_index == m_idx)[0]
        if not len(sel):
            continue
        used, inverse = np.unique(triangles[sel].ravel(), return_inverse=True)
        bsdf = mi.load_dict({
            "type": "roughconductor", "distribution": "beckmann",
            "alpha": float(np.sqrt(2.0) * max(mat.sigma, _SIGMA_FLOOR)),
            "eta": float(mat.n), "k": float(mat.k), "sample_visible": False})
        shapes[f"mat{m_idx}"] = _mesh(mi, f"mat{m_idx}", vertices[used],
                                      inverse.reshape(-1, 3), bsdf)
        tri_ids.append(sel)

    aovs = "dd:depth,pi:prim_index,si:shape_index" + (f",{extra_aovs}" if extra_aovs else "")
    inner = ({"type": "direct"} if integrator == "direct"
             else {"type": "path", "max_depth": 2})
    sampler_dict: dict = {"type": sampler, "sample_count": int(spp), "seed": int(seed)}
    if sampler == "stratified":
        sampler_dict["jitter"] = bool(jitter)
    sensor = {
        "type": "orthographic",
        "to_world": mi.ScalarTransform4f(_to_world(view, origin)),
        "near_clip": near, "far_clip": far,
        "film": {"type": "hdrfilm", "width": int(view.width_px), "height": int(view.height_px),
                 "rfilter": {"type": "box"}, "pixel_format": "luminance"
                 if "mono" in variant else "rgb"},
        "sampler": sampler_dict,
    }
    scene_dict = {
        "type": "scene",
        "integrator": {"type": "stokes", "aov": {"type": "aov", "aovs": aovs, "inner": inner}},
        "sensor": sensor,
        "sun": {"type": "directional", "direction": (-to_light).tolist(), "irradiance": 1.0},
        **shapes,
    }
    scene = mi.load_dict(scene_dict)
    keys = {}
    for pos_idx, shape in enumerate(scene.shapes()):
        keys[shape.id()] = _shape_key(mi, shape, variant, pos_idx)
    build_seconds = time.perf_counter() - t_build

    import drjit as dr

    times = []
    for _ in range(max(1, repeats)):
        t0 = time.perf_counter()
        out = mi.render(scene, spp=int(spp), seed=int(seed))
        dr.eval(out)
        dr.sync_thread()
        times.append(time.perf_counter() - t0)
    bitmap = scene.sensors()[0].film().bitmap(raw=False)
    render_seconds = float(np.median(times[1:] if len(times) > 1 else times))
    chans = {name: np.array(b, dtype=np.float64) for name, b in bitmap.split()}

    def plane(name: str) -> NDArray[np.float64]:
        a = chans[name]
        if a.ndim == 3:  # RGB AOV: mono gives R = G = B; spectral: luminance Y of sRGB
            a = a[..., 0] if "mono" in variant else (
                0.2126 * a[..., 0] + 0.7152 * a[..., 1] + 0.0722 * a[..., 2])
        return a

    stokes = [plane(f"S{i}") for i in range(4)]
    if "mono" not in variant:
        scale = _spectral_calibration(mi, sensor, spp, seed)
        stokes = [s / np.where(scale > 0, scale, 1.0) for s in stokes]

    depth = chans["dd"][..., 0] if chans["dd"].ndim == 3 else chans["dd"]
    hit = depth > 0
    prim = np.rint(chans["pi"].reshape(depth.shape)).astype(np.int64)
    sidx = np.rint(chans["si"].reshape(depth.shape)).astype(np.int64)
    tri = np.full(depth.shape, -1, dtype=np.int64)
    for m_pos, name in enumerate(k for k in shapes):
        sel = hit & (sidx == keys[name])
        ids = tri_ids[m_pos]
        ok = sel & (prim >= 0) & (prim < len(ids))
        tri[ok] = ids[prim[ok]]
    extra = {k: v for k, v in chans.items()
             if k.split(".")[0] in {s.split(":")[0] for s in extra_aovs.split(",") if s}}
    extra["camera_shift_m"] = shift
    extra["render_seconds_all"] = times
    return MitsubaImage(
        s0=stokes[0], s1=stokes[1], s2=stokes[2], s3=stokes[3], hit=hit, triangle=tri,
        depth=np.where(hit, depth + near + shift, 0.0), render_seconds=render_seconds,
        build_seconds=build_seconds, variant=variant, spp=int(spp), extra=extra)


def _spectral_calibration(mi, sensor: dict, spp: int, seed: int) -> NDArray[np.float64]:
    """Per-pixel response of the spectral variant to a unit uniform spectrum (same sensor and
    sampler, a ``constant`` environment of radiance 1 and no shapes)."""
    scene = mi.load_dict({
        "type": "scene",
        "integrator": {"type": "stokes", "inner": {"type": "direct"}},
        "sensor": sensor,
        "env": {"type": "constant", "radiance": 1.0},
    })
    mi.render(scene, spp=int(spp), seed=int(seed))
    chans = {n: np.array(b, dtype=np.float64) for n, b in
             scene.sensors()[0].film().bitmap(raw=False).split()}
    a = chans["S0"]
    return 0.2126 * a[..., 0] + 0.7152 * a[..., 1] + 0.0722 * a[..., 2]


def render_scene_geometry(scene, view: OrthoView, direction_to_light: ArrayLike,
                          **kwargs) -> MitsubaImage:
    """:func:`render_mitsuba` of a leopol ``SceneGeometry`` (its SurfaceOptics n, k, σ; the
    diffuse term, which Mitsuba's roughconductor lacks, must be 0)."""
    mats = []
    for m in scene.materials:
        if getattr(m, "diffuse_albedo", 0.0):
            raise ValueError(f"material {m.name!r} has a diffuse term; the reference has none")
        mats.append(Material(float(m.n), float(m.k), float(m.sigma)))
    return render_mitsuba(scene.vertices, scene.triangles, scene.material_index, mats, view,
                          direction_to_light, **kwargs)


def smith_factor_image(img: MitsubaImage, vertices: ArrayLike, triangles: ArrayLike,
                       material_index: ArrayLike, materials: Sequence[Material],
                       view: OrthoView, direction_to_light: ArrayLike) -> NDArray[np.float64]:
    """(H, W) Mitsuba Smith factor of each pixel's hit face (1 where nothing was hit); for an
    orthographic camera and a directional light it is constant per face."""
    vertices = np.asarray(vertices, float)
    triangles = np.asarray(triangles, np.int64)
    c = vertices[triangles]
    nrm = np.cross(c[:, 1] - c[:, 0], c[:, 2] - c[:, 0])
    nrm /= np.linalg.norm(nrm, axis=1, keepdims=True)
    sig = np.array([m.sigma for m in materials])[np.asarray(material_index, np.int64)]
    k_s = np.asarray(direction_to_light, float)
    k_s = k_s / np.linalg.norm(k_s)
    g_face = mitsuba_smith_factor(k_s, -view.forward, nrm, sig)
    out = np.ones(img.s0.shape)
    ok = img.triangle >= 0
    out[ok] = g_face[img.triangle[ok]]
    return out


def neighbourhood_constant(a: ArrayLike) -> NDArray[np.bool_]:
    """(H, W) True where the 3×3 neighbourhood of a pixel has one value (border: False): the
    interior pixels where leopol and Mitsuba images are compared."""
    a = np.asarray(a)
    out = np.zeros(a.shape, bool)
    c = a[1:-1, 1:-1]
    ok = np.ones(c.shape, bool)
    for dr in (-1, 0, 1):
        for dc in (-1, 0, 1):
            ok &= a[1 + dr:a.shape[0] - 1 + dr, 1 + dc:a.shape[1] - 1 + dc] == c
    out[1:-1, 1:-1] = ok
    return out
