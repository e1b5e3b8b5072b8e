"""Scene placement of a pass (leopol_addon.orbit.placement): world frames, the camera's
orientation, the model -> body axes, and invariance of the body-frame directions.

Independent references: the observatory's look angles (az/el of the satellite and of the Sun,
computed by passes.py from ECEF/ENU, not from the placement), closed-form axis maps, and the
'blender' attitude mode fed with a chosen rotation.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from leopol_addon.errors import LeopolError
from leopol_addon.orbit.attitude import AttitudeSpec
from leopol_addon.orbit.passes import Observatory, pass_geometry, time_grid
from leopol_addon.orbit.placement import (
    camera_rotation,
    model_to_body_matrix,
    scene_placement,
    wing_angle_of_normal,
)
from leopol_addon.orbit.tle import load_tle_file, select_tle

ROOT = Path(__file__).resolve().parents[1]
ISS = select_tle(load_tle_file(ROOT / "sample_scenes" / "tles" / "leo_2024-10.tle"), "ISS")
SITE = Observatory("Siding Spring", -31.273361, 149.061194, 1149.0)
TIMES = time_grid("2024-10-07T18:43:00Z", "2024-10-07T18:55:00Z", 30)
SAMPLE_C = model_to_body_matrix("-Z", "Y")  # the sample satellite's axes


def _enu_unit(az_deg: np.ndarray, el_deg: np.ndarray) -> np.ndarray:
    az, el = np.deg2rad(az_deg), np.deg2rad(el_deg)
    return np.stack([np.sin(az) * np.cos(el), np.cos(az) * np.cos(el), np.sin(el)], axis=-1)


def test_model_to_body_axes() -> None:
    c = SAMPLE_C
    # sample satellite: model +Z (mast, zenith) = body -Z; wings along model Y = body Y;
    # the dish side model +X = body -X (a rotation by 180 deg about Y)
    assert np.allclose(c @ [0, 0, 1], [0, 0, -1]) and np.allclose(c @ [0, 1, 0], [0, 1, 0])
    assert np.allclose(c @ [1, 0, 0], [-1, 0, 0]) and np.isclose(np.linalg.det(c), 1.0)
    assert np.allclose(model_to_body_matrix("Z", "Y"), np.eye(3))
    assert np.allclose(model_to_body_matrix("X", "-Z") @ [1, 0, 0], [0, 0, 1])
    with pytest.raises(LeopolError, match="perpendicular"):
        model_to_body_matrix("Z", "-Z")
    with pytest.raises(LeopolError, match="nadir axis must be one of"):
        model_to_body_matrix("W", "Y")


@pytest.mark.parametrize("mode", ["nadir", "sun_pointing"])
def test_enu_world_matches_the_look_angles(mode: str) -> None:
    """In the ENU world the camera sits toward the observer: -k_v is the satellite's az/el
    direction from the site, and the Sun direction is the Sun's az/el (to its parallax)."""
    g = pass_geometry(ISS, SITE, TIMES, attitude=mode)
    p = scene_placement(g, SAMPLE_C, "enu")
    np.testing.assert_allclose(-p.view_direction, _enu_unit(g.az_deg, g.el_deg), atol=1e-9)
    # satellite->Sun vs site->Sun differ by the parallax r/AU <= 2e-5 rad at this range
    np.testing.assert_allclose(p.sun_direction, _enu_unit(g.sun_az_deg, g.sun_el_deg),
                               atol=2e-5)
    np.testing.assert_allclose(p.up_world, np.broadcast_to([0, 0, 1], p.up_world.shape),
                               atol=1e-12)
    # alt-az camera: image right horizontal, image up toward the zenith
    x, y, z = (p.camera_rotation[..., i] for i in range(3))
    np.testing.assert_allclose(z, p.view_direction, atol=1e-12)
    np.testing.assert_allclose(x[:, 2], 0.0, atol=1e-12)
    assert np.all(y[:, 2] > 0)
    np.testing.assert_allclose(np.linalg.det(p.camera_rotation), 1.0, atol=1e-12)


@pytest.mark.parametrize("world", ["teme", "ecef", "enu"])
def test_body_frame_directions_do_not_depend_on_the_world_frame(world: str) -> None:
    g = pass_geometry(ISS, SITE, TIMES, attitude="sun_pointing")
    p = scene_placement(g, SAMPLE_C, world)
    rot = p.satellite_rotation  # model -> world
    model_ks = np.einsum("nji,nj->ni", rot, p.sun_direction)  # world -> model: rot.T
    np.testing.assert_allclose(model_ks @ SAMPLE_C.T, g.k_s, atol=1e-12)
    model_kv = np.einsum("nji,nj->ni", rot, p.view_direction)
    np.testing.assert_allclose(model_kv @ SAMPLE_C.T, g.k_v, atol=1e-12)
    # the camera in the body frame is the same whatever the world frame
    cam_body = np.swapaxes(p.body_to_world, 1, 2) @ p.camera_rotation
    np.testing.assert_allclose(cam_body, p.camera_rotation_body, atol=1e-12)
    np.testing.assert_allclose(np.linalg.det(rot), 1.0, atol=1e-12)
    np.testing.assert_allclose(p.wing_angle_rad, np.deg2rad(g.wing_angle_deg))


def test_blender_mode_reproduces_the_objects_rotation() -> None:
    """'blender' attitude: the user's object rotation (ENU world) in, the same rotation out."""
    rng = np.random.default_rng(7)
    q, _ = np.linalg.qr(rng.normal(size=(3, 3)))
    r_obj = q * np.sign(np.linalg.det(q))
    spec = AttitudeSpec("blender", body_to_world=r_obj @ SAMPLE_C.T, world_frame="enu")
    g = pass_geometry(ISS, SITE, TIMES, attitude=spec)
    p = scene_placement(g, SAMPLE_C, "enu")
    np.testing.assert_allclose(p.satellite_rotation, np.broadcast_to(r_obj, (len(g), 3, 3)),
                               atol=1e-12)


def test_camera_rotation_fallback_and_wing_angle() -> None:
    up = np.array([0.0, 0.0, 1.0])
    r = camera_rotation(np.array([[0.0, 0.0, -1.0]]), up, np.array([0.0, 1.0, 0.0]))
    np.testing.assert_allclose(r[0], [[-1, 0, 0], [0, 1, 0], [0, 0, -1]], atol=1e-12)
    theta = np.linspace(-3.0, 3.0, 13)
    n = np.stack([-np.sin(theta), np.zeros_like(theta), -np.cos(theta)], axis=-1)
    np.testing.assert_allclose(wing_angle_of_normal(n), theta, atol=1e-12)
