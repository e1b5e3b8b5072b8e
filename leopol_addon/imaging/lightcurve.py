"""Polarimetric light curves: the integrated Stokes vector of a whole (unresolved) target.

Most LEO satellites are unresolved from the ground; what a polarimeter measures is the
target's integrated Stokes vector over time. :func:`light_curve` computes it per epoch from the
body-frame geometry (``k_s``, ``k_v`` and the camera's image-up direction per epoch, e.g. from
:func:`~leopol_addon.orbit.placement.scene_placement`). The Sun and the observer are distant
(a 10 m target at 400 km subtends 25 µrad: k_v is constant across it to 1e-5 rad), so the
pBRDF is evaluated once per face, exactly, and rays decide only visibility and shadow.

Quantity: ``S_int = ∫ S dA⊥`` over the target's visible, lit surface — radiance per unit solar
irradiance (sr⁻¹) times area perpendicular to the line of sight (m²), i.e. the target's
**radiant intensity per unit solar irradiance**, m² sr⁻¹ (an effective area per steradian).
For a flat plate of area A: ``f · cos θi · cos θr · A``. The irradiance at an observer at range
r is ``E_sun · S0_int / r²``. Earth's shadow: ``S_int`` is multiplied by the epoch's
``sunlit_fraction`` (the visible part of the solar disc); epochs in umbra (fraction 0) cast no
rays and are exactly 0.

Two integrators (``LightCurveOptions.method``), both sized by the target, not by a detector:
``pixels_across`` pixels span the target's bounding-sphere diameter (times ``1 + margin``),
giving the footprint ``p`` (metres):

* ``"faces"`` (default): ``S_int = Σ_faces S_f · A_f cos θr,f · v_f`` with the face's exact
  Stokes ``S_f = f · cos θi`` (camera basis) and its exact projected area; only the fraction
  ``v_f`` of the face that is both unoccluded toward the observer and unshadowed toward the Sun
  is estimated, from points on the face (one per ``(p/samples)²`` of projected area, at least
  one, at most ``max_face_samples``; jittered stratified: one uniform point in each of k²
  congruent sub-triangles) with one ray toward the observer and, for the unoccluded ones, one
  toward the Sun. A fully visible face is exact whatever its size, so small glinting facets are
  not aliased away; ``projected_area_m2`` = Σ A_f cos θr,f · (unoccluded fraction) over the
  faces turned toward the observer.
* ``"grid"``: each epoch rendered by :func:`~.render.render_stokes` with an **orthographic**
  camera looking along −k_v and a directional Sun along k_s, ``pixels_across`` pixels across,
  per-face fidelity, rays only inside the target's projected bounding box; ``S_int =
  Σ_pixels S_pixel · p²``. Edges and facets smaller than p are sampled by pixel centres, so the
  error falls as the silhouette's pixel count; ``projected_area_m2`` is the hit-pixel area.
  ``on_image`` receives these images (for EXRs) with either method.

``bench/bench_lightcurve.py`` measures both against a dense reference on the sample satellite.

Stokes basis: the camera's (physics.md §6: x = image right, y = image up, propagation toward
the observer), the same for every point of the target, so Stokes vectors add. DOP =
sqrt(S1² + S2²)/S0 and AoP = ½ atan2(S2, S1) (degrees, counter-clockwise from image right) of
the integrated vector; 0 and NaN where S0 = 0.

Articulated targets (solar-array wings that track the Sun): :class:`ArticulatedGeometry`
rotates parts about hinges per epoch (the caster is rebuilt for each pose).
"""

from __future__ import annotations

import math
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import LeopolError
from ..optics.models import surface_stokes_unpolarized
from ..optics.pbrdf import MATERIAL_MODE, PBRDFOptions
from ..optics.spectral import Band, SpectralSampling, get_band
from ..orbit.placement import camera_rotation
from . import sources
from .camera import Camera
from .image import StokesImage
from .lights import DirectionalLight
from .raycast import BACKENDS, RayCaster, make_caster
from .render import RenderOptions, render_stokes
from .scene import SceneGeometry

__all__ = [
    "ArticulatedGeometry",
    "Hinge",
    "LightCurve",
    "LightCurveOptions",
    "light_curve",
    "rotation_about_axis",
]


def rotation_about_axis(axis: ArrayLike, angle_rad: float) -> NDArray[np.float64]:
    """(3, 3) right-handed rotation by ``angle_rad`` about the unit vector ``axis`` (Rodrigues)."""
    a = np.asarray(axis, dtype=float)
    a = a / np.linalg.norm(a)
    c, s = math.cos(angle_rad), math.sin(angle_rad)
    k = np.array([[0.0, -a[2], a[1]], [a[2], 0.0, -a[0]], [-a[1], a[0], 0.0]])
    return np.eye(3) + s * k + (1.0 - c) * (k @ k)


@dataclass(frozen=True)
class Hinge:
    """A part that rotates about an axis: ``vertices`` (indices into the geometry's vertex
    array), ``pivot`` (3,) a point on the axis and ``axis`` (3,) its direction (body frame, m).
    A hinge angle rotates the part right-handedly about ``axis`` from its pose in the base
    geometry (angle 0 = as given)."""

    name: str
    vertices: NDArray[np.int64]
    pivot: NDArray[np.float64]
    axis: NDArray[np.float64]

    def __post_init__(self) -> None:
        axis = np.asarray(self.axis, dtype=float).reshape(-1)
        if axis.shape != (3,) or not np.linalg.norm(axis) > 0:
            raise LeopolError(f"hinge {self.name!r}: axis must be a non-zero 3-vector")
        object.__setattr__(self, "axis", axis / np.linalg.norm(axis))
        object.__setattr__(self, "pivot", np.asarray(self.pivot, dtype=float).reshape(3))
        object.__setattr__(self, "vertices", np.asarray(self.vertices, dtype=np.int64))


@dataclass(frozen=True)
class ArticulatedGeometry:
    """A :class:`SceneGeometry` (body frame) with :class:`Hinge` parts (wings)."""

    base: SceneGeometry
    hinges: tuple[Hinge, ...] = ()

    def __post_init__(self) -> None:
        n = len(self.base.vertices)
        for h in self.hinges:
            if len(h.vertices) and (h.vertices.min() < 0 or h.vertices.max() >= n):
                raise LeopolError(f"hinge {h.name!r}: vertex indices out of range")

    def posed(self, angles_rad: ArrayLike) -> SceneGeometry:
        """The geometry with hinge ``i`` rotated by ``angles_rad[i]``."""
        angles = np.asarray(angles_rad, dtype=float).reshape(-1)
        if angles.shape != (len(self.hinges),):
            raise LeopolError(f"{len(self.hinges)} hinge angles expected (got {angles.size})")
        v = self.base.vertices.copy()
        for h, a in zip(self.hinges, angles, strict=True):
            if a == 0.0:
                continue
            r = rotation_about_axis(h.axis, float(a))
            v[h.vertices] = (v[h.vertices] - h.pivot) @ r.T + h.pivot
        b = self.base
        return SceneGeometry(v, b.triangles, b.material_index, b.materials, b.face_index,
                             b.object_index, b.object_names)


@dataclass(frozen=True)
class LightCurveOptions:
    """``method``: ``"faces"`` (default) or ``"grid"`` (module docstring). ``pixels_across``:
    pixels across the target's bounding-sphere diameter (>= 4), setting the pixel footprint
    ``p`` of the grid and the sample density of the faces method (one sample per p², at least
    one per face); ``margin``: relative margin around the sphere; ``samples``: n for n×n
    samples per pixel (grid) or n² times the density (faces); ``adaptive``: the renderer's
    adaptive supersampling (grid); ``max_face_samples``: cap per face (faces); ``seed``: of
    the jittered face samples (faces; per epoch ``[seed, i]``, so runs repeat exactly; None:
    stratum centroids, no jitter); ``shadows``,
    ``pbrdf``, ``backend``: as :class:`~.render.RenderOptions` (evaluation is per face).
    Light (:mod:`.sources`): ``band`` (a :class:`~..optics.spectral.Band` or its name; None:
    the materials' constants as given, one wavelength), ``spectral_tolerance`` and
    ``wavelengths`` (override) of the automatic wavelength count; ``earthshine``: "off",
    "on" or "auto" (skipped in an epoch where its share of S0, unshadowed — an upper bound —
    is below ``earthshine_tolerance``); ``earthshine_error``: the cap quadrature's estimated
    error allowed as a share of the epoch's S0 (the cap is refined until it is met, or at
    64 × 128, for the (normal, material) groups that need it); ``earthshine_albedo`` (None:
    the band's, else 0.3), ``earthshine_nodes`` (n_theta, n_phi) of the cap quadrature to
    start from (the fewest: 4 × 8 over the sunlit arcs; refined automatically,
    :mod:`.sources`), ``earthshine_rays``: the most shadow rays toward the Earth per visible
    face sample (faces method only; drawn by each sample's share of the earthshine, in rounds
    each planned from the blocked share found so far, until their standard error is within
    ``earthshine_ray_error`` × the epoch's S0 — None: half of ``earthshine_error``; 0:
    always all of them —,
    :class:`~.earth_shadows.ShadowRays`);
    ``extinction``: mag per air mass for the extincted magnitude
    column (None: the band's default)."""

    method: str = "faces"
    pixels_across: int = 128
    margin: float = 0.02
    samples: int = 1
    adaptive: bool = False
    max_face_samples: int = 1024
    seed: int | None = 0
    shadows: bool = True
    pbrdf: PBRDFOptions = MATERIAL_MODE
    backend: str = "auto"
    band: str | Band | None = None
    spectral_tolerance: float = 1e-3
    wavelengths: int | None = None
    earthshine: str = "off"
    earthshine_tolerance: float = 1e-3
    earthshine_albedo: float | None = None
    earthshine_nodes: tuple[int, int] = sources.EARTH_START_NODES
    earthshine_rays: int = 4
    earthshine_error: float = 1e-2
    earthshine_ray_error: float | None = None
    extinction: float | None = None

    def __post_init__(self) -> None:
        sources.check_source_options(self)
        if self.method not in ("faces", "grid"):
            raise LeopolError(f"method must be 'faces' or 'grid' (got {self.method!r})")
        if int(self.max_face_samples) != self.max_face_samples or self.max_face_samples < 1:
            raise LeopolError(f"max_face_samples must be a whole number >= 1 (got "
                              f"{self.max_face_samples})")
        if int(self.pixels_across) != self.pixels_across or not 4 <= self.pixels_across <= 4096:
            raise LeopolError(f"pixels_across must be a whole number in [4, 4096] (got "
                              f"{self.pixels_across})")
        if not (math.isfinite(self.margin) and 0.0 <= self.margin <= 1.0):
            raise LeopolError(f"margin must be in [0, 1] (got {self.margin})")
        if self.backend not in BACKENDS:
            raise LeopolError(f"backend must be one of {', '.join(BACKENDS)} "
                              f"(got {self.backend!r})")

    def render_options(self) -> RenderOptions:
        return RenderOptions(samples=self.samples, adaptive=self.adaptive, fidelity="per_face",
                             shadows=self.shadows, pbrdf=self.pbrdf, backend=self.backend,
                             band=self.band, wavelengths=self.wavelengths,
                             spectral_tolerance=self.spectral_tolerance)


@dataclass
class LightCurve:
    """Integrated polarimetry per epoch (N epochs; module docstring for units).

    ``S`` (N, 4): integrated Stokes, m² sr⁻¹ (radiant intensity per unit solar irradiance),
    camera basis, already scaled by ``sunlit_fraction``. ``dop`` (N,), ``aop_deg`` (N,)
    (NaN where S0 = 0). ``projected_area_m2``: the target's visible projected area (module
    docstring, per method); ``lit_area_m2``: the part that is also lit (and faces the Sun).
    ``pixel_size_m`` (N,): the footprint p; ``rays`` (N,): rays cast per epoch (view/primary +
    shadow). ``info``: method, backend, options, timing (``info["band"]``,
    ``info["earthshine"]``: the choices made).
    With earthshine: ``S`` is the total, ``S_earth`` (N, 4) the Earth's part (per unit solar
    irradiance, like S; ``S - S_earth`` is the Sun's), ``earth_error`` (N,) its estimated
    S0 error (quadrature + shadow-ray sampling), ``earth_skipped`` (N,) epochs where the
    automatic choice left it out. ``range_km``, ``elevation_deg`` (N,), when given, add the
    magnitude columns (:meth:`magnitude_columns`).
    """

    S: NDArray[np.float64]
    dop: NDArray[np.float64]
    aop_deg: NDArray[np.float64]
    sunlit_fraction: NDArray[np.float64]
    projected_area_m2: NDArray[np.float64]
    lit_area_m2: NDArray[np.float64]
    pixel_size_m: NDArray[np.float64]
    rays: NDArray[np.int64]
    info: dict[str, Any] = field(default_factory=dict)
    S_earth: NDArray[np.float64] | None = None
    earth_error: NDArray[np.float64] | None = None
    earth_skipped: NDArray[np.bool_] | None = None
    range_km: NDArray[np.float64] | None = None
    elevation_deg: NDArray[np.float64] | None = None

    def __len__(self) -> int:
        return len(self.S)

    @property
    def rays_total(self) -> int:
        return int(self.rays.sum())

    @classmethod
    def concatenate(cls, parts: list[LightCurve]) -> LightCurve:
        """One light curve from consecutive pieces (e.g. one per epoch); ``info`` of the first
        with summed rays, epochs and seconds."""
        if not parts:
            raise LeopolError("no light-curve pieces to concatenate")
        info = dict(parts[0].info)
        for key in ("rays_total", "epochs", "epochs_rendered", "seconds", "seconds_build",
                    "seconds_render"):
            if key in info:
                info[key] = sum(p.info.get(key, 0) for p in parts)
        if "earthshine" in info:
            info["earthshine"] = sources.merge_earth_summaries(
                [p.info["earthshine"] for p in parts if "earthshine" in p.info])
        extra = {}
        for f in ("S_earth", "earth_error", "earth_skipped", "range_km", "elevation_deg"):
            if all(getattr(p, f) is not None for p in parts):
                extra[f] = np.concatenate([getattr(p, f) for p in parts])
        return cls(*(np.concatenate([getattr(p, f) for p in parts]) for f in (
            "S", "dop", "aop_deg", "sunlit_fraction", "projected_area_m2", "lit_area_m2",
            "pixel_size_m", "rays")), info=info, **extra)

    def columns(self) -> dict[str, NDArray]:
        """Named per-epoch columns (for CSV): S0..S3 in m² sr⁻¹, dop, aop_deg, areas, rays."""
        return {
            "S0_m2_sr": self.S[:, 0], "S1_m2_sr": self.S[:, 1], "S2_m2_sr": self.S[:, 2],
            "S3_m2_sr": self.S[:, 3], "dop": self.dop, "aop_deg": self.aop_deg,
            "sunlit_fraction": self.sunlit_fraction,
            "projected_area_m2": self.projected_area_m2, "lit_area_m2": self.lit_area_m2,
            "pixel_size_m": self.pixel_size_m, "rays": self.rays,
            **sources.source_columns(self),
        }

    def magnitude_columns(self) -> dict[str, NDArray]:
        """Band magnitudes per epoch (:func:`.sources.magnitude_columns`; needs range_km)."""
        return sources.magnitude_columns(self)


def _as_vectors(name: str, a: ArrayLike, n: int | None) -> NDArray[np.float64]:
    v = np.atleast_2d(np.asarray(a, dtype=float))
    if v.ndim != 2 or v.shape[1] != 3 or (n is not None and len(v) != n):
        raise LeopolError(f"{name} must be (N, 3){'' if n is None else f' with N = {n}'} "
                          f"(got {v.shape})")
    norm = np.linalg.norm(v, axis=1)
    if not np.all(np.isfinite(norm)) or np.any(norm == 0):
        raise LeopolError(f"{name} must be finite non-zero vectors")
    return v / norm[:, None]


_STRATA: dict[int, NDArray[np.float64]] = {}


def triangle_strata(k: int) -> NDArray[np.float64]:
    """(k², 3, 2) barycentric (u, v) corners of the k² congruent sub-triangles of a triangle
    cut into k parts per side (points ``v0 + u (v1 − v0) + v (v2 − v0)``)."""
    if k not in _STRATA:
        g = np.array([[i / k, j / k] for i in range(k + 1) for j in range(k + 1)])
        at = {(i, j): g[i * (k + 1) + j] for i in range(k + 1) for j in range(k + 1 - i)}
        up = [(at[i, j], at[i + 1, j], at[i, j + 1]) for i in range(k) for j in range(k - i)]
        down = [(at[i + 1, j], at[i + 1, j + 1], at[i, j + 1])
                for i in range(k - 1) for j in range(k - 1 - i)]
        _STRATA[k] = np.array(up + down, dtype=float)
    return _STRATA[k]


def triangle_samples(k: int, rng: np.random.Generator | None = None, count: int = 1
                     ) -> NDArray[np.float64]:
    """(count, k², 2) barycentric (u, v): one point per sub-triangle of
    :func:`triangle_strata` — its centroid (``rng`` None) or uniform in it (jittered
    stratification: unbiased, and no aliasing with regular structures such as cell grids)."""
    st = triangle_strata(k)
    if rng is None:
        return np.broadcast_to(st.mean(axis=1), (count, len(st), 2))
    r = rng.random((count, len(st), 2))
    fold = r.sum(axis=-1) > 1.0
    r[fold] = 1.0 - r[fold]
    a = st[None, :, 0]
    return a + r[..., :1] * (st[None, :, 1] - a) + r[..., 1:] * (st[None, :, 2] - a)


def _faces_epoch(scene: SceneGeometry, caster: RayCaster, ks: NDArray, kv: NDArray,
                 rot: NDArray, pixel: float, radius: float, opt: LightCurveOptions,
                 rng: np.random.Generator | None, spectral: SpectralSampling | None = None,
                 earth: bool = False
                 ) -> tuple[NDArray, float, float, int, sources.EarthFaces | None]:
    """Integrated Stokes (4,), visible projected area, lit-and-visible projected area (m²),
    rays of one epoch by face sampling (module docstring) and, with ``earth``, what its
    earthshine needs (:class:`.sources.EarthFaces`, else None). ``spectral``: band-integrate."""
    normals = scene.face_normals
    areas = scene.face_areas
    cos_r = normals @ kv
    cos_i = normals @ ks
    front = np.flatnonzero((cos_r > 0) & (areas > 0))
    if not len(front):
        return np.zeros(4), 0.0, 0.0, 0, None
    # samples per face: one per (pixel / samples)² of projected area, >= 1, <= the cap
    density = (opt.samples / pixel) ** 2
    m = np.clip(np.ceil(areas[front] * cos_r[front] * density), 1, opt.max_face_samples)
    kk = np.ceil(np.sqrt(m)).astype(np.int64)
    corners = scene.corners()
    eps = 1e-5 * 2.0 * radius
    pts, owner = [], []
    first = np.empty(len(front), np.int64)  # each front face's samples: consecutive from here
    start = 0
    for k in np.unique(kk):
        rows = np.flatnonzero(kk == k)
        sel = front[rows]
        uv = triangle_samples(int(k), rng, len(sel))  # (F, k², 2)
        c = corners[sel]
        p = c[:, None, 0] + uv[..., :1] * (c[:, None, 1] - c[:, None, 0]) \
            + uv[..., 1:] * (c[:, None, 2] - c[:, None, 0])
        p = p + eps * normals[sel][:, None, :]
        pts.append(p.reshape(-1, 3))
        owner.append(np.repeat(sel, uv.shape[1]))
        first[rows] = start + np.arange(len(sel)) * uv.shape[1]
        start += len(sel) * uv.shape[1]
    points = np.concatenate(pts)
    face = np.concatenate(owner)
    per_face = np.bincount(face, minlength=scene.n_triangles).astype(float)
    hidden = caster.any_hit(points, np.broadcast_to(kv, points.shape))
    rays = len(points)
    seen = ~hidden
    lit_ok = seen & (cos_i[face] > 0)
    if opt.shadows and np.any(lit_ok):
        idx = np.flatnonzero(lit_ok)
        blocked = caster.any_hit(points[idx], np.broadcast_to(ks, (len(idx), 3)))
        rays += len(idx)
        lit_ok[idx[blocked]] = False
    with np.errstate(invalid="ignore", divide="ignore"):
        n_seen = np.bincount(face, weights=seen, minlength=scene.n_triangles)
        f_seen = n_seen / per_face
        f_lit = np.bincount(face, weights=lit_ok, minlength=scene.n_triangles) / per_face
    proj_area = areas * np.clip(cos_r, 0.0, None)
    visible_area = float(np.nansum((proj_area * f_seen)[front]))
    good = np.flatnonzero(np.nan_to_num(f_lit) > 0)
    mats = scene.materials
    total = np.zeros(4)
    weight = np.zeros(0)
    if len(good):
        weight = proj_area[good] * f_lit[good]
        mi = scene.material_index[good]
        x_cam, y_cam = np.broadcast_to(rot[:, 0], (len(good), 3)), \
            np.broadcast_to(rot[:, 1], (len(good), 3))

        # each material with its own model, band-integrated with ``spectral``
        st = surface_stokes_unpolarized(
            np.broadcast_to(ks, (len(good), 3)), np.broadcast_to(kv, (len(good), 3)),
            normals[good], mats, mi, options=opt.pbrdf, out_basis=(x_cam, y_cam),
            spectral=spectral)
        total = (st * (cos_i[good] * weight)[:, None]).sum(axis=0)
    handover = None
    if earth:
        seen_faces = np.flatnonzero(f_seen > 0)  # NaN (no samples) is not > 0
        row = np.searchsorted(front, seen_faces)  # (front ascending)
        handover = sources.EarthFaces(
            seen_faces, normals[seen_faces], scene.material_index[seen_faces],
            proj_area[seen_faces] * f_seen[seen_faces], points, first[row],
            n_seen[seen_faces].astype(np.int64), seen, kv, rot, caster, rng, float(total[0]))
    return total, visible_area, float(weight.sum()), rays, handover


def light_curve(geometry: SceneGeometry | ArticulatedGeometry, k_s: ArrayLike, k_v: ArrayLike,
                up: ArrayLike | None = None, sunlit_fraction: ArrayLike | None = None, *,
                hinge_angles: ArrayLike | None = None, options: LightCurveOptions | None = None,
                progress: Callable[[int, int, str], None] | None = None,
                on_image: Callable[[int, StokesImage], None] | None = None,
                camera_rotations: ArrayLike | None = None, first_epoch: int = 0,
                nadir: ArrayLike | None = None, distance_km: ArrayLike | None = None,
                range_km: ArrayLike | None = None, elevation_deg: ArrayLike | None = None,
                spectral_materials: Any = None) -> LightCurve:
    """Integrated Stokes light curve of ``geometry`` (body frame, metres) over N epochs.

    ``k_s``, ``k_v`` (N, 3): body-frame unit vectors toward the Sun and the observer. ``up``
    (N, 3): the image-up direction (body frame; projected onto the image plane), default body
    +Z; or ``camera_rotations`` (N, 3, 3): body-from-camera rotations (columns x, y, z = k_v)
    to use as they are. ``sunlit_fraction`` (N,) in [0, 1] (default 1). ``hinge_angles``
    (N, H) rad for an :class:`ArticulatedGeometry` (default 0). ``progress(i, N, text)`` after
    each epoch; ``on_image(i, image)`` receives each epoch's integration-grid image (its S
    scaled by the sunlit fraction) — e.g. to write EXRs. ``first_epoch``: index of the first
    epoch in a longer curve computed piecewise (it seeds the jittered samples, so pieces
    reproduce the whole). Earthshine (``options.earthshine`` not "off") needs ``nadir``
    (N, 3): body-frame unit vectors toward the Earth's centre, and ``distance_km`` (N,): the
    satellite's geocentric distance (:func:`.sources.earth_geometry` from a pass).
    ``range_km``, ``elevation_deg`` (N,): the observer's range and the target's elevation, for
    the magnitude columns. ``spectral_materials``: with ``options.band``, the
    :class:`~..optics.materials.Material` of each scene material (default: matched by name).
    Returns a :class:`LightCurve`.
    """
    opt = options or LightCurveOptions()
    if not isinstance(opt, LightCurveOptions):
        raise LeopolError("options must be a LightCurveOptions")
    ks = _as_vectors("k_s", k_s, None)
    n = len(ks)
    kv = _as_vectors("k_v", k_v, n)
    rots = None
    if camera_rotations is not None:
        rots = np.asarray(camera_rotations, dtype=float)
        if rots.shape != (n, 3, 3):
            raise LeopolError(f"camera_rotations must be (N, 3, 3) with N = {n} "
                              f"(got {rots.shape})")
        if np.abs(rots[:, :, 2] - kv).max() > 1e-6:
            raise LeopolError("camera_rotations: the z axes must equal k_v")
    ups = np.broadcast_to([0.0, 0.0, 1.0], (n, 3)) if up is None else _as_vectors("up", up, n)
    lit = np.ones(n) if sunlit_fraction is None else np.asarray(sunlit_fraction, dtype=float)
    if lit.shape != (n,) or not np.all((lit >= 0) & (lit <= 1)):
        raise LeopolError(f"sunlit_fraction must be (N,) = ({n},) values in [0, 1]")
    if isinstance(geometry, ArticulatedGeometry):
        art = geometry
    elif isinstance(geometry, SceneGeometry):
        art = ArticulatedGeometry(geometry)
    else:
        raise LeopolError("geometry must be a SceneGeometry or an ArticulatedGeometry")
    h = len(art.hinges)
    if hinge_angles is None or h == 0:
        angles = np.zeros((n, h))
    else:
        angles = np.asarray(hinge_angles, dtype=float).reshape(n, h)
    render_opt = opt.render_options()
    earth_geo = sources.check_earth_inputs(opt, n, nadir, distance_km)
    extra = sources.check_observer_inputs(n, range_km, elevation_deg)
    band = None if opt.band is None else get_band(opt.band)
    # The wavelengths depend on the band, the materials (the same in every pose) and the β of
    # all epochs: chosen once, before the epochs.
    spectral: SpectralSampling | None = None if band is None else sources.sampling_for(
        band, art.base.materials, ks, kv, opt, spectral_materials)
    S_earth = np.zeros((n, 4)) if earth_geo is not None else None
    earth_err = np.zeros(n) if earth_geo is not None else None
    earth_skip = np.zeros(n, bool) if earth_geo is not None else None
    earth_log: list[sources.EarthEpoch] = []

    S = np.zeros((n, 4))
    proj = np.zeros(n)
    lit_area = np.zeros(n)
    pix = np.zeros(n)
    rays = np.zeros(n, np.int64)
    caster: RayCaster | None = None
    caster_key: bytes | None = None
    backend = ""
    timing = {"build": 0.0, "render": 0.0}
    # Earthshine is evaluated for blocks of epochs after their Sun passes (one optics call
    # per stage for the block, :func:`.sources.earthshine_epochs`); the epochs' progress is
    # reported when their block is done.
    pending: list[tuple[int, sources.EarthEpoch, sources.EarthFaces]] = []
    unreported: list[int] = []
    pending_points = pending_triangles = 0

    def report(i: int) -> None:
        if progress:
            progress(i + 1, n, "in the Earth's shadow" if lit[i] <= 0.0 else
                     f"S0 {S[i, 0]:.4g} m2/sr, {rays[i]} rays")

    def flush() -> None:
        nonlocal pending_points, pending_triangles
        t0 = time.perf_counter()
        if pending:
            sources.earthshine_epochs([e for _, e, _ in pending], [x for _, _, x in pending],
                                      art.base.materials, opt, spectral)
        for i, earth, _ in pending:
            S_earth[i], earth_err[i], earth_skip[i] = earth.S, earth.error, earth.skipped
            S[i] += earth.S
            rays[i] += earth.rays
        timing["render"] += time.perf_counter() - t0
        pending.clear()
        pending_points = pending_triangles = 0
        for i in unreported:
            report(i)
        unreported.clear()

    start = time.perf_counter()
    for i in range(n):
        if lit[i] <= 0.0:
            if pending:
                unreported.append(i)
            else:
                report(i)
            continue
        key = angles[i].tobytes()
        if caster is None or key != caster_key:
            scene = art.posed(angles[i]) if h else art.base
            t0 = time.perf_counter()
            caster = make_caster(scene, opt.backend)
            timing["build"] += time.perf_counter() - t0
            caster_key = key
            lo, hi = scene.bounds()
            center = 0.5 * (lo + hi)
            radius = 0.5 * float(np.linalg.norm(hi - lo))
            if not radius > 0:
                raise LeopolError("the target has zero size")
            backend = caster.name
        rot = rots[i] if rots is not None else camera_rotation(kv[i], ups[i])[0]
        scale = 2.0 * radius * (1.0 + opt.margin)
        t0 = time.perf_counter()
        image = None
        if opt.method == "grid" or on_image is not None:
            cam = Camera(position=center + 3.0 * radius * kv[i], rotation=rot,
                         width=opt.pixels_across, height=opt.pixels_across,
                         projection="orthographic", ortho_scale=scale, sensor_fit="HORIZONTAL")
            image = render_stokes(scene, cam, DirectionalLight(ks[i], 1.0), render_opt,
                                  caster=caster, spectral_materials=spectral_materials)
        pix[i] = scale / opt.pixels_across
        if opt.method == "grid":
            p2 = pix[i] ** 2
            s64 = image.S.astype(np.float64)
            S[i] = s64.sum(axis=(0, 1)) * p2 * lit[i]
            proj[i] = float(image.mask.astype(np.float64).sum()) * p2
            lit_area[i] = float(np.count_nonzero(s64[..., 0] > 0)) * p2
            rays[i] = image.stats.rays_total
        else:
            rng = None if opt.seed is None else np.random.default_rng([opt.seed,
                                                                        first_epoch + i])
            s_i, proj[i], lit_area[i], rays[i], handover = _faces_epoch(
                scene, caster, ks[i], kv[i], rot, pix[i], radius, opt, rng, spectral,
                earth_geo is not None)
            S[i] = s_i * lit[i]
            if earth_geo is not None:
                earth = sources.EarthEpoch.make(earth_geo, i, ks[i], band, opt, lit[i])
                earth_log.append(earth)
                if handover is not None:
                    if not pending or pending[-1][2].caster is not caster:
                        pending_triangles += scene.n_triangles  # one more caster kept
                    pending.append((i, earth, handover))
                    pending_points += len(handover.points)
            if image is not None:  # the EXR's image was rendered on top
                rays[i] += image.stats.rays_total
        timing["render"] += time.perf_counter() - t0
        if on_image is not None and image is not None:
            if lit[i] != 1.0:
                image.S *= np.float32(lit[i])
            on_image(i, image)
        if pending or unreported:
            unreported.append(i)
            if (len(pending) >= sources.EARTH_BLOCK_EPOCHS
                    or pending_points >= sources.EARTH_BLOCK_POINTS
                    or pending_triangles >= sources.EARTH_BLOCK_TRIANGLES):
                flush()
        else:
            report(i)
    flush()
    s0 = S[:, 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        dop = np.where(s0 > 0, np.hypot(S[:, 1], S[:, 2]) / np.where(s0 > 0, s0, 1.0), 0.0)
        pol = np.hypot(S[:, 1], S[:, 2]) > 0
        aop = np.where((s0 > 0) & pol, 0.5 * np.degrees(np.arctan2(S[:, 2], S[:, 1])), np.nan)
    aop = np.where(aop <= -90.0, aop + 180.0, aop)
    info = {
        "units": "S: radiant intensity per unit solar irradiance, m^2 sr^-1 (radiance per "
                 "unit irradiance integrated over the projected area); camera Stokes basis",
        "method": opt.method, "backend": backend, "epochs": n,
        "epochs_rendered": int(np.count_nonzero(lit > 0)),
        "pixels_across": opt.pixels_across, "margin": opt.margin, "samples": opt.samples,
        "max_face_samples": opt.max_face_samples, "seed": opt.seed,
        "adaptive": opt.adaptive, "shadows": opt.shadows,
        "shadowing": opt.pbrdf.shadowing, "diffuse": opt.pbrdf.diffuse,
        "n_triangles": art.base.n_triangles, "hinges": [hg.name for hg in art.hinges],
        "rays_total": int(rays.sum()), "seconds": time.perf_counter() - start,
        "seconds_build": timing["build"], "seconds_render": timing["render"],
    }
    if spectral is not None:
        info["band"] = spectral.describe()
    if opt.extinction is not None:
        info["extinction_mag_per_airmass"] = opt.extinction
    if earth_geo is not None:
        info["earthshine"] = sources.earth_summary(earth_log, opt)
    return LightCurve(S, dop, aop, lit, proj, lit_area, pix, rays, info, S_earth, earth_err,
                      earth_skip, *extra)

