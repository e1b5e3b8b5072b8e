"""The render operator through io's output transaction (bpy module): repeated renders keep
their files under distinct names, overwrite replaces, and the Blender image carries the same
record as the EXR header and the JSON report."""

from __future__ import annotations

import json
from pathlib import Path

import pytest
from conftest import require

bpy = require("bpy")
require("OpenEXR")
from test_render_blender import addon, box_scene, ops  # noqa: E402, F401  (fixtures)

from leopol_addon.io.exr import read_stokes_exr  # noqa: E402
from leopol_addon.io.metadata import decode_attributes  # noqa: E402

pytestmark = pytest.mark.bpy


def _leopol_props(image) -> dict[str, str]:
    return {k: image[k] for k in image.keys() if k.startswith("leopol.")}


def test_names_overwrite_and_one_record_on_the_image(box_scene, tmp_path):  # noqa: F811
    before = {i.name for i in bpy.data.images}
    run = bpy.ops.leopol.render_polarization
    assert run(output_dir=str(tmp_path), samples=1) == {'FINISHED'}
    assert run(output_dir=str(tmp_path), samples=1) == {'FINISHED'}
    names = sorted(p.name for p in tmp_path.iterdir())
    assert "render.exr" in names and "render_0001.exr" in names and len(names) == 14
    assert not [n for n in names if n.startswith(".")]  # no staging left
    new = [i for i in bpy.data.images if i.name not in before]
    assert len(new) == 1  # the datablock follows the newest render
    image = new[0]
    assert Path(bpy.path.abspath(image.filepath)) == tmp_path / "render_0001.exr"
    _, header = read_stokes_exr(tmp_path / "render_0001.exr")
    props = _leopol_props(image)
    assert props == {k: v for k, v in header.items()
                     if k.startswith("leopol.") and k != "leopol.metadata"}
    report = json.loads((tmp_path / "render_0001_report.json").read_text())
    record = decode_attributes(props)
    assert record == report["record"] == header["metadata"]
    assert record["stem"] == "render_0001" and record["files"][0] == "render_0001.exr"
    assert record["exr_writer"] == json.loads(image[ops().SUMMARY_KEY])["exr_writer"]
    assert record["fidelity"] == header["leopol.fidelity"]
    # overwrite: the same names again, replaced together
    old = (tmp_path / "render.exr").stat().st_mtime_ns
    assert run(output_dir=str(tmp_path), samples=2, overwrite=True) == {'FINISHED'}
    assert sorted(p.name for p in tmp_path.iterdir()) == names
    assert (tmp_path / "render.exr").stat().st_mtime_ns > old
    assert json.loads(read_stokes_exr(tmp_path / "render.exr")[1]["leopol.render"])[
        "samples_per_pixel_side"] == 2
