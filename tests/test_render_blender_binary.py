"""``leopol.render_polarization`` in the real Blender binary (Debian's 3.4.1, numpy 1.24) from
the legacy zip, in batch: ``blender -b sample_satellite.blend --python-expr "...render..."``.

The zip is built and installed by the fixtures of ``test_addon_blender_binary``. Blender
writes the EXR, which the test reads back with the OpenEXR library and compares with the core's
``render_stokes`` run here (this Python, numpy 1.26, another ray caster) on the geometry the
add-on's adapter read in Blender 3.4, with the camera and light recorded in the EXR header.
"""

from __future__ import annotations

import json

import numpy as np
import pytest
import test_addon_blender_binary as base

from leopol_addon import __version__
from leopol_addon.imaging.camera import Camera
from leopol_addon.imaging.lights import DirectionalLight
from leopol_addon.imaging.render import RenderOptions, render_stokes
from leopol_addon.imaging.scene import SceneGeometry
from leopol_addon.io.exr import CHANNELS, read_stokes_exr, stokes_channels
from leopol_addon.optics.pbrdf import PBRDFOptions
from leopol_addon.optics.spec import SurfaceOptics

pytestmark = pytest.mark.blender
# The fixtures (the blender binary, the legacy zip, its install) of the add-on's binary tests.
blender, legacy_zip, user_scripts = base.blender, base.legacy_zip, base.user_scripts
SAMPLE, blender_run = base.SAMPLE, base.blender_run

RENDER = """
import bpy, json, sys
import numpy as np
result = bpy.ops.leopol.render_polarization(output_dir=OUT, resolution_scale=12.5)
ops = sys.modules["leopol.operators.render_ops"]
adapter = sys.modules["leopol.operators.scene_adapter"]
sc = bpy.context.scene
objs = adapter.scene_mesh_objects(sc, bpy.context.view_layer)
g = adapter.adapt_objects(bpy.context.evaluated_depsgraph_get(), objs,
                          sc.leopol.wavelength_nm).geometry
np.savez(OUT + "/../geometry.npz", vertices=g.vertices, triangles=g.triangles,
         material_index=g.material_index, face_index=g.face_index)
image, summary = ops.latest_summary()
ops.image_passes(image)  # Blender reads the file (the render itself does not read it back)
json.dump({"result": sorted(result), "numpy": np.__version__, "summary": summary,
           "image_type": image.type}, open(OUT + "/../dump.json", "w"))
"""


def test_batch_render_from_legacy_zip(blender, user_scripts, tmp_path):
    out = tmp_path / "out"
    run = blender_run(blender, user_scripts, [str(SAMPLE), "--addons", "leopol", "--python-expr",
                                              f"OUT = {str(out)!r}\n" + RENDER])
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-3000:]
    for stage in range(1, 6):
        assert f"leopol: render [{stage}/5]" in run.stdout
    dump = json.loads((tmp_path / "dump.json").read_text())
    assert dump["result"] == ["FINISHED"] and dump["numpy"].startswith("1.")  # Debian's numpy
    summary = dump["summary"]
    assert summary["resolution"] == [64, 64] and summary["backend"] == "embree"  # the zip's embreex
    # the image Blender loaded is multilayer with every leopol layer visible
    assert dump["image_type"] == 'MULTILAYER'
    passes = summary["image_passes"]
    if summary["companion_exr"]:  # Blender 3.4 does not read 'Stokes.S0': three-part names
        assert passes["Stokes"] == ["S0", "S1", "S2", "S3"]
        assert passes["Polarizer"] == ["I0", "I135", "I45", "I90"]
        assert {"DOP", "AoP", "DoCP", "Mask", "MaterialIndex", "FaceIndex"} <= set(
            passes["leopol"])
    else:
        assert "Stokes" in passes[""]
    files = sorted(p.name for p in out.iterdir())
    expected = ["render.exr", "render_report.json", "render_report.md"] + [
        f"render_{p}.png" for p in ("intensity", "dop", "aop", "fusion")]
    assert set(expected) <= set(files) and len(files) == len(expected) + bool(
        summary["companion_exr"])
    channels, header = read_stokes_exr(out / "render.exr")  # the OpenEXR library reads it
    assert set(channels) == set(CHANNELS) and len(channels) == 14
    assert header["leopol.version"] == __version__ and header["leopol.wavelength_nm"] == "550.0"
    md = header["metadata"]
    assert md["blender_version"].startswith("3.4") and md["exr_writer"] in (
        "OpenEXR", "leopol numpy writer")
    if summary["companion_exr"]:
        companion, _ = read_stokes_exr(out / "render_blender.exr")
        np.testing.assert_array_equal(companion["Stokes.S0.V"], channels["Stokes.S0"])
    # the core, here, on the geometry Blender 3.4 read, with the camera and Sun of the header
    geo = np.load(tmp_path / "geometry.npz")
    mats = tuple(SurfaceOptics(m["name"], m["n"], m["k"], m["sigma"], m["diffuse_albedo"],
                               m["model"], m["volume_albedo"]) for m in md["materials"])
    scene = SceneGeometry(geo["vertices"], geo["triangles"], geo["material_index"], mats,
                          face_index=geo["face_index"])
    cam = md["camera"]
    camera = Camera(position=cam["position_m"], rotation=cam["rotation_world_from_camera"],
                    width=cam["resolution"][0], height=cam["resolution"][1],
                    projection=cam["projection"], focal_length_mm=cam["focal_length_mm"],
                    sensor_width_mm=cam["sensor_width_mm"],
                    sensor_height_mm=cam["sensor_height_mm"], sensor_fit=cam["sensor_fit"],
                    shift_x=cam["shift"][0], shift_y=cam["shift"][1])
    light = DirectionalLight(md["light"]["direction_to_light"], md["light"]["irradiance"])
    r = md["render"]
    model = json.loads(header["leopol.model"])["model"]  # the header's model options
    ref = render_stokes(scene, camera, light, RenderOptions(
        samples=r["samples_per_pixel_side"], adaptive=r["adaptive"], fidelity=r["fidelity"],
        shadows=r["shadows"], backend="numpy",
        pbrdf=PBRDFOptions(model["shadowing"], model["diffuse"])))
    want = stokes_channels(ref)
    same = (channels["FaceIndex.V"] == want["FaceIndex.V"]) & (channels["Mask.V"]
                                                                == want["Mask.V"])
    hit = want["Mask.V"] > 0
    assert hit.sum() > 500 and (same & hit).sum() >= 0.99 * hit.sum()  # ties at edges only
    s0 = want["Stokes.S0"]
    scale = float(s0.max())
    for name in ("Stokes.S0", "Stokes.S1", "Stokes.S2"):
        np.testing.assert_allclose(channels[name][same], want[name][same], rtol=1e-4,
                                   atol=1e-6 * scale, err_msg=name)
    sig = same & (s0 > 1e-4 * scale)
    np.testing.assert_allclose(channels["DOP.V"][sig], want["DOP.V"][sig], atol=1e-5)


def test_batch_render_refuses_bad_input(blender, user_scripts, tmp_path):
    out = tmp_path / "out"
    expr = ("import bpy; bpy.context.scene.leopol.sun = None; "
            f"bpy.ops.leopol.render_polarization(output_dir={str(out)!r})")
    run = blender_run(blender, user_scripts, [str(SAMPLE), "--addons", "leopol",
                                              "--python-expr", expr])
    assert run.returncode == 1 and "no Sun" in run.stdout + run.stderr
    assert not out.exists()
