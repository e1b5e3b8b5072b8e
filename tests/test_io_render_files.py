"""A render's files as one transaction: both EXR writers (the numpy one is what Debian's
Blender 3.4 uses) give files OpenEXR reads back with the same layers, pixels and record;
repeated renders get distinct names; a failure leaves nothing."""

from __future__ import annotations

import errno
import json

import numpy as np
import pytest
from conftest import require

from leopol_addon.errors import LeopolError
from leopol_addon.imaging.image import StokesImage
from leopol_addon.io import exr_numpy, previews
from leopol_addon.io.exr import CHANNELS, stokes_channels
from leopol_addon.io.metadata import decode_attributes, image_record
from leopol_addon.io.render_files import render_file_names, write_render_files

OpenEXR = require("OpenEXR")


def _image() -> StokesImage:
    h, w = 12, 17
    yy, xx = np.mgrid[0:h, 0:w]
    S = np.zeros((h, w, 4), np.float32)
    hit = (xx - 8) ** 2 + (yy - 6) ** 2 < 25
    S[hit, 0] = 1.0 + 0.05 * xx[hit]
    S[hit, 1] = 0.3 * np.cos(0.4 * yy[hit])
    S[hit, 2] = -0.2
    mat = np.where(hit, xx % 2, -1).astype(np.int32)
    md = {"wavelength_nm": 550.0, "render": {"fidelity": "per_face", "samples": 1},
          "materials": [{"name": "Al"}, {"name": "Si"}], "camera": {"projection": "ortho"}}
    return StokesImage(S, hit.astype(np.float32), mat, np.where(hit, yy, -1).astype(np.int32),
                       md)


def _openexr_read(path):
    with OpenEXR.File(str(path), separate_channels=True) as f:
        return ({k: np.array(v.pixels) for k, v in f.channels().items()}, dict(f.header()))


@pytest.mark.parametrize("openexr_writes", [True, False], ids=["OpenEXR", "blender34_numpy"])
def test_both_writers_same_layers_pixels_and_record(tmp_path, monkeypatch, openexr_writes):
    monkeypatch.setattr(exr_numpy, "_openexr_writes", openexr_writes)
    image = _image()
    record = image_record(image.metadata, "0.0.0-test")
    out = tmp_path / "out"
    rf = write_render_files(image, out, "render", record=record, previews=("dop",),
                            companion_names={c: f"x.{c}.V" for c in CHANNELS})
    assert rf.exr_writer == (exr_numpy.OPENEXR_WRITER if openexr_writes
                             else exr_numpy.NUMPY_WRITER)
    assert sorted(p.name for p in out.iterdir()) == sorted(
        ["render.exr", "render_dop.png", "render_report.json", "render_report.md",
         "render_blender.exr"])
    assert [p.name for p in rf.files] == render_file_names("render", ("dop",), True)
    channels, header = _openexr_read(rf.exr)
    want = stokes_channels(image)
    assert set(channels) == set(CHANNELS)
    for name in CHANNELS:
        np.testing.assert_array_equal(channels[name], want[name])
    comp, comp_header = _openexr_read(rf.companion)
    for name in CHANNELS:
        np.testing.assert_array_equal(comp[f"x.{name}.V"], want[name])
    # one record: EXR header (both files), report JSON, Blender strings
    leopol = {k: v for k, v in header.items() if k.startswith("leopol.")}
    assert leopol == rf.metadata.exr_header == {k: v for k, v in comp_header.items()
                                                if k.startswith("leopol.")}
    report = json.loads(rf.report[0].read_text())
    assert report["record"] == decode_attributes(leopol) == decode_attributes(
        rf.metadata.blender) == rf.metadata.report
    assert report["record"]["exr_writer"] == rf.exr_writer
    assert report["record"]["files"] == [p.name for p in rf.files]
    assert report["record"]["fidelity"] == "per_face" and report["target"]["pixels"] > 0


def test_repeated_renders_get_distinct_names_unless_overwrite(tmp_path):
    image = _image()
    record = image_record(image.metadata, "t")
    stems = [write_render_files(image, tmp_path, "r", record=record, previews=()).stem
             for _ in range(3)]
    assert stems == ["r", "r_0001", "r_0002"]
    again = write_render_files(image, tmp_path, "r", record=record, previews=(),
                               overwrite=True)
    assert again.stem == "r" and len(list(tmp_path.iterdir())) == 9
    with pytest.raises(LeopolError, match="file_stem must be a plain file name"):
        write_render_files(image, tmp_path, "../x", record=record)


def test_a_failing_preview_leaves_no_file(tmp_path, monkeypatch):
    def full(*_a, **_k):
        raise OSError(errno.ENOSPC, "No space left on device")

    monkeypatch.setattr(previews, "write_previews", full)
    with pytest.raises(LeopolError, match="No space left on device"):
        write_render_files(_image(), tmp_path / "o", "r", record={})
    assert list(tmp_path.iterdir()) == []
