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


def material_users(material: bpy.types.Material) -> list[bpy.types.Object]:
    """Objects whose slots hold ``material`` (object- or data-linked)."""
    return [o for o in bpy.data.objects if any(
        slot.material is material for slot in getattr(o, "material_slots", ()))]


def shared_outside(context: bpy.types.Context, mats: list[bpy.types.Material],
                   active_only: bool) -> dict[str, list[str]]:
    """{material: [names of objects outside the targets that also use it]}, for the shared
    materials among ``mats`` (the targets: the selection, or the active object)."""
    if active_only:
        targets = {context.active_object.name} if context.active_object else set()
    else:
        targets = {o.name for o in context.selected_objects}
    out = {}
    for mat in mats:
        others = sorted(o.name for o in material_users(mat) if o.name not in targets)
        if others:
            out[mat.name] = others
    return out


SHARED_ITEMS = [
    ('ALL', "Every user", "Change the shared material itself: every object using it changes"),
    ('COPY', "This object only", "Give the target objects' slots their own copy of a shared "
     "material and change the copy; other users keep the original"),
]


class LEOPOL_OT_apply_material_preset(bpy.types.Operator):
    """Enable leopol on the materials of the selected objects and fill n, k, sigma and diffuse
    albedo from a material-library preset (n, k at the scene wavelength); asks first when a
    material is shared with other objects"""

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
    shared: EnumProperty(
        name="Shared materials", items=SHARED_ITEMS, default='ALL', options={'SKIP_SAVE'},
        description="What to do with a material other objects use too")

    @classmethod
    def poll(cls, context: bpy.types.Context) -> bool:
        return context.scene is not None and (bool(context.selected_objects)
                                              or context.active_object is not None)

    def invoke(self, context: bpy.types.Context, event: bpy.types.Event) -> set[str]:
        mats = target_materials(context, self.active_only)
        self._shared = shared_outside(context, mats, self.active_only)
        if self._shared:
            return context.window_manager.invoke_props_dialog(self, width=360)
        return self.execute(context)

    def draw(self, context: bpy.types.Context) -> None:
        layout = self.layout
        shared = getattr(self, "_shared", None) or shared_outside(
            context, target_materials(context, self.active_only), self.active_only)
        for name, others in list(shared.items())[:4]:
            layout.label(text=f"{name} is also used by {', '.join(others[:3])}"
                         + (" ..." if len(others) > 3 else ""), icon='ERROR')
        layout.prop(self, "shared", expand=True)

    def execute(self, context: bpy.types.Context) -> set[str]:
        def body() -> set[str]:
            mats = target_materials(context, self.active_only)
            if not mats:
                raise LeopolError("no material to set: select objects that have materials")
            wavelength = context.scene.leopol.wavelength_nm
            get_material(self.preset).nk(wavelength)  # validate before changing anything
            shared = shared_outside(context, mats, self.active_only)
            if shared and self.shared == 'COPY':
                mats = _copy_shared(context, shared, self.active_only)
            for mat in mats:
                mat.leopol.enabled = True
                mat.leopol.preset = self.preset
                # fill explicitly too: re-applying the same preset resets sigma and albedo
                properties.fill_from_preset(mat.leopol, wavelength)
            skipped = [] if self.active_only else [
                o.name for o in context.selected_objects
                if not any(sl.material for sl in getattr(o, "material_slots", ()))]
            self.report({'INFO'}, f"leopol: preset {self.preset} on {len(mats)} material(s): "
                        + ", ".join(m.name for m in mats))
            if skipped:
                self.report({'WARNING'}, f"leopol: skipped {len(skipped)} selected object(s) "
                            "without materials: " + ", ".join(skipped[:5])
                            + (" ..." if len(skipped) > 5 else ""))
            if shared and self.shared == 'ALL':
                self.report({'WARNING'}, "leopol: shared material(s) changed for their other "
                            "users too: " + "; ".join(f"{m} ({', '.join(o[:3])})"
                                                      for m, o in shared.items()))
            return {'FINISHED'}

        return common.run_guarded(self, body)


def _copy_shared(context: bpy.types.Context, shared: dict[str, list[str]], active_only: bool
                 ) -> list[bpy.types.Material]:
    """Give the targets' slots of each shared material one copy (per material, shared by
    the targets); the targets' materials after the swap."""
    objs = ([context.active_object] if active_only else list(context.selected_objects))
    copies: dict[str, bpy.types.Material] = {}
    for obj in objs:
        slots = ([obj.material_slots[obj.active_material_index]] if active_only
                 and obj.material_slots else obj.material_slots)
        for slot in slots:
            mat = slot.material
            if mat is not None and mat.name in shared:
                if mat.name not in copies:
                    copies[mat.name] = mat.copy()
                slot.material = copies[mat.name]
    return target_materials(context, active_only)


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
