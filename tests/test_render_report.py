"""The render report's per-material statistics against hand-built Stokes images."""

import json

import numpy as np
import pytest

from leopol_addon.imaging.image import StokesImage
from leopol_addon.io.render_report import render_report, write_render_report


def _image():
    h, w = 10, 20
    S = np.zeros((h, w, 4))
    mat = np.full((h, w), -1, np.int32)
    # material 0: S0 = 2, P = 0.5 along 0°; material 1: S0 = 1, P = 0.2 along 45°;
    # one hit-but-unlit pixel of material 1 (shadow).
    S[2:5, 2:8] = [2.0, 1.0, 0.0, 0.0]
    mat[2:5, 2:8] = 0
    S[5:9, 10:15] = [1.0, 0.0, 0.2, 0.0]
    mat[5:9, 10:15] = 1
    mat[1, 1] = 1
    mask = (mat >= 0).astype(np.float32)
    meta = {"materials": [{"name": "Al"}, {"name": "Si"}]}
    return StokesImage(S, mask, mat, np.where(mat >= 0, 0, -1).astype(np.int32), meta)


def test_per_material_and_target_statistics():
    rep = render_report(_image())
    al, si = rep["materials"]
    assert (al["name"], al["pixels"], al["lit_pixels"]) == ("Al", 18, 18)
    assert al["mean_s0_lit"] == pytest.approx(2.0)
    assert al["mean_pixel_dop_lit"] == pytest.approx(0.5)
    assert al["summed_dop"] == pytest.approx(0.5) and al["summed_aop_deg"] == pytest.approx(0)
    assert (si["pixels"], si["lit_pixels"]) == (21, 20)
    assert si["summed_aop_deg"] == pytest.approx(45.0)
    tot = rep["target"]
    # Summed Stokes: (36 + 20, 18, 4, 0) -> DOP = sqrt(18² + 4²)/56.
    assert tot["summed_stokes"][:3] == pytest.approx([56.0, 18.0, 4.0])
    assert tot["summed_dop"] == pytest.approx(np.hypot(18, 4) / 56)


def test_written_files(tmp_path):
    paths = write_render_report(_image(), tmp_path, "r")
    assert json.loads(paths[0].read_text())["materials"][1]["name"] == "Si"
    md = paths[1].read_text()
    assert "| Si | 21 | 20 |" in md and "whole target" in md
