"""The orbit operators in the real Blender binary (Debian's blender 3.4.1, legacy add-on zip):
``blender -b FILE.blend --python-expr "...; bpy.ops.leopol.keyframe_pass(...)"`` — the batch
path of Blender versions without ``-c``, and the pre-4.4 animation API (``Action.fcurves``).

The zip is built and installed as in ``test_addon_blender_binary.py`` (its fixtures); the
expected directions come from the core here, compared in the satellite's body frame.
"""

from __future__ import annotations

import csv
import json
from pathlib import Path

import numpy as np
import pytest
from test_addon_blender_binary import blender, blender_run, legacy_zip, user_scripts  # noqa: F401

from leopol_addon.orbit.passes import get_observatory, pass_geometry
from leopol_addon.orbit.timescales import time_grid
from leopol_addon.orbit.tle import load_tle_file, select_tle

pytestmark = pytest.mark.blender

ROOT = Path(__file__).resolve().parents[1]
SAMPLE = ROOT / "sample_scenes" / "sample_satellite.blend"
TLE = ROOT / "sample_scenes" / "tles" / "leo_2024-10.tle"
C_SAMPLE = np.array([[-1.0, 0, 0], [0, 1.0, 0], [0, 0, -1.0]])  # body = C @ model

EXPR = """
import addon_utils, bpy, json
addon_utils.enable('leopol', default_set=True)
o = bpy.context.scene.leopol.orbit
o.tle_source, o.tle_file, o.satellite_name = 'FILE', TLE, 'ISS (ZARYA)'
o.site_preset, o.attitude_mode = 'Siding Spring', 'SUN_POINTING'
bpy.ops.leopol.keyframe_pass(start='2024-10-07T18:43:00Z', end='2024-10-07T18:55:00Z',
                             step_s=20)
bpy.ops.leopol.render_light_curve(output_dir=OUT, step_s=20)
sc = bpy.context.scene
sc.leopol.earthshine = 'AUTO'  # the same curve with earthshine (blocks of epochs)
bpy.ops.leopol.render_light_curve(output_dir=OUT + "/earthshine", step_s=20)
out = {"frames": [sc.frame_start, sc.frame_end], "poses": []}
for f in (1, 19, 37):
    sc.frame_set(f)
    m = lambda ob: [list(r) for r in ob.matrix_world.to_3x3().normalized()]
    out["poses"].append({"frame": f, "sat": m(sc.objects["Satellite"]), "sun": m(sc.leopol.sun),
                         "cam": m(sc.camera), "wing": m(sc.objects["Wing_L"])})
json.dump(out, open(OUT + "/dump.json", "w"))
"""


def test_keyframe_pass_and_light_curve_in_blender_34(blender, user_scripts, tmp_path):  # noqa: F811
    out = tmp_path / "out"
    out.mkdir()
    run = blender_run(blender, user_scripts, [str(SAMPLE), "--python-expr",
                                              f"OUT = {str(out)!r}\nTLE = {str(TLE)!r}\n" + EXPR])
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-3000:]
    assert "leopol: pass [3/3]" in run.stdout and "leopol: lightcurve [" in run.stdout
    dump = json.loads((out / "dump.json").read_text())
    times = time_grid("2024-10-07T18:43:00Z", "2024-10-07T18:55:00Z", 20)
    geo = pass_geometry(select_tle(load_tle_file(TLE), "ISS (ZARYA)"),
                        get_observatory("Siding Spring"), times, attitude="sun_pointing")
    assert dump["frames"] == [1, len(times)]
    for pose in dump["poses"]:
        i = pose["frame"] - 1
        sat = np.array(pose["sat"])
        to_body = C_SAMPLE @ sat.T
        np.testing.assert_allclose(to_body @ np.array(pose["sun"])[:, 2], geo.k_s[i], atol=1e-6)
        np.testing.assert_allclose(to_body @ np.array(pose["cam"])[:, 2], geo.k_v[i], atol=1e-6)
        theta = np.radians(geo.wing_angle_deg[i])
        np.testing.assert_allclose(to_body @ np.array(pose["wing"])[:, 0],
                                   [-np.sin(theta), 0, -np.cos(theta)], atol=1e-6)
    rows = (out / "lightcurve.csv").read_text().splitlines()
    assert len(rows) == len(times) + 1 and (out / "lightcurve.png").stat().st_size > 10_000
    # The legacy zip bundles embreex (loaded beside Blender's libembree3): the user's caster.
    assert json.loads((out / "lightcurve.json").read_text())["backend"] == "embree"
    # With earthshine (auto): the Sun's columns are the curve without it (the same face
    # samples: the earthshine's shadow rays draw after them), the total is their sum, and the
    # Earth-facing epochs get an earthshine part.
    sun_only = list(csv.DictReader(open(out / "lightcurve.csv", newline="")))
    both = list(csv.DictReader(open(out / "earthshine" / "lightcurve.csv", newline="")))
    assert len(both) == len(sun_only)
    computed = 0
    for a, b in zip(sun_only, both, strict=True):
        for c in range(4):
            assert float(b[f"S{c}_sun_m2_sr"]) == pytest.approx(float(a[f"S{c}_m2_sr"]),
                                                                 rel=1e-9, abs=1e-300)
            assert float(b[f"S{c}_m2_sr"]) == pytest.approx(
                float(b[f"S{c}_sun_m2_sr"]) + float(b[f"S{c}_earth_m2_sr"]), rel=1e-8,
                abs=1e-15)
        share = float(b["earth_share"])
        assert 0.0 <= share <= 1.0
        computed += b["earth_skipped"] in ("0", "False") and share > 1e-3
    assert computed >= 3
    meta = json.loads((out / "earthshine" / "lightcurve.json").read_text())
    assert meta["earthshine"]["epochs_computed"] >= computed
