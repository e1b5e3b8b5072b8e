"""Detector → Blender camera (paper Eqs. 13–14) and the ``leopol.apply_detector`` operator.

The paper gives the field of view of an M×N detector with pixel pitch d behind optics of focal
length f as ``HFoV = arcsin(d/f)·M`` and ``VFoV = arcsin(d/f)·N`` (Eqs. 13–14). A Blender
perspective camera with ``sensor_fit = 'HORIZONTAL'`` has ``HFoV = 2·atan(sensor_width /
(2·lens))``, so leopol sets

* ``lens = f`` and ``sensor_width = 2·f·tan(HFoV/2)`` (= M·d to first order in d/f), which makes
  Blender's horizontal field of view exactly Eq. 13;
* render resolution M × N at 100 %, square pixels; Blender's vertical field of view is then
  ``2·atan(tan(HFoV/2)·N/M)``, equal to Eq. 14 up to terms of order (M·d/f)³ (for a 512-pixel,
  6.5 µm, 50 mm system the two differ by 2e-4 relative);
* if the sensor width would fall below Blender's 1 mm minimum, lens and sensor are scaled by the
  same factor (the field of view depends only on their ratio).

An orthographic camera has no field of view to set: only the resolution is applied.
"""

import math
from dataclasses import dataclass

import bpy
import numpy as np

from ..leopol_addon.errors import LeopolError
from ..leopol_addon.imaging.camera import Camera
from . import common

BLENDER_MIN_MM = 1.0  # Blender's lower limit of Camera.sensor_width and Camera.lens


@dataclass(frozen=True)
class CameraSetup:
    """Blender camera values for a detector: millimetres, pixels, radians."""

    sensor_width_mm: float
    lens_mm: float
    resolution_x: int
    resolution_y: int
    hfov_rad: float  # Eq. 13
    vfov_rad: float  # Eq. 14


def camera_setup(pixels_x: int, pixels_y: int, pixel_pitch_um: float,
                 focal_length_mm: float) -> CameraSetup:
    """Eqs. 13–14 and the Blender sensor/lens that reproduce HFoV exactly (module docstring).

    The mapping and its validation are the imaging core's
    :meth:`~..leopol_addon.imaging.camera.Camera.from_detector` (``fov="paper"``), so the
    Blender camera and leopol's renderer agree; this adds Blender's 1 mm limits.
    """
    core = Camera.from_detector(pixels_x, pixels_y, pixel_pitch_um, focal_length_mm,
                                position=(0.0, 0.0, 0.0), rotation=np.eye(3), fov="paper")
    pixel_angle = math.asin(pixel_pitch_um * 1e-3 / focal_length_mm)
    sensor, lens = core.sensor_width_mm, core.focal_length_mm
    scale = max(1.0, BLENDER_MIN_MM / sensor, BLENDER_MIN_MM / lens)
    return CameraSetup(sensor * scale, lens * scale, core.width, core.height,
                       pixel_angle * core.width, pixel_angle * core.height)


def apply_to_scene(scene: bpy.types.Scene, quiet: bool = False) -> CameraSetup | None:
    """Apply ``scene.leopol``'s detector to the observer camera and the render resolution.

    Raises :class:`LeopolError` for an impossible detector or a missing camera, unless
    ``quiet`` (property updates), where it returns None and changes nothing.
    """
    s = scene.leopol
    try:
        setup = camera_setup(s.pixels_x, s.pixels_y, s.pixel_pitch_um, s.focal_length_mm)
        cam = common.observer_camera(scene)
    except LeopolError:
        if quiet:
            return None
        raise
    data = cam.data
    if data.type == 'PERSP':
        data.sensor_fit = 'HORIZONTAL'
        data.sensor_width = setup.sensor_width_mm
        data.lens_unit = 'MILLIMETERS'
        data.lens = setup.lens_mm
    render = scene.render
    render.resolution_x, render.resolution_y = setup.resolution_x, setup.resolution_y
    render.resolution_percentage = 100
    render.pixel_aspect_x = render.pixel_aspect_y = 1.0
    return setup


class LEOPOL_OT_apply_detector(bpy.types.Operator):
    """Set the observer camera's sensor, lens and the render resolution from the detector
    (paper Eqs. 13-14)"""

    bl_idname = "leopol.apply_detector"
    bl_label = "Apply Detector to Camera"
    bl_options = {'REGISTER', 'UNDO'}

    @classmethod
    def poll(cls, context: bpy.types.Context) -> bool:
        return context.scene is not None

    def execute(self, context: bpy.types.Context) -> set[str]:
        def body() -> set[str]:
            setup = apply_to_scene(context.scene)
            self.report({'INFO'}, f"leopol: camera {common.observer_camera(context.scene).name}: "
                        f"{setup.resolution_x}x{setup.resolution_y} px, HFoV "
                        f"{math.degrees(setup.hfov_rad):.4f} deg, VFoV "
                        f"{math.degrees(setup.vfov_rad):.4f} deg (Eqs. 13-14)")
            return {'FINISHED'}

        return common.run_guarded(self, body)


CLASSES = (LEOPOL_OT_apply_detector,)
register, unregister = bpy.utils.register_classes_factory(CLASSES)
