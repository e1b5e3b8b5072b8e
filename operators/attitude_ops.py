"""Named attitudes of a satellite model and ``leopol.set_attitude``.

A model stores its attitudes (the paper's Fig. 7 "operating attitudes") as a custom property
on its root object: ``obj["leopol_attitudes"] = {"attitude_1": (rx, ry, rz), ...}`` — XYZ Euler
angles in degrees of the root object in world space. ``leopol.set_attitude`` rotates the root
object to one of them and records its name in ``obj["leopol_attitude"]``; children (panels,
dish, ...) follow through parenting. ``sample_scenes/build_sample_satellite.py`` writes three.
"""

import math

import bpy
from bpy.props import EnumProperty

from ..leopol_addon.errors import LeopolError
from . import common

ATTITUDES_KEY = "leopol_attitudes"
CURRENT_KEY = "leopol_attitude"


def attitude_objects(scene: bpy.types.Scene) -> list[bpy.types.Object]:
    """Objects of the scene that carry named attitudes, sorted by name."""
    return sorted((o for o in scene.objects if ATTITUDES_KEY in o.keys()), key=lambda o: o.name)


def attitudes(obj: bpy.types.Object) -> dict[str, tuple[float, float, float]]:
    """{name: (rx, ry, rz) degrees} of an object (validated)."""
    raw = obj.get(ATTITUDES_KEY)
    try:
        table = {str(k): tuple(float(x) for x in v) for k, v in raw.items()}
    except (AttributeError, TypeError, ValueError):
        raise LeopolError(f"{obj.name}[{ATTITUDES_KEY!r}] must map names to three Euler "
                          "angles in degrees") from None
    for name, angles in table.items():
        if len(angles) != 3 or not all(math.isfinite(a) for a in angles):
            raise LeopolError(f"attitude {name!r} of {obj.name!r} must be three finite angles "
                              f"in degrees (got {angles})")
    return table


def set_attitude(scene: bpy.types.Scene, name: str) -> bpy.types.Object:
    """Rotate the scene's attitude object to the named attitude; returns the object."""
    objs = attitude_objects(scene)
    if not objs:
        raise LeopolError(f"no object in scene {scene.name!r} has named attitudes "
                          f"(custom property {ATTITUDES_KEY!r})")
    for obj in objs:
        table = attitudes(obj)
        if name in table:
            obj.rotation_mode = 'XYZ'
            obj.rotation_euler = [math.radians(a) for a in table[name]]
            obj[CURRENT_KEY] = name
            return obj
    known = sorted({n for o in objs for n in attitudes(o)})
    raise LeopolError(f"attitude {name!r} is not defined (known: {', '.join(known)})")


_items_cache: list[tuple[str, str, str]] = []


def _attitude_items(_self: object, context: bpy.types.Context | None):
    scene = context.scene if context is not None else None
    items = []
    if scene is not None:
        for obj in attitude_objects(scene):
            try:
                for name, angles in attitudes(obj).items():
                    items.append((name, name, f"{obj.name}: XYZ Euler "
                                  f"{', '.join(f'{a:g}' for a in angles)} deg"))
            except LeopolError:
                continue
    _items_cache[:] = items or [("NONE", "(none)", "the scene has no named attitudes")]
    return _items_cache


class LEOPOL_OT_set_attitude(bpy.types.Operator):
    """Rotate the satellite to one of its named attitudes (paper Fig. 7)"""

    bl_idname = "leopol.set_attitude"
    bl_label = "Set Attitude"
    bl_options = {'REGISTER', 'UNDO'}

    attitude: EnumProperty(name="Attitude", items=_attitude_items,
                           description="Named attitude (XYZ Euler angles, degrees)")

    @classmethod
    def poll(cls, context: bpy.types.Context) -> bool:
        return context.scene is not None and bool(attitude_objects(context.scene))

    def execute(self, context: bpy.types.Context) -> set[str]:
        def body() -> set[str]:
            obj = set_attitude(context.scene, self.attitude)
            self.report({'INFO'}, f"leopol: {obj.name} in attitude {self.attitude}")
            return {'FINISHED'}

        return common.run_guarded(self, body)


CLASSES = (LEOPOL_OT_set_attitude,)
register, unregister = bpy.utils.register_classes_factory(CLASSES)
