"""The exported campaign scene renders as Blender does (issue 15): the sample satellite is
exported with ``leopol.campaign_export`` (the ``bpy`` module, add-on enabled), the spec it
writes is expanded by the Blender-free core, and the task's light curve (S0, S1, S2, DOP, AoP)
must equal ``leopol.render_light_curve`` on the same pass in Blender — nadir and Sun-tracking
wings (hinges), so geometry, materials, body frame and wing angles all travel."""

from __future__ import annotations

import csv
import dataclasses

import numpy as np
import pytest
from conftest import require

bpy = require("bpy")
import addon_env  # noqa: E402  (needs bpy)

from leopol_addon.campaign.scene_file import load_scene  # noqa: E402
from leopol_addon.campaign.spec import load_spec  # noqa: E402
from leopol_addon.campaign.tasks import expand, run_task  # noqa: E402

pytestmark = pytest.mark.bpy



@pytest.fixture(scope="module")
def addon():
    with addon_env.enabled(bpy) as mod:
        yield mod


@pytest.fixture()
def sample(addon):
    sc = addon_env.open_sample_with_iss(bpy, "2024-10-07T18:47:30Z", "2024-10-07T18:47:00Z",
                                        "2024-10-07T18:48:00Z", 30)
    o = sc.leopol.orbit
    o.visible_only = False
    o.lc_pixels_across = 32
    return sc


@pytest.mark.parametrize("mode", ['NADIR', 'SUN_POINTING'])
def test_exported_scene_renders_as_blender(sample, tmp_path, mode):
    sc = sample
    sc.leopol.orbit.attitude_mode = mode
    assert bpy.ops.leopol.render_light_curve(output_dir=str(tmp_path), stem="blender") == \
        {'FINISHED'}
    rows = list(csv.DictReader(open(tmp_path / "blender.csv", newline="")))
    c = sc.leopol_campaign
    c.folder, c.stem, c.days, c.min_el_deg = str(tmp_path / "camp"), "sample", 0.0, 5.0
    c.attitudes = {mode}
    assert bpy.ops.leopol.campaign_export() == {'FINISHED'}
    spec = load_spec(tmp_path / "camp" / "sample.toml")
    scene = load_scene(spec.scene_path)
    assert len(scene.geometry.hinges) >= 1  # the wings, whatever the current mode
    assert all(m.settings.get("enabled") is not None for m in scene.materials
               if m.name != "leopol default (Al, sigma 0.2)")
    tasks = expand(spec, scene.sha256)
    assert len(tasks) == 1 and tasks[0].epochs == len(rows) == 3
    got = run_task(scene, tasks[0]).columns
    ref = {k: np.array([float(r[k]) for r in rows]) for k in
           ("S0_m2_sr", "S1_m2_sr", "S2_m2_sr", "dop", "aop_deg")}
    assert np.all(ref["S0_m2_sr"] > 0)
    s0max = ref["S0_m2_sr"].max()
    for k in ("S0_m2_sr", "S1_m2_sr", "S2_m2_sr"):
        np.testing.assert_allclose(got[k], ref[k], rtol=1e-5, atol=1e-7 * s0max, err_msg=k)
    np.testing.assert_allclose(got["dop"], ref["dop"], atol=1e-5)
    np.testing.assert_allclose(got["aop_deg"], ref["aop_deg"], atol=1e-3)
    # and the wings matter in the Sun-pointing case: a frozen-wing export differs
    if mode == 'SUN_POINTING':
        frozen = dataclasses.replace(scene, hinge_theta0_rad=(0.0,) * len(scene.hinge_theta0_rad))
        off = run_task(frozen, tasks[0]).columns["S0_m2_sr"]
        assert np.abs(off - ref["S0_m2_sr"]).max() > 1e-3 * s0max


def test_campaign_run_operator_loads_table_and_plot(sample, tmp_path):
    """The run operator (background mode: to the end) starts the campaign in a separate
    Python and loads the summary table and the light-curve plot back."""
    require("distributed")
    import sys

    sc = sample
    c = sc.leopol_campaign
    c.folder, c.stem, c.min_el_deg = str(tmp_path), "run", 5.0
    c.attitudes = {'NADIR', 'SUN_POINTING'}
    c.python, c.workers = sys.executable, 1
    assert bpy.ops.leopol.campaign_export() == {'FINISHED'}
    assert bpy.ops.leopol.campaign_run() == {'FINISHED'}
    text = bpy.data.texts["run_summary.csv"].as_string().splitlines()
    assert text[0].startswith("task_index,task_id") and len(text) == 1 + 2
    assert {r.split(",")[6] for r in text[1:]} == {"nadir", "sun_pointing"}
    assert "lightcurves.png" in bpy.data.images
    assert c.status.startswith("campaign run: 2 tasks computed")
