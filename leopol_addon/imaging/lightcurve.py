"""Polarimetric light curves: the integrated Stokes vector of a whole (unresolved) target.

Most LEO satellites are unresolved from the ground; what a polarimeter measures is the
target's integrated Stokes vector over time. :func:`light_curve` computes it per epoch from the
body-frame geometry (``k_s``, ``k_v`` and the camera's image-up direction per epoch, e.g. from
:func:`~leopol_addon.orbit.placement.scene_placement`) with :func:`~.render.render_stokes`:

* Each epoch is rendered with an **orthographic** camera looking along ``-k_v`` (the distant
  observer: a 10 m target at 400 km subtends 25 µrad, so k_v is constant across it to 1e-5 rad)
  and a directional Sun along ``k_s``, with per-face pBRDF evaluation (exact for this pair).
* The image is an **integration grid**, not the observer's detector: ``pixels_across`` pixels
  span the target's bounding-sphere diameter (times ``1 + margin``), so the pixel footprint
  ``p`` (metres) follows the target's size, and only the pixels inside the target's projected
  bounding box cast rays. An unresolved target needs no megapixel image: the integral
  converges as the pixel count along the silhouette (``rays_total`` is reported).
* Integrated Stokes: ``S_int = Σ_pixels S_pixel · p²`` — pixel radiance per unit solar
  irradiance (sr⁻¹) times the pixel's area perpendicular to the view (m²), i.e. the target's
  **radiant intensity per unit solar irradiance**, units m² sr⁻¹ (an effective area per
  steradian). For a flat plate of area A this is ``f · cos θi · cos θr · A``. The irradiance at
  an observer at range r is ``E_sun · S0_int / r²``.
* Earth's shadow: ``S_int`` is multiplied by the epoch's ``sunlit_fraction`` (the visible part
  of the solar disc); epochs in umbra (fraction 0) cast no rays and are exactly 0.

Stokes basis: the camera's (physics.md §6: x = image right, y = image up, propagation toward
the observer), constant across an orthographic image, so pixel Stokes vectors add. DOP =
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
from ..optics.pbrdf import PAPER_MODE, PBRDFOptions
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
    """``pixels_across``: integration-grid pixels across the target's bounding-sphere diameter
    (>= 4); ``margin``: relative margin around it; ``samples``/``adaptive``/``shadows``/
    ``pbrdf``/``backend``: as :class:`~.render.RenderOptions` (fidelity is always per_face)."""

    pixels_across: int = 64
    margin: float = 0.02
    samples: int = 1
    adaptive: bool = False
    shadows: bool = True
    pbrdf: PBRDFOptions = PAPER_MODE
    backend: str = "auto"

    def __post_init__(self) -> None:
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
                             shadows=self.shadows, pbrdf=self.pbrdf, backend=self.backend)


@dataclass
class LightCurve:
    """Integrated polarimetry per epoch (N epochs; module docstring for units).

    ``S`` (N, 4): integrated Stokes, m² sr⁻¹ (radiant intensity per unit solar irradiance),
    camera basis, already scaled by ``sunlit_fraction``. ``dop`` (N,), ``aop_deg`` (N,)
    (NaN where S0 = 0). ``projected_area_m2``: area of the integration-grid pixels that hit the
    target (its silhouette); ``lit_area_m2``: of those that are lit and seen. ``pixel_size_m``
    (N,), ``rays`` (N,) primary + shadow rays per epoch. ``info``: backend, options, timing.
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
        return cls(*(np.concatenate([getattr(p, f) for p in parts]) for f in (
            "S", "dop", "aop_deg", "sunlit_fraction", "projected_area_m2", "lit_area_m2",
            "pixel_size_m", "rays")), info=info)

    def columns(self) -> dict[str, NDArray]:
        """Named per-epoch columns (for CSV): S0..S3 in m² sr⁻¹, dop, aop_deg, areas, rays."""
        return {
            "S0_m2_sr": self.S[:, 0], "S1_m2_sr": self.S[:, 1], "S2_m2_sr": self.S[:, 2],
            "S3_m2_sr": self.S[:, 3], "dop": self.dop, "aop_deg": self.aop_deg,
            "sunlit_fraction": self.sunlit_fraction,
            "projected_area_m2": self.projected_area_m2, "lit_area_m2": self.lit_area_m2,
            "pixel_size_m": self.pixel_size_m, "rays": self.rays,
        }


def _as_vectors(name: str, a: ArrayLike, n: int | None) -> NDArray[np.float64]:
    v = np.atleast_2d(np.asarray(a, dtype=float))
    if v.ndim != 2 or v.shape[1] != 3 or (n is not None and len(v) != n):
        raise LeopolError(f"{name} must be (N, 3){'' if n is None else f' with N = {n}'} "
                          f"(got {v.shape})")
    norm = np.linalg.norm(v, axis=1)
    if not np.all(np.isfinite(norm)) or np.any(norm == 0):
        raise LeopolError(f"{name} must be finite non-zero vectors")
    return v / norm[:, None]


def _camera_rotation(k_v: NDArray, up: NDArray) -> NDArray[np.float64]:
    z = k_v
    x = np.cross(up, z)
    nx = np.linalg.norm(x)
    if nx < 1e-9:
        x = np.cross([1.0, 0.0, 0.0] if abs(z[0]) < 0.9 else [0.0, 1.0, 0.0], z)
        nx = np.linalg.norm(x)
    x = x / nx
    return np.column_stack([x, np.cross(z, x), z])


def light_curve(geometry: SceneGeometry | ArticulatedGeometry, k_s: ArrayLike, k_v: ArrayLike,
                up: ArrayLike | None = None, sunlit_fraction: ArrayLike | None = None, *,
                hinge_angles: ArrayLike | None = None, options: LightCurveOptions | None = None,
                progress: Callable[[int, int, str], None] | None = None,
                on_image: Callable[[int, StokesImage], None] | None = None,
                camera_rotations: ArrayLike | None = None) -> LightCurve:
    """Integrated Stokes light curve of ``geometry`` (body frame, metres) over N epochs.

    ``k_s``, ``k_v`` (N, 3): body-frame unit vectors toward the Sun and the observer. ``up``
    (N, 3): the image-up direction (body frame; projected onto the image plane), default body
    +Z; or ``camera_rotations`` (N, 3, 3): body-from-camera rotations (columns x, y, z = k_v)
    to use as they are. ``sunlit_fraction`` (N,) in [0, 1] (default 1). ``hinge_angles``
    (N, H) rad for an :class:`ArticulatedGeometry` (default 0). ``progress(i, N, text)`` after
    each epoch; ``on_image(i, image)`` receives each epoch's integration-grid image (its S
    scaled by the sunlit fraction) — e.g. to write EXRs. Returns a :class:`LightCurve`.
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

    S = np.zeros((n, 4))
    proj = np.zeros(n)
    lit_area = np.zeros(n)
    pix = np.zeros(n)
    rays = np.zeros(n, np.int64)
    caster: RayCaster | None = None
    caster_key: bytes | None = None
    backend = ""
    timing = {"build": 0.0, "render": 0.0}
    start = time.perf_counter()
    for i in range(n):
        if lit[i] <= 0.0:
            if progress:
                progress(i + 1, n, "in the Earth's shadow")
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
        rot = rots[i] if rots is not None else _camera_rotation(kv[i], ups[i])
        scale = 2.0 * radius * (1.0 + opt.margin)
        cam = Camera(position=center + 3.0 * radius * kv[i], rotation=rot,
                     width=opt.pixels_across, height=opt.pixels_across,
                     projection="orthographic", ortho_scale=scale, sensor_fit="HORIZONTAL")
        t0 = time.perf_counter()
        image = render_stokes(scene, cam, DirectionalLight(ks[i], 1.0), render_opt,
                              caster=caster)
        timing["render"] += time.perf_counter() - t0
        p2 = cam.pixel_size ** 2
        s64 = image.S.astype(np.float64)
        S[i] = s64.sum(axis=(0, 1)) * p2 * lit[i]
        proj[i] = float(image.mask.astype(np.float64).sum()) * p2
        lit_area[i] = float(np.count_nonzero(s64[..., 0] > 0)) * p2
        pix[i] = cam.pixel_size
        rays[i] = image.stats.rays_total
        if on_image is not None:
            if lit[i] != 1.0:
                image.S *= np.float32(lit[i])
            on_image(i, image)
        if progress:
            progress(i + 1, n, f"S0 {S[i, 0]:.4g} m2/sr, {rays[i]} rays")
    s0 = S[:, 0]
    with np.errstate(divide="ignore", invalid="ignore"):
        dop = np.where(s0 > 0, np.hypot(S[:, 1], S[:, 2]) / np.where(s0 > 0, s0, 1.0), 0.0)
        pol = np.hypot(S[:, 1], S[:, 2]) > 0
        aop = np.where((s0 > 0) & pol, 0.5 * np.degrees(np.arctan2(S[:, 2], S[:, 1])), np.nan)
    aop = np.where(aop <= -90.0, aop + 180.0, aop)
    info = {
        "units": "S: radiant intensity per unit solar irradiance, m^2 sr^-1 (sum of pixel "
                 "radiance per unit irradiance times pixel area); camera Stokes basis",
        "backend": backend, "epochs": n, "epochs_rendered": int(np.count_nonzero(lit > 0)),
        "pixels_across": opt.pixels_across, "margin": opt.margin, "samples": opt.samples,
        "adaptive": opt.adaptive, "shadows": opt.shadows,
        "shadowing": opt.pbrdf.shadowing, "diffuse": opt.pbrdf.diffuse,
        "n_triangles": art.base.n_triangles, "hinges": [hg.name for hg in art.hinges],
        "rays_total": int(rays.sum()), "seconds": time.perf_counter() - start,
        "seconds_build": timing["build"], "seconds_render": timing["render"],
    }
    return LightCurve(S, dop, aop, lit, proj, lit_area, pix, rays, info)

