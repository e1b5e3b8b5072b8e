"""Attitude modes and the body-frame directions k_s, k_v of pass_geometry."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from leopol_addon.errors import LeopolError
from leopol_addon.orbit.attitude import (
    AttitudeSpec,
    lvlh_matrix,
    quaternion_to_matrix,
    wing_tracking,
)
from leopol_addon.orbit.passes import (
    Observatory,
    get_observatory,
    load_observatories,
    pass_geometry,
    time_grid,
)
from leopol_addon.orbit.tle import load_tle_file, select_tle

ROOT = Path(__file__).resolve().parents[1]
TLES = load_tle_file(ROOT / "sample_scenes" / "tles" / "leo_2024-10.tle")
ISS = select_tle(TLES, "ISS")
SITE = Observatory("Siding Spring", -31.273361, 149.061194, 1149.0)
# a visible ISS pass over Siding Spring (Sun about -11°)
TIMES = time_grid("2024-10-07T18:43:00Z", "2024-10-07T18:55:00Z", 20)


def _modes() -> list[AttitudeSpec]:
    rng = np.random.default_rng(4)
    return [AttitudeSpec("nadir"), AttitudeSpec("sun_pointing"),
            AttitudeSpec("inertial", quaternion_wxyz=tuple(rng.normal(size=4)))]


def test_lvlh_axes() -> None:
    r, v = ISS.propagate(TIMES)
    b = lvlh_matrix(r, v)
    assert np.allclose(np.swapaxes(b, 1, 2) @ b, np.eye(3), atol=1e-12)
    assert np.allclose(np.linalg.det(b), 1.0)
    x, y, z = b[..., 0], b[..., 1], b[..., 2]
    assert np.allclose(z, -r / np.linalg.norm(r, axis=1, keepdims=True))  # +Z nadir
    h = np.cross(r, v)
    assert np.allclose(y, -h / np.linalg.norm(h, axis=1, keepdims=True))  # +Y = -orbit normal
    vhat = v / np.linalg.norm(v, axis=1, keepdims=True)
    assert np.all(np.einsum("ij,ij->i", x, vhat) > 0.9999)  # +X along the velocity (e ≈ 0)


@pytest.mark.parametrize("spec", _modes(), ids=lambda s: s.mode)
def test_body_directions_are_unit_and_consistent_with_phase(spec: AttitudeSpec) -> None:
    g = pass_geometry(ISS, SITE, TIMES, attitude=spec)
    for k in (g.k_s, g.k_v, g.k_s_teme, g.k_v_teme):
        assert np.allclose(np.linalg.norm(k, axis=1), 1.0, atol=1e-12)
    cos_phase = np.cos(np.deg2rad(g.phase_angle_deg))
    assert np.allclose(np.einsum("ij,ij->i", g.k_s, g.k_v), cos_phase, atol=1e-12)
    # body components are the TEME vectors seen in the body axes
    assert np.allclose(np.einsum("nij,nj->ni", g.body_to_teme, g.k_v), g.k_v_teme, atol=1e-12)
    # k_v is the direction back to the site: the range vector reversed
    los = g.r_site_teme - g.r_sat_teme
    assert np.allclose(np.linalg.norm(los, axis=1), g.range_km, rtol=1e-12)
    # the records carry the same vectors (rounded to 1e-9)
    rec = g.records()
    assert np.allclose([r["k_s"] for r in rec], g.k_s, atol=1e-9)


def test_nadir_k_v_points_up_from_the_satellite_and_visible_flag() -> None:
    g = pass_geometry(ISS, SITE, TIMES)
    # the observer is below the satellite: k_v has a positive nadir (+Z) component
    assert np.all(g.k_v[:, 2] > 0)
    # near culmination (el ≈ 81°) the site is almost straight down
    i = int(np.argmax(g.el_deg))
    assert g.k_v[i, 2] > np.cos(np.deg2rad(15))
    assert g.visible.any()
    expected = (g.el_deg > 0) & (g.sunlit_fraction > 0) & (g.sun_el_deg < -6)
    assert np.array_equal(g.visible, expected)


def test_sun_pointing_wings_maximise_illumination() -> None:
    g = pass_geometry(ISS, SITE, TIMES, attitude="sun_pointing")
    assert g.wing_angle_deg is not None and g.k_s_wing is not None
    theta = np.deg2rad(g.wing_angle_deg)
    normal = np.stack([-np.sin(theta), np.zeros_like(theta), -np.cos(theta)], axis=1)
    cos_inc = np.einsum("ij,ij->i", normal, g.k_s)
    # the best a single Y axis can do: all of the Sun's XZ component
    assert np.allclose(cos_inc, np.hypot(g.k_s[:, 0], g.k_s[:, 2]), atol=1e-12)
    # brute force over the wing angle agrees
    grid = np.deg2rad(np.arange(-180, 180, 0.05))
    brute = -np.sin(grid)[None] * g.k_s[:, :1] - np.cos(grid)[None] * g.k_s[:, 2:]
    assert np.all(cos_inc >= brute.max(axis=1) - 1e-9)
    # in the wing frame (normal = -Z_wing) the Sun lies in the plane of the normal and the axis
    assert np.allclose(g.k_s_wing[:, 0], 0.0, atol=1e-12)
    assert np.all(g.k_s_wing[:, 2] <= 1e-12)
    # bus directions are those of nadir mode
    n = pass_geometry(ISS, SITE, TIMES, attitude="nadir")
    assert np.allclose(g.k_s, n.k_s) and n.wing_angle_deg is None
    # travel limit
    lim_theta, _ = wing_tracking(g.k_s, limit_deg=10.0)
    assert np.all(np.abs(np.rad2deg(lim_theta)) <= 10.0 + 1e-12)


def test_inertial_quaternion_convention() -> None:
    assert np.allclose(quaternion_to_matrix((1, 0, 0, 0)), np.eye(3))
    c = np.cos(np.pi / 4)
    qz = quaternion_to_matrix((c, 0, 0, c))  # +90° about z: body x -> world y
    assert np.allclose(qz @ [1, 0, 0], [0, 1, 0], atol=1e-15)
    assert np.allclose(quaternion_to_matrix((2, 0, 0, 0)), np.eye(3))  # normalised
    g = pass_geometry(ISS, SITE, TIMES[:3], attitude=AttitudeSpec("inertial", (1, 0, 0, 0)))
    assert np.allclose(g.k_s, g.k_s_teme)  # identity: body = TEME
    for bad in ((0, 0, 0, 0), (1, 2, 3), (np.nan, 0, 0, 1)):
        with pytest.raises(LeopolError, match="quaternion"):
            AttitudeSpec("inertial", bad)  # type: ignore[arg-type]


def test_blender_mode_reproduces_nadir_in_each_world_frame() -> None:
    n = pass_geometry(ISS, SITE, TIMES)
    lvlh = n.body_to_teme
    worlds = {
        "teme": lvlh,
        "ecef": n.teme_to_ecef @ lvlh,
        "enu": SITE.enu() @ n.teme_to_ecef @ lvlh,
    }
    for frame, body_to_world in worlds.items():
        spec = AttitudeSpec("blender", body_to_world=body_to_world, world_frame=frame)
        g = pass_geometry(ISS, SITE, TIMES, attitude=spec)
        assert np.allclose(g.k_s, n.k_s, atol=1e-12), frame
        assert np.allclose(g.k_v, n.k_v, atol=1e-12), frame
    # one fixed matrix for all epochs is accepted too
    one = AttitudeSpec("blender", body_to_world=np.eye(3), world_frame="teme")
    assert np.allclose(pass_geometry(ISS, SITE, TIMES, attitude=one).k_s, n.k_s_teme)


def test_bad_attitudes_raise() -> None:
    with pytest.raises(LeopolError, match="attitude must be one of"):
        AttitudeSpec("tumbling")
    with pytest.raises(LeopolError, match="needs a quaternion"):
        AttitudeSpec("inertial")
    with pytest.raises(LeopolError, match="proper rotations"):
        AttitudeSpec("blender", body_to_world=2 * np.eye(3))
    with pytest.raises(LeopolError, match="world_frame"):
        AttitudeSpec("blender", body_to_world=np.eye(3), world_frame="icrf")
    spec = AttitudeSpec("blender", body_to_world=np.tile(np.eye(3), (4, 1, 1)))
    with pytest.raises(LeopolError, match="4 matrices for"):
        pass_geometry(ISS, SITE, TIMES, attitude=spec)


def test_observatory_presets_and_validation() -> None:
    table = load_observatories()
    assert {"greenwich", "paranal", "xinglong", "siding spring", "subaru"} <= set(table)
    assert get_observatory("BAO") == get_observatory("xinglong")
    assert get_observatory("Paranal").height_m == 2669.0
    with pytest.raises(LeopolError, match="unknown observatory 'Atlantis'.*Greenwich"):
        get_observatory("Atlantis")
    with pytest.raises(LeopolError, match="lat_deg must be in"):
        Observatory("x", 91.0, 0.0, 0.0)
    assert Observatory("x", 0.0, 350.0, 0.0).lon_deg == pytest.approx(-10.0)


def test_observatory_presets_ship_with_the_core() -> None:
    """The presets file is inside leopol_addon/ and no manifest exclude pattern drops it, so
    an installed add-on (extension or legacy zip) has the presets."""
    import fnmatch
    import tomllib
    from pathlib import Path

    from leopol_addon.orbit.passes import OBSERVATORIES_FILE

    root = Path(__file__).resolve().parents[1]
    core = root / "leopol_addon"
    assert OBSERVATORIES_FILE.is_file() and OBSERVATORIES_FILE.is_relative_to(core)
    rel = "/" + OBSERVATORIES_FILE.relative_to(root).as_posix()
    manifest = tomllib.loads((root / "blender_manifest.toml").read_text(encoding="utf-8"))
    parts = rel.strip("/").split("/")
    for pattern in manifest["build"]["paths_exclude_pattern"]:  # gitignore-style patterns
        if pattern.startswith("/"):
            assert not fnmatch.fnmatch(parts[0] + "/", pattern.lstrip("/")), pattern
        else:
            assert not any(fnmatch.fnmatch(p, pattern.rstrip("/")) for p in parts), pattern
