"""Input checks of the Blender batch commands (``blender -c leopol ...`` = tools/leopol_bpy.py)
and of the operators, in the ``bpy`` module: every bad flag gives exit status 2, one line on
stderr and nothing written; a file that is not a .blend is one line, not a RuntimeError
traceback; text and curve objects render through the mesh Blender evaluates for them (as a
mesh copy of them renders); Face Polarization on a selection with a camera and a Sun skips
them and says how many."""

from __future__ import annotations

import math
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import require

bpy = require("bpy")
mathutils = require("mathutils")
import addon_env  # noqa: E402  (needs bpy)

from leopol_addon.io.exr import read_stokes_exr  # noqa: E402

pytestmark = pytest.mark.bpy
ROOT = Path(__file__).resolve().parents[1]
SAMPLE = ROOT / "sample_scenes" / "sample_satellite.blend"
BOX_FACES = [(0, 1, 3, 2), (4, 6, 7, 5), (0, 4, 5, 1), (2, 3, 7, 6), (0, 2, 6, 4), (1, 5, 7, 3)]


@pytest.fixture(scope="module")
def addon():
    with addon_env.enabled(bpy) as mod:
        yield mod


def cli():
    return addon_env.submodule("operators.cli")


def build_scene(text: bool = False) -> bpy.types.Scene:
    """A 1 m Al cube at the origin, a Sun, a perspective camera, 64 x 48 pixels; with
    ``text``, an extruded Al text object 'Label' in front of the cube, facing the camera."""
    bpy.ops.wm.read_homefile(use_empty=True)
    sc = bpy.context.scene
    mat = bpy.data.materials.new("Body_Al")
    mat.leopol.enabled, mat.leopol.preset = True, "Al"
    mesh = bpy.data.meshes.new("Box")
    mesh.from_pydata([(x, y, z) for x in (-.5, .5) for y in (-.5, .5) for z in (-.5, .5)], [],
                     BOX_FACES)
    mesh.materials.append(mat)
    mesh.update()
    box = bpy.data.objects.new("Box", mesh)
    sc.collection.objects.link(box)
    sun = bpy.data.objects.new("Sun", bpy.data.lights.new("Sun", 'SUN'))
    sc.collection.objects.link(sun)
    sun.rotation_mode = 'QUATERNION'
    sun.rotation_quaternion = mathutils.Vector((0.5, -0.6, 0.6)).to_track_quat('Z', 'Y')
    sc.leopol.sun = sun
    cam = bpy.data.objects.new("Camera", bpy.data.cameras.new("Camera"))
    sc.collection.objects.link(cam)
    cam.location = (0.0, -6.0, 1.0)
    cam.rotation_mode = 'QUATERNION'
    cam.rotation_quaternion = (mathutils.Vector((0, 0, 0)) - cam.location).to_track_quat('-Z',
                                                                                         'Y')
    sc.camera = cam
    sc.render.resolution_x, sc.render.resolution_y, sc.render.resolution_percentage = 64, 48, 100
    if text:
        curve = bpy.data.curves.new("Label", 'FONT')
        curve.body = "LEO"
        curve.extrude = 0.05
        curve.size = 0.8
        curve.materials.append(mat)
        label = bpy.data.objects.new("Label", curve)
        sc.collection.objects.link(label)
        label.location = (-0.7, -1.0, -0.2)
        label.rotation_euler = (np.pi / 2, 0.0, 0.0)  # upright, facing -y (the camera)
    bpy.context.view_layer.update()
    return sc


@pytest.fixture(scope="module")
def blend(addon, tmp_path_factory) -> Path:
    build_scene()
    path = tmp_path_factory.mktemp("blend") / "box.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(path))
    return path


def one_line_error(capsys) -> str:
    err = capsys.readouterr().err
    lines = err.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("leopol: error: "), err
    assert "Traceback" not in err
    return lines[0]


# --------------------------------------------------------------------------- flags
@pytest.mark.parametrize("command, extra, message", [
    ("render", ["--spp", "0"], "--spp must be an integer in [1, 64]"),
    ("render", ["--spp", "99"], "--spp must be an integer in [1, 64]"),
    ("render", ["--scale", "-5"], "--scale must be in [0, 400] %"),
    ("render", ["--scale", "nan"], "--scale must be in [0, 400] % (0: the scene's Resolution "
                                   "%) (got nan)"),
    ("render", ["--scale", "1e9"], "--scale must be in [0, 400] %"),  # quietly 2048² before
    ("render", ["--tolerance", "-1"], "--tolerance must be in [0, 180] deg (got -1.0)"),
    ("render", ["--tolerance", "inf"], "--tolerance must be in [0, 180] deg"),
    # Blender clamped 0 to 0.001 s: a one-minute pass became 60,001 epochs
    ("lightcurve", ["--step-s", "0"], "--step-s must be in [0.001, 1e+09] s (got 0.0)"),
    ("lightcurve", ["--step-s", "0.0005"], "--step-s must be in [0.001, 1e+09] s"),
    ("lightcurve", ["--step-s", "1e308"], "--step-s must be in [0.001, 1e+09] s"),
    ("lightcurve", ["--pixels", "2"], "--pixels must be an integer in [4, 4096]"),
    ("lightcurve", ["--samples", "17"], "--samples must be an integer in [1, 16]"),
    ("lightcurve", ["--working-distance-m", "-1"], "--working-distance-m must be in [0, inf) m"),
    ("pass", ["--step-s", "nan"], "--step-s must be in [0.001, 1e+09] s (got nan)"),
    ("pass", ["--lat", "95", "--lon", "0"], "--lat must be in [-90, 90] deg (got 95.0)"),
    ("place", ["--dut1", "nan"], "--dut1 must be in [-1, 1] s (got nan)"),
    ("place", ["--height-m", "1e6"], "--height-m must be in [-500, 10000] m"),
])
def test_bad_flag_exit_2_one_line_nothing_written(blend, tmp_path, capsys, command, extra,
                                                  message):
    out = tmp_path / "out"
    argv = [command, str(blend), *extra]
    if command in ("render", "lightcurve"):
        argv += ["--out", str(out)]
    mtime = blend.stat().st_mtime_ns
    assert cli().execute(argv) == 2
    assert message in one_line_error(capsys)
    assert not out.exists() and blend.stat().st_mtime_ns == mtime


def test_render_flags_at_their_limits_are_accepted(blend, tmp_path, capsys):
    """The range ends are accepted (and used): --spp 1 at --scale 25 renders 16 x 12."""
    out = tmp_path / "out"
    assert cli().execute(["render", str(blend), "--out", str(out), "--spp", "1",
                          "--scale", "25", "--tolerance", "0"]) == 0, capsys.readouterr().err
    channels, _ = read_stokes_exr(out / "render.exr")
    assert channels["Stokes.S0"].shape == (12, 16)


# --------------------------------------------------------------------------- not a .blend
@pytest.mark.parametrize("content, message", [
    (b"hello, not a blend file", "is not a .blend file"),
    (b"BLENDER-v300" + bytes(range(256)) * 4, "cannot be opened"),  # a truncated/corrupt one
])
@pytest.mark.parametrize("command", ["render", "lightcurve", "faces"])
def test_not_a_blend_file_is_one_line(addon, tmp_path, capsys, content, message, command):
    fake = tmp_path / "scene.blend"
    fake.write_bytes(content)
    out = tmp_path / "out"
    argv = [command, str(fake)] + (["--out", str(out)] if command != "faces" else [])
    assert cli().execute(argv) == 2
    line = one_line_error(capsys)
    assert message in line and "scene.blend" in line
    assert not out.exists()


def test_bpy_tool_not_a_blend_exit_2_without_traceback(tmp_path):
    """tools/leopol_bpy.py in a fresh process (it raised RuntimeError with a traceback)."""
    fake = tmp_path / "model.png"
    fake.write_bytes(b"\x89PNG\r\n\x1a\n not a blend")
    out = tmp_path / "out"
    run = subprocess.run([sys.executable, str(ROOT / "tools" / "leopol_bpy.py"), "lightcurve",
                          "--blend", str(fake), "--out", str(out), "--step-s", "10"],
                         capture_output=True, text=True, timeout=300)
    assert run.returncode == 2, run.stderr[-2000:]
    lines = run.stderr.strip().splitlines()
    assert lines == [f"leopol: error: blend file {str(fake)!r} is not a .blend file (it does "
                     "not start with 'BLENDER' nor a gzip/zstd header)"]
    assert not out.exists()


# --------------------------------------------------------------------------- text objects
def _render(out: Path) -> tuple[dict, dict]:
    result = bpy.ops.leopol.render_polarization(output_dir=str(out), samples=1,
                                                adaptive=False)
    assert result == {'FINISHED'}
    return read_stokes_exr(out / "render.exr")


def test_text_object_renders_as_its_evaluated_mesh(addon, tmp_path):
    """A visible text object beside the meshes is rendered (it was silently left out): the
    image equals the one of a mesh copy of Blender's evaluated text (the same triangles, the
    text hidden), and differs from the cube alone."""
    sc = build_scene(text=True)
    label = sc.objects["Label"]
    with_text, header = _render(tmp_path / "text")
    assert sorted(header["metadata"]["objects"]) == ["Box", "Label"]
    depsgraph = bpy.context.evaluated_depsgraph_get()
    copy_mesh = bpy.data.meshes.new_from_object(label.evaluated_get(depsgraph))
    copy = bpy.data.objects.new("LabelMesh", copy_mesh)
    sc.collection.objects.link(copy)
    copy.matrix_world = label.matrix_world.copy()
    label.hide_render = True
    bpy.context.view_layer.update()
    as_mesh, _ = _render(tmp_path / "mesh")
    copy.hide_render = True
    bpy.context.view_layer.update()
    box_only, _ = _render(tmp_path / "box")
    s0_text, s0_mesh, s0_box = (c["Stokes.S0"] for c in (with_text, as_mesh, box_only))
    # float32 vertex and matrix copies: equal to single-precision rounding
    np.testing.assert_allclose(s0_text, s0_mesh, rtol=1e-5, atol=1e-7)
    changed = np.abs(s0_text - s0_box) > 1e-6
    assert changed.sum() > 20  # the letters cover pixels of the cube and the background


def test_text_only_scene_renders(addon, tmp_path):
    """With only a text object (no mesh) the scene renders the text (was: 'no visible mesh')."""
    sc = build_scene(text=True)
    bpy.data.objects.remove(sc.objects["Box"])
    channels, _ = _render(tmp_path / "t")
    assert (channels["Stokes.S0"] > 0).sum() > 20


# --------------------------------------------------------------------------- selections
def test_face_polarization_skips_non_mesh_selection(addon, tmp_path):
    """Select All (cube, camera, Sun) then Face Polarization: the cube gets its attributes,
    the camera and the Sun are skipped and counted (it failed on the camera before)."""
    sc = build_scene()
    for obj in sc.objects:
        obj.select_set(True)
    bpy.context.view_layer.objects.active = sc.objects["Box"]
    face_ops = addon_env.submodule("operators.face_ops")
    results, warnings, _ = face_ops.compute(bpy.context, sorted(bpy.context.selected_objects,
                                                                key=lambda o: o.name))
    assert [r[0].name for r in results] == ["Box"]
    assert "skipped 2 selected object(s) that are not meshes: Camera (CAMERA), Sun (LIGHT)" \
        in warnings
    assert bpy.ops.leopol.face_polarization() == {'FINISHED'}
    assert "leopol_dop" in sc.objects["Box"].data.attributes
    for obj in sc.objects:
        obj.select_set(obj.type != 'MESH')
    with pytest.raises(RuntimeError, match="none of the 2 selected object"):
        bpy.ops.leopol.face_polarization()


# --------------------------------------------------------------------------- operator inputs
def test_render_operator_refuses_a_nan_scale(addon, tmp_path):
    """Blender stores NaN in a float property unclamped; the render refused nothing and used
    the scene's percentage. Now: one ERROR, nothing written."""
    sc = build_scene()
    sc.leopol_render.resolution_scale = float("nan")
    out = tmp_path / "out"
    with pytest.raises(RuntimeError, match=r"resolution_scale must be in \[0, 400\] %"):
        bpy.ops.leopol.render_polarization(output_dir=str(out))
    assert not out.exists()


@pytest.mark.parametrize("step", [float("nan"), 1e-4])
def test_pass_operators_refuse_a_step_outside_the_stated_range(addon, tmp_path, step):
    """A pass step below 0.001 s (the operator's own step_s, which only has min 0) or NaN in
    the scene settings is refused, naming the range."""
    bpy.ops.wm.open_mainfile(filepath=str(SAMPLE))
    sc = bpy.context.scene
    o = sc.leopol.orbit
    o.tle_source, o.tle_file = 'FILE', str(ROOT / "sample_scenes" / "tles" / "leo_2024-10.tle")
    o.satellite_name, o.site_preset = "ISS (ZARYA)", "Siding Spring"
    o.pass_start, o.pass_end = "2024-10-07T18:43:00Z", "2024-10-07T18:44:00Z"
    if math.isnan(step):
        sc.leopol.orbit.pass_step_s = step
        kwargs = {}
    else:
        kwargs = {"step_s": step}
    out = tmp_path / "out"
    with pytest.raises(RuntimeError, match=r"step_s must be in \[0.001, 1e\+09\] s"):
        bpy.ops.leopol.render_light_curve(output_dir=str(out), **kwargs)
    assert not out.exists()
