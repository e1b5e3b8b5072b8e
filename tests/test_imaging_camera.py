"""Camera model: Blender's view plane, the paper's detector (Eqs. 13–14), rays, projection."""

import math

import numpy as np
import pytest

from leopol_addon.errors import LeopolError
from leopol_addon.imaging.camera import (
    Camera,
    look_at_rotation,
    rotation_from_view,
    stratified_offsets,
)


def _random_rotation(seed: int) -> np.ndarray:
    q, r = np.linalg.qr(np.random.default_rng(seed).normal(size=(3, 3)))
    q = q * np.sign(np.diag(r))
    if np.linalg.det(q) < 0:
        q[:, 0] = -q[:, 0]
    return q


def test_blender_default_camera_field_of_view():
    # Blender's default camera: 50 mm lens, 36 mm sensor, AUTO fit, 1920x1080:
    # horizontal FoV = 2 atan(18/50) = 39.5978 deg, vertical = 2 atan(18/50 * 1080/1920).
    cam = Camera(np.zeros(3), np.eye(3), 1920, 1080)
    assert cam.hfov_deg == pytest.approx(39.5978, abs=1e-4)
    assert cam.vfov_deg == pytest.approx(math.degrees(2 * math.atan(18 / 50 * 1080 / 1920)))


@pytest.mark.parametrize("fit,w,h,sensor_axis", [
    ("AUTO", 640, 480, "w"),        # AUTO: sensor_width along the larger side...
    ("AUTO", 480, 640, "h"),        # ...which is the height for portrait images
    ("HORIZONTAL", 480, 640, "w"),
    ("VERTICAL", 640, 480, "h"),
])
def test_sensor_fit_semantics(fit, w, h, sensor_axis):
    cam = Camera(np.zeros(3), np.eye(3), w, h, focal_length_mm=35.0, sensor_width_mm=36.0,
                 sensor_height_mm=20.0, sensor_fit=fit)
    sensor = 20.0 if fit == "VERTICAL" else 36.0
    span = w if sensor_axis == "w" else h
    assert cam.pixel_size == pytest.approx(sensor / 35.0 / span, rel=1e-14)
    ortho = Camera(np.zeros(3), np.eye(3), w, h, projection="orthographic", ortho_scale=7.0,
                   sensor_fit=fit)
    assert ortho.pixel_size == pytest.approx(7.0 / span, rel=1e-14)


def test_from_detector_paper_fov_is_eq13_and_sensor_fov_is_flat_sensor():
    m, n, d_um, f_mm = 2048, 1536, 6.5, 50.0
    rot = np.eye(3)
    paper = Camera.from_detector(m, n, d_um, f_mm, np.zeros(3), rot)
    ifov = math.asin(d_um * 1e-3 / f_mm)
    assert paper.hfov_deg == pytest.approx(math.degrees(ifov * m), rel=1e-12)      # Eq. 13
    half = math.tan(ifov * m / 2)
    assert paper.vfov_deg == pytest.approx(math.degrees(2 * math.atan(half * n / m)), rel=1e-12)
    x = m * d_um * 1e-3 / f_mm
    assert paper.vfov_deg == pytest.approx(math.degrees(ifov * n), rel=x * x / 12)  # ~Eq. 14
    sensor = Camera.from_detector(m, n, d_um, f_mm, np.zeros(3), rot, fov="sensor")
    flat = 2 * math.atan(m * d_um * 1e-3 / (2 * f_mm))
    assert sensor.hfov_deg == pytest.approx(math.degrees(flat), rel=1e-12)
    assert sensor.sensor_width_mm == pytest.approx(m * d_um * 1e-3)
    # The documented size of the difference: about (M d / f)^2 / 12 relative.
    rel = (math.radians(paper.hfov_deg) - flat) / flat
    assert rel == pytest.approx(x * x / 12 + (d_um * 1e-3 / f_mm) ** 2 / 6, rel=0.02)
    assert (paper.width, paper.height, paper.sensor_fit) == (m, n, "HORIZONTAL")


def test_from_detector_rejects_bad_input():
    with pytest.raises(LeopolError, match="pixel_pitch_um"):
        Camera.from_detector(100, 100, -1.0, 50.0, np.zeros(3), np.eye(3))
    with pytest.raises(LeopolError, match="180"):
        Camera.from_detector(100000, 100, 10.0, 1.0, np.zeros(3), np.eye(3))


@pytest.mark.parametrize("projection", ["perspective", "orthographic"])
def test_rays_through_pixel_centres_project_back(projection):
    rot = _random_rotation(3)
    cam = Camera(np.array([1.0, -2.0, 0.5]), rot, 37, 23, projection=projection,
                 focal_length_mm=30.0, ortho_scale=4.0, shift_x=0.1, shift_y=-0.05)
    u, v = cam.pixel_centers()
    o, d = cam.generate_rays(u, v)
    assert np.allclose(np.linalg.norm(d, axis=-1), 1.0)
    pts = o + 5.0 * d
    pu, pv, depth = cam.project(pts)
    assert np.allclose(pu, u, atol=1e-9) and np.allclose(pv, v, atol=1e-9)
    assert np.all(depth > 0)
    # Shift moves the image window: the optical axis projects off centre by shift * 37 px.
    pu0, pv0, _ = cam.project(cam.position - 10.0 * rot[:, 2])
    assert pu0 == pytest.approx(37 / 2 - 0.1 * 37)
    assert pv0 == pytest.approx(23 / 2 - 0.05 * 37)


def test_row_zero_is_the_top_and_column_zero_the_left():
    cam = Camera(np.zeros(3), np.eye(3), 11, 9)  # looks along -z, up = +y
    u, v, _ = cam.project(np.array([[0.0, 0.1, -1.0], [-0.1, 0.0, -1.0]]))
    assert v[0] < 4.5 and u[0] == pytest.approx(5.5)   # above the axis: upper half
    assert u[1] < 5.5 and v[1] == pytest.approx(4.5)   # left of the axis: left half


def test_stokes_basis_is_right_handed_and_matches_camera_axes_on_axis():
    rot = _random_rotation(7)
    cam = Camera(np.zeros(3), rot, 64, 48, projection="orthographic")
    x, y = cam.stokes_basis(rot[:, 2])
    assert np.allclose(x, rot[:, 0]) and np.allclose(y, rot[:, 1])
    persp = Camera(np.zeros(3), rot, 64, 48)
    u, v = persp.pixel_centers()
    _, d = persp.generate_rays(u, v)
    kv = -d.reshape(-1, 3)
    bx, by = persp.stokes_basis(kv)
    assert np.allclose(np.cross(bx, by), kv, atol=1e-12)
    assert np.allclose(np.sum(bx * kv, axis=1), 0, atol=1e-12)
    # Mitsuba's stokes integrator: x = d × up (d = -k_v), up = camera +y.
    mx = np.cross(-kv, rot[:, 1])
    assert np.allclose(bx, mx / np.linalg.norm(mx, axis=1, keepdims=True), atol=1e-12)


def test_look_at_and_view_rotation():
    rot = look_at_rotation([10, 0, 0], [0, 0, 0])
    assert np.allclose(-rot[:, 2], [-1, 0, 0]) and np.allclose(rot[:, 1], [0, 0, 1])
    r2 = rotation_from_view([0, 0, 1])  # up parallel to the view: still a rotation
    assert np.allclose(r2.T @ r2, np.eye(3)) and np.linalg.det(r2) == pytest.approx(1)


def test_stratified_offsets():
    assert np.allclose(stratified_offsets(1), [[0.5, 0.5]])
    off = stratified_offsets(4)
    assert off.shape == (16, 2)
    assert np.allclose(np.sort(np.unique(off[:, 0])), (np.arange(4) + 0.5) / 4)
    assert len({tuple(p) for p in off}) == 16
    with pytest.raises(LeopolError, match="samples"):
        stratified_offsets(0)


def test_bad_camera_input():
    with pytest.raises(LeopolError, match="orthonormal"):
        Camera(np.zeros(3), 2 * np.eye(3), 10, 10)
    with pytest.raises(LeopolError, match="width"):
        Camera(np.zeros(3), np.eye(3), 0, 10)
    with pytest.raises(LeopolError, match="projection"):
        Camera(np.zeros(3), np.eye(3), 10, 10, projection="fisheye")
    m = np.eye(4)
    m[:3, :3] *= 3.0  # scaled object: from_matrix_world removes the scale
    m[:3, 3] = [1, 2, 3]
    cam = Camera.from_matrix_world(m, 8, 8)
    assert np.allclose(cam.rotation, np.eye(3)) and np.allclose(cam.position, [1, 2, 3])
