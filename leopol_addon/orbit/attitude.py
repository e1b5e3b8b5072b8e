"""Attitude modes: the satellite's body frame per epoch, and directions in that frame.

A body frame is given as ``body_to_teme`` (N, 3, 3): its *columns* are the body X, Y, Z axes
written in TEME, so ``v_teme = B @ v_body`` and ``v_body = B.T @ v_teme`` (:func:`to_body`).

Modes (:data:`ATTITUDE_MODES`):

- ``nadir`` - LVLH, the usual Earth-pointing frame: **+Z body toward nadir** (-r̂), **+Y body
  along the negative orbit normal** (-(r × v)/|r × v|), **+X = Y × Z**, along the velocity for
  a circular orbit (exactly along the in-plane direction perpendicular to r, the side the
  satellite moves to). r, v are TEME (inertial velocity).
- ``sun_pointing`` - the same nadir-pointing bus carrying solar-array wings whose rotation axis
  is body +Y. A wing at rotation angle θ (right-handed about +Y) has its active face normal
  ``n(θ) = Ry(θ) (0, 0, -1) = (-sin θ, 0, -cos θ)`` in body axes (θ = 0: facing zenith, away
  from Earth). The wings track the Sun as far as one axis allows: ``θ = atan2(-s_x, -s_z)``
  for the Sun direction s in body axes (optionally clamped to ±``wing_limit_deg``); the Sun
  then lies at ``asin |s_y|`` (the residual out-of-plane angle) from the wing normal.
  ``wing_to_body = Ry(θ)`` maps wing-frame vectors to body vectors.
- ``inertial`` - a fixed quaternion ``(w, x, y, z)`` (scalar first, as Blender's
  ``Quaternion``) that rotates body vectors into TEME: ``v_teme = q v_body q*``.
- ``blender`` - the caller supplies the body -> world rotation matrix per epoch, (3, 3) or
  (N, 3, 3) (e.g. ``obj.matrix_world.to_quaternion().to_matrix()`` - without scale), and says
  which frame its world is: ``"teme"``, ``"ecef"`` (Earth fixed) or ``"enu"`` (the
  observatory's East-North-Up).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from ..errors import LeopolError

__all__ = [
    "ATTITUDE_MODES",
    "WORLD_FRAMES",
    "AttitudeSpec",
    "AttitudeState",
    "attitude_state",
    "lvlh_matrix",
    "quaternion_to_matrix",
    "to_body",
    "wing_tracking",
]

ATTITUDE_MODES = ("nadir", "sun_pointing", "inertial", "blender")
WORLD_FRAMES = ("teme", "ecef", "enu")


def _unit(v: np.ndarray, what: str) -> np.ndarray:
    n = np.linalg.norm(v, axis=-1, keepdims=True)
    if np.any(n == 0.0) or not np.all(np.isfinite(n)):
        raise LeopolError(f"{what} is zero or not finite; the attitude frame is undefined")
    return v / n


def quaternion_to_matrix(q_wxyz: object) -> np.ndarray:
    """Rotation matrix (3, 3) of a quaternion (w, x, y, z), normalised first:
    ``v_world = M @ v_body``."""
    q = np.asarray(q_wxyz, dtype=float).reshape(-1)
    if q.shape != (4,) or not np.all(np.isfinite(q)):
        raise LeopolError(f"quaternion must be 4 finite numbers (w, x, y, z) (got {q_wxyz!r})")
    n = np.linalg.norm(q)
    if n < 1e-12:
        raise LeopolError(f"quaternion must be non-zero (got {q_wxyz!r})")
    w, x, y, z = q / n
    return np.array([
        [1 - 2 * (y * y + z * z), 2 * (x * y - w * z), 2 * (x * z + w * y)],
        [2 * (x * y + w * z), 1 - 2 * (x * x + z * z), 2 * (y * z - w * x)],
        [2 * (x * z - w * y), 2 * (y * z + w * x), 1 - 2 * (x * x + y * y)],
    ])


def lvlh_matrix(r_teme: np.ndarray, v_teme: np.ndarray) -> np.ndarray:
    """LVLH body frame (N, 3, 3), columns X (≈ velocity), Y (-orbit normal), Z (nadir) in TEME."""
    r = np.atleast_2d(np.asarray(r_teme, dtype=float))
    v = np.atleast_2d(np.asarray(v_teme, dtype=float))
    z = -_unit(r, "satellite position")
    y = -_unit(np.cross(r, v), "orbital angular momentum r × v")
    x = np.cross(y, z)
    return np.stack([x, y, z], axis=-1)


def to_body(body_to_teme: np.ndarray, vec_teme: np.ndarray) -> np.ndarray:
    """TEME vectors (N, 3) -> body components (N, 3) (``B.T @ v``)."""
    return np.einsum("...ji,...j->...i", body_to_teme, vec_teme)


def wing_tracking(s_body: np.ndarray, limit_deg: float = 180.0) -> tuple[np.ndarray, np.ndarray]:
    """Solar-array angle θ (rad, about body +Y) facing the Sun direction ``s_body`` (N, 3), and
    the wing_to_body rotations ``Ry(θ)`` (N, 3, 3). θ is clamped to ±``limit_deg``."""
    s = np.atleast_2d(np.asarray(s_body, dtype=float))
    theta = np.arctan2(-s[:, 0], -s[:, 2])
    lim = np.deg2rad(float(limit_deg))
    theta = np.clip(theta, -lim, lim)
    c, sn = np.cos(theta), np.sin(theta)
    o, z = np.ones_like(c), np.zeros_like(c)
    ry = np.stack([np.stack([c, z, sn], -1), np.stack([z, o, z], -1),
                   np.stack([-sn, z, c], -1)], -2)
    return theta, ry


@dataclass(frozen=True)
class AttitudeSpec:
    """How the body frame is defined (see the module docstring).

    ``mode``: one of :data:`ATTITUDE_MODES`. ``quaternion_wxyz``: for ``inertial``.
    ``body_to_world`` (3, 3) or (N, 3, 3) and ``world_frame`` (one of :data:`WORLD_FRAMES`):
    for ``blender``. ``wing_limit_deg``: travel limit of the ``sun_pointing`` wings.
    """

    mode: str = "nadir"
    quaternion_wxyz: tuple[float, float, float, float] | None = None
    body_to_world: np.ndarray | None = None
    world_frame: str = "teme"
    wing_limit_deg: float = 180.0

    def __post_init__(self) -> None:
        if self.mode not in ATTITUDE_MODES:
            raise LeopolError(f"attitude must be one of {', '.join(ATTITUDE_MODES)} "
                              f"(got {self.mode!r})")
        if self.mode == "inertial":
            if self.quaternion_wxyz is None:
                raise LeopolError("attitude 'inertial' needs a quaternion (w, x, y, z)")
            quaternion_to_matrix(self.quaternion_wxyz)
        if self.mode == "blender":
            if self.body_to_world is None:
                raise LeopolError("attitude 'blender' needs body_to_world rotation matrices")
            if self.world_frame not in WORLD_FRAMES:
                raise LeopolError(f"world_frame must be one of {', '.join(WORLD_FRAMES)} "
                                  f"(got {self.world_frame!r})")
            m = np.asarray(self.body_to_world, dtype=float)
            if m.shape[-2:] != (3, 3) or m.ndim not in (2, 3):
                raise LeopolError(f"body_to_world must have shape (3, 3) or (N, 3, 3) "
                                  f"(got {m.shape})")
            err = np.abs(np.swapaxes(m, -1, -2) @ m - np.eye(3)).max()
            if not np.isfinite(err) or err > 1e-5 or np.any(np.linalg.det(m) < 0):
                raise LeopolError("body_to_world must be proper rotations (orthonormal, det +1, "
                                  f"no scale): max |MᵀM - I| = {err:.2g}")
        if not (0.0 <= float(self.wing_limit_deg) <= 180.0):
            raise LeopolError(f"wing_limit_deg must be in [0, 180] (got {self.wing_limit_deg})")


@dataclass(frozen=True)
class AttitudeState:
    """Body frame per epoch: ``body_to_teme`` (N, 3, 3); for ``sun_pointing`` also the wing
    angle ``wing_angle`` (N,) rad and ``wing_to_body`` (N, 3, 3), else None."""

    body_to_teme: np.ndarray
    wing_angle: np.ndarray | None = None
    wing_to_body: np.ndarray | None = None


def attitude_state(spec: AttitudeSpec, r_teme: np.ndarray, v_teme: np.ndarray, *,
                   sun_teme: np.ndarray | None = None, teme_to_ecef: np.ndarray | None = None,
                   ecef_to_enu: np.ndarray | None = None) -> AttitudeState:
    """The body frame for ``spec`` at N epochs.

    ``r_teme``, ``v_teme`` (N, 3): satellite state in TEME (km, km/s). ``sun_teme`` (N, 3):
    unit vectors satellite -> Sun in TEME (needed by ``sun_pointing``). ``teme_to_ecef``
    (N, 3, 3) and ``ecef_to_enu`` (3, 3): needed by ``blender`` with an ECEF/ENU world.
    """
    r = np.atleast_2d(np.asarray(r_teme, dtype=float))
    n = r.shape[0]
    if spec.mode in ("nadir", "sun_pointing"):
        b = lvlh_matrix(r, v_teme)
        if spec.mode == "nadir":
            return AttitudeState(b)
        if sun_teme is None:
            raise LeopolError("attitude 'sun_pointing' needs the Sun direction")
        theta, ry = wing_tracking(to_body(b, sun_teme), spec.wing_limit_deg)
        return AttitudeState(b, theta, ry)
    if spec.mode == "inertial":
        m = quaternion_to_matrix(spec.quaternion_wxyz)
        return AttitudeState(np.broadcast_to(m, (n, 3, 3)).copy())
    m = np.asarray(spec.body_to_world, dtype=float)
    if m.ndim == 3 and m.shape[0] != n:
        raise LeopolError(f"body_to_world has {m.shape[0]} matrices for {n} epochs")
    m = np.broadcast_to(m, (n, 3, 3))
    if spec.world_frame == "teme":
        return AttitudeState(m.copy())
    if teme_to_ecef is None:
        raise LeopolError(f"world_frame {spec.world_frame!r} needs the TEME -> ECEF rotation")
    ecef_to_teme = np.swapaxes(np.asarray(teme_to_ecef, dtype=float), -1, -2)
    if spec.world_frame == "ecef":
        return AttitudeState(ecef_to_teme @ m)
    if ecef_to_enu is None:
        raise LeopolError("world_frame 'enu' needs the observatory's ENU matrix")
    return AttitudeState(ecef_to_teme @ np.asarray(ecef_to_enu, dtype=float).T @ m)
