"""``leopol.analyse_materials``: hemisphere DOP/BRDF maps and the material-contrast report.

For every leopol-enabled material on the scene's visible meshes it writes the paper's Figs. 2–3
(hemisphere maps at the incidence angles of ``scene.leopol.hemisphere_theta_i``) and Figs. 4–5
(BRDF and DOP versus θi and the contrasts against the reference material) as PNG + CSV + JSON
into the output folder, and loads the PNGs as Blender images (Image Editor).
"""

import re
from pathlib import Path

import bpy
from bpy.props import StringProperty

from ..leopol_addon.errors import LeopolError
from ..leopol_addon.optics.spec import SurfaceOptics
from ..leopol_addon.validate import bounded_text
from . import common, scene_adapter


def parse_angles_deg(text: str, name: str = "incidence angles") -> list[float]:
    """'15, 30, 45' → [15.0, 30.0, 45.0]; each in [0, 90) degrees."""
    parts = [p for p in re.split(r"[,\s;]+", text.strip()) if p]
    if not parts:
        raise LeopolError(f"{name} must list at least one angle in degrees "
                          f"(got {bounded_text(text)})")
    try:
        values = [float(p) for p in parts]
    except ValueError:
        raise LeopolError(f"{name} must be numbers in degrees separated by commas "
                          f"(got {bounded_text(text)})") from None
    for v in values:
        if not 0.0 <= v < 90.0:
            raise LeopolError(f"{name} must be in [0, 90) degrees (got {v:g})")
    return values


def scene_leopol_materials(scene: bpy.types.Scene) -> list[bpy.types.Material]:
    """leopol-enabled materials of the scene's visible mesh objects, sorted by name."""
    found: dict[str, bpy.types.Material] = {}
    for obj in scene_adapter.scene_mesh_objects(scene):
        for slot in obj.material_slots:
            if slot.material is not None and slot.material.leopol.enabled:
                found.setdefault(slot.material.name, slot.material)
    return [found[name] for name in sorted(found)]


def analyse(scene: bpy.types.Scene, context: bpy.types.Context, out_override: str = ""
            ) -> tuple[list[Path], list[str]]:
    """Validate, write both reports, return (files, warnings). Raises :class:`LeopolError`.
    Runs :func:`analyse_job` straight through."""
    return common.JobRunner("analyse", lambda r: analyse_job(scene, out_override)).run_all()


def analyse_job(scene: bpy.types.Scene, out_override: str = ""):
    """The analysis as a job generator (:class:`.common.JobRunner`): validation here, each
    report a bpy-free :class:`.common.Background` step into one output transaction (a cancel
    aborts it: nothing written), the PNGs loaded; returns (files, warnings)."""
    from ..leopol_addon.io.reports import write_contrast_report, write_hemisphere_report
    from ..leopol_addon.io.transaction import OutputTransaction

    s = scene.leopol
    materials = scene_leopol_materials(scene)
    if not materials:
        raise LeopolError("no leopol material in the scene: enable leopol on the materials "
                          "(leopol > Materials) or apply a preset")
    optics: list[SurfaceOptics] = [scene_adapter.material_optics(m, s.wavelength_nm)
                                   for m in materials]
    thetas = parse_angles_deg(s.hemisphere_theta_i)
    reference = s.contrast_reference
    if reference is not None and reference.name not in {m.name for m in materials}:
        raise LeopolError(f"contrast reference {reference.name!r} is not a leopol material of "
                          f"the scene ({', '.join(m.name for m in materials)})")
    ref_name = (reference or materials[0]).name
    out = common.output_dir(scene, out_override)
    options = s.options()
    warnings = []
    staged: list[Path] = []
    yield common.Total(2)
    with OutputTransaction(out, param="output folder", kind="analyse") as tx:
        # both reports in one transaction: all their files appear together, or none
        staged = yield common.Background(write_hemisphere_report, optics, thetas, tx.staging,
                                         options=options, wavelength_nm=s.wavelength_nm)
        yield (f"hemisphere maps of {len(optics)} material(s) at "
               f"theta_i = {', '.join(f'{t:g}' for t in thetas)} deg")
        if len(optics) > 1:
            staged += yield common.Background(
                write_contrast_report, optics, ref_name, tx.staging,
                theta_r_deg=s.contrast_theta_r_deg, phi_r_deg=s.contrast_phi_r_deg,
                options=options, wavelength_nm=s.wavelength_nm)
            yield f"contrast report against {ref_name}"
        else:
            warnings.append("contrast report needs two or more leopol materials: skipped")
            yield "contrast report skipped"
    files = [tx.final(p) for p in staged]
    common.load_images([p for p in files if p.suffix.lower() == ".png"])
    common.console(f"analyse: {len(files)} file(s) in {out}")
    return files, warnings


#: The figure shown after an analysis: the contrast plot (Fig. 5), else the first DOP map.
def main_figure(files: list[Path]) -> Path | None:
    pngs = [p for p in files if p.suffix.lower() == ".png"]
    for key in ("fig5", "contrast", "dop"):
        hit = [p for p in pngs if key in p.name]
        if hit:
            return hit[0]
    return pngs[0] if pngs else None


class LEOPOL_OT_analyse_materials(common.JobOperator, bpy.types.Operator):
    """Hemisphere DOP/BRDF maps and the material-contrast report of the scene's leopol
    materials (paper Figs. 2-5), as PNG + CSV in the output folder, shown in the Image
    Editor (Esc cancels)"""

    bl_idname = "leopol.analyse_materials"
    bl_label = "Analyse Materials"
    bl_options = {'REGISTER'}
    job_task = "analyse"

    output_dir: StringProperty(
        name="Output folder", default="", subtype='DIR_PATH', options={'SKIP_SAVE'},
        description="Folder for the files; empty: the scene's leopol output folder")

    @classmethod
    def poll(cls, context: bpy.types.Context) -> bool:
        return context.scene is not None

    def job(self, context: bpy.types.Context, runner: common.JobRunner):
        return (yield from analyse_job(context.scene, self.output_dir))

    def finish(self, context: bpy.types.Context, result) -> set[str]:
        files, warnings = result
        common.report_warnings(self, warnings)
        pngs = [p for p in files if p.suffix == ".png"]
        self.report({'INFO'}, f"leopol: wrote {len(files)} files ({len(pngs)} PNG loaded as "
                    f"images) to {files[0].parent}")
        images = common.images_of(pngs)
        main = main_figure(files)
        shown = common.images_of([main])[0] if main else None
        common.remember_result("analyse", files, images, shown)
        if shown is not None and not bpy.app.background:
            common.show_image(context, shown)
        return {'FINISHED'}


CLASSES = (LEOPOL_OT_analyse_materials,)
register, unregister = bpy.utils.register_classes_factory(CLASSES)


def add_cli_command(subparsers) -> None:  # argparse._SubParsersAction
    """``blender -c leopol analyse FILE.blend [--out DIR] [--theta-i LIST] [--reference MAT]``."""
    p = subparsers.add_parser("analyse", help="hemisphere maps and contrast report (PNG, CSV)")
    p.add_argument("blend", help=".blend file to analyse")
    p.add_argument("--out", default="", help="output folder (default: the scene's)")
    p.add_argument("--theta-i", default=None, help="incidence angles, degrees, e.g. 15,30,45,60")
    p.add_argument("--reference", default=None, help="reference material of the contrasts")
    p.set_defaults(run=_run_cli)


def _run_cli(args) -> int:
    from . import cli

    scene = cli.open_blend(args.blend)
    if args.theta_i is not None:
        scene.leopol.hemisphere_theta_i = args.theta_i
    if args.reference is not None:
        if args.reference not in bpy.data.materials:
            raise LeopolError(f"--reference: no material {args.reference!r} in {args.blend}")
        scene.leopol.contrast_reference = bpy.data.materials[args.reference]
    return cli.run_operator(bpy.ops.leopol.analyse_materials, output_dir=args.out)
