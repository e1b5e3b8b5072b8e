"""Ray casters: analytic ray–box hits, and the three backends against each other."""

import numpy as np
import pytest
from conftest import require
from imaging_oracles import slab_hit

from leopol_addon.errors import LeopolError
from leopol_addon.imaging import meshes
from leopol_addon.imaging.camera import Camera, rotation_from_view
from leopol_addon.imaging.raycast import (
    BVHTreeCaster,
    EmbreeCaster,
    NumpyCaster,
    make_caster,
)
from leopol_addon.imaging.scene import SceneGeometry
from leopol_addon.optics.spec import SurfaceOptics

AL = SurfaceOptics("Al", 1.015, 6.627, 0.2)
CENTER = np.array([0.3, -0.2, 0.1])
SIZE = np.array([2.0, 1.2, 0.8])
ROT = rotation_from_view([0.3, 0.5, 0.8], up=[0.2, 0.1, -1.0])


def _box_scene(subdivisions: int = 2) -> SceneGeometry:
    return meshes.merge([meshes.box(CENTER, SIZE, ROT, subdivisions=subdivisions)], [AL])


def _casters(scene, with_bvh: bool):
    casters = [NumpyCaster(scene)]
    require("embreex")
    casters.append(EmbreeCaster(scene))
    if with_bvh:
        require("bpy")  # registers mathutils outside Blender
        casters.append(BVHTreeCaster(scene))
    return casters


def _random_rays(n: int, seed: int):
    rng = np.random.default_rng(seed)
    d = rng.normal(size=(n, 3))
    d /= np.linalg.norm(d, axis=1, keepdims=True)
    # Start 4 m away on the far side of a random point near the box, aimed through it.
    target = CENTER + rng.uniform(-1.0, 1.0, (n, 3)) * SIZE
    return target - 4.0 * d, d


@pytest.mark.parametrize("backend", ["numpy", "embree", "bvh"])
def test_hits_match_analytic_ray_box(backend):
    scene = _box_scene()
    if backend == "bvh":
        require("bpy")
    if backend == "embree":
        require("embreex")
    caster = make_caster(scene, backend)
    o, d = _random_rays(4000, 1)
    t_ref, side_ref, edge = slab_hit(o, d, CENTER, SIZE / 2, ROT)
    hits = caster.cast(o, d)
    away = edge > 1e-5  # not within 10 µm of an edge of the box (ties between sides)
    hit_ref = np.isfinite(t_ref)
    assert 1000 < np.sum(hit_ref & away) < 4000  # both hits and misses are exercised
    assert np.array_equal(hits.mask[away], hit_ref[away])
    both = away & hit_ref
    # float32 backends: t to ~1e-6 of the ray's extent (origins 4-6 m from the box centre).
    assert np.allclose(hits.t[both], t_ref[both], rtol=0, atol=1e-5)
    side = scene.face_index[hits.triangle[both]]
    assert np.array_equal(side, side_ref[both])
    assert np.all(np.isinf(hits.t[~hits.mask])) and np.all(hits.triangle[~hits.mask] == -1)


@pytest.mark.parametrize("backend", ["numpy", "embree", "bvh"])
def test_any_hit_respects_t_max(backend):
    if backend == "bvh":
        require("bpy")
    if backend == "embree":
        require("embreex")
    caster = make_caster(_box_scene(1), backend)
    o, d = _random_rays(500, 2)
    t_ref, _, edge = slab_hit(o, d, CENTER, SIZE / 2, ROT)
    ok = np.isfinite(t_ref) & (edge > 1e-5)
    assert np.all(caster.any_hit(o[ok], d[ok], t_ref[ok] + 1e-3))
    assert not np.any(caster.any_hit(o[ok], d[ok], t_ref[ok] - 1e-3))
    assert not np.any(caster.any_hit(o[~np.isfinite(t_ref)], d[~np.isfinite(t_ref)]))
    # The nearest-hit query honours t_max too.
    assert not np.any(caster.cast(o[ok], d[ok], t_ref[ok] - 1e-3).mask)


def _edge_distance(points, tri_corners):
    """Distance (m) from points (R, 3) to the nearest edge of their triangles (R, 3, 3)."""
    best = np.full(len(points), np.inf)
    for a, b in ((0, 1), (1, 2), (2, 0)):
        pa, pb = tri_corners[:, a], tri_corners[:, b]
        e = pb - pa
        s = np.clip(np.sum((points - pa) * e, axis=1) / np.sum(e * e, axis=1), 0, 1)
        best = np.minimum(best, np.linalg.norm(points - (pa + s[:, None] * e), axis=1))
    return best


@pytest.mark.parametrize("kv", [(0.8, -0.5, 0.45), (0.0, 0.0, 1.0)])  # the top view has ties
def test_backends_agree_on_a_satellite_grid(kv):
    """Pixel-centre grids hit shared triangle edges exactly (the diagonals of subdivided
    quads): the backends may report either triangle there. The test requires identical
    triangles everywhere except at such ties, where both reported triangles must contain
    the hit point (distance to an edge of each below 1e-5 m) at the same depth."""
    scene = meshes.satellite(subdivisions=3)
    kv = np.array(kv)
    cam = Camera(12 * kv, rotation_from_view(kv), 160, 120, projection="orthographic",
                 ortho_scale=10.5)
    u, v = cam.pixel_centers()
    o, d = cam.generate_rays(u.ravel(), v.ravel())
    casters = _casters(scene, with_bvh=True)
    results = [c.cast(o, d) for c in casters]
    ref = results[0]
    corners = scene.corners()
    assert ref.mask.sum() > 2000
    for caster, res in zip(casters[1:], results[1:], strict=True):
        assert np.array_equal(res.mask, ref.mask), caster.name
        hit = ref.mask
        assert np.allclose(res.t[hit], ref.t[hit], atol=1e-5), caster.name
        differ = np.flatnonzero(res.triangle != ref.triangle)
        assert len(differ) < 0.02 * hit.sum(), caster.name
        if len(differ):
            p = o[differ] + ref.t[differ, None] * d[differ]
            assert np.all(_edge_distance(p, corners[ref.triangle[differ]]) < 1e-5)
            assert np.all(_edge_distance(p, corners[res.triangle[differ]]) < 1e-5)


def test_embree_and_bvh_give_identical_faces_on_the_test_scene():
    """The two production backends agree polygon for polygon (FaceIndex) on the render
    test grid, ties at the diagonals of subdivided quads being inside one polygon."""
    scene = meshes.satellite(subdivisions=2)
    kv = np.array([0.6, 0.7, 0.4])
    cam = Camera(15 * kv, rotation_from_view(kv), 128, 96, projection="orthographic",
                 ortho_scale=11.0)
    u, v = cam.pixel_centers()
    o, d = cam.generate_rays(u.ravel(), v.ravel())
    require("embreex")
    require("bpy")
    emb, bvh = EmbreeCaster(scene).cast(o, d), BVHTreeCaster(scene).cast(o, d)
    assert np.array_equal(emb.mask, bvh.mask)
    fe = scene.face_index[emb.triangle[emb.mask]]
    fb = scene.face_index[bvh.triangle[bvh.mask]]
    assert np.array_equal(fe, fb)


def test_relative_origins_and_far_origins():
    """relative=True takes origins already shifted by caster.origin; float32 backends keep
    their precision for a scene far from the world origin."""
    far = np.array([7.0e6, -1.0e6, 2.0e5])  # an ECEF-like position, metres
    scene = meshes.merge([meshes.box(far, SIZE, ROT)], [AL])
    require("embreex")
    caster = EmbreeCaster(scene)
    o, d = _random_rays(300, 5)
    o = o - CENTER + far
    t_ref, _, edge = slab_hit(o, d, far, SIZE / 2, ROT)
    res_rel = caster.cast(o - caster.origin, d, relative=True)
    ok = np.isfinite(t_ref) & (edge > 1e-4)
    assert np.allclose(res_rel.t[ok], t_ref[ok], atol=5e-6)


def test_make_caster_errors():
    with pytest.raises(LeopolError, match="backend"):
        make_caster(_box_scene(1), "optix")
    empty = SceneGeometry(np.zeros((0, 3)), np.zeros((0, 3), int), np.zeros(0, int), (AL,))
    with pytest.raises(LeopolError, match="no triangles"):
        make_caster(empty, "numpy")
    with pytest.raises(LeopolError, match=r"\(R, 3\)"):
        NumpyCaster(_box_scene(1)).cast(np.zeros((3, 2)), np.zeros((3, 2)))


def test_auto_prefers_embree():
    require("embreex")
    assert make_caster(_box_scene(1)).name == "embree"
