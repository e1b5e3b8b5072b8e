"""io's EXR writer choice in Debian's Blender 3.4 (legacy zip): the light curve's frame EXRs
are written by the numpy writer there (the bundled OpenEXR cannot write in that Blender) and
OpenEXR reads them back here with every leopol layer; a render into the same folder twice keeps
both under distinct names, with the writer recorded."""

from __future__ import annotations

import json
from pathlib import Path

import numpy as np
import pytest
import test_addon_blender_binary as base

from leopol_addon.io.exr import CHANNELS, read_stokes_exr
from leopol_addon.io.metadata import decode_attributes
from leopol_addon.io.transaction import STAGING_PREFIX

pytestmark = pytest.mark.blender
blender, legacy_zip, user_scripts = base.blender, base.legacy_zip, base.user_scripts
SAMPLE, blender_run = base.SAMPLE, base.blender_run
TLE = Path(__file__).resolve().parents[1] / "sample_scenes" / "tles" / "leo_2024-10.tle"

EXPR = """
import addon_utils, bpy, json, sys
addon_utils.enable('leopol', default_set=True)
o = bpy.context.scene.leopol.orbit
o.tle_source, o.tle_file, o.satellite_name = 'FILE', TLE, 'ISS (ZARYA)'
o.site_preset, o.attitude_mode = 'Siding Spring', 'SUN_POINTING'
o.lc_write_exr, o.lc_pixels_across = True, 16
bpy.ops.leopol.render_light_curve(output_dir=OUT, start='2024-10-07T18:46:00Z',
                                  end='2024-10-07T18:47:00Z', step_s=30)
for _ in range(2):
    bpy.ops.leopol.render_polarization(output_dir=OUT, resolution_scale=6.25, samples=1)
ops = sys.modules["leopol.operators.render_ops"]
image, summary = ops.latest_summary()
json.dump({"props": {k: image[k] for k in image.keys() if k.startswith("leopol.")},
           "summary": summary}, open(OUT + "/../dump.json", "w"))
"""


def test_frame_exrs_and_renders_through_io_in_blender_34(blender, user_scripts, tmp_path):
    out = tmp_path / "out"
    run = blender_run(blender, user_scripts, [str(SAMPLE), "--python-expr",
                                              f"OUT = {str(out)!r}\nTLE = {str(TLE)!r}\n"
                                              + EXPR])
    assert run.returncode == 0, run.stdout[-3000:] + run.stderr[-3000:]
    names = sorted(p.name for p in out.iterdir())
    assert not [n for n in names if n.startswith(STAGING_PREFIX)]
    assert {"lightcurve.csv", "lightcurve.json", "lightcurve.png", "lightcurve_frames",
            "render.exr", "render_0001.exr"} <= set(names)
    frames = sorted((out / "lightcurve_frames").glob("*.exr"))
    assert len(frames) == 3
    meta = json.loads((out / "lightcurve.json").read_text())
    assert meta["frame_exrs"] == {"folder": "lightcurve_frames",
                                  "exr_writer": "leopol numpy writer"}
    for f in frames:
        ch, header = read_stokes_exr(f)  # OpenEXR (this Python) reads Blender 3.4's file
        assert set(ch) == set(CHANNELS) and ch["Stokes.S0"].max() > 0
        assert header["metadata"]["exr_writer"] == "leopol numpy writer"
        np.testing.assert_allclose(ch["Polarizer.I0"] - ch["Polarizer.I90"], ch["Stokes.S1"],
                                   atol=1e-6 * ch["Stokes.S0"].max())  # the layers' pixels
    dump = json.loads((tmp_path / "dump.json").read_text())
    assert dump["summary"]["exr_writer"] == "leopol numpy writer"
    assert dump["summary"]["stem"] == "render_0001"
    _, header = read_stokes_exr(out / "render_0001.exr")
    assert decode_attributes(dump["props"]) == header["metadata"]
    assert header["metadata"]["exr_writer"] == "leopol numpy writer"
