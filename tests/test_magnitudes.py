"""Magnitudes and extinction (issue 13 item 3): a Lambertian sphere's light curve in V
magnitudes against the closed-form phase function, the Kasten–Young air mass, bad input."""

from __future__ import annotations

import numpy as np
import pytest

from leopol_addon.errors import LeopolError
from leopol_addon.imaging.lightcurve import LightCurveOptions, light_curve
from leopol_addon.imaging.scene import SceneGeometry
from leopol_addon.optics.pbrdf import PBRDFOptions
from leopol_addon.optics.spec import SurfaceOptics
from leopol_addon.optics.spectral import get_band
from leopol_addon.orbit.magnitudes import (
    airmass_kasten_young,
    apparent_magnitude,
    extinction_mag,
    lambertian_sphere_intensity,
)


def icosphere(level: int, radius: float = 1.0) -> tuple[np.ndarray, np.ndarray]:
    t = (1.0 + 5 ** 0.5) / 2.0
    v = [[-1, t, 0], [1, t, 0], [-1, -t, 0], [1, -t, 0], [0, -1, t], [0, 1, t], [0, -1, -t],
         [0, 1, -t], [t, 0, -1], [t, 0, 1], [-t, 0, -1], [-t, 0, 1]]
    f = [[0, 11, 5], [0, 5, 1], [0, 1, 7], [0, 7, 10], [0, 10, 11], [1, 5, 9], [5, 11, 4],
         [11, 10, 2], [10, 7, 6], [7, 1, 8], [3, 9, 4], [3, 4, 2], [3, 2, 6], [3, 6, 8],
         [3, 8, 9], [4, 9, 5], [2, 4, 11], [6, 2, 10], [8, 6, 7], [9, 8, 1]]
    verts = [np.array(p, float) / np.linalg.norm(p) for p in v]
    for _ in range(level):
        cache: dict = {}

        def mid(a, b, cache=cache):
            key = (min(a, b), max(a, b))
            if key not in cache:
                m = verts[a] + verts[b]
                verts.append(m / np.linalg.norm(m))
                cache[key] = len(verts) - 1
            return cache[key]
        nf = []
        for a, b, c in f:
            ab, bc, ca = mid(a, b), mid(b, c), mid(c, a)
            nf += [[a, ab, ca], [b, bc, ab], [c, ca, bc], [ab, bc, ca]]
        f = nf
    return np.array(verts) * radius, np.array(f)


def test_lambertian_sphere_magnitude_matches_closed_form():
    """A white Lambertian sphere (n = 1: no specular term; albedo 0.8, R = 1 m) at 1000 km:
    the light curve's V magnitude equals the closed-form phase-function magnitude within
    0.01 mag (the inscribed icosphere: 0.0013 mag at full phase, 0.006 at 150°), at phase
    angles 0–150°."""
    v, f = icosphere(4)
    white = SurfaceOptics("white", 1.0, 0.0, 0.3, 0.8)
    scene = SceneGeometry(v, f, np.zeros(len(f), np.int64), (white,))
    phases = np.radians([1.0, 30.0, 60.0, 90.0, 120.0, 150.0])
    ks = np.array([[1.0, 0.0, 0.0]] * len(phases))
    kv = np.stack([np.cos(phases), np.sin(phases), np.zeros_like(phases)], axis=1)
    lc = light_curve(scene, ks, kv, options=LightCurveOptions(
        pbrdf=PBRDFOptions(diffuse=True), shadows=False))
    rng = np.full(len(phases), 1000.0)
    got = apparent_magnitude(lc.S[:, 0], rng, "V")
    want = apparent_magnitude(lambertian_sphere_intensity(1.0, 0.8, phases), rng, "V")
    assert np.max(np.abs(got - want)) < 0.01
    # and the magnitude scale itself: the Sun's V magnitude, 5 log10 r, 2.5 log10 of S0
    m = apparent_magnitude(1.0, 1e-3, "V")  # S0 / r² = 1: the Sun's magnitude
    assert float(m) == pytest.approx(get_band("V").sun_magnitude(), abs=1e-12)
    assert float(apparent_magnitude(1.0, 10e-3, "V") - m) == pytest.approx(5.0, abs=1e-12)


def test_kasten_young_airmass():
    """X = 1 at the zenith, 38.09 at the horizon to 0.5 % (Kasten & Young 1989), ≈ sec z at high
    elevation (plane-parallel limit within 0.5 % for z <= 60°)."""
    assert float(airmass_kasten_young(90.0)) == pytest.approx(1.0, abs=1e-3)
    # their tabulated horizon value 38.0868; the formula is documented to within 0.5 %
    assert float(airmass_kasten_young(0.0)) == pytest.approx(38.0868, rel=5e-3)
    z = np.radians([0.0, 20.0, 40.0, 60.0])
    x = airmass_kasten_young(90.0 - np.degrees(z))
    assert np.all(np.abs(x * np.cos(z) - 1.0) < 5e-3)
    assert np.isnan(airmass_kasten_young(-1.0))


def test_extinction_uses_band_coefficient():
    assert float(extinction_mag(90.0, "V")) == pytest.approx(get_band("V").extinction, rel=1e-3)
    assert float(extinction_mag(30.0, "V", 0.2)) == pytest.approx(
        0.2 * float(airmass_kasten_young(30.0)))
    with pytest.raises(LeopolError, match="extinction coefficient"):
        extinction_mag(30.0, "V", -0.1)


def test_zero_intensity_is_nan_and_bad_range_refused():
    assert np.isnan(apparent_magnitude(0.0, 500.0))
    with pytest.raises(LeopolError, match="range_km"):
        apparent_magnitude(1.0, 0.0)
