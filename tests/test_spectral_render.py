"""Band-integrated renders (issue 13 item 1): each face's Stokes integrated over the band once,
per face and per sample, against a 1 nm quadrature; the record and metadata carry the band."""

from __future__ import annotations

import numpy as np
import pytest

from leopol_addon.errors import LeopolError
from leopol_addon.imaging import meshes
from leopol_addon.imaging.camera import Camera, look_at_rotation
from leopol_addon.imaging.lights import DirectionalLight, PointLight
from leopol_addon.imaging.render import RenderOptions, render_stokes
from leopol_addon.optics.materials import get_material
from leopol_addon.optics.pbrdf import pbrdf_stokes_unpolarized
from leopol_addon.optics.spec import SurfaceOptics
from leopol_addon.optics.spectral import brute_force_average, get_band

KS = np.array([0.3, -0.2, 0.93]) / np.linalg.norm([0.3, -0.2, 0.93])
KV = np.array([-0.25, 0.1, 0.96]) / np.linalg.norm([-0.25, 0.1, 0.96])


def _scene():
    au = get_material("Au").optics(550.0)  # named "Au": the render takes Au's n, k(λ)
    return meshes.merge([meshes.plate([0, 0, 0], [1, 0, 0], [0, 1, 0], 1)], [au])


def _camera(projection="orthographic", dist=5.0):
    pos = dist * KV
    return Camera(position=pos, rotation=look_at_rotation(pos, [0, 0, 0], [0, 1, 0]),
                  width=32, height=32, projection=projection, ortho_scale=1.5)


def _reference(band, ks, kv, basis):
    au = get_material("Au")
    n = np.array([0.0, 0.0, 1.0])

    def f(nn, kk):
        return pbrdf_stokes_unpolarized(ks, kv, n, nn[0], kk[0], au.sigma, out_basis=basis) \
            * float(n @ ks)
    return brute_force_average(get_band(band), [au], f)


@pytest.mark.parametrize("band", ["V", "clear"])
def test_per_face_band_render_matches_1nm_quadrature(band):
    cam = _camera()
    img = render_stokes(_scene(), cam, DirectionalLight(KS), RenderOptions(samples=1,
                                                                          band=band))
    assert img.stats.fidelity == "per_face"
    lit = img.S[..., 0] > 0
    assert lit.sum() > 100
    ref = _reference(band, KS, cam.axes[2], (cam.rotation[:, 0], cam.rotation[:, 1]))
    s = img.S[lit].astype(float)
    assert np.allclose(s[:, 0], ref[0], rtol=1e-3)
    dop = np.hypot(s[:, 1], s[:, 2]) / s[:, 0]
    assert np.allclose(dop, np.hypot(ref[1], ref[2]) / ref[0], atol=1e-3)
    rec = img.stats.to_dict()
    assert rec["band"] == band and rec["wavelengths"] == img.metadata["band"]["wavelengths"]
    assert "auto" in rec["spectral_choice"]
    # one wavelength (the monochromatic render at 550 nm) differs from the band
    mono = render_stokes(_scene(), cam, DirectionalLight(KS), RenderOptions(samples=1))
    assert "band" not in mono.metadata
    if band == "clear":
        assert abs(float(mono.S[lit][0, 0]) / ref[0] - 1.0) > 0.01


def test_per_sample_band_render_matches_1nm_quadrature():
    """A point light near the plate: per-sample shading, each sample integrated over the
    band; the pixel nearest the plate centre against the 1 nm quadrature at its geometry."""
    cam = _camera("orthographic")
    lamp = PointLight(3.0 * KS, 9.0)
    img = render_stokes(_scene(), cam, lamp, RenderOptions(samples=1, band="R",
                                                           adaptive=False))
    assert img.stats.fidelity == "per_sample"
    r, c = 15, 15
    assert img.S[r, c, 0] > 0
    # the ray of pixel (r, c) of the orthographic camera
    o, d = (x.reshape(-1, 3)[0] for x in cam.generate_rays(np.array([c + 0.5]),
                                                            np.array([r + 0.5])))
    p = o + (-o[2] / d[2]) * d
    ks = lamp.position - p
    dist2 = float(ks @ ks)
    ks = ks / np.sqrt(dist2)
    ref = _reference("R", ks, cam.axes[2], (cam.rotation[:, 0], cam.rotation[:, 1])) \
        * 9.0 / dist2
    assert float(img.S[r, c, 0]) == pytest.approx(ref[0], rel=2e-3)


def test_band_outside_material_range_refused_before_rendering():
    al = SurfaceOptics("Al", 1.0, 6.6, 0.2)
    scene = meshes.merge([meshes.plate([0, 0, 0], [1, 0, 0], [0, 1, 0], 1)], [al])
    with pytest.raises(LeopolError, match="outside the data of material 'Al'"):
        render_stokes(scene, _camera(), DirectionalLight(KS), RenderOptions(band="U"))
    with pytest.raises(LeopolError, match="unknown band"):
        RenderOptions(band="Z")
    with pytest.raises(LeopolError, match="wavelengths"):
        RenderOptions(band="V", wavelengths=0)
