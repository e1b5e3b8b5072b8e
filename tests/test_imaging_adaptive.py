"""Adaptive refinement (imaging/adaptive.py) through its public functions and render_stokes:
the conservative edge rasteriser against an exact segment–box test, parts and shadows thinner
than a pixel that no pixel centre sees, and the accuracy of adaptive n×n against uniform n×n
on a model with sub-pixel struts."""

from __future__ import annotations

import numpy as np
import pytest
from conftest import require

from leopol_addon.imaging import meshes
from leopol_addon.imaging.adaptive import rasterise
from leopol_addon.imaging.camera import Camera, rotation_from_view
from leopol_addon.imaging.lights import DirectionalLight
from leopol_addon.imaging.render import RenderOptions, render_stokes
from leopol_addon.optics.spec import SurfaceOptics

AL = SurfaceOptics("Al", 1.015, 6.627, 0.3)
AU = SurfaceOptics("Au", 0.424, 2.472, 0.3)
SI = SurfaceOptics("Si", 4.077, 0.0280, 0.15)


def _unit(v):
    v = np.asarray(v, dtype=float)
    return v / np.linalg.norm(v)


def _segment_meets_box(p, q, lo, hi) -> bool:
    """Liang–Barsky: does the closed segment p–q meet the closed box [lo, hi] (2-D)?"""
    t0, t1 = 0.0, 1.0
    d = q - p
    for k in range(2):
        if d[k] == 0:
            if not lo[k] <= p[k] <= hi[k]:
                return False
            continue
        a, b = (lo[k] - p[k]) / d[k], (hi[k] - p[k]) / d[k]
        t0, t1 = max(t0, min(a, b)), min(t1, max(a, b))
        if t0 > t1:
            return False
    return True


def test_rasterise_marks_exactly_the_pixels_a_segment_crosses():
    """Random segments (long, short, sub-pixel, steep, flat, partly outside the window):
    every pixel box the segment meets is marked, and no pixel farther than 1e-5 px."""
    rng = np.random.default_rng(3)
    window = (2, 14, 3, 19)  # rows 2..13, columns 3..18
    for trial in range(200):
        scale = [0.3, 3.0, 20.0][trial % 3]
        p = rng.uniform([0, 0], [22, 16])
        q = p + rng.normal(size=2) * scale
        got = rasterise(np.array([p[0]]), np.array([p[1]]), np.array([q[0]]),
                        np.array([q[1]]), window)
        for r in range(window[0], window[1]):
            for c in range(window[2], window[3]):
                exact = _segment_meets_box(p, q, np.array([c, r]), np.array([c + 1, r + 1]))
                near = _segment_meets_box(p, q, np.array([c - 1e-5, r - 1e-5]),
                                          np.array([c + 1 + 1e-5, r + 1 + 1e-5]))
                marked = got[r - window[0], c - window[2]]
                assert (not exact or marked) and (not marked or near), (trial, p, q, r, c)


def _top_camera(size=40, scale=4.0):
    """Orthographic camera looking down −z: pixel (r, c) covers x in [−2 + 0.1 c, ...),
    y in [2 − 0.1 (r + 1), 2 − 0.1 r) for 40 px over 4 m."""
    return Camera(np.array([0.0, 0.0, 5.0]), np.eye(3), size, size,
                  projection="orthographic", ortho_scale=scale)


def test_a_strut_no_pixel_centre_hits_appears_in_the_adaptive_image():
    """A strut 0.3 px wide lying between two columns of pixel centres: invisible with one
    sample per pixel, covered at its true fraction (2 of 4 sample columns) with adaptive 4×4,
    exactly as the uniform 4×4 image."""
    strut = meshes.box((0.025, 0.0, 0.0), (0.03, 2.0, 0.03))  # x in [0.01, 0.04]: column 20
    scene = meshes.merge([strut], [AL])
    cam = _top_camera()
    light = DirectionalLight(_unit([0.3, 0.2, 1.0]))
    one = render_stokes(scene, cam, light, RenderOptions(samples=1, backend="numpy"))
    assert one.mask.max() == 0  # no centre sample hits it
    adapt = render_stokes(scene, cam, light, RenderOptions(samples=4, adaptive=True,
                                                           backend="numpy"))
    uniform = render_stokes(scene, cam, light, RenderOptions(samples=4, adaptive=False,
                                                             backend="numpy"))
    rows = slice(12, 28)  # y in (-0.8, 0.8): well inside the strut's length
    assert np.all(adapt.mask[rows, 20] == 0.5) and np.all(adapt.S[rows, 20, 0] > 0)
    assert np.array_equal(adapt.mask, uniform.mask)
    assert np.array_equal(adapt.S, uniform.S)
    assert adapt.stats.rays_primary < 0.25 * uniform.stats.rays_primary


def test_every_pixel_where_n_by_n_differs_from_the_centre_is_refined():
    """Thin struts over a plate under an oblique Sun cast shadows narrower than a pixel that
    fall between pixel centres. Wherever the uniform 4×4 image differs from the one-sample
    image — silhouettes, sub-pixel struts, their thin shadows — the adaptive image equals the
    uniform one; elsewhere it is the one-sample image."""
    parts = [meshes.plate((0, 0, 0), (3.4, 0, 0), (0, 3.4, 0), material=0)]
    for i, (x, ang) in enumerate([(-0.95, 0.0), (-0.3, 0.2), (0.45, -0.35), (1.1, 0.6)]):
        rot = np.array([[np.cos(ang), -np.sin(ang), 0], [np.sin(ang), np.cos(ang), 0],
                        [0, 0, 1]])
        parts.append(meshes.box((x, 0.0, 0.3 + 0.05 * i), (0.03, 2.6, 0.03), rotation=rot,
                                material=1))
    scene = meshes.merge(parts, [SI, AU])
    cam = _top_camera()
    light = DirectionalLight(_unit([0.55, -0.25, 1.0]))
    require("embreex")
    opts = {"backend": "embree"}
    one = render_stokes(scene, cam, light, RenderOptions(samples=1, **opts))
    uni = render_stokes(scene, cam, light, RenderOptions(samples=4, adaptive=False, **opts))
    ada = render_stokes(scene, cam, light, RenderOptions(samples=4, adaptive=True, **opts))
    differs = np.any(uni.S != one.S, axis=-1) | (uni.mask != one.mask)
    shadowed = (uni.S[..., 0] < one.S[..., 0]) & (uni.mask == 1) & (one.face_index == 0)
    assert shadowed.sum() > 50  # thin shadows on the plate the centres do not all see
    assert np.array_equal(ada.S[differs], uni.S[differs])
    assert np.array_equal(ada.mask, uni.mask)
    assert np.array_equal(ada.S[~differs], one.S[~differs])
    assert ada.stats.rays_total < uni.stats.rays_total


def _strut_satellite():
    """A bus, a solar wing on a boom, an antenna mast and a truss of struts 0.01–0.015 m
    thick (0.4–0.6 px at 256 px over 6 m), in several orientations and materials."""
    parts = [meshes.box((0, 0, 0), (1.0, 1.0, 1.4), material=0),
             meshes.plate((0, 2.1, 0), (0.9, 0, 0), (0, 2.2, 0), material=1),
             meshes.plate((0, 2.1, 0), (-0.9, 0, 0), (0, 2.2, 0), material=2)]
    ang = np.radians(25)
    tilt = np.array([[1, 0, 0], [0, np.cos(ang), -np.sin(ang)], [0, np.sin(ang), np.cos(ang)]])
    parts.append(meshes.box((0, 0.75, 0), (0.012, 0.5, 0.012), material=0))  # boom
    parts.append(meshes.box((0.2, -0.2, 1.3), (0.015, 0.015, 1.2), rotation=tilt,
                            material=3))  # antenna mast
    for k, x in enumerate((-0.45, 0.45)):
        for j, z in enumerate((-0.6, 0.6)):
            a = np.radians(35 + 20 * k - 15 * j)
            r = np.array([[np.cos(a), 0, np.sin(a)], [0, 1, 0], [-np.sin(a), 0, np.cos(a)]])
            parts.append(meshes.box((x, -0.9, z), (0.01, 0.01, 1.1), rotation=r,
                                    material=3))  # truss struts
    return meshes.merge(parts, [AL, SI, SurfaceOptics("Kapton", 1.83, 0.0, 0.3), AU])


@pytest.mark.parametrize("n,fraction", [(2, 0.65), (4, 0.45)])
def test_adaptive_error_equals_uniform_at_a_fraction_of_the_rays(n, fraction):
    """Against a converged reference (uniform 12×12), adaptive n×n reaches the S0 RMS error of
    uniform n×n within 2 % on a model with sub-pixel struts, with
    a fraction of its rays (the earlier centre-key test missed struts no centre hit)."""
    require("embreex")
    scene = _strut_satellite()
    kv = _unit([0.8, -0.5, 0.45])
    rot = rotation_from_view(kv)
    cam = Camera(8.0 * kv, rot, 256, 256, projection="orthographic", ortho_scale=6.0)
    light = DirectionalLight(_unit([-0.3, -0.6, 0.75]))
    ref = render_stokes(scene, cam, light, RenderOptions(samples=12, adaptive=False))
    s0_ref = ref.S[..., 0].astype(float)
    uni = render_stokes(scene, cam, light, RenderOptions(samples=n, adaptive=False))
    ada = render_stokes(scene, cam, light, RenderOptions(samples=n, adaptive=True))
    one = render_stokes(scene, cam, light, RenderOptions(samples=1))

    def rms(img):
        return float(np.sqrt(np.mean((img.S[..., 0] - s0_ref) ** 2)))

    assert rms(uni) < 0.7 * rms(one)  # the supersampling matters on this model
    assert rms(ada) <= 1.02 * rms(uni)
    assert ada.stats.rays_total <= fraction * uni.stats.rays_total


def test_box_edges_are_welded_and_only_its_twelve_edges_are_features():
    """meshes.box gives each side its own vertices: after welding by position the box has
    12 + 6 edges (sides and diagonals), each shared by two triangles. Seen obliquely (three
    sides facing the camera) the features are the 3 creases between visible sides and the 6
    silhouette edges; the 3 edges between hidden sides and the 6 diagonals are not."""
    from leopol_addon.imaging.adaptive import feature_edges
    from leopol_addon.imaging.tables import SceneTables

    scene = meshes.merge([meshes.box((0, 0, 0), (1.0, 2.0, 3.0))], [AL])
    tables, _ = SceneTables.of(scene)
    e = tables.edges
    assert len(e.a) == 18 and np.all(e.count == 2)
    cam = Camera(8.0 * _unit([1, 0.7, 0.4]), rotation_from_view(_unit([1, 0.7, 0.4])), 32, 32,
                 projection="orthographic", ortho_scale=5.0)
    a, b = feature_edges(tables, cam)
    d = np.abs(scene.vertices[a] - scene.vertices[b])
    assert len(a) == 9
    assert np.all(np.count_nonzero(d > 1e-12, axis=1) == 1)  # each along one box axis
    mid = 0.5 * (scene.vertices[a] + scene.vertices[b])
    # On the hidden corner's three edges (x = -0.5, y = -1, z = -1.5 twice each) none lies.
    hidden = (np.isclose(mid, [-0.5, -1.0, -1.5]).sum(axis=1) == 2)
    assert not hidden.any()
