"""One metadata record, three readers: the EXR header (both writers), the JSON report and the
Blender image's string properties must say the same thing."""

from __future__ import annotations

import json
import math

import numpy as np
import pytest
from conftest import require

from leopol_addon.imaging.image import StokesImage
from leopol_addon.io import exr_numpy
from leopol_addon.io.exr import read_stokes_exr, write_stokes_exr
from leopol_addon.io.metadata import (
    WHOLE_KEY,
    decode_attributes,
    encode_value,
    image_record,
    jsonable,
    serialise_metadata,
)
from leopol_addon.io.render_report import write_render_report

OpenEXR = require("OpenEXR")

RECORD = {
    "fidelity": "per_face", "wavelength_nm": 550.0, "samples": np.int64(4),
    "adaptive": np.bool_(True), "camera": {"projection": "orthographic",
                                           "resolution": np.array([64, 48])},
    "rays": {"primary": 3072, "shadow": 2980}, "timings_s": {"cast": 0.0125, "shade": 1e-9},
    "aop_deg": float("nan"), "peak": float("inf"), "scene": "550",  # a string that looks numeric
    "note": "null", "empty": "", "blend_file": None, "files": ["render.exr", "render_dop.png"],
    "exr_writer": "leopol numpy writer", "µ-unicode": "Ångström",
}


def test_three_forms_decode_to_the_one_report():
    ser = serialise_metadata(RECORD)
    report = ser.report
    assert json.loads(json.dumps(report, allow_nan=False)) == report  # strict JSON
    assert report["samples"] == 4 and report["adaptive"] is True
    assert report["camera"]["resolution"] == [64, 48]
    assert report["aop_deg"] is None and report["peak"] is None  # no NaN/Infinity in JSON
    assert list(report) == list(RECORD)  # the caller's order
    assert all(isinstance(v, str) for v in ser.exr_header.values())
    assert all(isinstance(v, str) for v in ser.blender.values())
    assert decode_attributes(ser.exr_header) == report == decode_attributes(ser.blender)
    assert json.loads(ser.exr_header[WHOLE_KEY]) == report
    assert set(ser.exr_header) - set(ser.blender) == {WHOLE_KEY}
    # human-readable plain strings where that is unambiguous
    assert ser.exr_header["leopol.fidelity"] == "per_face"
    assert ser.exr_header["leopol.wavelength_nm"] == "550.0"
    assert ser.blender["leopol.scene"] == '"550"' and ser.blender["leopol.note"] == '"null"'


def test_jsonable_against_hand_values():
    assert jsonable({1: (np.float32(0.5), np.nan)}) == {"1": [0.5, None]}
    assert jsonable(np.arange(3).reshape(1, 3)) == [[0, 1, 2]]
    assert encode_value([1, {"b": 2, "a": None}]) == '[1,{"a":null,"b":2}]'
    assert math.isfinite(jsonable(np.float64(1e308)))


@pytest.mark.parametrize("writer", ["OpenEXR", "numpy"])
def test_exr_header_written_by_either_writer_carries_the_record(tmp_path, writer, monkeypatch):
    S = np.zeros((6, 8, 4), np.float32)
    S[2:4, 2:6] = [1.0, 0.3, -0.1, 0.0]
    image = StokesImage.from_stokes(S, {})
    ser = serialise_metadata(RECORD)
    monkeypatch.setattr(exr_numpy, "_openexr_writes", writer == "OpenEXR")
    path, name = exr_numpy.write_stokes_exr_any(image, tmp_path / "r.exr",
                                                attributes=ser.exr_header)
    assert name == exr_numpy.exr_writer() == {"OpenEXR": exr_numpy.OPENEXR_WRITER,
                                              "numpy": exr_numpy.NUMPY_WRITER}[writer]
    _, header = read_stokes_exr(path)
    leopol = {k: v for k, v in header.items() if k.startswith("leopol.")}
    assert leopol == ser.exr_header
    assert decode_attributes(leopol) == ser.report == header["metadata"]


def test_legacy_image_header_is_the_serialised_image_record(tmp_path):
    md = {"leopol_version": "9.9.1", "wavelength_nm": 633.0, "camera": {"projection": "x"},
          "render": {"fidelity": "per_sample", "adaptive": False}, "model": {"brdf": "PM"},
          "materials": [{"name": "Al"}], "time_utc": "2024-03-20T12:00:00Z"}
    image = StokesImage.from_stokes(np.ones((3, 4, 4), np.float32) * [1, 0, 0, 0], md)
    path = write_stokes_exr(image, tmp_path / "i.exr")
    _, header = read_stokes_exr(path)
    record = header["metadata"]
    assert header["leopol.version"] == "9.9.1" and header["leopol.fidelity"] == "per_sample"
    assert header["leopol.wavelength_nm"] == "633.0"
    assert json.loads(header["leopol.model"]) == {"model": {"brdf": "PM"},
                                                  "materials": [{"name": "Al"}]}
    assert record["time_utc"] == md["time_utc"] and record["materials"] == md["materials"]
    assert decode_attributes({k: v for k, v in header.items() if k.startswith("leopol.")}) \
        == record
    assert image_record({}, "1.0")["wavelength_nm"] == "unknown"


def test_render_report_json_holds_the_same_record(tmp_path):
    S = np.zeros((4, 5, 4))
    S[1:3, 1:4] = [2.0, 1.0, 0.0, 0.0]
    mat = np.where(S[..., 0] > 0, 0, -1).astype(np.int32)
    image = StokesImage(S, (mat >= 0).astype(np.float32), mat, mat, {"materials": [
        {"name": "Al"}]})
    ser = serialise_metadata(RECORD)
    json_path, _ = write_render_report(image, tmp_path, "r", record=ser.report)
    report = json.loads(json_path.read_text())
    assert report["record"] == ser.report == decode_attributes(ser.blender)
    assert report["target"]["pixels"] == 6
