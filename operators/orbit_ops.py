"""Orbit operators: place the Sun and the observer for the scene time, keyframe a pass.

``leopol.place_from_orbit`` — for ``scene.leopol.orbit.time_utc``: the TLE is propagated (SGP4),
the observatory, Sun and attitude give ``k_s`` and ``k_v`` in the satellite's body frame
(:func:`~..leopol_addon.orbit.passes.pass_geometry`), and the scene is posed by
:func:`~..leopol_addon.orbit.placement.scene_placement`:

* **World frame** (``orbit.world_frame``, default TEME): the scene's world axes are TEME (or
  ECEF, or the site's East-North-Up). The satellite object stays where it is and is *rotated*
  so that its body axes are the attitude's body frame in that world frame (the model's axes map
  onto the body axes by ``nadir_axis``/``wing_axis``); in the ``BLENDER`` attitude mode its own
  rotation is kept and is the attitude. The Sun light (a SUN light, shining along its -Z) gets
  its +Z axis along k_s; the camera looks at the satellite's origin from the direction k_v
  (camera +Z = k_v, image up toward the site's zenith). So, in the satellite's body frame, the
  Sun direction is the core's k_s and the camera's direction is k_v, whichever world frame.
* **Camera** (``orbit.camera_mode``): ``PERSPECTIVE`` — a perspective camera at the true range
  (km converted to scene units with the scene's unit scale; clip start/end bracket the target),
  its field of view left to the detector settings (leopol > Detector), so the satellite is as
  small as a real telescope sees it; ``ORTHO`` — an orthographic camera at the working distance
  (default 10 x the satellite's radius) along the same direction, its ortho scale 1.1 x the
  satellite's diameter. Both give the same directions; ORTHO is the useful view for renders.
* **Wings** (``SUN_POINTING``): each wing object — a descendant of the satellite named
  ``Wing*`` or with the custom property ``leopol_wing`` = 1 (``leopol_wing`` = 0 excludes one) —
  turns about the axis through its origin parallel to body +Y until its cell side (the local
  axis ``orbit.wing_normal_axis``, or the wing's custom property ``leopol_wing_normal``, a local
  3-vector) has the core's wing angle (``n(θ) = (−sin θ, 0, −cos θ)`` in body axes).
* Constraints on the placed objects (e.g. the sample camera's Track To) are muted with a
  warning, because they would override the placement.
* The geometry is stored on the satellite object as custom properties ``leopol_time_utc``,
  ``leopol_az_deg``, ``leopol_el_deg``, ``leopol_range_km``, ``leopol_phase_angle_deg``,
  ``leopol_sunlit_fraction``, ``leopol_sun_el_deg``, ``leopol_k_s_body``, ``leopol_k_v_body``
  (and ``leopol_wing_angle_deg``) and reported.

``leopol.keyframe_pass`` — the same for every epoch of ``pass_start`` .. ``pass_end`` every
``pass_step_s`` (only the visible part on request): **one scene frame per step**, from the
scene's start frame; frame ``f`` shows epoch ``start + (f − frame_start)·step`` (with "visible
part only", the kept epochs on consecutive frames). The scene's frame rate is not changed (at
fps frames per second the animation runs fps·step times faster than real time). Keyframes
(linear) on the satellite's rotation (not in BLENDER mode), the Sun's and the camera's
location and rotation, the camera's clip range, the wings' rotation and the geometry custom
properties; these channels' previous keys are replaced. The scene's end frame is set. The
epoch of each frame is stored as ``scene["leopol_pass_unix_s"]`` (UTC seconds since 1970 per
frame, from ``scene["leopol_pass"]["frame_start"]``) and the records as the text datablock
``leopol_pass.csv``.

Bad input raises :class:`LeopolError` before anything changes (operators: ERROR report and
``{'CANCELLED'}``). Batch: ``blender -c leopol place|pass FILE.blend ...`` (Blender 4.2+) or
``blender -b FILE.blend --python-expr "import bpy; o = bpy.context.scene.leopol.orbit; ...;
bpy.ops.leopol.place_from_orbit()"``.
"""

from __future__ import annotations

import contextlib
import datetime as _dt
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import bpy
import numpy as np
from bpy.props import FloatProperty, StringProperty
from mathutils import Matrix
from numpy.typing import NDArray

from ..leopol_addon.errors import LeopolError
from . import attitude_ops, common, orbit_props, panels, scene_adapter
from .panels import CATEGORY, PANEL_ORDER

WING_KEY = "leopol_wing"
WING_NORMAL_KEY = "leopol_wing_normal"
WING_ANGLE_KEY = "leopol_wing_angle_deg"
PASS_KEY = "leopol_pass"
PASS_EPOCHS_KEY = "leopol_pass_unix_s"
PASS_TEXT = "leopol_pass.csv"
#: Geometry custom properties on the satellite object (name -> PassGeometry attribute).
GEOMETRY_PROPS = {"leopol_az_deg": "az_deg", "leopol_el_deg": "el_deg",
                  "leopol_range_km": "range_km", "leopol_phase_angle_deg": "phase_angle_deg",
                  "leopol_sunlit_fraction": "sunlit_fraction", "leopol_sun_el_deg": "sun_el_deg"}
_MODES = {'NADIR': "nadir", 'SUN_POINTING': "sun_pointing", 'INERTIAL': "inertial",
          'BLENDER': "blender"}
_LINEAR = 1  # the enum value of 'LINEAR' in FCurve keyframe interpolation


# --------------------------------------------------------------------------- inputs
def settings(scene: bpy.types.Scene):
    """``scene.leopol.orbit``."""
    return scene.leopol.orbit


def has_settings(context: bpy.types.Context) -> bool:
    """Whether the context has a scene with ``scene.leopol.orbit`` (the orbit operators' poll)."""
    return context.scene is not None and hasattr(context.scene.leopol, "orbit")


def read_tle(scene: bpy.types.Scene):
    """The selected, validated TLE (LeopolError naming the problem)."""
    from ..leopol_addon.orbit.tle import load_tle_file, parse_tle_text, select_tle

    s = settings(scene)
    if s.tle_source == 'TEXT':
        if s.tle_text is None:
            raise LeopolError("TLE: no text datablock: paste the TLE into a text and choose it "
                              "in leopol > Orbit > TLE text (or use a file)")
        tles = parse_tle_text(s.tle_text.as_string(), source=f"text {s.tle_text.name!r}")
    else:
        raw = s.tle_file.strip()
        if not raw:
            raise LeopolError("TLE: no file given (leopol > Orbit > TLE file)")
        tles = load_tle_file(bpy.path.abspath(raw))
    return select_tle(tles, s.satellite_name.strip() or None)


def read_site(scene: bpy.types.Scene):
    """The observatory of the settings (LeopolError for values out of range)."""
    from ..leopol_addon.orbit.passes import Observatory

    s = settings(scene)
    if s.site_preset != orbit_props.CUSTOM_SITE:  # the preset's exact (double) values: the
        for p in orbit_props.load_presets():      # float32 fields round longitude to ~1 m
            if p["name"] == s.site_preset:
                return Observatory(p["name"], p["lat_deg"], p["lon_deg"], p.get("height_m", 0))
    try:
        return Observatory(s.site_name.strip() or "site", s.site_lat_deg, s.site_lon_deg,
                           s.site_height_m)
    except LeopolError as err:
        raise LeopolError(f"site: {err}") from None


def parse_time(text: str, what: str) -> np.datetime64:
    from ..leopol_addon.orbit.timescales import parse_utc

    return parse_utc(text, what)


def satellite_object(scene: bpy.types.Scene) -> bpy.types.Object:
    """``orbit.satellite``, or the scene's only object with named attitudes."""
    obj = settings(scene).satellite
    if obj is None:
        objs = attitude_ops.attitude_objects(scene)
        if len(objs) == 1:
            obj = objs[0]
        elif not objs:
            raise LeopolError("no satellite object: set leopol > Orbit > Satellite object "
                              "(scene.leopol.orbit.satellite)")
        else:
            raise LeopolError(f"no satellite object chosen and {len(objs)} objects have named "
                              f"attitudes ({', '.join(o.name for o in objs)}): set leopol > "
                              "Orbit > Satellite object")
    if obj.name not in scene.objects:
        raise LeopolError(f"satellite object {obj.name!r} is not in scene {scene.name!r}")
    return obj


def target_meshes(sat: bpy.types.Object) -> list[bpy.types.Object]:
    """The satellite's renderable objects: itself and its descendants that are meshes, or
    curves, texts, ... (:data:`.scene_adapter.GEOMETRY_TYPES`)."""
    objs = [sat] + list(sat.children_recursive)
    meshes = [o for o in objs if o.type in scene_adapter.GEOMETRY_TYPES and not o.hide_render]
    if not meshes:
        raise LeopolError(f"satellite object {sat.name!r} has no mesh (itself or children)")
    return sorted(meshes, key=lambda o: o.name)


def sun_object(scene: bpy.types.Scene) -> bpy.types.Object:
    sun = common.sun_light(scene)
    if sun.data.type != 'SUN':
        raise LeopolError(f"Sun object {sun.name!r} is a {sun.data.type} light: orbit placement "
                          "needs a SUN light (the distant Sun)")
    return sun


def model_to_body(scene: bpy.types.Scene) -> NDArray[np.float64]:
    from ..leopol_addon.orbit.placement import model_to_body_matrix

    s = settings(scene)
    return model_to_body_matrix(orbit_props.AXIS_NAMES[s.nadir_axis],
                                orbit_props.AXIS_NAMES[s.wing_axis])


def rotation_of(matrix: Any) -> NDArray[np.float64]:
    """The rotation part (3, 3) of a 4x4 (or 3x3) matrix, scale removed per column."""
    m = np.array(matrix, dtype=float)[:3, :3]
    scale = np.linalg.norm(m, axis=0)
    if np.any(scale <= 0):
        raise LeopolError("an object has zero scale")
    r = m / scale
    u, _, vt = np.linalg.svd(r)
    return u @ vt


def attitude_spec(scene: bpy.types.Scene, c: NDArray, body_to_world: NDArray | None = None):
    """The core's AttitudeSpec for the settings; ``body_to_world`` for the BLENDER mode."""
    from ..leopol_addon.orbit.attitude import AttitudeSpec

    s = settings(scene)
    mode = _MODES[s.attitude_mode]
    if mode == "inertial":
        return AttitudeSpec(mode, quaternion_wxyz=tuple(s.attitude_quaternion),
                            wing_limit_deg=s.wing_limit_deg)
    if mode == "blender":
        return AttitudeSpec(mode, body_to_world=body_to_world,
                            world_frame=s.world_frame.lower())
    return AttitudeSpec(mode, wing_limit_deg=s.wing_limit_deg)


@dataclass
class Wing:
    """A wing object: ``k`` (3, 3) maps its basis space to the satellite's model frame,
    ``rotation`` its basis rotation, ``theta`` its current wing angle (rad)."""

    obj: bpy.types.Object
    k: NDArray[np.float64]
    rotation: NDArray[np.float64]
    theta: float

    def basis_rotation(self, theta: float, c: NDArray) -> NDArray[np.float64]:
        """Basis rotation (3, 3) that gives wing angle ``theta`` (rad)."""
        from ..leopol_addon.imaging.lightcurve import rotation_about_axis

        axis_model = c.T @ np.array([0.0, 1.0, 0.0])
        turn = rotation_about_axis(axis_model, theta - self.theta)
        r = np.linalg.solve(self.k, turn @ self.k @ self.rotation)
        u, _, vt = np.linalg.svd(r)
        return u @ vt


def find_wings(scene: bpy.types.Scene, sat: bpy.types.Object, c: NDArray) -> list[Wing]:
    """The satellite's wing objects (module docstring) with their current angles."""
    s = settings(scene)
    default_normal = _axis_vector(orbit_props.AXIS_NAMES[s.wing_normal_axis])
    m_root_inv = np.linalg.inv(np.array(sat.matrix_world, dtype=float))
    wings = []
    for obj in sorted(sat.children_recursive, key=lambda o: o.name):
        flag = obj.get(WING_KEY)
        if flag is not None:
            if not flag:
                continue
        elif not obj.name.lower().startswith("wing"):
            continue
        raw = obj.get(WING_NORMAL_KEY)
        try:
            n_local = default_normal if raw is None else np.array([float(x) for x in raw])
        except (TypeError, ValueError):
            raise LeopolError(f"wing {obj.name!r}: {WING_NORMAL_KEY!r} must be 3 numbers") \
                from None
        if n_local.shape != (3,) or not np.linalg.norm(n_local) > 0:
            raise LeopolError(f"wing {obj.name!r}: {WING_NORMAL_KEY!r} must be a non-zero "
                              "3-vector")
        parent = np.array(obj.parent.matrix_world, dtype=float)
        k = (m_root_inv @ parent @ np.array(obj.matrix_parent_inverse, dtype=float))[:3, :3]
        rot = rotation_of(obj.matrix_basis)
        n_body = c @ (k @ rot @ n_local)
        n_body /= np.linalg.norm(n_body)
        if abs(n_body[1]) > 0.1:
            raise LeopolError(f"wing {obj.name!r}: its cell side {np.round(n_body, 3).tolist()} "
                              "(body frame) is not perpendicular to the wing axis (body +Y): "
                              "check leopol > Orbit > Wing axis / Cell side")
        wings.append(Wing(obj, k, rot, math.atan2(-n_body[0], -n_body[2])))
    return wings


def _axis_vector(name: str) -> NDArray[np.float64]:
    from ..leopol_addon.orbit.placement import AXES

    return np.array(AXES[name])


def target_radius(sat: bpy.types.Object, meshes: list[bpy.types.Object]) -> float:
    """Radius (scene units) of the sphere about the satellite's origin holding its meshes'
    bounding boxes."""
    origin = np.array(sat.matrix_world.translation)
    r = 0.0
    for obj in meshes:
        mw = np.array(obj.matrix_world, dtype=float)
        corners = np.array([tuple(c) for c in obj.bound_box], dtype=float)
        world = corners @ mw[:3, :3].T + mw[:3, 3]
        r = max(r, float(np.linalg.norm(world - origin, axis=1).max()))
    if not r > 0:
        raise LeopolError(f"satellite {sat.name!r} has zero size")
    return r


@dataclass
class Inputs:
    """Everything an orbit operator needs, validated."""

    scene: bpy.types.Scene
    tle: Any
    site: Any
    sat: bpy.types.Object
    sun: bpy.types.Object
    camera: bpy.types.Object
    c: NDArray[np.float64]
    wings: list[Wing]
    meshes: list[bpy.types.Object]
    radius: float

    @property
    def mode(self) -> str:
        return _MODES[settings(self.scene).attitude_mode]


def gather(scene: bpy.types.Scene, *, need_sun: bool = True, need_camera: bool = True
           ) -> Inputs:
    """Validate the settings and objects (no scene change)."""
    s = settings(scene)
    tle = read_tle(scene)
    site = read_site(scene)
    sat = satellite_object(scene)
    meshes = target_meshes(sat)
    sun = sun_object(scene) if need_sun else None
    cam = common.observer_camera(scene) if need_camera else None
    if cam is not None and cam.name not in scene.objects:
        raise LeopolError(f"camera {cam.name!r} is not in scene {scene.name!r}")
    family = {sat.name} | {o.name for o in sat.children_recursive}
    for obj, what in ((sun, "Sun"), (cam, "camera")):
        if obj is not None and obj.name in family:
            raise LeopolError(f"the {what} {obj.name!r} is part of the satellite {sat.name!r} "
                              "(it or a child): it must be placed independently")
    c = model_to_body(scene)
    if s.attitude_mode == 'INERTIAL':
        attitude_spec(scene, c)  # validates the quaternion
    wings = find_wings(scene, sat, c) if s.attitude_mode == 'SUN_POINTING' else []
    return Inputs(scene, tle, site, sat, sun, cam, c, wings, meshes,
                  target_radius(sat, meshes))


def geometry(inputs: Inputs, times: object, body_to_world: NDArray | None = None):
    """``pass_geometry`` for the settings at UTC ``times``."""
    from ..leopol_addon.orbit.passes import pass_geometry

    s = settings(inputs.scene)
    spec = attitude_spec(inputs.scene, inputs.c, body_to_world)
    age = s.max_epoch_age_days if s.max_epoch_age_days > 0 else None
    with _age_setting_named():
        return pass_geometry(inputs.tle, inputs.site, times, dut1_s=s.dut1_s, attitude=spec,
                             max_epoch_age_days=age)


@contextlib.contextmanager
def _age_setting_named():
    """The core's TLE-age refusal names its keyword; in Blender, name the panel setting."""
    try:
        yield
    except LeopolError as err:
        text = str(err)
        if "max_epoch_age_days" not in text:
            raise
        raise LeopolError(text.replace(
            "raise max_epoch_age_days",
            "raise leopol > Orbit > Max age (d) (scene.leopol.orbit.max_epoch_age_days; "
            "0 = no limit)")) from None


def blender_body_to_world(inputs: Inputs, frames: list[int] | None = None) -> NDArray:
    """(N, 3, 3) body -> world of the satellite object (its rotation, model -> body mapped)
    at the current frame (``frames=None``: (1, 3, 3)) or at each frame (restored after)."""
    scene = inputs.scene
    if frames is None:
        return (rotation_of(inputs.sat.matrix_world) @ inputs.c.T)[None]
    current = (scene.frame_current, scene.frame_subframe)
    out = []
    try:
        for f in frames:
            scene.frame_set(int(f))
            out.append(rotation_of(inputs.sat.matrix_world) @ inputs.c.T)
    finally:
        scene.frame_set(current[0], subframe=current[1])
    return np.array(out)


# --------------------------------------------------------------------------- poses
@dataclass
class Poses:
    """Per-epoch poses in scene units (N epochs)."""

    sat_rotation: NDArray | None  # (N, 3, 3) model -> world, None: keep (BLENDER mode)
    sun_location: NDArray
    sun_rotation: NDArray
    cam_location: NDArray
    cam_rotation: NDArray
    clip: NDArray  # (N, 2)
    ortho_scale: float | None
    wing_rotations: list[NDArray]  # per wing (N, 3, 3) basis rotations
    wing_deg: NDArray | None


def compute_poses(inputs: Inputs, geo, placement) -> Poses:
    """Where everything goes (module docstring), without touching the scene."""
    from ..leopol_addon.orbit.placement import camera_rotation

    s = settings(inputs.scene)
    target = np.array(inputs.sat.matrix_world.translation, dtype=float)
    r = inputs.radius
    unit = inputs.scene.unit_settings.scale_length or 1.0
    n = len(geo)
    if s.camera_mode == 'PERSPECTIVE':
        dist = np.asarray(geo.range_km, dtype=float) * 1000.0 / unit
        clip = np.stack([np.maximum(dist - 4.0 * r, 1e-3 * dist), dist + 4.0 * r], axis=1)
        ortho = None
    else:
        d = s.working_distance_m / unit if s.working_distance_m > 0 else 10.0 * r
        if d <= 1.5 * r:
            raise LeopolError(f"working distance {d * unit:g} m is inside the satellite's "
                              f"bounding sphere (radius {r * unit:.3g} m)")
        dist = np.full(n, d)
        clip = np.tile([max(d - 4.0 * r, 1e-3 * d), d + 4.0 * r], (n, 1))
        ortho = 2.2 * r
    kv = placement.view_direction
    ks = placement.sun_direction
    sun_rot = camera_rotation(ks, placement.up_world, None)
    wing_rots = []
    if inputs.wings and placement.wing_angle_rad is not None:
        for w in inputs.wings:
            wing_rots.append(np.array([w.basis_rotation(t, inputs.c)
                                       for t in placement.wing_angle_rad]))
    return Poses(
        sat_rotation=None if inputs.mode == "blender" else placement.satellite_rotation,
        sun_location=target + ks * max(4.0 * r, 1.0), sun_rotation=sun_rot,
        cam_location=target + kv * dist[:, None], cam_rotation=placement.camera_rotation,
        clip=clip, ortho_scale=ortho, wing_rotations=wing_rots,
        wing_deg=None if geo.wing_angle_deg is None else np.asarray(geo.wing_angle_deg))


def _parent_matrix(obj: bpy.types.Object) -> NDArray[np.float64]:
    if obj.parent is None:
        return np.eye(4)
    return np.array(obj.parent.matrix_world, dtype=float) @ \
        np.array(obj.matrix_parent_inverse, dtype=float)


def basis_pose(obj: bpy.types.Object, location: NDArray | None, rotation: NDArray
               ) -> tuple[NDArray, NDArray]:
    """(location (N, 3), quaternion (N, 4)) of ``obj``'s basis that give world ``location``
    (None: keep the world location) and world ``rotation`` (N, 3, 3); quaternions continuous
    in sign."""
    p_inv = np.linalg.inv(_parent_matrix(obj))
    mw = np.array(obj.matrix_world, dtype=float)
    scale = np.linalg.norm(mw[:3, :3], axis=0)
    rot = np.asarray(rotation, dtype=float)
    n = len(rot)
    loc_w = np.broadcast_to(mw[:3, 3], (n, 3)) if location is None else np.asarray(location)
    locs, quats = np.zeros((n, 3)), np.zeros((n, 4))
    prev = None
    for i in range(n):
        w = np.eye(4)
        w[:3, :3] = rot[i] * scale
        w[:3, 3] = loc_w[i]
        b = p_inv @ w
        locs[i] = b[:3, 3]
        q = np.array(Matrix(rotation_of(b).tolist()).to_quaternion())
        if prev is not None and float(q @ prev) < 0:
            q = -q
        quats[i] = prev = q
    return locs, quats


def _quats(rotations: NDArray) -> NDArray:
    out, prev = np.zeros((len(rotations), 4)), None
    for i, r in enumerate(rotations):
        q = np.array(Matrix(np.asarray(r).tolist()).to_quaternion())
        if prev is not None and float(q @ prev) < 0:
            q = -q
        out[i] = prev = q
    return out


def mute_constraints(objs: list[bpy.types.Object]) -> list[str]:
    """Mute the constraints of ``objs``; returns "object: constraint" for each muted one."""
    muted = []
    for obj in objs:
        for con in obj.constraints:
            if not con.mute:
                con.mute = True
                muted.append(f"{obj.name}: {con.name}")
    return muted


def _geometry_values(geo, i: int) -> dict[str, Any]:
    vals = {key: float(getattr(geo, attr)[i]) for key, attr in GEOMETRY_PROPS.items()}
    vals["leopol_time_utc"] = geo.time[i]
    vals["leopol_k_s_body"] = [float(x) for x in geo.k_s[i]]
    vals["leopol_k_v_body"] = [float(x) for x in geo.k_v[i]]
    if geo.wing_angle_deg is not None:
        vals[WING_ANGLE_KEY] = float(geo.wing_angle_deg[i])
    return vals


def summary(geo, i: int) -> str:
    text = (f"{geo.time[i]}: az {geo.az_deg[i]:.2f} deg, el {geo.el_deg[i]:.2f} deg, range "
            f"{geo.range_km[i]:.1f} km, phase {geo.phase_angle_deg[i]:.2f} deg, sunlit "
            f"{geo.sunlit_fraction[i]:.3f}, Sun el {geo.sun_el_deg[i]:.2f} deg")
    if geo.wing_angle_deg is not None:
        text += f", wings {geo.wing_angle_deg[i]:.2f} deg"
    return text + ("" if geo.visible[i] else " (not visible)")


# --------------------------------------------------------------------------- place
def place(scene: bpy.types.Scene, time_utc: str | None = None) -> tuple[Any, list[str]]:
    """Pose the scene for one time (validated first); returns (PassGeometry, warnings)."""
    from ..leopol_addon.orbit.placement import scene_placement

    s = settings(scene)
    inputs = gather(scene)
    t = parse_time(s.time_utc if time_utc is None else time_utc, "time")
    b2w = blender_body_to_world(inputs) if inputs.mode == "blender" else None
    geo = geometry(inputs, [t], b2w)
    pl = scene_placement(geo, inputs.c, s.world_frame.lower())
    poses = compute_poses(inputs, geo, pl)
    warnings = []
    for obj in [inputs.sat, inputs.sun, inputs.camera] + [w.obj for w in inputs.wings]:
        ad = obj.animation_data
        if ad is not None and ad.action is not None:
            warnings.append(f"{obj.name} has keyframes: the placement holds until the frame "
                            "changes (keyframe_pass animates a whole pass)")
    # --- validation passed: change the scene
    muted = mute_constraints([inputs.sat, inputs.sun, inputs.camera]
                             + [w.obj for w in inputs.wings])
    if muted:
        warnings.append("muted constraints that would override the placement: "
                        + ", ".join(muted))
    if poses.sat_rotation is not None:
        _, q = basis_pose(inputs.sat, None, poses.sat_rotation)
        inputs.sat.rotation_mode = 'QUATERNION'
        inputs.sat.rotation_quaternion = q[0]
        bpy.context.view_layer.update()
    for w, rots in zip(inputs.wings, poses.wing_rotations, strict=True):
        w.obj.rotation_mode = 'QUATERNION'
        w.obj.rotation_quaternion = _quats(rots)[0]
    for obj, loc, rot in ((inputs.sun, poses.sun_location, poses.sun_rotation),
                          (inputs.camera, poses.cam_location, poses.cam_rotation)):
        locs, q = basis_pose(obj, loc, rot)
        obj.rotation_mode = 'QUATERNION'
        obj.location = locs[0]
        obj.rotation_quaternion = q[0]
    _set_camera_data(inputs.camera.data, poses)
    inputs.camera.data.clip_start, inputs.camera.data.clip_end = poses.clip[0]
    for key, value in _geometry_values(geo, 0).items():
        inputs.sat[key] = value
    bpy.context.view_layer.update()
    return geo, warnings


def _set_camera_data(cam: bpy.types.Camera, poses: Poses) -> None:
    if poses.ortho_scale is None:
        cam.type = 'PERSP'
    else:
        cam.type = 'ORTHO'
        cam.ortho_scale = poses.ortho_scale


# --------------------------------------------------------------------------- keyframes
def _fcurves(id_data: bpy.types.ID):
    ad = id_data.animation_data
    slot = getattr(ad, "action_slot", None)
    if slot is not None:  # Blender 4.4+: layered actions
        from bpy_extras import anim_utils

        return anim_utils.action_get_channelbag_for_slot(ad.action, slot).fcurves
    return ad.action.fcurves


def write_keys(id_data: bpy.types.ID, data_path: str, frames: NDArray, values: NDArray
               ) -> None:
    """Replace the keys of ``data_path`` (all ``values.shape[1]`` indices) with linear keys
    at ``frames``."""
    vals = np.asarray(values, dtype=float).reshape(len(frames), -1)
    width = vals.shape[1]
    for idx in range(width):
        id_data.keyframe_insert(data_path, index=idx if width > 1 else -1,
                                frame=float(frames[0]))
    curves = _fcurves(id_data)
    for idx in range(width):
        fc = curves.find(data_path, index=idx)
        points = fc.keyframe_points
        if hasattr(points, "clear"):
            points.clear()
        else:  # pragma: no cover - old Blender
            while len(points):
                points.remove(points[0], fast=True)
        points.add(len(frames))
        co = np.column_stack([np.asarray(frames, dtype=np.float32),
                              vals[:, idx].astype(np.float32)])
        points.foreach_set("co", co.ravel())
        points.foreach_set("interpolation", np.full(len(frames), _LINEAR, np.int32))
        fc.update()


def pass_times(scene: bpy.types.Scene, start: str = "", end: str = "", step_s: float = 0.0
               ) -> NDArray:
    from ..leopol_addon.orbit.cli import MAX_STEP_S, MIN_STEP_S
    from ..leopol_addon.orbit.timescales import time_grid
    from ..leopol_addon.validate import in_range

    s = settings(scene)
    step = in_range("step_s", step_s if step_s > 0 else s.pass_step_s, MIN_STEP_S, MAX_STEP_S,
                    "s")
    return time_grid(parse_time(start or s.pass_start, "pass start"),
                     parse_time(end or s.pass_end, "pass end"), step, max_epochs=100_000)


def pass_geometry_for_frames(inputs: Inputs, times: NDArray, visible_only: bool,
                             frame_start: int):
    """(PassGeometry of the kept epochs, their frames): visibility does not depend on the
    attitude, so the BLENDER mode first finds the kept epochs, then reads the satellite's
    rotation on their frames."""
    if inputs.mode == "blender":
        from ..leopol_addon.orbit.passes import pass_geometry

        s = settings(inputs.scene)
        age = s.max_epoch_age_days if s.max_epoch_age_days > 0 else None
        with _age_setting_named():
            probe = pass_geometry(inputs.tle, inputs.site, times, dut1_s=s.dut1_s,
                                  attitude="nadir", max_epoch_age_days=age)
        keep = probe.visible if visible_only else np.ones(len(times), bool)
        _require_epochs(keep, visible_only)
        frames = frame_start + np.arange(int(keep.sum()))
        geo = geometry(inputs, times[keep], blender_body_to_world(inputs, list(frames)))
        return geo, frames
    geo = geometry(inputs, times)
    if visible_only:
        _require_epochs(geo.visible, True)
        geo = geometry(inputs, times[geo.visible])
    return geo, frame_start + np.arange(len(geo))


def _require_epochs(keep: NDArray, visible_only: bool) -> None:
    if not np.any(keep):
        raise LeopolError("pass: no visible epoch between start and end (satellite above the "
                          "horizon, sunlit, Sun below -6 deg at the site)" if visible_only
                          else "pass: no epochs")


def records_csv(geo, frames: NDArray) -> str:
    """The pass records (one line per frame) as CSV text."""
    cols = ["frame", "time_utc", "az_deg", "el_deg", "range_km", "range_rate_km_s",
            "sun_az_deg", "sun_el_deg", "phase_angle_deg", "sunlit_fraction", "twilight",
            "visible", "k_s_x", "k_s_y", "k_s_z", "k_v_x", "k_v_y", "k_v_z", "wing_angle_deg"]
    lines = [",".join(cols)]
    for f, r in zip(frames, geo.records(), strict=True):
        wing = "" if r["wing_angle_deg"] is None else f"{r['wing_angle_deg']:.6f}"
        lines.append(",".join([str(int(f)), r["time"]] + [
            f"{r[k]:.9g}" for k in ("az_deg", "el_deg", "range_km", "range_rate_km_s",
                                    "sun_az_deg", "sun_el_deg", "phase_angle_deg",
                                    "sunlit_fraction")]
            + [r["twilight"], "1" if r["visible"] else "0"]
            + [f"{x:.9f}" for x in r["k_s"] + r["k_v"]] + [wing]))
    return "\n".join(lines) + "\n"


def unix_seconds(geo) -> list[float]:
    ns = np.asarray(geo.epochs.utc, dtype="datetime64[ns]").astype(np.int64)
    return [float(x) / 1e9 for x in ns]


def keyframe(scene: bpy.types.Scene, start: str = "", end: str = "", step_s: float = 0.0,
             progress: common.Progress | None = None) -> tuple[Any, NDArray, list[str]]:
    """Keyframe the pass (validated first); returns (PassGeometry, frames, warnings).
    Runs :func:`keyframe_job` straight through."""
    return common.drive("pass", keyframe_job(scene, start, end, step_s), progress)


def keyframe_job(scene: bpy.types.Scene, start: str = "", end: str = "", step_s: float = 0.0):
    """The keyframing as a job generator (:class:`.common.JobRunner`): the pass geometry and
    poses first (a cancel up to there changes nothing), then every key in one step (not
    cancellable: the scene is never left half-keyframed)."""
    from ..leopol_addon.orbit.placement import scene_placement

    s = settings(scene)
    inputs = gather(scene)
    times = pass_times(scene, start, end, step_s)
    yield common.Total(3)
    geo, frames = pass_geometry_for_frames(inputs, times, s.visible_only, scene.frame_start)
    pl = scene_placement(geo, inputs.c, s.world_frame.lower())
    poses = compute_poses(inputs, geo, pl)
    yield f"{len(geo)} epochs computed"
    # --- validation passed: change the scene (no yield until every key is written)
    warnings = []
    muted = mute_constraints([inputs.sat, inputs.sun, inputs.camera]
                             + [w.obj for w in inputs.wings])
    if muted:
        warnings.append("muted constraints that would override the pass: " + ", ".join(muted))
    if poses.sat_rotation is not None:
        inputs.sat.rotation_mode = 'QUATERNION'
        _, q = basis_pose(inputs.sat, None, poses.sat_rotation)
        write_keys(inputs.sat, "rotation_quaternion", frames, q)
    for w, rots in zip(inputs.wings, poses.wing_rotations, strict=True):
        w.obj.rotation_mode = 'QUATERNION'
        write_keys(w.obj, "rotation_quaternion", frames, _quats(rots))
    for obj, loc, rot in ((inputs.sun, poses.sun_location, poses.sun_rotation),
                          (inputs.camera, poses.cam_location, poses.cam_rotation)):
        locs, q = basis_pose(obj, loc, rot)
        obj.rotation_mode = 'QUATERNION'
        write_keys(obj, "location", frames, locs)
        write_keys(obj, "rotation_quaternion", frames, q)
    cam = inputs.camera.data
    _set_camera_data(cam, poses)
    write_keys(cam, "clip_start", frames, poses.clip[:, :1])
    write_keys(cam, "clip_end", frames, poses.clip[:, 1:])
    for key, attr in GEOMETRY_PROPS.items():
        inputs.sat[key] = float(getattr(geo, attr)[0])
        write_keys(inputs.sat, f'["{key}"]', frames, np.asarray(getattr(geo, attr)))
    if geo.wing_angle_deg is not None:
        inputs.sat[WING_ANGLE_KEY] = float(geo.wing_angle_deg[0])
        write_keys(inputs.sat, f'["{WING_ANGLE_KEY}"]', frames, geo.wing_angle_deg)
    scene.frame_end = int(frames[-1])
    scene[PASS_EPOCHS_KEY] = unix_seconds(geo)
    scene[PASS_KEY] = {
        "frame_start": int(frames[0]), "frames": len(frames), "start_utc": geo.time[0],
        "end_utc": geo.time[-1], "step_s": float(s.pass_step_s if step_s <= 0 else step_s),
        "visible_only": bool(s.visible_only), "satellite": geo.satellite,
        "site": inputs.site.name, "attitude": geo.attitude, "world_frame": s.world_frame,
        "camera_mode": s.camera_mode, "text": PASS_TEXT}
    text = bpy.data.texts.get(PASS_TEXT) or bpy.data.texts.new(PASS_TEXT)
    text.clear()
    text.write(records_csv(geo, frames))
    scene.frame_set(int(frames[0]))
    yield "poses keyframed"
    yield f"frames {frames[0]}-{frames[-1]}"
    return geo, frames, warnings


def frame_epoch(scene: bpy.types.Scene, frame: int | None = None) -> str | None:
    """ISO UTC epoch of a frame of the keyframed pass (None outside it)."""
    epochs = scene.get(PASS_EPOCHS_KEY)
    info = scene.get(PASS_KEY)
    if epochs is None or info is None:
        return None
    i = (scene.frame_current if frame is None else frame) - int(info["frame_start"])
    if not 0 <= i < len(epochs):
        return None
    t = _dt.datetime(1970, 1, 1) + _dt.timedelta(seconds=float(epochs[i]))
    return t.isoformat(timespec="milliseconds") + "Z"


# --------------------------------------------------------------------------- operators
class LEOPOL_OT_place_from_orbit(bpy.types.Operator):
    """Place the Sun light and the observer camera around the satellite for the scene time
    (TLE, site, attitude of leopol > Orbit); rotate the satellite (and its wings) to the
    attitude"""

    bl_idname = "leopol.place_from_orbit"
    bl_label = "Place from Orbit"
    bl_options = {'REGISTER', 'UNDO'}

    time_utc: StringProperty(
        name="Time (UTC)", default="", options={'SKIP_SAVE'},
        description="ISO 8601 UTC time; empty: leopol > Orbit > Time (a given time is "
                    "written there)")

    @classmethod
    def poll(cls, context: bpy.types.Context) -> bool:
        return has_settings(context)

    def execute(self, context: bpy.types.Context) -> set[str]:
        def body() -> set[str]:
            scene = context.scene
            with common.Progress(context, "place", 1) as progress:
                geo, warnings = place(scene, self.time_utc or None)
                if self.time_utc:
                    settings(scene).time_utc = self.time_utc
                progress.step(summary(geo, 0))
            common.report_warnings(self, warnings)
            self.report({'INFO'}, f"leopol: {geo.satellite} from {geo.site.name} at "
                                  f"{summary(geo, 0)}")
            return {'FINISHED'}

        return common.run_guarded(self, body)


class PassRangeProperties:
    """Mixin: an operator's override of the scene's pass range (empty / 0: the scene's)."""

    start: StringProperty(name="Start (UTC)", default="", options={'SKIP_SAVE'},
                          description="First epoch, ISO 8601 UTC; empty: the scene's pass start")
    end: StringProperty(name="End (UTC)", default="", options={'SKIP_SAVE'},
                        description="Last epoch, ISO 8601 UTC; empty: the scene's pass end")
    step_s: FloatProperty(name="Step", default=0.0, min=0.0, options={'SKIP_SAVE'},
                          description="Step in seconds; 0: the scene's pass step")


class LEOPOL_OT_keyframe_pass(common.JobOperator, PassRangeProperties, bpy.types.Operator):
    """Keyframe the whole pass (leopol > Orbit > Pass) on scene frames, one frame per step:
    Sun, camera, satellite attitude and wings, so the timeline scrubs through it (Esc
    cancels while the pass is computed, before any key is written)"""

    bl_idname = "leopol.keyframe_pass"
    bl_label = "Keyframe Pass"
    bl_options = {'REGISTER', 'UNDO'}
    job_task = "pass"

    @classmethod
    def poll(cls, context: bpy.types.Context) -> bool:
        return has_settings(context)

    def job(self, context: bpy.types.Context, runner: common.JobRunner):
        return (yield from keyframe_job(context.scene, self.start, self.end, self.step_s))

    def finish(self, context: bpy.types.Context, result) -> set[str]:
        geo, frames, warnings = result
        s = settings(context.scene)
        if self.start:
            s.pass_start = self.start
        if self.end:
            s.pass_end = self.end
        if self.step_s > 0:
            s.pass_step_s = self.step_s
        common.report_warnings(self, warnings)
        vis = int(np.count_nonzero(geo.visible))
        self.report({'INFO'}, f"leopol: {geo.satellite}: {len(frames)} frames "
                              f"{frames[0]}-{frames[-1]} ({geo.time[0]} .. {geo.time[-1]}), "
                              f"{vis} visible; max el {np.max(geo.el_deg):.2f} deg")
        return {'FINISHED'}


class LEOPOL_OT_orbit_time_now(bpy.types.Operator):
    """Set the orbit time to the current UTC time"""

    bl_idname = "leopol.orbit_time_now"
    bl_label = "Now"
    bl_options = {'REGISTER', 'UNDO'}

    @classmethod
    def poll(cls, context: bpy.types.Context) -> bool:
        return has_settings(context)

    def execute(self, context: bpy.types.Context) -> set[str]:
        now = _dt.datetime.now(_dt.UTC).replace(tzinfo=None)
        settings(context.scene).time_utc = now.isoformat(timespec="seconds") + "Z"
        return {'FINISHED'}


class LEOPOL_OT_orbit_time_from_frame(bpy.types.Operator):
    """Set the orbit time to the epoch of the current frame of the keyframed pass"""

    bl_idname = "leopol.orbit_time_from_frame"
    bl_label = "From Frame"
    bl_options = {'REGISTER', 'UNDO'}

    @classmethod
    def poll(cls, context: bpy.types.Context) -> bool:
        return context.scene is not None and frame_epoch(context.scene) is not None

    def execute(self, context: bpy.types.Context) -> set[str]:
        settings(context.scene).time_utc = frame_epoch(context.scene)
        return {'FINISHED'}


_tle_items: list[tuple[str, str, str]] = []


def _tle_names(_self: object, context: bpy.types.Context | None):
    items = []
    if context is not None and context.scene is not None:
        s = settings(context.scene)
        try:
            from ..leopol_addon.orbit.tle import load_tle_file, parse_tle_text

            if s.tle_source == 'TEXT' and s.tle_text is not None:
                tles = parse_tle_text(s.tle_text.as_string())
            elif s.tle_source == 'FILE' and s.tle_file.strip():
                tles = load_tle_file(bpy.path.abspath(s.tle_file.strip()))
            else:
                tles = []
            for t in tles:
                key = t.name or t.satnum
                items.append((key, key, f"{t.label}, epoch {str(t.epoch)[:19]}Z"))
        except (LeopolError, ImportError) as err:
            items = [("NONE", "(TLE not readable)", str(err))]
    _tle_items[:] = items or [("NONE", "(no TLE)", "choose a TLE text or file first")]
    return _tle_items


class LEOPOL_OT_orbit_pick_satellite(bpy.types.Operator):
    """Choose the satellite from the element sets of the TLE"""

    bl_idname = "leopol.orbit_pick_satellite"
    bl_label = "Pick Satellite"
    bl_options = {'REGISTER', 'UNDO'}
    bl_property = "satellite"

    satellite: bpy.props.EnumProperty(name="Satellite", items=_tle_names,
                                      description="Element sets of the TLE text or file")

    @classmethod
    def poll(cls, context: bpy.types.Context) -> bool:
        return has_settings(context)

    def execute(self, context: bpy.types.Context) -> set[str]:
        if self.satellite == "NONE":
            self.report({'ERROR'}, "leopol: no readable TLE")
            return {'CANCELLED'}
        settings(context.scene).satellite_name = self.satellite
        return {'FINISHED'}

    def invoke(self, context: bpy.types.Context, _event) -> set[str]:
        context.window_manager.invoke_search_popup(self)
        return {'RUNNING_MODAL'}


class LEOPOL_PT_orbit(bpy.types.Panel):
    """Sidebar > leopol > Orbit: the TLE and satellite; sub-panels for the site, time,
    attitude, placement, pass and light curve (the rarely changed ones closed)."""

    bl_idname = "LEOPOL_PT_orbit"
    bl_label = "Orbit"
    bl_space_type = 'VIEW_3D'
    bl_region_type = 'UI'
    bl_category = CATEGORY
    bl_order = PANEL_ORDER["orbit"]
    bl_options = {'DEFAULT_CLOSED'}

    def draw(self, context: bpy.types.Context) -> None:
        layout = panels.split_layout(self.layout)
        s = settings(context.scene)
        if "sgp4" in common.MISSING_DEPENDENCIES:
            layout.label(text="sgp4 is missing: orbit tools disabled", icon='ERROR')
        layout.row(align=True).prop(s, "tle_source", expand=True)
        layout.prop(s, "tle_text" if s.tle_source == 'TEXT' else "tle_file", text="TLE")
        row = layout.row(align=True)
        row.prop(s, "satellite_name", text="Satellite")
        row.operator("leopol.orbit_pick_satellite", text="", icon='VIEWZOOM')
        row = layout.row(align=True)
        row.prop(s, "max_epoch_age_days", text="Max age (d)")
        if s.max_epoch_age_days <= 0:
            row.label(text="No limit")


class _OrbitChild:
    bl_space_type = 'VIEW_3D'
    bl_region_type = 'UI'
    bl_category = CATEGORY
    bl_parent_id = "LEOPOL_PT_orbit"


class LEOPOL_PT_orbit_site(_OrbitChild, bpy.types.Panel):
    bl_idname = "LEOPOL_PT_orbit_site"
    bl_label = "Site"
    bl_options = {'DEFAULT_CLOSED'}

    def draw(self, context: bpy.types.Context) -> None:
        layout = panels.split_layout(self.layout)
        s = settings(context.scene)
        layout.prop(s, "site_preset", text="Preset")
        col = layout.column(align=True)
        col.prop(s, "site_name", text="Name")
        col.prop(s, "site_lat_deg", text="Lat (°N)")
        col.prop(s, "site_lon_deg", text="Lon (°E)")
        col.prop(s, "site_height_m", text="Height (m)")


class LEOPOL_PT_orbit_time(_OrbitChild, bpy.types.Panel):
    bl_idname = "LEOPOL_PT_orbit_time"
    bl_label = "Time"

    def draw(self, context: bpy.types.Context) -> None:
        layout = self.layout
        s = settings(context.scene)
        layout.prop(s, "time_utc", text="UTC")
        row = layout.row(align=True)
        row.operator("leopol.orbit_time_now", text="Now")
        row.operator("leopol.orbit_time_from_frame", text="From Frame", icon='KEYFRAME')
        panels.split_layout(layout.column()).prop(s, "dut1_s", text="ΔUT1 (s)")


class LEOPOL_PT_orbit_attitude(_OrbitChild, bpy.types.Panel):
    bl_idname = "LEOPOL_PT_orbit_attitude"
    bl_label = "Attitude"
    bl_options = {'DEFAULT_CLOSED'}

    def draw(self, context: bpy.types.Context) -> None:
        layout = panels.split_layout(self.layout)
        scene = context.scene
        s = settings(scene)
        layout.prop(s, "attitude_mode", text="Mode")
        if s.attitude_mode == 'INERTIAL':
            layout.prop(s, "attitude_quaternion", text="Quaternion")
        if s.attitude_mode == 'SUN_POINTING':
            layout.prop(s, "wing_limit_deg", text="Wing limit (°)")
            layout.prop(s, "wing_normal_axis", text="Cell side")
        layout.prop(s, "nadir_axis", text="Nadir axis")
        layout.prop(s, "wing_axis", text="Wing axis")
        layout.prop(s, "world_frame", text="World frame")
        layout.prop(s, "satellite", text="Object")
        if s.satellite is None:
            found = attitude_ops.attitude_objects(scene)
            layout.label(text=f"Using {found[0].name}" if len(found) == 1 else
                         "Choose the satellite object", icon='INFO')


class LEOPOL_PT_orbit_place(_OrbitChild, bpy.types.Panel):
    bl_idname = "LEOPOL_PT_orbit_place"
    bl_label = "Place"

    def draw(self, context: bpy.types.Context) -> None:
        layout = panels.split_layout(self.layout)
        s = settings(context.scene)
        layout.prop(s, "camera_mode", text="Camera")
        if s.camera_mode == 'ORTHO':
            row = layout.row(align=True)
            row.prop(s, "working_distance_m", text="Distance (m)")
            if s.working_distance_m <= 0:
                row.label(text="Auto")
        layout.operator("leopol.place_from_orbit", icon='LIGHT_SUN')


class LEOPOL_PT_orbit_pass(_OrbitChild, bpy.types.Panel):
    bl_idname = "LEOPOL_PT_orbit_pass"
    bl_label = "Pass"

    def draw(self, context: bpy.types.Context) -> None:
        layout = panels.split_layout(self.layout)
        scene = context.scene
        s = settings(scene)
        col = layout.column(align=True)
        col.prop(s, "pass_start", text="Start (UTC)")
        col.prop(s, "pass_end", text="End (UTC)")
        col.prop(s, "pass_step_s", text="Step (s)")
        layout.prop(s, "visible_only", text="Visible only")
        layout.operator("leopol.keyframe_pass", icon='KEYINGSET')
        epoch = frame_epoch(scene)
        if epoch:
            layout.label(text=f"Frame {scene.frame_current}: {epoch}", icon='INFO')
        sat = s.satellite or next(iter(attitude_ops.attitude_objects(scene)), None)
        if sat is not None and "leopol_el_deg" in sat.keys():
            col = layout.column(align=True)
            col.label(text=f"el {sat['leopol_el_deg']:.2f}°, range "
                           f"{sat['leopol_range_km']:.1f} km")
            col.label(text=f"phase {sat['leopol_phase_angle_deg']:.2f}°, sunlit "
                           f"{sat['leopol_sunlit_fraction']:.3f}")


class LEOPOL_PT_orbit_light_curve(_OrbitChild, bpy.types.Panel):
    bl_idname = "LEOPOL_PT_orbit_light_curve"
    bl_label = "Light Curve"

    def draw(self, context: bpy.types.Context) -> None:
        layout = panels.split_layout(self.layout)
        s = settings(context.scene)
        col = layout.column(align=True)
        col.prop(s, "lc_pixels_across", text="Pixels across")
        col.prop(s, "lc_samples", text="Samples")
        layout.prop(s, "lc_shadows", text="Shadows")
        layout.prop(s, "lc_write_exr", text="Frame EXRs")
        ls = context.scene.leopol
        layout.prop(ls, "earthshine", text="Earthshine")
        if ls.earthshine != 'OFF':
            layout.prop(ls, "earth_albedo", text="Earth albedo")
        layout.prop(ls, "extinction", text="Extinction")
        if ls.extinction:
            row = layout.row(align=True)
            row.prop(ls, "extinction_k", text="k (mag/airm.)")
            if ls.extinction_k <= 0:
                row.label(text="Auto")
        if hasattr(bpy.types, "LEOPOL_OT_render_light_curve"):
            layout.operator("leopol.render_light_curve", icon='RENDER_ANIMATION')
        common.draw_last_result(layout, "lightcurve")


ORBIT_PANELS = (LEOPOL_PT_orbit, LEOPOL_PT_orbit_site, LEOPOL_PT_orbit_time,
                LEOPOL_PT_orbit_attitude, LEOPOL_PT_orbit_place, LEOPOL_PT_orbit_pass,
                LEOPOL_PT_orbit_light_curve)


CLASSES = (LEOPOL_OT_place_from_orbit, LEOPOL_OT_keyframe_pass, LEOPOL_OT_orbit_time_now,
           LEOPOL_OT_orbit_time_from_frame, LEOPOL_OT_orbit_pick_satellite, *ORBIT_PANELS)
register, unregister = bpy.utils.register_classes_factory(CLASSES)


# --------------------------------------------------------------------------- blender -c
def add_orbit_arguments(p) -> None:
    """The orbit flags shared by ``place``, ``pass`` and ``lightcurve``."""
    p.add_argument("blend", help=".blend file")
    p.add_argument("--tle", metavar="FILE", help="TLE file (default: the file's settings)")
    p.add_argument("--name", metavar="SAT", help="satellite name or catalog number")
    p.add_argument("--site", metavar="NAME", help="observatory preset (e.g. 'Siding Spring')")
    p.add_argument("--lat", type=float, metavar="DEG", help="site latitude, deg N (WGS84)")
    p.add_argument("--lon", type=float, metavar="DEG", help="site longitude, deg E")
    p.add_argument("--height-m", type=float, metavar="M", help="site height, m")
    p.add_argument("--dut1", type=float, metavar="S", help="UT1-UTC, seconds")
    p.add_argument("--attitude", choices=[m.lower() for m in _MODES],
                   help="attitude mode (default: the file's settings)")
    p.add_argument("--quaternion", metavar="W,X,Y,Z", help="inertial body->TEME quaternion")
    p.add_argument("--world-frame", choices=("teme", "ecef", "enu"), help="scene world frame")
    p.add_argument("--camera", choices=("perspective", "ortho"), help="camera placement")
    p.add_argument("--working-distance-m", type=float, metavar="M",
                   help="orthographic camera distance, m (0: automatic)")
    p.add_argument("--satellite", metavar="OBJECT", help="satellite root object")
    p.add_argument("--start", metavar="ISO", help="pass start, UTC")
    p.add_argument("--end", metavar="ISO", help="pass end, UTC")
    p.add_argument("--step-s", type=float, metavar="S", help="pass step, seconds")
    p.add_argument("--visible-only", action="store_true", help="only the visible epochs")
    p.add_argument("--save", metavar="OUT.blend", help="save the result (default: not saved)")


def check_orbit_arguments(args) -> None:
    """Refuse numeric orbit flags before any file is opened: non-finite values, and values the
    orbit settings would clamp silently (``--step-s`` below 0.001 s became 0.001 s, a negative
    ``--working-distance-m`` became 0 = automatic). Ranges are the settings' own (LeopolError
    naming the flag, the range and the unit)."""
    from ..leopol_addon.orbit.cli import MAX_STEP_S, MIN_STEP_S
    from .cli import check_setting

    props = orbit_props.LeopolOrbitSettings
    if args.step_s is not None:
        check_setting("--step-s", props, "pass_step_s", args.step_s, "s",
                      lo=MIN_STEP_S, hi=MAX_STEP_S)
    for flag, prop, value, unit in (("--lat", "site_lat_deg", args.lat, "deg"),
                                    ("--lon", "site_lon_deg", args.lon, "deg"),
                                    ("--height-m", "site_height_m", args.height_m, "m"),
                                    ("--dut1", "dut1_s", args.dut1, "s"),
                                    ("--working-distance-m", "working_distance_m",
                                     args.working_distance_m, "m (0: automatic)")):
        if value is not None:
            check_setting(flag, props, prop, value, unit)


def apply_orbit_arguments(scene: bpy.types.Scene, args) -> None:
    """Write the given flags into ``scene.leopol.orbit`` (LeopolError for unknown names and
    for the values :func:`check_orbit_arguments` refuses)."""
    check_orbit_arguments(args)
    s = settings(scene)
    if args.tle:
        s.tle_source, s.tle_file = 'FILE', str(Path(args.tle).expanduser().resolve())
    if args.name is not None:
        s.satellite_name = args.name
    if args.site is not None:
        if any(v is not None for v in (args.lat, args.lon, args.height_m)):
            raise LeopolError("site: give either --site NAME or --lat/--lon/--height-m")
        names = {p["name"].lower(): p["name"] for p in orbit_props.load_presets()}
        for p in orbit_props.load_presets():
            for alias in p.get("aliases", []):
                names[alias.lower()] = p["name"]
        key = names.get(args.site.strip().lower())
        if key is None:
            raise LeopolError(f"--site: unknown observatory {args.site!r} (known: "
                              f"{', '.join(sorted(set(names.values())))})")
        s.site_preset = key
    elif args.lat is not None or args.lon is not None:
        if args.lat is None or args.lon is None:
            raise LeopolError("site: give both --lat and --lon")
        s.site_preset = orbit_props.CUSTOM_SITE
        s.site_name = "custom"
        s["site_lat_deg"], s["site_lon_deg"] = args.lat, args.lon  # validated by the operator
        s["site_height_m"] = args.height_m or 0.0
    if args.dut1 is not None:
        s["dut1_s"] = args.dut1
    if args.attitude:
        s.attitude_mode = args.attitude.upper()
    if args.quaternion:
        try:
            q = [float(x) for x in args.quaternion.split(",")]
        except ValueError:
            raise LeopolError(f"--quaternion: expected W,X,Y,Z (got {args.quaternion!r})") \
                from None
        if len(q) != 4:
            raise LeopolError(f"--quaternion: expected 4 numbers (got {args.quaternion!r})")
        s.attitude_quaternion = q
    if args.world_frame:
        s.world_frame = args.world_frame.upper()
    if args.camera:
        s.camera_mode = 'PERSPECTIVE' if args.camera == "perspective" else 'ORTHO'
    if args.working_distance_m is not None:
        s.working_distance_m = args.working_distance_m
    if args.satellite:
        if args.satellite not in scene.objects:
            raise LeopolError(f"--satellite: no object {args.satellite!r} in scene "
                              f"{scene.name!r}")
        s.satellite = scene.objects[args.satellite]
    if args.start:
        s.pass_start = args.start
    if args.end:
        s.pass_end = args.end
    if args.step_s is not None:
        s.pass_step_s = args.step_s
    if args.visible_only:
        s.visible_only = True


def add_cli_command(subparsers) -> None:
    """``blender -c leopol place FILE.blend --time ISO ...`` and ``... pass FILE.blend
    --start ISO --end ISO --step-s S ...`` (flags: :func:`add_orbit_arguments`)."""
    p = subparsers.add_parser("place", help="place Sun and camera for one time (TLE, site)")
    add_orbit_arguments(p)
    p.add_argument("--time", metavar="ISO", help="UTC time (default: the file's orbit time)")
    p.set_defaults(run=_run_place)
    p = subparsers.add_parser("pass", help="keyframe a satellite pass (one frame per step)")
    add_orbit_arguments(p)
    p.set_defaults(run=_run_pass)


def _save(args) -> None:
    """``--save OUT.blend`` (its folder is created)."""
    if args.save:
        path = Path(args.save).expanduser().resolve()
        try:
            path.parent.mkdir(parents=True, exist_ok=True)
            bpy.ops.wm.save_as_mainfile(filepath=str(path), copy=True)
        except (OSError, RuntimeError) as err:
            raise LeopolError(f"--save: cannot write {str(path)!r}: {err}") from None
        common.console(f"saved {path}")


def _run_place(args) -> int:
    from . import cli

    check_orbit_arguments(args)
    scene = cli.open_blend(args.blend)
    apply_orbit_arguments(scene, args)
    status = cli.run_operator(bpy.ops.leopol.place_from_orbit, time_utc=args.time or "")
    if status == 0:
        _save(args)
    return status


def _run_pass(args) -> int:
    from . import cli

    check_orbit_arguments(args)
    scene = cli.open_blend(args.blend)
    apply_orbit_arguments(scene, args)
    status = cli.run_operator(bpy.ops.leopol.keyframe_pass)
    if status == 0:
        _save(args)
    return status
