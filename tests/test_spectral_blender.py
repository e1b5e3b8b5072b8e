"""A band render through the Blender operator (the ``bpy`` module, add-on enabled): the EXR
equals the core's band render with the materials' presets, and records the band."""

from __future__ import annotations

import json

import numpy as np
import pytest
from conftest import require

bpy = require("bpy")
import addon_env  # noqa: E402
from test_render_blender import addon, box_scene, ops, read  # noqa: E402, F401

pytestmark = pytest.mark.bpy


def test_band_render_equals_core_band_render(box_scene, tmp_path):  # noqa: F811
    sc = box_scene
    sc.leopol.band = 'CLEAR'
    assert bpy.ops.leopol.render_polarization(output_dir=str(tmp_path)) == {'FINISHED'}
    got, header = read(tmp_path / "render.exr")
    adapter = addon_env.submodule("operators.scene_adapter")
    core = addon_env.submodule("leopol_addon.imaging.render")
    lights = addon_env.submodule("leopol_addon.imaging.lights")
    pbrdf = addon_env.submodule("leopol_addon.optics.pbrdf")
    mats = addon_env.submodule("leopol_addon.optics.materials")
    exr = addon_env.submodule("leopol_addon.io.exr")
    objects = adapter.scene_mesh_objects(sc, bpy.context.view_layer)
    adapted = adapter.adapt_objects(bpy.context.evaluated_depsgraph_get(), objects,
                                    sc.leopol.wavelength_nm)
    presets = [mats.get_material(bpy.data.materials[n].leopol.preset)
               for n in adapted.material_names]
    camera = ops().core_camera(sc, sc.camera)
    light = lights.DirectionalLight.from_matrix_world(np.array(sc.leopol.sun.matrix_world))
    s = sc.leopol_render
    want = core.render_stokes(adapted.geometry, camera, light, core.RenderOptions(
        samples=s.samples, adaptive=s.adaptive,
        pbrdf=pbrdf.PBRDFOptions(shadowing="smith", diffuse=True), band="clear"),
        spectral_materials=presets)
    channels = exr.stokes_channels(want)
    for name in ("Stokes.S0", "Stokes.S1", "Stokes.S2"):
        np.testing.assert_array_equal(got[name], channels[name], err_msg=name)
    band = json.loads(header["leopol.band"])
    assert band["band"] == "clear" and band["wavelengths"] >= 2  # Au and Si vary across it
    # and it differs from the monochromatic render at 550 nm
    sc.leopol.band = 'MONO'
    assert bpy.ops.leopol.render_polarization(output_dir=str(tmp_path / "m")) == {'FINISHED'}
    mono, hdr = read(tmp_path / "m" / "render.exr")
    assert "leopol.band" not in hdr
    assert not np.allclose(mono["Stokes.S0"], got["Stokes.S0"], rtol=1e-3)
