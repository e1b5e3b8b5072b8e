"""Band, earthshine and magnitudes through the Blender light-curve operator and the
``lightcurve`` batch command (the ``bpy`` module, add-on enabled)."""

from __future__ import annotations

import csv

import numpy as np
import pytest
from conftest import require

bpy = require("bpy")
mathutils = require("mathutils")
import addon_env  # noqa: E402
from test_orbit_blender import ISS, SITE, plate_scene  # noqa: E402

from leopol_addon.optics.materials import get_material  # noqa: E402
from leopol_addon.optics.pbrdf import pbrdf_stokes_unpolarized  # noqa: E402
from leopol_addon.optics.spectral import brute_force_average, get_band  # noqa: E402
from leopol_addon.orbit.attitude import AttitudeSpec  # noqa: E402
from leopol_addon.orbit.magnitudes import airmass_kasten_young  # noqa: E402
from leopol_addon.orbit.passes import pass_geometry  # noqa: E402
from leopol_addon.orbit.timescales import time_grid  # noqa: E402

pytestmark = pytest.mark.bpy


@pytest.fixture(scope="module")
def addon():
    with addon_env.enabled(bpy) as mod:
        yield mod


def test_band_light_curve_with_earthshine_and_magnitudes(addon, tmp_path):
    """The Al plate's light curve in V with earthshine: the Sun's S0 column is the 1 nm band
    average of f cos θi cos θr A (1e-3), and the V magnitudes per source and through the
    atmosphere are in the CSV."""
    sc, area = plate_scene(tmp_path)
    o = sc.leopol.orbit
    sc.leopol.band, sc.leopol.earthshine, sc.leopol.extinction = 'V', 'ON', True
    assert bpy.ops.leopol.render_light_curve(stem="plate") == {'FINISHED'}
    rows = list(csv.DictReader(open(tmp_path / "plate.csv", newline="")))
    times = time_grid(o.pass_start, o.pass_end, o.pass_step_s)
    geo = pass_geometry(ISS, SITE, times, attitude=AttitudeSpec(
        "inertial", quaternion_wxyz=tuple(o.attitude_quaternion)))
    al = get_material("Al")
    nrm = np.array([0.0, 0.0, 1.0])

    def f(n, k):
        return pbrdf_stokes_unpolarized(geo.k_s, geo.k_v, nrm, n[0], k[0], 0.2)[:, 0]
    want = brute_force_average(get_band("V"), [al], f) * geo.k_s[:, 2] * geo.k_v[:, 2] * area
    sun = np.array([float(r["S0_sun_m2_sr"]) for r in rows])
    np.testing.assert_allclose(sun, want, rtol=1e-3)
    earth = np.array([float(r["S0_earth_m2_sr"]) for r in rows])
    assert np.all(earth >= 0)
    for key in ("mag_V", "mag_V_sun", "mag_V_observed", "airmass", "extinction_mag"):
        assert key in rows[0]
    m = np.array([float(r["mag_V"]) for r in rows])
    obs = np.array([float(r["mag_V_observed"]) for r in rows])
    np.testing.assert_allclose(obs - m, 0.12 * airmass_kasten_young(geo.el_deg), rtol=1e-6)


def test_cli_band_flags_and_bad_input(addon, tmp_path, capfd):
    cli = addon_env.submodule("operators.cli")
    plate_scene(tmp_path)
    blend = tmp_path / "plate.blend"
    bpy.ops.wm.save_as_mainfile(filepath=str(blend), copy=True)
    out = tmp_path / "lc"
    args = ["lightcurve", str(blend), "--out", str(out), "--pixels", "16"]
    assert cli.execute([*args, "--band", "R", "--earthshine", "auto"]) == 0
    rows = list(csv.DictReader(open(out / "lightcurve.csv", newline="")))
    assert "mag_R" in rows[0] and "earth_skipped" in rows[0]
    bad = tmp_path / "bad"
    assert cli.execute([*args[:2], "--out", str(bad), "--earth-albedo", "1.5"]) == 2
    assert cli.execute([*args[:2], "--out", str(bad), "--band", "U"]) == 2  # Al from 326 nm
    assert not bad.exists() or not any(bad.iterdir())  # no file written
    err = capfd.readouterr().err
    assert "--earth-albedo must be in [0, 1]" in err
    assert "outside the data of material 'Al'" in err
