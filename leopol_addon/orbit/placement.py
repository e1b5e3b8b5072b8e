"""Scene placement of a pass: where the satellite, the Sun and the observer go in a 3D scene.

The Blender operators (``leopol.place_from_orbit``, ``leopol.keyframe_pass``) and the
light-curve renderer take their poses from :func:`scene_placement`, so that the scene the user
scrubs through and the light curve are the same geometry. bpy-free: numpy only.

Frames
------
* **Body frame**: the core's (:mod:`.attitude`): for ``nadir``/``sun_pointing`` +X ≈ velocity,
  +Y = -orbit normal (the solar-array axis), +Z = nadir.
* **Model frame**: the satellite object's local axes in the .blend file. A model is rarely
  built in LVLH axes, so :func:`model_to_body_matrix` maps them: the user names which model
  axis is body +Z (nadir) and which is body +Y (the wing axis); body +X = Y × Z. The sample
  satellite (``sample_scenes/build_sample_satellite.py``: +Z mast/zenith, wings along ±Y) uses
  nadir axis ``-Z`` and wing axis ``Y``, so model +X (the dish side) is body -X.
* **World frame** (the scene's): TEME by default — the satellite object is rotated so that its
  body axes are the body frame in TEME (``body_to_teme``) and the Sun and the camera are set
  along the TEME directions. ``"ecef"`` (Earth fixed) and ``"enu"`` (the observatory's
  East-North-Up: Z is the site's zenith) are the same placement rotated as a whole.
  Whatever the world frame, the Sun and camera directions expressed in the satellite's body
  frame are the core's ``k_s`` and ``k_v``.

Camera orientation: the camera's +Z axis is ``k_v`` (it looks along -k_v, at the satellite),
and its +Y (image up) is the projection of the **observatory's zenith** onto the image plane
(an alt-azimuth telescope without field derotation); when the satellite is within 1e-9 rad of
the zenith, image up is the site's north instead. The Stokes basis of images and light curves
(physics.md §6: x = image right, y = image up) follows from it, so AoP is measured
counter-clockwise from image right, i.e. from the horizontal, toward the zenith.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from ..errors import LeopolError

__all__ = [
    "AXES",
    "WORLD_FRAMES",
    "ScenePlacement",
    "camera_rotation",
    "model_to_body_matrix",
    "scene_placement",
    "teme_to_world",
    "wing_angle_of_normal",
]

#: Named model axes.
AXES: dict[str, tuple[float, float, float]] = {
    "X": (1.0, 0.0, 0.0), "-X": (-1.0, 0.0, 0.0),
    "Y": (0.0, 1.0, 0.0), "-Y": (0.0, -1.0, 0.0),
    "Z": (0.0, 0.0, 1.0), "-Z": (0.0, 0.0, -1.0),
}
WORLD_FRAMES = ("teme", "ecef", "enu")


def _axis(name: str, what: str) -> NDArray[np.float64]:
    key = str(name).upper().replace("+", "")
    if key not in AXES:
        raise LeopolError(f"{what} must be one of {', '.join(AXES)} (got {name!r})")
    return np.array(AXES[key])


def model_to_body_matrix(nadir_axis: str = "-Z", wing_axis: str = "Y") -> NDArray[np.float64]:
    """(3, 3) C with ``v_body = C @ v_model``: body +Z is the model's ``nadir_axis``, body +Y
    its ``wing_axis`` (both one of :data:`AXES`, perpendicular), body +X = Y × Z."""
    z = _axis(nadir_axis, "nadir axis")
    y = _axis(wing_axis, "wing axis")
    if abs(float(z @ y)) > 0.5:
        raise LeopolError(f"the nadir axis ({nadir_axis}) and the wing axis ({wing_axis}) must "
                          "be perpendicular model axes")
    x = np.cross(y, z)
    return np.stack([x, y, z])  # rows: body axes in model coordinates


def teme_to_world(teme_to_ecef: NDArray, enu_rows: NDArray | None, world_frame: str
                  ) -> NDArray[np.float64]:
    """(N, 3, 3) rotations TEME -> the scene's world frame (:data:`WORLD_FRAMES`).
    ``teme_to_ecef`` (N, 3, 3); ``enu_rows`` (3, 3), rows E, N, U in ECEF (for ``"enu"``)."""
    m = np.asarray(teme_to_ecef, dtype=float)
    if world_frame == "teme":
        return np.broadcast_to(np.eye(3), m.shape).copy()
    if world_frame == "ecef":
        return m.copy()
    if world_frame == "enu":
        if enu_rows is None:
            raise LeopolError("world frame 'enu' needs the observatory's ENU matrix")
        return np.asarray(enu_rows, dtype=float) @ m
    raise LeopolError(f"world frame must be one of {', '.join(WORLD_FRAMES)} "
                      f"(got {world_frame!r})")


def _unit(v: NDArray) -> NDArray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def camera_rotation(k_v: NDArray, up: NDArray, fallback_up: NDArray | None = None
                    ) -> NDArray[np.float64]:
    """(N, 3, 3) world-from-camera rotations (columns: camera x = image right, y = image up,
    z = ``k_v``) with y as close to ``up`` as possible; where ``up`` is within 1e-9 rad of
    ±k_v, ``fallback_up`` (default: any perpendicular) is used."""
    z = _unit(np.atleast_2d(np.asarray(k_v, dtype=float)))
    u = np.broadcast_to(np.asarray(up, dtype=float), z.shape)
    x = np.cross(u, z)
    norm = np.linalg.norm(x, axis=-1)
    bad = norm < 1e-9 * np.linalg.norm(u, axis=-1)
    if np.any(bad):
        if fallback_up is None:
            alt = np.where(np.abs(z[:, :1]) < 0.9, [[1.0, 0.0, 0.0]], [[0.0, 1.0, 0.0]])
        else:
            alt = np.broadcast_to(np.asarray(fallback_up, dtype=float), z.shape)
        x = np.where(bad[:, None], np.cross(alt, z), x)
    x = _unit(x)
    y = np.cross(z, x)
    return np.stack([x, y, z], axis=-1)


def wing_angle_of_normal(n_body: NDArray) -> NDArray[np.float64]:
    """The :mod:`.attitude` wing angle θ (rad) of active-face normals ``n_body`` (..., 3):
    ``n(θ) = (-sin θ, 0, -cos θ)`` so ``θ = atan2(-n_x, -n_z)``."""
    n = np.asarray(n_body, dtype=float)
    return np.arctan2(-n[..., 0], -n[..., 2])


@dataclass(frozen=True)
class ScenePlacement:
    """Per-epoch poses (N epochs; world = the chosen world frame; unit vectors).

    ``satellite_rotation`` (N, 3, 3): model -> world rotation of the satellite object.
    ``body_to_world`` (N, 3, 3) = satellite_rotation @ C⁻¹ (C: :func:`model_to_body_matrix`).
    ``sun_direction`` (N, 3): toward the Sun (a SUN light's +Z axis). ``view_direction``
    (N, 3): from the satellite toward the observer (the camera's +Z axis).
    ``camera_rotation`` (N, 3, 3): world-from-camera. ``up_world`` (N, 3): the site's zenith.
    Body-frame copies: ``k_s``, ``k_v`` (the core's), ``up_body``, ``camera_rotation_body``.
    ``wing_angle_rad`` (N,) for ``sun_pointing``, else None. ``model_to_body``: C.
    """

    world_frame: str
    model_to_body: NDArray[np.float64]
    teme_to_world: NDArray[np.float64]
    satellite_rotation: NDArray[np.float64]
    body_to_world: NDArray[np.float64]
    sun_direction: NDArray[np.float64]
    view_direction: NDArray[np.float64]
    camera_rotation: NDArray[np.float64]
    up_world: NDArray[np.float64]
    k_s: NDArray[np.float64]
    k_v: NDArray[np.float64]
    up_body: NDArray[np.float64]
    camera_rotation_body: NDArray[np.float64]
    wing_angle_rad: NDArray[np.float64] | None

    def __len__(self) -> int:
        return len(self.k_s)


def scene_placement(geo, model_to_body: NDArray | None = None, world_frame: str = "teme"
                    ) -> ScenePlacement:
    """Poses for every epoch of a :class:`~.passes.PassGeometry` ``geo`` (module docstring).

    ``model_to_body``: C of :func:`model_to_body_matrix` (default identity: the model's axes
    are the body axes). ``world_frame``: ``"teme"`` (default), ``"ecef"`` or ``"enu"``.
    """
    c = np.eye(3) if model_to_body is None else np.asarray(model_to_body, dtype=float)
    if c.shape != (3, 3) or np.abs(c @ c.T - np.eye(3)).max() > 1e-9 or np.linalg.det(c) < 0:
        raise LeopolError("model_to_body must be a proper rotation (3 x 3)")
    enu = geo.site.enu()
    w = teme_to_world(geo.teme_to_ecef, enu, world_frame)
    b = np.asarray(geo.body_to_teme, dtype=float)
    b2w = w @ b
    sat = b2w @ c  # model -> body (C) -> TEME (B) -> world (W)
    ecef_to_teme = np.swapaxes(np.asarray(geo.teme_to_ecef, dtype=float), -1, -2)
    up_teme = ecef_to_teme @ enu[2]
    north_teme = ecef_to_teme @ enu[1]
    ks_w = np.einsum("nij,nj->ni", w, geo.k_s_teme)
    kv_w = np.einsum("nij,nj->ni", w, geo.k_v_teme)
    up_w = np.einsum("nij,nj->ni", w, up_teme)
    north_w = np.einsum("nij,nj->ni", w, north_teme)
    cam_w = camera_rotation(kv_w, up_w, north_w)
    up_b = np.einsum("nji,nj->ni", b, up_teme)
    north_b = np.einsum("nji,nj->ni", b, north_teme)
    cam_b = camera_rotation(np.asarray(geo.k_v, dtype=float), up_b, north_b)
    wing = None if geo.wing_angle_deg is None else np.deg2rad(geo.wing_angle_deg)
    return ScenePlacement(
        world_frame=world_frame, model_to_body=c, teme_to_world=w, satellite_rotation=sat,
        body_to_world=b2w, sun_direction=ks_w, view_direction=kv_w, camera_rotation=cam_w,
        up_world=up_w, k_s=np.asarray(geo.k_s, dtype=float),
        k_v=np.asarray(geo.k_v, dtype=float), up_body=up_b, camera_rotation_body=cam_b,
        wing_angle_rad=wing)
