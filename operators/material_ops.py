"""``leopol.apply_material_preset``: give materials a preset from the material library."""

import bpy
from bpy.props import BoolProperty, EnumProperty

from ..leopol_addon.errors import LeopolError
from ..leopol_addon.optics.materials import get_material
from . import common, properties


def target_materials(context: bpy.types.Context, active_only: bool) -> list[bpy.types.Material]:
    """Materials of the selected objects (or only the active object's active slot), no repeats."""
    if active_only:
        obj = context.active_object
        mat = obj.active_material if obj is not None else None
        return [mat] if mat is not None else []
    seen: dict[str, bpy.types.Material] = {}
    for obj in context.selected_objects:
        for slot in obj.material_slots:
            if slot.material is not None:
                seen.setdefault(slot.material.name, slot.material)
    return list(seen.values())


class LEOPOL_OT_apply_material_preset(bpy.types.Operator):
    """Enable leopol on the materials of the selected objects and fill n, k, sigma and diffuse
    albedo from a material-library preset (n, k at the scene wavelength)"""

    bl_idname = "leopol.apply_material_preset"
    bl_label = "Apply Material Preset"
    bl_options = {'REGISTER', 'UNDO'}

    preset: EnumProperty(name="Preset", items=properties.LIBRARY_PRESET_ITEMS,
                         default=properties.DEFAULT_PRESET,
                         description="Material library entry to apply")
    active_only: BoolProperty(
        name="Active slot only", default=False,
        description="Only the active material of the active object (otherwise every material "
                    "of every selected object)")

    @classmethod
    def poll(cls, context: bpy.types.Context) -> bool:
        return context.scene is not None and (bool(context.selected_objects)
                                              or context.active_object is not None)

    def execute(self, context: bpy.types.Context) -> set[str]:
        def body() -> set[str]:
            mats = target_materials(context, self.active_only)
            if not mats:
                raise LeopolError("no material to set: select objects that have materials")
            wavelength = context.scene.leopol.wavelength_nm
            get_material(self.preset).nk(wavelength)  # validate before changing anything
            for mat in mats:
                mat.leopol.enabled = True
                mat.leopol.preset = self.preset
                # fill explicitly too: re-applying the same preset resets sigma and albedo
                properties.fill_from_preset(mat.leopol, wavelength)
            self.report({'INFO'}, f"leopol: preset {self.preset} on {len(mats)} material(s): "
                        + ", ".join(m.name for m in mats))
            return {'FINISHED'}

        return common.run_guarded(self, body)


class LEOPOL_MT_material_presets(bpy.types.Menu):
    """Material-library presets for the active material"""

    bl_idname = "LEOPOL_MT_material_presets"
    bl_label = "leopol Material Presets"

    def draw(self, _context: bpy.types.Context) -> None:
        layout = self.layout
        for key, name, *_ in properties.LIBRARY_PRESET_ITEMS:
            op = layout.operator(LEOPOL_OT_apply_material_preset.bl_idname, text=name)
            op.preset = key
            op.active_only = True


CLASSES = (LEOPOL_OT_apply_material_preset, LEOPOL_MT_material_presets)
register, unregister = bpy.utils.register_classes_factory(CLASSES)
