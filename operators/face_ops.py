"""``leopol.face_polarization``: per-face DOP and scalar BRDF as mesh attributes.

For the scene's Sun (``scene.leopol.sun``) and observer camera, every polygon of the selected
meshes gets, in world space at its centroid:

* ``leopol_dop`` (FLOAT, FACE): DOP = sqrt(S1² + S2²)/S0 of the reflected sunlight;
* ``leopol_brdf`` (FLOAT, FACE): the scalar pBRDF f00 = S0 per unit unpolarized irradiance, sr⁻¹;
* ``leopol_dop_color`` (FLOAT_COLOR): DOP through :data:`DOP_COLORMAP` (0 dark blue → 1
  yellow), set as the active colour attribute. It lives on the CORNER domain (each corner of a
  face carries the face's value) because Blender's viewport shows colour attributes of the POINT
  and CORNER domains only: Solid shading → Color → Attribute shows the flat per-face colours.

Directions (physics.md §1): ``k_s`` is the Sun light's +Z axis (a SUN light shines along its -Z)
or, for a POINT light, the unit vector from the centroid to the light; ``k_v`` is the unit vector
from the centroid to a perspective camera, or an orthographic camera's +Z axis. Faces turned
away from the Sun or the observer get DOP 0 and BRDF 0. Values come from
:func:`~..leopol_addon.optics.models.surface_stokes_unpolarized` on arrays of all faces at once.

The mesh evaluated by the depsgraph is used when its polygons are the original ones (no
modifier, or deform-only modifiers); otherwise the original mesh (a warning says so), because
attributes are stored on the original polygons.
"""

import csv
from pathlib import Path

import bpy
import numpy as np
from bpy.props import BoolProperty, StringProperty
from numpy.typing import NDArray

from ..leopol_addon.errors import LeopolError
from ..leopol_addon.optics.models import surface_stokes_unpolarized
from ..leopol_addon.optics.stokes import dolp
from . import common, scene_adapter

DOP_ATTRIBUTE = "leopol_dop"
BRDF_ATTRIBUTE = "leopol_brdf"
COLOR_ATTRIBUTE = "leopol_dop_color"

#: Linear-RGB colour stops for DOP 0, 0.25, 0.5, 0.75, 1 (the 'viridis' map, 5 samples).
DOP_COLORMAP = np.array([
    [0.267, 0.005, 0.329], [0.230, 0.322, 0.546], [0.128, 0.567, 0.551],
    [0.369, 0.789, 0.383], [0.993, 0.906, 0.144]])


def dop_colors(dop: NDArray[np.float64]) -> NDArray[np.float64]:
    """(..., 4) RGBA of DOP values through :data:`DOP_COLORMAP` (clipped to [0, 1])."""
    x = np.clip(np.asarray(dop, dtype=float), 0.0, 1.0) * (len(DOP_COLORMAP) - 1)
    stops = np.arange(len(DOP_COLORMAP))
    rgb = np.stack([np.interp(x, stops, DOP_COLORMAP[:, c]) for c in range(3)], axis=-1)
    return np.concatenate([rgb, np.ones(rgb.shape[:-1] + (1,))], axis=-1)


def _unit(v: NDArray[np.float64]) -> NDArray[np.float64]:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def view_directions(sun: bpy.types.Object, camera: bpy.types.Object,
                    points: NDArray[np.float64]) -> tuple[NDArray, NDArray]:
    """(k_s, k_v), each (P, 3), at world-space points (module docstring)."""
    sun_m = np.array(sun.matrix_world, dtype=float)
    cam_m = np.array(camera.matrix_world, dtype=float)
    if sun.data.type == 'SUN':
        k_s = np.broadcast_to(_unit(sun_m[:3, 2]), points.shape)
    else:
        k_s = _unit(sun_m[:3, 3] - points)
    if camera.data.type == 'ORTHO':
        k_v = np.broadcast_to(_unit(cam_m[:3, 2]), points.shape)
    else:
        k_v = _unit(cam_m[:3, 3] - points)
    return k_s, k_v


def face_values(adapted: scene_adapter.AdaptedScene, sun: bpy.types.Object,
                camera: bpy.types.Object, options) -> tuple[NDArray, NDArray]:
    """(DOP, BRDF f00 in sr⁻¹) per polygon of ``adapted``."""
    k_s, k_v = view_directions(sun, camera, adapted.polygon_center)
    stokes = surface_stokes_unpolarized(k_s, k_v, adapted.polygon_normal,
                                        adapted.geometry.materials, adapted.polygon_material,
                                        options=options)  # each material with its own model
    return dolp(stokes), stokes[..., 0]


def _write_attributes(mesh: bpy.types.Mesh, dop: NDArray, brdf: NDArray) -> None:
    for name in (DOP_ATTRIBUTE, BRDF_ATTRIBUTE, COLOR_ATTRIBUTE):
        old = mesh.attributes.get(name)
        if old is not None:
            mesh.attributes.remove(old)
    for name, values in ((DOP_ATTRIBUTE, dop), (BRDF_ATTRIBUTE, brdf)):
        mesh.attributes.new(name, 'FLOAT', 'FACE').data.foreach_set(
            "value", np.ascontiguousarray(values, dtype=np.float32))
    totals = np.empty(len(mesh.polygons), np.int64)
    starts = np.empty(len(mesh.polygons), np.int64)
    mesh.polygons.foreach_get("loop_total", totals)
    mesh.polygons.foreach_get("loop_start", starts)
    poly_of_loop = np.empty(len(mesh.loops), np.int64)
    order = np.argsort(starts)
    poly_of_loop[:] = np.repeat(order, totals[order])
    color = mesh.color_attributes.new(COLOR_ATTRIBUTE, 'FLOAT_COLOR', 'CORNER')
    color.data.foreach_set("color", dop_colors(dop[poly_of_loop]).astype(np.float32).ravel())
    mesh.color_attributes.active_color = color
    if hasattr(mesh.color_attributes, "render_color_index"):
        mesh.color_attributes.render_color_index = mesh.color_attributes.active_color_index


def compute(context: bpy.types.Context, objects: list[bpy.types.Object]
            ) -> tuple[list[tuple[bpy.types.Object, NDArray, NDArray]], list[str], list[str]]:
    """Validate and evaluate: ([(object, dop, brdf)], warnings, material names) or LeopolError.
    Selected objects that are not meshes (camera, lights, empties, curves: no polygons to
    write attributes on) are skipped, with a warning that counts them."""
    scene = context.scene
    if not objects:
        raise LeopolError("no object selected: select the mesh object(s) to evaluate")
    skipped = [o for o in objects if o.type != 'MESH']
    objects = [o for o in objects if o.type == 'MESH']
    if not objects:
        raise LeopolError(f"none of the {len(skipped)} selected object(s) is a mesh ("
                          + ", ".join(f"{o.name} ({o.type})" for o in skipped[:5])
                          + (" ..." if len(skipped) > 5 else "") + "): select mesh objects")
    sun = common.sun_light(scene)
    camera = common.observer_camera(scene)
    depsgraph = context.evaluated_depsgraph_get()
    wavelength = scene.leopol.wavelength_nm
    options = scene.leopol.options()
    results, warnings, defaulted, materials = [], [], [], set()
    if skipped:  # e.g. Select All also selects the camera and the Sun
        warnings.append(f"skipped {len(skipped)} selected object(s) that are not meshes: "
                        + ", ".join(f"{o.name} ({o.type})" for o in skipped[:5])
                        + (" ..." if len(skipped) > 5 else ""))
    for obj in objects:
        adapted = scene_adapter.adapt_objects(depsgraph, [obj], wavelength, evaluated=True)
        if adapted.polygon_counts[0] != len(obj.data.polygons):
            warnings.append(f"{obj.name}: modifiers change the faces, the original mesh is used")
            adapted = scene_adapter.adapt_objects(depsgraph, [obj], wavelength, evaluated=False)
        dop, brdf = face_values(adapted, sun, camera, options)
        results.append((obj, dop, brdf))
        defaulted += adapted.defaulted
        materials.update(m.name for m in adapted.geometry.materials)
    if defaulted:
        warnings.append(f"{len(defaulted)} material slot(s) without leopol settings use the "
                        f"default (Al, sigma 0.2): " + "; ".join(defaulted[:5])
                        + (" ..." if len(defaulted) > 5 else ""))
    return results, warnings, sorted(materials)


def write_csv(path: Path, results: list[tuple[bpy.types.Object, NDArray, NDArray]]) -> Path:
    """object, polygon, dop, brdf_sr: one row per polygon (through io's output transaction:
    a failed write leaves nothing, not even the folder it created)."""
    from ..leopol_addon.io.transaction import OutputTransaction

    with OutputTransaction(path.parent, param="output folder", kind="faces") as tx, \
            open(tx.path(path.name), "w", newline="", encoding="utf-8") as fh:
        out = csv.writer(fh)
        out.writerow(["object", "polygon", "dop", "brdf_sr"])
        for obj, dop, brdf in results:
            for i, (d, b) in enumerate(zip(dop.tolist(), brdf.tolist(), strict=True)):
                out.writerow([obj.name, i, f"{d:.9g}", f"{b:.9g}"])
    return tx.final(path.name)


class LEOPOL_OT_face_polarization(bpy.types.Operator):
    """Write each face's DOP and scalar BRDF for the current Sun and observer as mesh
    attributes (leopol_dop, leopol_brdf, colour leopol_dop_color) of the selected meshes"""

    bl_idname = "leopol.face_polarization"
    bl_label = "Face Polarization"
    bl_options = {'REGISTER', 'UNDO'}

    write_csv: BoolProperty(
        name="Write CSV", default=False, options={'SKIP_SAVE'},
        description="Also write face_polarization.csv (object, polygon, DOP, BRDF in sr^-1) "
                    "into the output folder")
    output_dir: StringProperty(
        name="Output folder", default="", subtype='DIR_PATH', options={'SKIP_SAVE'},
        description="Folder for the CSV; empty: the scene's leopol output folder")

    @classmethod
    def poll(cls, context: bpy.types.Context) -> bool:
        return context.scene is not None and bool(context.selected_objects)

    def execute(self, context: bpy.types.Context) -> set[str]:
        def body() -> set[str]:
            objects = sorted(context.selected_objects, key=lambda o: o.name)
            out = common.output_dir(context.scene, self.output_dir) if self.write_csv else None
            n_mesh = sum(o.type == 'MESH' for o in objects)
            with common.Progress(context, "faces", n_mesh + 1) as progress:
                results, warnings, materials = compute(context, objects)
                progress.step(f"evaluated {len(results)} object(s)")
                for obj, dop, brdf in results:  # validation passed: now change the meshes
                    _write_attributes(obj.data, dop, brdf)
                    obj.data.update()
                    progress.step(f"{obj.name}: {len(dop)} faces")
            if out is not None:
                path = write_csv(out / "face_polarization.csv", results)
                self.report({'INFO'}, f"leopol: wrote {path}")
            common.report_warnings(self, warnings)
            dops = np.concatenate([r[1] for r in results])
            lit = np.concatenate([r[2] for r in results]) > 0
            self.report({'INFO'}, (
                f"leopol: {dops.size} faces of {len(results)} object(s), {int(lit.sum())} lit and "
                f"seen; DOP {dops[lit].min():.4f}-{dops[lit].max():.4f}" if lit.any() else
                f"leopol: {dops.size} faces, none both lit and seen") + f"; materials: "
                f"{', '.join(materials)}")
            return {'FINISHED'}

        return common.run_guarded(self, body)


CLASSES = (LEOPOL_OT_face_polarization,)
register, unregister = bpy.utils.register_classes_factory(CLASSES)


def add_cli_command(subparsers) -> None:  # argparse._SubParsersAction
    """``blender -c leopol faces FILE.blend [--objects A,B] [--csv DIR] [--save OUT.blend]``."""
    p = subparsers.add_parser("faces", help="per-face DOP/BRDF attributes (and CSV)")
    p.add_argument("blend", help=".blend file")
    p.add_argument("--objects", default="", help="comma-separated mesh objects "
                   "(default: every visible mesh)")
    p.add_argument("--csv", default=None, metavar="DIR", help="write face_polarization.csv here")
    p.add_argument("--save", default=None, metavar="OUT.blend",
                   help="save the file with the attributes (default: not saved)")
    p.set_defaults(run=_run_cli)


def _run_cli(args) -> int:
    from . import cli

    scene = cli.open_blend(args.blend)
    names = [n.strip() for n in args.objects.split(",") if n.strip()]
    for name in names:
        if name not in scene.objects:
            raise LeopolError(f"--objects: no object {name!r} in scene {scene.name!r}")
    objects = ([scene.objects[n] for n in names] if names
               else scene_adapter.scene_mesh_objects(scene, types=('MESH',)))
    cli.select_only(objects)
    status = cli.run_operator(bpy.ops.leopol.face_polarization, write_csv=args.csv is not None,
                              output_dir=args.csv or "")
    if status == 0 and args.save:
        bpy.ops.wm.save_as_mainfile(filepath=str(Path(args.save).resolve()), copy=True)
        common.console(f"saved {args.save}")
    return status
