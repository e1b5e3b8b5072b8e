"""The add-on inside the ``bpy`` module (Blender 5.0 as a Python module), enabled as an extension.

Each test starts from an empty home file and builds a small scene: a cube with two leopol
materials (Al on four faces, Si on two), a Sun light and a perspective camera. Expected values
are computed here independently of the add-on: Blender's own polygon normals and centres,
the library's n and k, and physics.md's closed forms; the core's pBRDF is called on that
independent geometry.
"""

from __future__ import annotations

import csv
import math
import sys

import numpy as np
import pytest
from conftest import require
from imaging_oracles import closed_form_dolp

bpy = require("bpy")
mathutils = require("mathutils")
import addon_env  # noqa: E402  (needs bpy)

from leopol_addon.optics.materials import get_material  # noqa: E402
from leopol_addon.optics.pbrdf import PBRDFOptions, pbrdf_stokes_unpolarized  # noqa: E402

pytestmark = pytest.mark.bpy

OPERATORS = ("apply_material_preset", "analyse_materials", "face_polarization",
             "apply_detector", "set_attitude")
SCENE_PROPS = ("wavelength_nm", "shadowing", "use_diffuse", "sun", "observer", "drive_camera",
               "pixels_x", "pixels_y", "pixel_pitch_um", "focal_length_mm", "output_dir",
               "hemisphere_theta_i", "contrast_theta_r", "contrast_phi_r",
               "contrast_reference")
MATERIAL_PROPS = ("enabled", "preset", "n", "k", "sigma", "diffuse_albedo", "model",
                  "volume_albedo")


@pytest.fixture(scope="module")
def addon():
    with addon_env.enabled(bpy) as mod:
        yield mod


@pytest.fixture()
def scene(addon):
    """Fresh file: cube 'Box' (Al: 4 faces, Si: 2 faces), Sun, camera; the cube selected."""
    bpy.ops.wm.read_homefile(use_empty=True)
    sc = bpy.context.scene
    mesh, box = addon_env.add_box(bpy, sc)
    box.location = (0.3, -0.2, 0.1)
    box.rotation_euler = (0.3, 0.5, 0.7)
    box.scale = (1.0, 2.0, 0.5)
    for name, preset in (("Body_Al", "Al"), ("Panel_Si", "Si")):
        mat = bpy.data.materials.new(name)
        mat.leopol.enabled = True
        mat.leopol.preset = preset
        mesh.materials.append(mat)
    mesh.polygons.foreach_set("material_index", [0, 0, 0, 0, 1, 1])
    sun = bpy.data.objects.new("Sun", bpy.data.lights.new("Sun", 'SUN'))
    sc.collection.objects.link(sun)
    sun.rotation_euler = (0.6, 0.2, 0.4)
    cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    sc.collection.objects.link(cam)
    cam.location = (6.0, -5.0, 4.0)
    cam.rotation_euler = (1.1, 0.0, 0.87)
    sc.camera = cam
    sc.leopol.sun = sun
    # the closed-form oracles below are the paper's model (the UI default is MATERIAL_MODE)
    sc.leopol.shadowing, sc.leopol.use_diffuse = 'NONE', False
    bpy.context.view_layer.update()
    for obj in sc.objects:
        obj.select_set(obj is box)
    bpy.context.view_layer.objects.active = box
    return sc


def expected_faces(sc, obj):
    """Independent per-face (DOP, f00): Blender's normals/centres, library n, k, core pBRDF."""
    mw = obj.matrix_world
    normal_matrix = mw.to_3x3().inverted().transposed()
    normals = np.array([(normal_matrix @ p.normal).normalized() for p in obj.data.polygons])
    centers = np.array([mw @ p.center for p in obj.data.polygons])
    sun = sc.leopol.sun
    k_s = np.array(sun.matrix_world.to_3x3() @ mathutils.Vector((0, 0, 1)))
    k_s = np.broadcast_to(k_s / np.linalg.norm(k_s), normals.shape)
    k_v = np.array(sc.camera.matrix_world.translation) - centers
    k_v /= np.linalg.norm(k_v, axis=1, keepdims=True)
    mats = [obj.material_slots[p.material_index].material for p in obj.data.polygons]
    nk = np.array([get_material(m.leopol.preset).nk(sc.leopol.wavelength_nm) for m in mats])
    sigma = np.array([m.leopol.sigma for m in mats])
    s = pbrdf_stokes_unpolarized(k_s, k_v, normals, nk[:, 0], nk[:, 1], sigma,
                                 options=PBRDFOptions())
    return np.hypot(s[:, 1], s[:, 2]) / np.where(s[:, 0] > 0, s[:, 0], 1), s[:, 0], k_s, k_v, \
        normals, nk


def face_attribute(mesh, name):
    attr = mesh.attributes[name]
    out = np.empty(len(attr.data), np.float32)
    attr.data.foreach_get("value", out)
    return attr.domain, out


def snapshot(sc):
    """What an operator must not change when it refuses its input."""
    objs = {}
    for o in sc.objects:
        mesh_attrs = sorted(a.name for a in o.data.attributes) if o.type == 'MESH' else None
        objs[o.name] = (tuple(tuple(r) for r in o.matrix_world), mesh_attrs)
    mats = {m.name: tuple(getattr(m.leopol, p) for p in MATERIAL_PROPS)
            for m in bpy.data.materials}
    return objs, mats, sorted(i.name for i in bpy.data.images)


# ---------------------------------------------------------------------------- registration
def test_every_operator_and_property_registers(addon):
    for name in OPERATORS:
        op = getattr(bpy.ops.leopol, name)
        assert op.idname_py() == f"leopol.{name}"
        assert op.get_rna_type().description, name
    for owner, names in ((bpy.types.Scene, SCENE_PROPS), (bpy.types.Material, MATERIAL_PROPS)):
        rna = owner.bl_rna.properties["leopol"].fixed_type
        for prop in names:
            assert prop in rna.properties, prop
            assert rna.properties[prop].description, prop  # every one has a tooltip
    for cls in ("LEOPOL_PT_scene", "LEOPOL_PT_materials", "LEOPOL_PT_analyses",
                "LEOPOL_PT_material", "LEOPOL_UL_material_slots", "LEOPOL_MT_material_presets"):
        assert hasattr(bpy.types, cls), cls
    assert bpy.types.LEOPOL_PT_scene.bl_category == "leopol"
    orders = [getattr(bpy.types, c).bl_order for c in
              ("LEOPOL_PT_scene", "LEOPOL_PT_materials", "LEOPOL_PT_analyses")]
    assert orders == sorted(orders)


def test_ui_model_defaults_and_presets(addon):
    """Scene defaults are RenderOptions' (MATERIAL_MODE: Smith, diffuse on); a coating preset
    fills its model and albedos; the face values use each material's model."""
    from leopol_addon.imaging.options import RenderOptions
    from leopol_addon.optics.models import surface_stokes_unpolarized

    bpy.ops.wm.read_homefile(use_empty=True)
    sc = bpy.context.scene
    opts, default = sc.leopol.options(), RenderOptions().pbrdf  # the add-on's own module copy
    assert (opts.shadowing, opts.diffuse) == (default.shadowing, default.diffuse)
    assert (default.shadowing, default.diffuse) == ("smith", True)
    mat = bpy.data.materials.new("Paint")
    mat.leopol.enabled = True
    mat.leopol.preset = "white_paint"
    ref = get_material("white_paint")
    assert mat.leopol.model == 'MAXWELL_BEARD'
    assert mat.leopol.volume_albedo == pytest.approx(ref.volume_albedo, rel=1e-6)
    assert mat.leopol.diffuse_albedo == pytest.approx(ref.diffuse_albedo, rel=1e-6)
    optics = addon_env.submodule("operators.scene_adapter").material_optics(mat, 550.0)
    assert (optics.model, optics.volume_albedo) == ("maxwell_beard", mat.leopol.volume_albedo)
    mat.leopol.model = 'PPLASTIC'
    optics = addon_env.submodule("operators.scene_adapter").material_optics(mat, 550.0)
    assert (optics.model, optics.volume_albedo) == ("pplastic", 0.0)
    z = np.array([0.3, 0.0, 1.0]) / np.hypot(0.3, 1.0)
    from leopol_addon.optics.pbrdf import MATERIAL_MODE
    from leopol_addon.optics.spec import SurfaceOptics

    optics = SurfaceOptics(optics.name, optics.n, optics.k, optics.sigma,
                           optics.diffuse_albedo, optics.model, optics.volume_albedo)
    s = surface_stokes_unpolarized(z, np.array([0.0, 0.0, 1.0]), np.array([0.0, 0.0, 1.0]),
                                   optics, options=MATERIAL_MODE)
    assert s[0] > 0.1  # the base's diffuse light is there


def test_tooltips_state_units(addon):
    rna = bpy.types.Scene.bl_rna.properties["leopol"].fixed_type.properties
    for prop, unit in (("wavelength_nm", "nm"), ("pixel_pitch_um", "µm"),
                       ("focal_length_mm", "mm"), ("contrast_theta_r", "angle")):
        assert unit in rna[prop].description, prop
    for prop, subtype, unit in (("contrast_theta_r", 'ANGLE', 'ROTATION'),
                                ("contrast_phi_r", 'ANGLE', 'ROTATION'),
                                ("focal_length_mm", 'DISTANCE_CAMERA', 'CAMERA')):
        assert (rna[prop].subtype, rna[prop].unit) == (subtype, unit), prop
    mrna = bpy.types.Material.bl_rna.properties["leopol"].fixed_type.properties
    assert "dimensionless" in mrna["sigma"].description


def test_disable_enable_cycles_leave_nothing_behind(addon):
    handlers = {n: len(getattr(bpy.app.handlers, n)) for n in dir(bpy.app.handlers)
                if isinstance(getattr(bpy.app.handlers, n), list)}
    cli = addon_env.submodule("operators.cli")
    assert len(cli._handles) == 1  # registered through bpy.utils.register_cli_command
    for _ in range(2):
        addon_env.disable(bpy)
        assert not [n for n in dir(bpy.types) if n.startswith("LEOPOL")]
        assert not hasattr(bpy.types.Scene, "leopol")
        assert not hasattr(bpy.types.Material, "leopol")
        with pytest.raises(KeyError):
            bpy.ops.leopol.face_polarization.get_rna_type()
        assert cli._handles == []
        addon_env.enable(bpy)
        assert hasattr(bpy.types.Scene, "leopol") and hasattr(bpy.types, "LEOPOL_PT_scene")
        assert len(cli._handles) == 1
    after = {n: len(getattr(bpy.app.handlers, n)) for n in handlers}
    assert after == handlers


# ---------------------------------------------------------------------------- properties
def test_preset_fills_constants_and_follows_wavelength(scene):
    mat = bpy.data.materials["Panel_Si"]
    si = get_material("Si")
    n, k = si.nk(550.0)
    assert mat.leopol.n == pytest.approx(n, rel=1e-6) and mat.leopol.k == pytest.approx(k, rel=1e-5)
    assert mat.leopol.sigma == pytest.approx(si.sigma, rel=1e-6)
    scene.leopol.wavelength_nm = 800.0
    n8, k8 = si.nk(800.0)
    assert mat.leopol.n == pytest.approx(n8, rel=1e-6)
    assert mat.leopol.k == pytest.approx(k8, rel=1e-5)
    mat.leopol.n = 3.5  # typed by hand: preset becomes CUSTOM and keeps the value
    assert mat.leopol.preset == "CUSTOM"
    scene.leopol.wavelength_nm = 632.8
    assert mat.leopol.n == pytest.approx(3.5)


def test_apply_material_preset_to_selected(scene):
    assert bpy.ops.leopol.apply_material_preset(preset="Ti") == {'FINISHED'}
    n, k = get_material("Ti").nk(550.0)
    for name in ("Body_Al", "Panel_Si"):
        s = bpy.data.materials[name].leopol
        assert s.enabled and s.preset == "Ti"
        assert (s.n, s.k) == pytest.approx((n, k), rel=1e-6)
        assert s.sigma == pytest.approx(get_material("Ti").sigma, rel=1e-6)


def test_detector_drives_camera_eq13_14(scene):
    s = scene.leopol
    s.pixels_x, s.pixels_y, s.pixel_pitch_um, s.focal_length_mm = 640, 480, 6.5, 35.0
    cam = scene.camera.data
    hfov = 640 * math.asin(6.5e-3 / 35.0)
    assert cam.angle_x == pytest.approx(hfov, rel=1e-6)  # Blender's own FoV = Eq. 13
    frame = cam.view_frame(scene=scene)  # Blender's framing of the render, camera space
    half_w = max(abs(c.x) for c in frame) / abs(frame[0].z)
    half_h = max(abs(c.y) for c in frame) / abs(frame[0].z)
    assert 2 * math.atan(half_w) == pytest.approx(hfov, rel=1e-6)
    assert 2 * math.atan(half_h) == pytest.approx(480 * math.asin(6.5e-3 / 35.0), rel=1e-3)
    assert cam.lens == pytest.approx(35.0)
    assert (scene.render.resolution_x, scene.render.resolution_y) == (640, 480)
    assert bpy.ops.leopol.apply_detector() == {'FINISHED'}


# ---------------------------------------------------------------------------- face polarization
def test_face_polarization_attributes_equal_core(scene, tmp_path):
    box = scene.objects["Box"]
    result = bpy.ops.leopol.face_polarization(write_csv=True, output_dir=str(tmp_path))
    assert result == {'FINISHED'}
    dom_d, dop = face_attribute(box.data, "leopol_dop")
    dom_b, brdf = face_attribute(box.data, "leopol_brdf")
    assert dom_d == dom_b == 'FACE'
    exp_dop, exp_brdf, k_s, k_v, normals, nk = expected_faces(scene, box)
    np.testing.assert_allclose(brdf, exp_brdf, rtol=2e-6, atol=1e-7)
    np.testing.assert_allclose(dop, exp_dop, rtol=2e-6, atol=1e-7)
    lit = (np.einsum("ij,ij->i", normals, k_s) > 0) & (np.einsum("ij,ij->i", normals, k_v) > 0)
    assert 0 < lit.sum() < 6 and np.all(brdf[~lit] == 0)
    # physics.md §5: DOP depends only on the material and the local angle beta
    closed = closed_form_dolp(np.einsum("ij,ij->i", k_s, k_v), nk[:, 0], nk[:, 1])
    np.testing.assert_allclose(dop[lit], closed[lit], rtol=1e-5)
    # colour attribute: per-corner copy of the face's DOP colour
    color = box.data.color_attributes["leopol_dop_color"]
    assert color.domain == 'CORNER' and box.data.color_attributes.active_color.name == color.name
    rgba = np.empty(len(box.data.loops) * 4, np.float32)
    color.data.foreach_get("color", rgba)
    poly_of_loop = np.repeat(np.arange(6), 4)
    colors = addon_env.submodule("operators.face_ops").dop_colors(exp_dop)
    np.testing.assert_allclose(rgba.reshape(-1, 4), colors[poly_of_loop], atol=1e-5)
    # CSV has the same numbers
    with open(tmp_path / "face_polarization.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert [int(r["polygon"]) for r in rows] == list(range(6))
    np.testing.assert_allclose([float(r["dop"]) for r in rows], exp_dop, rtol=1e-6, atol=1e-9)
    np.testing.assert_allclose([float(r["brdf_sr"]) for r in rows], exp_brdf, rtol=1e-6,
                               atol=1e-9)


def test_face_polarization_undo_flag_and_smith_option(scene):
    assert 'UNDO' in bpy.types.LEOPOL_OT_face_polarization.bl_options
    assert 'UNDO' not in bpy.types.LEOPOL_OT_analyse_materials.bl_options
    box = scene.objects["Box"]
    bpy.ops.leopol.face_polarization()
    _, plain = face_attribute(box.data, "leopol_brdf")
    scene.leopol.shadowing = 'SMITH'
    bpy.ops.leopol.face_polarization()
    _, smith = face_attribute(box.data, "leopol_brdf")
    lit = plain > 0
    assert np.all(smith[lit] < plain[lit]) and np.all(smith[lit] > 0)  # G in (0, 1)


def test_adapter_world_space_modifiers_and_mirroring(scene):
    adapter = addon_env.submodule("operators.scene_adapter")
    box = scene.objects["Box"]
    box.scale = (1.0, -2.0, 0.5)  # mirrored
    mod = box.modifiers.new("arr", 'ARRAY')
    mod.count = 2
    bpy.context.view_layer.update()
    dg = bpy.context.evaluated_depsgraph_get()
    a = adapter.adapt_objects(dg, [box], 550.0)
    g = a.geometry
    assert g.n_triangles == 24 and a.polygon_counts == (12,)
    assert [m.name for m in g.materials] == ["Body_Al", "Panel_Si"]
    # outward normals: each face normal points away from the centre of its array copy
    centers = g.corners().mean(axis=1)
    copy_center = np.array([np.array(box.matrix_world @ mathutils.Vector(
        (2.0 * (fi >= 6), 0, 0))) for fi in g.face_index])
    assert np.all(np.einsum("ij,ij->i", g.face_normals, centers - copy_center) > 0)
    orig = adapter.adapt_objects(dg, [box], 550.0, evaluated=False)
    assert orig.polygon_counts == (6,)
    with pytest.raises(Exception, match="not a mesh"):
        adapter.adapt_objects(dg, [scene.leopol.sun], 550.0)


# ---------------------------------------------------------------------------- analyses
def test_analyse_materials_writes_and_loads_reports(scene, tmp_path):
    scene.leopol.hemisphere_theta_i = "20, 50"
    assert bpy.ops.leopol.analyse_materials(output_dir=str(tmp_path)) == {'FINISHED'}
    pngs = sorted(p.name for p in tmp_path.glob("*.png"))
    assert "contrast_fig4_brdf_dop.png" in pngs and "contrast_fig5_contrasts.png" in pngs
    assert any("Body_Al" in p and "dop" in p for p in pngs)
    loaded = {bpy.path.abspath(i.filepath) for i in bpy.data.images}
    assert {str(tmp_path / p) for p in pngs} <= loaded
    for image in bpy.data.images:
        assert image.size[0] > 0
    with open(tmp_path / "contrast.csv", newline="") as fh:
        rows = list(csv.DictReader(fh))
    assert {r["material"] for r in rows} == {"Body_Al", "Panel_Si"}
    # at (theta_r 45, phi_r 180) the DOP equals the closed form at beta = (theta_i + 45)/2
    for r in rows[::7]:
        ti = math.radians(float(r["theta_i_deg"]))
        cos_2beta = math.cos(ti + math.radians(45.0))
        n, k = get_material("Al" if r["material"] == "Body_Al" else "Si").nk(550.0)
        assert float(r["dop"]) == pytest.approx(float(closed_form_dolp(cos_2beta, n, k)),
                                                rel=1e-6)
    with open(tmp_path / "hemisphere.csv", newline="") as fh:
        thetas = {float(r["theta_i_deg"]) for r in csv.DictReader(fh)}
    assert thetas == {20.0, 50.0}


# ---------------------------------------------------------------------------- bad input
def _no_sun(sc):
    sc.leopol.sun = None


def _no_camera(sc):
    cam = sc.camera
    sc.camera = None
    bpy.data.objects.remove(cam)


def _non_mesh(sc):  # only non-mesh objects selected (beside a mesh they are skipped)
    sc.objects["Box"].select_set(False)
    sc.objects["Sun"].select_set(True)


def _negative_k(sc):
    s = bpy.data.materials["Panel_Si"].leopol
    s.preset = "CUSTOM"
    s["k"] = -0.1  # bypasses the UI's min=0, as a script or a damaged file could


def _unwritable(sc, tmp_path):
    blocker = tmp_path / "file"
    blocker.write_text("x")
    sc.leopol.output_dir = str(blocker / "out")


BAD_FACES = [(_no_sun, "no Sun"), (_no_camera, "no observer camera"),
             (_non_mesh, "none of the 1 selected object"),
             (_negative_k, "k for Panel_Si must be >= 0")]


@pytest.mark.parametrize(("spoil", "message"), BAD_FACES, ids=[b[1] for b in BAD_FACES])
def test_face_polarization_refuses_bad_input(scene, spoil, message):
    spoil(scene)
    before = snapshot(scene)
    with pytest.raises(RuntimeError, match=message):  # bpy.ops raises on an ERROR report
        bpy.ops.leopol.face_polarization()
    assert snapshot(scene) == before
    # the operator itself returns {'CANCELLED'} with the message
    reports = []
    stub = type("Stub", (), {"write_csv": False, "output_dir": "",
                             "report": lambda self, kind, text: reports.append((kind, text))})()
    assert bpy.types.LEOPOL_OT_face_polarization.execute(stub, bpy.context) == {'CANCELLED'}
    assert reports and reports[0][0] == {'ERROR'} and message in reports[0][1]
    assert snapshot(scene) == before


@pytest.mark.parametrize("case", ["negative_k", "unwritable", "no_materials"])
def test_analyse_materials_refuses_bad_input(scene, tmp_path, case):
    if case == "negative_k":
        _negative_k(scene)
        scene.leopol.output_dir, message = str(tmp_path), "k for Panel_Si must be >= 0"
    elif case == "unwritable":
        _unwritable(scene, tmp_path)
        message = "not writable"
    else:
        for m in bpy.data.materials:
            m.leopol.enabled = False
        scene.leopol.output_dir, message = str(tmp_path), "no leopol material"
    before = snapshot(scene)
    files = sorted(tmp_path.rglob("*"))
    with pytest.raises(RuntimeError, match=message):
        bpy.ops.leopol.analyse_materials()
    assert snapshot(scene) == before and sorted(tmp_path.rglob("*")) == files


def test_set_attitude(scene):
    box = scene.objects["Box"]
    box["leopol_attitudes"] = {"a1": [0.0, 0.0, 0.0], "a2": [10.0, 20.0, 30.0]}
    assert bpy.ops.leopol.set_attitude(attitude="a2") == {'FINISHED'}
    assert tuple(math.degrees(a) for a in box.rotation_euler) == pytest.approx((10, 20, 30))
    assert box["leopol_attitude"] == "a2"


# ---------------------------------------------------------------------------- batch command
def test_cli_command_faces_and_errors(scene, tmp_path, capsys):
    blend = tmp_path / "box.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(blend))
    cli = addon_env.submodule("operators.cli")
    out = tmp_path / "out"
    assert cli.execute(["faces", str(blend), "--objects", "Box", "--csv", str(out),
                        "--save", str(tmp_path / "box_faces.blend")]) == 0
    rows = list(csv.DictReader(open(out / "face_polarization.csv", newline="")))
    box = bpy.context.scene.objects["Box"]
    exp_dop, *_ = expected_faces(bpy.context.scene, box)
    np.testing.assert_allclose([float(r["dop"]) for r in rows], exp_dop, rtol=1e-6, atol=1e-9)
    assert (tmp_path / "box_faces.blend").is_file()
    assert cli.execute(["analyse", str(blend), "--out", str(tmp_path / "an"),
                        "--theta-i", "30"]) == 0
    assert (tmp_path / "an" / "contrast.csv").is_file()
    assert cli.execute(["faces", str(tmp_path / "missing.blend")]) == 2
    assert cli.execute(["faces", str(blend), "--objects", "Nope"]) == 2
    assert cli.execute(["bogus"]) == 2
    err = capsys.readouterr().err
    assert "does not exist" in err and "no object 'Nope'" in err


def test_progress_lines_in_background(scene, tmp_path, capfd):
    assert bpy.app.background
    bpy.ops.leopol.face_polarization()
    assert "leopol: faces [2/2] Box: 6 faces" in capfd.readouterr().out


if __name__ == "__main__":  # pragma: no cover
    sys.exit(pytest.main([__file__, "-q"]))


def test_other_operators_refuse_bad_input(scene):
    s = scene.leopol
    s.drive_camera = False
    s.pixels_x, s.pixel_pitch_um, s.focal_length_mm = 8192, 20.0, 10.0  # FoV > 180 deg
    before = snapshot(scene), scene.camera.data.lens, scene.render.resolution_x
    with pytest.raises(RuntimeError, match="below 180"):
        bpy.ops.leopol.apply_detector()
    scene.objects["Box"]["leopol_attitudes"] = {"a1": [0.0, 0.0, 0.0]}
    before = snapshot(scene), scene.camera.data.lens, scene.render.resolution_x
    with pytest.raises(TypeError, match="not found"):  # Blender checks the enum itself
        bpy.ops.leopol.set_attitude(attitude="nope")
    attitude_ops = addon_env.submodule("operators.attitude_ops")
    with pytest.raises(ValueError, match="attitude 'nope' is not defined"):
        attitude_ops.set_attitude(scene, "nope")
    bpy.ops.object.select_all(action='DESELECT')
    scene.objects["Sun"].select_set(True)
    bpy.context.view_layer.objects.active = scene.objects["Sun"]
    with pytest.raises(RuntimeError, match="no material to set"):
        bpy.ops.leopol.apply_material_preset(preset="Au")
    assert (snapshot(scene), scene.camera.data.lens, scene.render.resolution_x) == before
