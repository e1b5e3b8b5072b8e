"""Issue 12 item 5: the contrast report masks ratios whose denominator is numerically zero.

A near-mirror (σ = 0.02 fused silica, an OSR radiator) has B ~ 1e-93 sr⁻¹ at θi = 0 (the
issue's sample scene: 1.4e-15 sr⁻¹, C_B 1.5e14). C_B must be NaN there and flagged, and
finite with the closed form |B_ref − B_i| / B_i elsewhere.
"""

from __future__ import annotations

import json

import numpy as np
import pytest

from leopol_addon.optics.analysis import BRDF_FLOOR_REL, material_contrast
from leopol_addon.optics.materials import get_material
from leopol_addon.optics.spec import SurfaceOptics

AL = SurfaceOptics("Al", *get_material("Al").nk(550.0), 0.2)
OSR = SurfaceOptics("OSR", *get_material("fused_silica").nk(550.0), 0.02)


def test_near_zero_brdf_denominator_is_masked_and_flagged():
    r = material_contrast([AL, OSR], "Al")
    b = r.brdf["OSR"]
    floor = BRDF_FLOOR_REL * b.max()
    low = b <= floor
    assert low[0] and not low.all()  # θi = 0 is far from the OSR's specular peak
    assert r.brdf_floors["OSR"] == pytest.approx(floor)
    assert np.all(np.isnan(r.c_b["OSR"][low])) and np.all(r.masked["OSR"][low])
    ok = ~low
    np.testing.assert_allclose(r.c_b["OSR"][ok], np.abs(r.brdf["Al"][ok] - b[ok]) / b[ok])
    # bounded by the floor: no 1e14 ratios left
    assert np.nanmax(r.c_b["OSR"]) <= r.brdf["Al"].max() / floor


def test_report_json_states_floors_and_plot_is_written(tmp_path):
    pytest.importorskip("matplotlib")
    from leopol_addon.io.reports import write_contrast_report

    files = write_contrast_report([AL, OSR], "Al", tmp_path, wavelength_nm=550.0)
    names = {p.name for p in files}
    assert any(n.endswith("fig5_contrasts.png") for n in names)
    record = json.loads(next(p for p in files if p.suffix == ".json").read_text())
    assert record["brdf_floors_sr"]["OSR"] > 0
    assert "largest BRDF" in record["mask_rule"]
    assert sum(record["masked"]["OSR"]) > 0
