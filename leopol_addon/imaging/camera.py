"""The observer camera: Blender's camera model, the paper's detector (Eqs. 13–14), rays.

Frames and conventions
----------------------
* Pose: ``position`` (3,) in world metres and ``rotation`` (3, 3), world-from-camera: its columns
  are the camera's x, y, z axes in world coordinates (the 3×3 part of Blender's
  ``camera.matrix_world`` with the scale removed). As in Blender the camera looks along its
  −Z axis, +X is image right and +Y image up.
* Pixels: ``width`` × ``height`` (Blender's resolution_x × resolution_y at 100 %, square pixels).
  Continuous pixel coordinates ``(u, v)``: ``u`` grows to the right from 0 at the left edge,
  ``v`` grows downward from 0 at the top edge; pixel ``(row, col)`` covers
  ``[col, col+1) × [row, row+1)`` and its centre is ``(col + ½, row + ½)``. Array row 0 is the
  top of the image (physics.md §6).
* The view plane follows Blender's ``BKE_camera_params_compute_viewplane``:
  ``sensor_fit`` AUTO fits ``sensor_width`` (not ``sensor_height``) to the *larger* of width
  and height, HORIZONTAL fits ``sensor_width`` to the width, VERTICAL fits ``sensor_height`` to
  the height; an orthographic camera's ``ortho_scale`` (metres) spans the same fitted side
  (for AUTO: the larger side). ``shift_x``/``shift_y`` are in units of the fitted side.
  leopol does not clip (no clip_start/clip_end): the whole target is rendered.
* Stokes basis (physics.md §6): x = image right, y = image up, propagation toward the camera.
  For a ray arriving along ``k_v`` (from the surface toward the camera) leopol uses
  ``x = (y_cam × k_v)/|…|``, ``y = k_v × x`` — exactly (x_cam, y_cam) for an orthographic camera
  and on the optical axis, and the same per-ray basis as Mitsuba 3's ``stokes`` integrator
  (``x = d × up`` with ``d = −k_v``) off axis.

The paper's detector (Eqs. 13–14)
---------------------------------
The paper gives ``HFoV = arcsin(d/f)·M``, ``VFoV = arcsin(d/f)·N`` for an M×N detector of
pixel pitch d behind optics of focal length f: M pixels of equal angular size arcsin(d/f).
A pinhole camera with a flat sensor of width M·d has ``HFoV = 2·atan(M·d / 2f)`` instead;
the two agree to first order and differ by the relative amount ≈ (M·d/f)²/12 (+ (d/f)²/6):
2e-4 for a 512-pixel, 6.5 µm, 50 mm system; 1.4 % for 4096 × 5 µm behind 50 mm.
:meth:`Camera.from_detector` defaults to ``fov="paper"``: lens = f and
``sensor_width = 2·f·tan(HFoV_Eq13 / 2)``, so the horizontal field of view is exactly Eq. 13
(the same choice as ``operators/detector.py``, so a Blender camera set up by
``leopol.apply_detector`` and this camera agree); the pixels are then equal steps on a flat
sensor of pitch ``sensor_width/M`` (within that relative difference of d) and the vertical field
of view is ``2·atan(tan(HFoV/2)·N/M)`` (Eq. 14 up to terms of order (M·d/f)³).
``fov="sensor"`` uses the physical sensor width M·d (pixel pitch exactly d).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field
from typing import Literal

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import LeopolError
from ..orbit.placement import camera_rotation

Projection = Literal["perspective", "orthographic"]
SensorFit = Literal["AUTO", "HORIZONTAL", "VERTICAL"]


def look_at_rotation(position: ArrayLike, target: ArrayLike,
                     up: ArrayLike = (0.0, 0.0, 1.0)) -> NDArray[np.float64]:
    """World-from-camera rotation of a camera at ``position`` looking at ``target``
    (camera −Z toward the target, +Y as close to ``up`` as possible)."""
    p = np.asarray(position, dtype=float)
    forward = np.asarray(target, dtype=float) - p
    return rotation_from_view(-forward, up)


def rotation_from_view(k_v: ArrayLike, up: ArrayLike = (0.0, 0.0, 1.0)) -> NDArray[np.float64]:
    """World-from-camera rotation (3, 3) whose +Z axis is ``k_v`` (the direction from the target
    toward the camera) and whose +Y is as close to ``up`` as possible: the one definition,
    :func:`~leopol_addon.orbit.placement.camera_rotation` (its fallback where ``up`` is
    parallel to the view)."""
    z = np.asarray(k_v, dtype=float).reshape(-1)
    norm = np.linalg.norm(z)
    if z.shape != (3,) or not np.isfinite(norm) or norm == 0:
        raise LeopolError("the view direction must be a finite, non-zero vector")
    return camera_rotation(z / norm, np.asarray(up, dtype=float))[0]


def stratified_offsets(n: int) -> NDArray[np.float64]:
    """(n², 2) sub-pixel offsets ``((j + ½)/n, (i + ½)/n)`` in [0, 1)², as (du, dv), row-major
    over (i = sub-row, j = sub-column); n = 1 is the pixel centre."""
    if n < 1:
        raise LeopolError(f"samples per pixel side must be >= 1 (got {n})")
    g = (np.arange(n) + 0.5) / n
    dv, du = np.meshgrid(g, g, indexing="ij")
    return np.column_stack([du.ravel(), dv.ravel()])


@dataclass(frozen=True)
class Camera:
    """A Blender-style perspective or orthographic camera (module docstring for frames).

    position: (3,) world metres; rotation: (3, 3) world-from-camera (orthonormal, det +1);
    width, height: pixels; focal_length_mm, sensor_width_mm, sensor_height_mm: Blender's lens
    and sensor (perspective); sensor_fit: "AUTO" | "HORIZONTAL" | "VERTICAL"; ortho_scale:
    metres across the fitted side (orthographic); shift_x, shift_y: Blender's lens shift.
    """

    position: NDArray[np.float64]
    rotation: NDArray[np.float64]
    width: int
    height: int
    projection: Projection = "perspective"
    focal_length_mm: float = 50.0
    sensor_width_mm: float = 36.0
    sensor_height_mm: float = 24.0
    sensor_fit: SensorFit = "AUTO"
    ortho_scale: float = 1.0
    shift_x: float = 0.0
    shift_y: float = 0.0
    _plane: tuple[float, float, float] = field(init=False, repr=False, compare=False)

    def __post_init__(self) -> None:
        pos = np.asarray(self.position, dtype=float).reshape(-1)
        rot = np.asarray(self.rotation, dtype=float)
        if pos.shape != (3,) or not np.all(np.isfinite(pos)):
            raise LeopolError(f"camera position must be 3 finite numbers (got {self.position!r})")
        if rot.shape != (3, 3) or not np.all(np.isfinite(rot)):
            raise LeopolError("camera rotation must be a finite 3x3 matrix")
        if (np.abs(rot.T @ rot - np.eye(3)).max() > 1e-6
                or abs(np.linalg.det(rot) - 1.0) > 1e-6):
            raise LeopolError("camera rotation must be orthonormal with det +1 (remove scale "
                              "from matrix_world: Camera.from_matrix_world does)")
        for label, value in (("width", self.width), ("height", self.height)):
            if int(value) != value or value < 1:
                raise LeopolError(f"camera {label} must be a whole number of pixels >= 1 "
                                  f"(got {value})")
        if self.projection not in ("perspective", "orthographic"):
            raise LeopolError("camera projection must be 'perspective' or 'orthographic' "
                              f"(got {self.projection!r})")
        if self.sensor_fit not in ("AUTO", "HORIZONTAL", "VERTICAL"):
            raise LeopolError("sensor_fit must be 'AUTO', 'HORIZONTAL' or 'VERTICAL' "
                              f"(got {self.sensor_fit!r})")
        for label in ("focal_length_mm", "sensor_width_mm", "sensor_height_mm", "ortho_scale"):
            value = float(getattr(self, label))
            if not (math.isfinite(value) and value > 0):
                raise LeopolError(f"camera {label} must be > 0 (got {value})")
        for label in ("shift_x", "shift_y"):
            if not math.isfinite(float(getattr(self, label))):
                raise LeopolError(f"camera {label} must be finite")
        object.__setattr__(self, "position", pos)
        object.__setattr__(self, "rotation", rot)
        object.__setattr__(self, "width", int(self.width))
        object.__setattr__(self, "height", int(self.height))
        # Blender's view plane: pixel size (at unit distance, or metres for ortho) and shift.
        fit = self.sensor_fit
        if fit == "AUTO":
            fit = "HORIZONTAL" if self.width >= self.height else "VERTICAL"
        viewfac = float(self.width if fit == "HORIZONTAL" else self.height)
        if self.projection == "orthographic":
            size = float(self.ortho_scale)
        else:
            sensor = self.sensor_height_mm if self.sensor_fit == "VERTICAL" else \
                self.sensor_width_mm
            size = float(sensor) / float(self.focal_length_mm)
        pix = size / viewfac
        object.__setattr__(self, "_plane", (pix, self.shift_x * viewfac, self.shift_y * viewfac))

    # ------------------------------------------------------------------ constructors
    @classmethod
    def from_matrix_world(cls, matrix_world: ArrayLike, width: int, height: int,
                          **kwargs) -> Camera:
        """From a Blender-style 4×4 ``matrix_world`` (scale removed from its columns)."""
        m = np.asarray(matrix_world, dtype=float)
        if m.shape != (4, 4):
            raise LeopolError(f"matrix_world must be 4x4 (got {m.shape})")
        r = m[:3, :3]
        scale = np.linalg.norm(r, axis=0)
        if np.any(scale <= 0):
            raise LeopolError("matrix_world has a zero scale")
        return cls(position=m[:3, 3], rotation=r / scale, width=width, height=height, **kwargs)

    @classmethod
    def from_detector(cls, pixels_x: int, pixels_y: int, pixel_pitch_um: float,
                      focal_length_mm: float, position: ArrayLike, rotation: ArrayLike,
                      fov: Literal["paper", "sensor"] = "paper") -> Camera:
        """A perspective camera for an M×N detector of pitch d (µm) behind focal length f (mm).

        ``fov="paper"``: horizontal field of view exactly Eq. 13, ``HFoV = arcsin(d/f)·M``
        (lens f, sensor width 2·f·tan(HFoV/2), sensor_fit HORIZONTAL); ``fov="sensor"``: the
        flat sensor of width M·d, ``HFoV = 2·atan(M·d/2f)`` (module docstring).
        """
        if int(pixels_x) != pixels_x or int(pixels_y) != pixels_y or pixels_x < 1 \
                or pixels_y < 1:
            raise LeopolError(f"detector pixels must be whole numbers >= 1 (got {pixels_x} x "
                              f"{pixels_y})")
        if not (pixel_pitch_um > 0 and focal_length_mm > 0):
            raise LeopolError(f"pixel_pitch_um and focal_length_mm must be > 0 (got "
                              f"{pixel_pitch_um}, {focal_length_mm})")
        ratio = pixel_pitch_um * 1e-3 / focal_length_mm
        if ratio >= 1.0:
            raise LeopolError(f"pixel_pitch_um ({pixel_pitch_um} µm) must be smaller than "
                              f"focal_length_mm ({focal_length_mm} mm)")
        if fov == "paper":
            hfov = math.asin(ratio) * pixels_x
            if max(hfov, math.asin(ratio) * pixels_y) >= math.pi:
                raise LeopolError("the detector's field of view (Eq. 13-14) must be below 180 "
                                  "deg: fewer or smaller pixels, or a longer focal length")
            sensor = 2.0 * focal_length_mm * math.tan(hfov / 2.0)
        elif fov == "sensor":
            sensor = pixels_x * pixel_pitch_um * 1e-3
        else:
            raise LeopolError(f"fov must be 'paper' or 'sensor' (got {fov!r})")
        return cls(position=np.asarray(position, dtype=float), rotation=rotation,
                   width=int(pixels_x), height=int(pixels_y), projection="perspective",
                   focal_length_mm=float(focal_length_mm), sensor_width_mm=sensor,
                   sensor_height_mm=sensor * pixels_y / pixels_x, sensor_fit="HORIZONTAL")

    # ------------------------------------------------------------------ basics
    @property
    def is_orthographic(self) -> bool:
        return self.projection == "orthographic"

    @property
    def pixel_size(self) -> float:
        """Pixel pitch on the view plane: at unit distance (perspective, dimensionless) or in
        metres (orthographic)."""
        return self._plane[0]

    @property
    def axes(self) -> tuple[NDArray, NDArray, NDArray]:
        """World-space camera axes: (x = image right, y = image up, z = toward the viewer)."""
        r = self.rotation
        return r[:, 0], r[:, 1], r[:, 2]

    @property
    def view_direction(self) -> NDArray[np.float64]:
        """World direction the camera looks along (its −Z axis)."""
        return -self.rotation[:, 2]

    def _half_extent(self, size_px: int, shift_px: float) -> tuple[float, float]:
        pix = self._plane[0]
        return ((-0.5 * size_px + shift_px) * pix, (0.5 * size_px + shift_px) * pix)

    @property
    def hfov_deg(self) -> float:
        """Horizontal field of view in degrees (perspective; 0 for orthographic)."""
        if self.is_orthographic:
            return 0.0
        lo, hi = self._half_extent(self.width, self._plane[1])
        return math.degrees(math.atan(hi) - math.atan(lo))

    @property
    def vfov_deg(self) -> float:
        """Vertical field of view in degrees (perspective; 0 for orthographic)."""
        if self.is_orthographic:
            return 0.0
        lo, hi = self._half_extent(self.height, self._plane[2])
        return math.degrees(math.atan(hi) - math.atan(lo))

    def describe(self) -> dict:
        """JSON-able description (degrees, millimetres, metres) for metadata."""
        d = {
            "projection": self.projection,
            "resolution": [self.width, self.height],
            "position_m": self.position.tolist(),
            "rotation_world_from_camera": self.rotation.tolist(),
            "sensor_fit": self.sensor_fit,
            "shift": [self.shift_x, self.shift_y],
        }
        if self.is_orthographic:
            d["ortho_scale_m"] = self.ortho_scale
            d["pixel_size_m"] = self.pixel_size
        else:
            d.update(focal_length_mm=self.focal_length_mm, sensor_width_mm=self.sensor_width_mm,
                     sensor_height_mm=self.sensor_height_mm, hfov_deg=self.hfov_deg,
                     vfov_deg=self.vfov_deg, ifov_urad=self.pixel_size * 1e6)
        return d

    # ------------------------------------------------------------------ sampling and rays
    def pixel_centers(self, rows: ArrayLike | None = None, cols: ArrayLike | None = None
                      ) -> tuple[NDArray, NDArray]:
        """(u, v) pixel-coordinate grids (len(rows), len(cols)) of the pixel centres."""
        rows = np.arange(self.height) if rows is None else np.asarray(rows)
        cols = np.arange(self.width) if cols is None else np.asarray(cols)
        v, u = np.meshgrid(rows + 0.5, cols + 0.5, indexing="ij")
        return u, v

    def sample_positions(self, rows: ArrayLike, cols: ArrayLike, n: int = 1
                         ) -> tuple[NDArray, NDArray]:
        """(u, v) of the n×n stratified samples of each pixel, shape (len(rows), len(cols), n²);
        sample order as :func:`stratified_offsets`."""
        off = stratified_offsets(n)
        rows = np.asarray(rows, dtype=float)
        cols = np.asarray(cols, dtype=float)
        u = cols[None, :, None] + off[None, None, :, 0]
        v = rows[:, None, None] + off[None, None, :, 1]
        return np.broadcast_to(u, (len(rows), len(cols), len(off))), \
            np.broadcast_to(v, (len(rows), len(cols), len(off)))

    def plane_coordinates(self, u: ArrayLike, v: ArrayLike) -> tuple[NDArray, NDArray]:
        """Camera-frame view-plane coordinates (x, y) of pixel coordinates (u, v): at unit
        distance in front of a perspective camera, in metres on an orthographic one."""
        pix, sx, sy = self._plane
        x = (np.asarray(u, dtype=float) - 0.5 * self.width + sx) * pix
        y = (0.5 * self.height - np.asarray(v, dtype=float) + sy) * pix
        return x, y

    def generate_rays(self, u: ArrayLike, v: ArrayLike) -> tuple[NDArray, NDArray]:
        """World rays through pixel coordinates (u, v) (any equal shapes S):
        origins (S..., 3) and unit directions (S..., 3), float64. Perspective rays start at
        the camera position, orthographic rays on the camera's z = 0 plane."""
        x, y = self.plane_coordinates(u, v)
        r = self.rotation
        if self.is_orthographic:
            origins = self.position + x[..., None] * r[:, 0] + y[..., None] * r[:, 1]
            directions = np.broadcast_to(-r[:, 2], origins.shape).copy()
            return origins, directions
        inv = 1.0 / np.sqrt(x * x + y * y + 1.0)
        d = (x * inv)[..., None] * r[:, 0] + (y * inv)[..., None] * r[:, 1] \
            - inv[..., None] * r[:, 2]
        return np.broadcast_to(self.position, d.shape).copy(), d

    def project(self, points: ArrayLike) -> tuple[NDArray, NDArray, NDArray]:
        """Pixel coordinates (u, v) and depth of world points (..., 3). Depth is the distance
        in front of the camera along its view axis (metres); points with depth <= 0 are behind
        a perspective camera and their (u, v) are NaN."""
        p = np.asarray(points, dtype=float) - self.position
        cam = p @ self.rotation  # camera-frame coordinates
        depth = -cam[..., 2]
        pix, sx, sy = self._plane
        if self.is_orthographic:
            x, y = cam[..., 0], cam[..., 1]
        else:
            with np.errstate(divide="ignore", invalid="ignore"):
                ok = depth > 0
                safe = np.where(ok, depth, 1.0)
                x = np.where(ok, cam[..., 0] / safe, np.nan)
                y = np.where(ok, cam[..., 1] / safe, np.nan)
        u = x / pix + 0.5 * self.width - sx
        v = 0.5 * self.height + sy - y / pix
        return u, v, depth

    def direction_to_camera(self, points: ArrayLike) -> NDArray[np.float64]:
        """k_v: unit vectors (..., 3) from world points toward the camera (the camera's +Z for
        an orthographic camera)."""
        p = np.asarray(points, dtype=float)
        if self.is_orthographic:
            return np.broadcast_to(self.rotation[:, 2], p.shape).copy()
        d = self.position - p
        return d / np.linalg.norm(d, axis=-1, keepdims=True)

    def stokes_basis(self, k_v: ArrayLike) -> tuple[NDArray, NDArray]:
        """The camera Stokes basis (x, y) for light arriving along ``k_v`` (..., 3) (from the
        surface toward the camera): ``x = (y_cam × k_v)/|…|``, ``y = k_v × x``; right-handed
        with the propagation direction k_v (x × y = k_v)."""
        k = np.asarray(k_v, dtype=float)
        x = np.cross(self.rotation[:, 1], k)
        x = x / np.linalg.norm(x, axis=-1, keepdims=True)
        return x, np.cross(k, x)
