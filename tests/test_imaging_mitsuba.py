"""leopol's Stokes image against Mitsuba 3 (issue 4, "Against Mitsuba 3").

Scene: the generated satellite of ``bench/satellite.py`` (box bus, two tilted wings, a faceted
dish; Al, Si, Au, Kapton), a distant Sun, an orthographic camera. Mitsuba
(``bench/mitsuba_ref.py``: polarized ``roughconductor`` Beckmann α = √2σ, flat-shaded meshes,
``directional`` emitter, ``orthographic`` sensor, ``stokes(aov(direct))``, ``stratified`` sampler
without jitter, box filter) renders 1 sample per pixel at the pixel centre; leopol renders paper
mode with 1 sample per pixel centre and per-face evaluation.

Both Stokes images are in the camera basis (x = image right, y = image up; Mitsuba's ``stokes``
integrator uses ``x = forward × up``, which is image right, and ``y = propagation × x`` = up).
Mitsuba's values carry its Smith factor G = G1(k_s)·G1(k_v) (rational Beckmann fit), divided
out per hit face before comparing S0.

Checks:
- Mitsuba's own camera model first (independent of leopol): its single sample lands on the
  pixel centre (``position`` AOV), and its hit mask and depth equal an analytic ray–box
  intersection.
- Hit masks of leopol and Mitsuba agree pixel for pixel; the hit triangle agrees on every pixel
  whose centre is not within 1e-4 pixel of a triangle edge (seen from the camera).
- Interior pixels (the 3×3 neighbourhood hits the same face and has the same lit/shadowed state
  in both renders): DOP to 1e-5 absolute, AoP to 1e-3°, S0 to 1e-4 relative (Mitsuba divided by
  its Smith factor), where S0 is above 1e-9 of the image maximum (Mitsuba flushes microfacet
  densities below 1e-20 to zero and computes in float32).
"""

from __future__ import annotations

import numpy as np
import pytest
from conftest import require

from bench.mitsuba_ref import (
    Material,
    OrthoView,
    neighbourhood_constant,
    render_mitsuba,
    render_scene_geometry,
    smith_factor_image,
)
from bench.satellite import satellite_scene
from leopol_addon.optics.pbrdf import PAPER_MODE

pytestmark = pytest.mark.mitsuba

DOP_ATOL = 1e-5
AOP_ATOL_DEG = 1e-3
S0_RTOL = 1e-4
#: Pixels whose S0 is below this fraction of the image maximum are not compared in value.
S0_FLOOR_REL = 1e-9


@pytest.fixture(scope="module")
def mitsuba():
    return require("mitsuba")


def _rotation(axis, angle_deg):
    axis = np.asarray(axis, float) / np.linalg.norm(axis)
    a = np.radians(angle_deg)
    k = np.array([[0, -axis[2], axis[1]], [axis[2], 0, -axis[0]], [-axis[1], axis[0], 0]])
    return np.eye(3) + np.sin(a) * k + (1 - np.cos(a)) * (k @ k)


def _look_at(position, target, up=(0.0, 0.0, 1.0)):
    """World-from-camera rotation (Blender: camera looks along −Z, +Y up)."""
    z = np.asarray(position, float) - np.asarray(target, float)
    z /= np.linalg.norm(z)
    x = np.cross(up, z)
    x /= np.linalg.norm(x)
    return np.column_stack([x, np.cross(z, x), z])


# --------------------------------------------------------------------------- Mitsuba's camera
def test_mitsuba_reference_samples_pixel_centres_and_hits_like_analytic_box(mitsuba):
    """Mitsuba with 1 spp and no jitter samples the pixel centre, and its hit mask and depth are
    those of an analytic ray–box intersection (slab test) — independent of leopol."""
    q = _rotation([0.3, -0.5, 0.8], 33.0)
    half = np.array([1.0, 0.6, 0.4])
    corners = np.array([[sx, sy, sz] for sz in (-1, 1) for sy in (-1, 1) for sx in (-1, 1)])
    verts = (corners * half) @ q.T
    quads = [(0, 2, 3, 1), (4, 5, 7, 6), (0, 1, 5, 4), (2, 6, 7, 3), (0, 4, 6, 2), (1, 3, 7, 5)]
    tris = np.array([t for a, b, c, d in quads for t in ((a, b, c), (a, c, d))])
    pos = np.array([3.0, -4.0, 2.5])
    view = OrthoView(pos, _look_at(pos, [0.1, -0.05, 0.0]), 3.1, 2.3, 62, 46)
    img = render_mitsuba(verts, tris, np.zeros(len(tris), int), [Material(1.015, 6.627, 0.2)],
                         view, [0.2, -0.4, 0.9], extra_aovs="pp:position")

    centres = view.pixel_centres()
    # Analytic slab intersection in the box frame.
    o = (centres @ q)[..., :]
    d = np.broadcast_to(view.forward @ q, o.shape)
    with np.errstate(divide="ignore"):
        t1 = (-half - o) / d
        t2 = (half - o) / d
    t_near = np.minimum(t1, t2).max(axis=-1)
    t_far = np.maximum(t1, t2).min(axis=-1)
    hit = (t_far >= t_near) & (t_far > 0)
    assert hit.sum() > 300 and (~hit).sum() > 300
    np.testing.assert_array_equal(img.hit, hit)
    np.testing.assert_allclose(img.depth[hit], t_near[hit], atol=2e-5)
    # The one sample is the pixel centre: the hit point lies on the centre's ray.
    p = img.extra["pp"][hit]
    off = p - centres[hit]
    off -= (off @ view.forward)[:, None] * view.forward
    assert np.abs(off).max() < 2e-6  # metres; a pixel is 0.05 m


# --------------------------------------------------------------------------- leopol vs Mitsuba
#: (camera direction k_v, Sun direction k_s, body rotation (axis, deg), W, H, ortho_scale m)
VIEWS = {
    # Sun on the dish side: the dish shadows the bus's +x face, the +y wing glints weakly.
    "dish_side": ((0.6, -0.6, 0.53), (0.8, 0.3, 0.5), None, 320, 320, 8.0),
    # Another attitude, non-square image, wings shadowing parts of the bus.
    "tilted": ((-0.35, -0.8, 0.45), (0.3, -0.4, 0.87), ((0.2, 1.0, 0.3), 40.0), 320, 224,
               9.0),
}

#: Materials that must appear among the interior pixels compared.
MIN_MATERIALS = {"dish_side": 3, "tilted": 2}
#: Shadowed pixels (facing light and camera, blocked by another part) that must appear.
MIN_SHADOWED = {"dish_side": 1000, "tilted": 5}


def _setup(name):
    from leopol_addon.imaging.camera import Camera
    from leopol_addon.imaging.lights import DirectionalLight

    kv, ks, rot, w, h, scale = VIEWS[name]
    kv = np.asarray(kv, float) / np.linalg.norm(kv)
    ks = np.asarray(ks, float) / np.linalg.norm(ks)
    scene = satellite_scene(rotation=None if rot is None else _rotation(*rot))
    pos = 40.0 * kv
    cam = Camera(pos, _look_at(pos, [0.0, 0.0, 0.0]), w, h, projection="orthographic",
                 ortho_scale=scale)
    return scene, cam, DirectionalLight(ks), ks


#: (view, leopol backend, fidelity, Mitsuba variant: None = the fast one when it loads)
CASES = [("dish_side", "embree", "per_face", None), ("tilted", "embree", "per_face", None),
         ("dish_side", "bvh", "per_face", None), ("tilted", "embree", "per_sample", None),
         ("tilted", "embree", "per_face", "scalar_spectral_polarized")]


@pytest.mark.parametrize(("view", "backend", "fidelity", "variant"), CASES)
def test_stokes_image_matches_mitsuba(mitsuba, view, backend, fidelity, variant):
    require("embreex" if backend == "embree" else "bpy")  # bpy registers mathutils
    from leopol_addon.imaging.render import RenderOptions, render_stokes

    scene, cam, light, ks = _setup(view)
    leo = render_stokes(scene, cam, light, RenderOptions(samples=1, fidelity=fidelity,
                                                         backend=backend, pbrdf=PAPER_MODE))
    assert leo.stats.fidelity == fidelity and leo.stats.backend == backend
    mats = [Material(m.n, m.k, m.sigma) for m in scene.materials]
    view_m = OrthoView.from_camera(cam)
    ref = render_scene_geometry(scene, view_m, ks, spp=1, jitter=False, variant=variant)

    # Hit masks pixel for pixel; hit triangles wherever the choice is not an edge tie.
    leo_hit = leo.mask > 0
    np.testing.assert_array_equal(leo_hit, ref.hit)
    assert 0.05 < leo_hit.mean() < 0.6
    face_l = np.where(leo_hit, leo.face_index, -1)
    face_m = ref.triangle
    differ = face_l != face_m
    assert differ.sum() <= 0.002 * leo_hit.sum()
    assert not np.any(differ & neighbourhood_constant(face_l))

    # Mitsuba without its Smith factor = leopol's paper mode.
    g = smith_factor_image(ref, scene.vertices, scene.triangles, scene.material_index, mats,
                           view_m, ks)
    s_m = ref.stokes / np.where(g > 0, g, 1.0)[..., None]
    s_l = leo.S.astype(float)
    floor = S0_FLOOR_REL * s_l[..., 0].max()
    sig_l, sig_m = s_l[..., 0] > floor, s_m[..., 0] > floor
    assert (sig_l != sig_m).sum() <= 0.002 * leo_hit.sum()  # shadow-edge ties only

    # Self-shadowing (shadow rays): pixels facing both light and camera but dark in leopol are
    # dark in Mitsuba too, away from the shadow's edge.
    nrm = scene.face_normals[np.where(leo_hit, face_l, 0)]
    facing = leo_hit & (nrm @ ks > 0) & (nrm @ cam.rotation[:, 2] > 0)
    shadowed = facing & (s_l[..., 0] == 0) & neighbourhood_constant(sig_l)
    assert shadowed.sum() >= MIN_SHADOWED[view]
    assert np.all(ref.s0[shadowed] == 0)

    interior = (neighbourhood_constant(face_l) & neighbourhood_constant(face_m)
                & neighbourhood_constant(sig_l) & neighbourhood_constant(sig_m)
                & (face_l == face_m) & sig_l & sig_m)
    n_int = int(interior.sum())
    assert n_int > 0.5 * sig_l.sum()
    assert len(np.unique(scene.material_index[face_l[interior]])) >= MIN_MATERIALS[view]

    s0_l, s0_m = s_l[..., 0][interior], s_m[..., 0][interior]
    np.testing.assert_allclose(s0_m, s0_l, rtol=S0_RTOL, atol=0)
    dop_l = np.hypot(s_l[..., 1], s_l[..., 2])[interior] / s0_l
    dop_m = np.hypot(s_m[..., 1], s_m[..., 2])[interior] / s0_m
    np.testing.assert_allclose(dop_m, dop_l, rtol=0, atol=DOP_ATOL)
    assert dop_l.max() > 0.05  # polarization is actually being compared
    aop_l = np.degrees(0.5 * np.arctan2(s_l[..., 2], s_l[..., 1]))[interior]
    aop_m = np.degrees(0.5 * np.arctan2(s_m[..., 2], s_m[..., 1]))[interior]
    d_aop = (aop_l - aop_m + 90.0) % 180.0 - 90.0
    assert np.abs(d_aop).max() <= AOP_ATOL_DEG
    # S3 stays 0 for single reflections of unpolarized light in both.
    assert np.abs(s_m[..., 3][interior]).max() <= 1e-6 * s0_m.max()
