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
    render_mitsuba,
)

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
