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


def _wrapper_and_direct(scene, monkeypatch):
    """The embree caster through embreex's wrapper (kernels off while it is built) and with
    Embree called from the compiled kernels."""
    require("embreex")
    require("numba")
    from leopol_addon.imaging import kernels

    assert kernels.embree_enabled(), kernels.EMBREE_FAILURE
    direct = EmbreeCaster(scene)
    monkeypatch.setattr(kernels, "AVAILABLE", False)
    wrapper = EmbreeCaster(scene)
    monkeypatch.setattr(kernels, "AVAILABLE", True)
    assert direct.direct is not None and wrapper.direct is None
    assert (direct.via, wrapper.via) == ("Embree direct (numba)", "embreex")
    return wrapper, direct


def test_embree_called_directly_gives_embreex_hits_bit_for_bit(monkeypatch):
    """Embree called from the kernels (its own robust scene, rays set up as embreex sets
    them) against embreex's EmbreeScene.run: the same triangles and the same float32 t for
    random rays, a perspective fan (one origin, stride 0) and an orthographic grid (one
    direction), with no t_max, a finite one and one per ray; shadow queries likewise."""
    scene = meshes.satellite(subdivisions=3)
    wrapper, direct = _wrapper_and_direct(scene, monkeypatch)
    o, d = _random_rays(4000, 11)
    kv = np.array([0.8, -0.5, 0.45])
    cam = Camera(12 * kv, rotation_from_view(kv), 96, 64, projection="orthographic",
                 ortho_scale=10.5)
    u, v = cam.pixel_centers()
    og, dg = cam.generate_rays(u.ravel(), v.ravel())
    fan = np.random.default_rng(3).normal(size=(3000, 3))
    fan /= np.linalg.norm(fan, axis=1, keepdims=True)
    rel = lambda a: (a - wrapper.origin).astype(np.float32)  # noqa: E731
    sets = [
        (rel(o), d.astype(np.float32)),
        (np.broadcast_to(rel(np.array([[0.5, 9.0, 0.2]])), fan.shape), fan.astype(np.float32)),
        (rel(og), np.broadcast_to(dg[:1].astype(np.float32), og.shape)),
    ]
    t_rand = np.random.default_rng(4).uniform(0.0, 8.0, max(len(a) for a, _ in sets))
    hits = 0
    for oo, dd in sets:
        for need_t in (True, False):
            a, b = wrapper.cast_raw(oo, dd, need_t), direct.cast_raw(oo, dd, need_t)
            assert np.array_equal(a[0], b[0]) and a[0].dtype == b[0].dtype == np.int32
            if need_t:
                assert np.array_equal(a[1], b[1]) and b[1].dtype == np.float32
            else:
                assert b[1] is None
        hits += int((b[0] >= 0).sum())
        for t_max in (np.inf, 4.5, t_rand[:len(oo)]):
            ha = wrapper.cast(oo, dd, t_max, relative=True)
            hb = direct.cast(oo, dd, t_max, relative=True)
            assert all(np.array_equal(x, y) for x, y in zip(
                (ha.mask, ha.t, ha.triangle), (hb.mask, hb.t, hb.triangle), strict=True))
            assert np.array_equal(wrapper.any_hit(oo, dd, t_max, relative=True),
                                  direct.any_hit(oo, dd, t_max, relative=True))
            assert np.array_equal(wrapper.occluded_raw(oo, dd, t_max),
                                  direct.occluded_raw(oo, dd, t_max))
    assert hits > 3000  # the sets do hit the satellite


def test_embree_falls_back_to_embreex_without_the_library(monkeypatch):
    """No Embree library next to embreex: the kernels say why and the caster uses the
    wrapper (the same hits as the numpy reference on the box)."""
    require("embreex")
    require("numba")
    from leopol_addon.imaging import embree_direct, kernels

    monkeypatch.setattr(kernels, "_embree_state", None)
    monkeypatch.setattr(embree_direct, "library_path", lambda: None)
    assert not kernels.embree_enabled()
    assert "no Embree library" in kernels.EMBREE_FAILURE
    scene = _box_scene(2)
    caster = EmbreeCaster(scene)
    assert caster.direct is None and caster.via == "embreex"
    o, d = _random_rays(500, 8)
    ref = NumpyCaster(scene).cast(o, d)
    res = caster.cast(o, d)
    assert np.array_equal(res.mask, ref.mask)
    assert np.allclose(res.t[ref.mask], ref.t[ref.mask], atol=1e-5)


def test_embree_refuses_a_name_that_leads_to_another_library(monkeypatch):
    """The kernels call Embree by symbol name; where that name would reach functions other
    than the bundled library's (another Embree in the process), they are not used."""
    require("embreex")
    require("numba")
    from leopol_addon.imaging import embree_direct, kernels

    monkeypatch.setattr(kernels, "_embree_state", None)
    monkeypatch.setattr(embree_direct, "function_address", lambda name: 1)
    assert not kernels.embree_enabled()
    assert "another Embree library" in kernels.EMBREE_FAILURE
    assert EmbreeCaster(_box_scene(1)).via == "embreex"
