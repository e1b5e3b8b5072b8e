"""Reference frames: TEME -> ECEF, WGS84 geodetic <-> ECEF, topocentric ENU/SEZ, look angles.

Frames (all right-handed, positions in km, velocities in km/s):

- **TEME** - True Equator, Mean Equinox of date: the output frame of SGP4 (AIAA 2006-6753
  App. C). z = true celestial pole of date, x = the *mean* equinox measured along the true
  equator, so TEME differs from true-of-date (TOD) by the equation of the equinoxes.
- **PEF / ECEF** - Earth fixed. ``r_PEF = R3(θ_GMST82) r_TEME`` with GMST from the IAU 1982
  expression evaluated in UT1 (Vallado, *Fundamentals of Astrodynamics*, 4th ed., Eq. 3-45 and
  Alg. "TEME to PEF"); ``v_PEF = R3(θ) v_TEME - ω × r_PEF``. Polar motion (xp, yp, ~0.3",
  ≤ 10 m at LEO radius) is optional and zero by default, so "ECEF" here is PEF unless
  ``xp_arcsec``/``yp_arcsec`` are given: then ``r_ITRF = R1(-yp) R2(-xp) r_PEF``. Observatory
  coordinates are used as given in the same Earth-fixed frame.
- **ENU** - topocentric East, North, Up at a geodetic site; **SEZ** - South, East, Zenith.
  Azimuth is measured from north through east (0°..360°), elevation above the ellipsoid's
  tangent plane (geometric, no refraction).

Relation to the paper (seed, Section V):

- Eq. 11 is :func:`geodetic_to_ecef` (N = a/sqrt(1 - e² sin²B), e = WGS84 first eccentricity).
- Eq. 12, ``R = Rz(L) · Ry(90°-B) · P`` with ``P = [[0,-1,0],[1,0,0],[0,0,1]]``, is the matrix
  whose *columns* are the local axes written in ECEF. ``Rz(L) · Ry(90°-B)`` alone has
  columns (South, East, Up), i.e. it is the SEZ -> ECEF rotation (``sez_matrix(...).T``);
  the extra factor ``P`` (a +90° turn about the local vertical) swaps the first two axes so
  that R's columns become (East, North, Up). Hence ``R = enu_matrix(lat, lon).T`` exactly
  (see :func:`paper_R`) and ``R⁻¹ = Rᵀ`` maps ECEF components to ENU components.
- Eq. 10 applies ``R⁻¹`` to ``X_SG - X_MG`` (observatory minus satellite): that is the vector
  from the satellite to the observer, i.e. ``-ρ`` and the direction of ``k_v`` (physics.md §1);
  the topocentric position of the satellite used for azimuth/elevation here is
  ``ρ = R⁻¹ (X_MG - X_SG)``, the same equation with the opposite sign.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

__all__ = [
    "WGS84_A_KM",
    "WGS84_B_KM",
    "WGS84_E2",
    "WGS84_F",
    "TopocentricLook",
    "ecef_to_geodetic",
    "ecef_to_teme",
    "enu_matrix",
    "geodetic_to_ecef",
    "gmst82",
    "paper_R",
    "sez_matrix",
    "teme_to_ecef",
    "teme_to_ecef_matrix",
    "topocentric",
]

#: WGS84 semi-major axis (km), flattening, first eccentricity squared, semi-minor axis (km).
WGS84_A_KM = 6378.137
WGS84_F = 1.0 / 298.257223563
WGS84_E2 = WGS84_F * (2.0 - WGS84_F)
WGS84_B_KM = WGS84_A_KM * (1.0 - WGS84_F)

_TAU = 2.0 * np.pi
_ARCSEC = np.pi / (180.0 * 3600.0)


# --------------------------------------------------------------------------- rotations
def _r1(angle: np.ndarray) -> np.ndarray:
    """Passive rotation about x by ``angle`` (rad): (..., 3, 3)."""
    c, s = np.cos(angle), np.sin(angle)
    o, z = np.ones_like(c), np.zeros_like(c)
    return np.stack([np.stack([o, z, z], -1), np.stack([z, c, s], -1),
                     np.stack([z, -s, c], -1)], -2)


def _r2(angle: np.ndarray) -> np.ndarray:
    """Passive rotation about y by ``angle`` (rad): (..., 3, 3)."""
    c, s = np.cos(angle), np.sin(angle)
    o, z = np.ones_like(c), np.zeros_like(c)
    return np.stack([np.stack([c, z, -s], -1), np.stack([z, o, z], -1),
                     np.stack([s, z, c], -1)], -2)


def _r3(angle: np.ndarray) -> np.ndarray:
    """Passive rotation about z by ``angle`` (rad): (..., 3, 3); ``R3(θ) r`` lowers longitude."""
    c, s = np.cos(angle), np.sin(angle)
    o, z = np.ones_like(c), np.zeros_like(c)
    return np.stack([np.stack([c, s, z], -1), np.stack([-s, c, z], -1),
                     np.stack([z, z, o], -1)], -2)


def _mv(m: np.ndarray, v: np.ndarray) -> np.ndarray:
    """Matrix (..., 3, 3) times vector (..., 3)."""
    return np.einsum("...ij,...j->...i", m, v)


# --------------------------------------------------------------------------- sidereal time
def gmst82(jd_ut1: tuple[np.ndarray, np.ndarray]) -> tuple[np.ndarray, np.ndarray]:
    """Greenwich mean sidereal time, IAU 1982 (Vallado Eq. 3-45), and its rate.

    ``jd_ut1`` is a two-part Julian date in UT1 (days). Returns ``(θ, θ̇)``: θ in radians in
    [0, 2π), θ̇ in rad per UT1 second. This is the angle between the TEME x-axis (mean equinox)
    and the Greenwich meridian.
    """
    whole, frac = (np.asarray(p, dtype=float) for p in jd_ut1)
    t = ((whole - 2451545.0) + frac) / 36525.0
    g = 67310.54841 + (8640184.812866 + (0.093104 - 6.2e-6 * t) * t) * t  # s, minus 36525 d·T
    theta = _TAU * np.mod(np.mod(whole, 1.0) + frac + g / 86400.0, 1.0)
    dg = 8640184.812866 + (2.0 * 0.093104 - 3.0 * 6.2e-6 * t) * t
    theta_dot = _TAU / 86400.0 * (1.0 + dg / (86400.0 * 36525.0))
    return theta, theta_dot


def teme_to_ecef_matrix(theta: np.ndarray, xp_arcsec: float = 0.0,
                        yp_arcsec: float = 0.0) -> np.ndarray:
    """Rotation matrices (N, 3, 3) with ``r_ECEF = M @ r_TEME`` for GMST angles ``theta`` (rad).

    Polar motion ``xp, yp`` in arcseconds (IERS Bulletin A); zero gives PEF.
    """
    m = _r3(np.asarray(theta, dtype=float))
    if xp_arcsec or yp_arcsec:
        w = _r1(np.asarray(-yp_arcsec * _ARCSEC)) @ _r2(np.asarray(-xp_arcsec * _ARCSEC))
        m = w @ m
    return m


def teme_to_ecef(r_teme: np.ndarray, v_teme: np.ndarray | None,
                 jd_ut1: tuple[np.ndarray, np.ndarray], xp_arcsec: float = 0.0,
                 yp_arcsec: float = 0.0) -> tuple[np.ndarray, np.ndarray | None]:
    """TEME position (N, 3) km and velocity (N, 3) km/s -> Earth-fixed (PEF/ITRF) at UT1 dates.

    The velocity gains ``-ω × r`` (Earth rotation, ω = dθ_GMST/dt); pass ``v_teme=None`` for
    a position only (e.g. the Sun).
    """
    theta, theta_dot = gmst82(jd_ut1)
    r_pef = _mv(_r3(theta), np.asarray(r_teme, dtype=float))
    v_pef = None
    if v_teme is not None:
        v_pef = _mv(_r3(theta), np.asarray(v_teme, dtype=float))
        omega = np.zeros_like(r_pef)
        omega[..., 2] = theta_dot
        v_pef = v_pef - np.cross(omega, r_pef)
    if xp_arcsec or yp_arcsec:
        w = _r1(np.asarray(-yp_arcsec * _ARCSEC)) @ _r2(np.asarray(-xp_arcsec * _ARCSEC))
        r_pef = _mv(w, r_pef)
        v_pef = None if v_pef is None else _mv(w, v_pef)
    return r_pef, v_pef


def ecef_to_teme(r_ecef: np.ndarray, jd_ut1: tuple[np.ndarray, np.ndarray],
                 xp_arcsec: float = 0.0, yp_arcsec: float = 0.0) -> np.ndarray:
    """Earth-fixed position(s) (N, 3) or (3,) km -> TEME (N, 3) at the UT1 dates."""
    theta, _ = gmst82(jd_ut1)
    m = teme_to_ecef_matrix(theta, xp_arcsec, yp_arcsec)
    return np.einsum("...ji,...j->...i", m, np.broadcast_to(r_ecef, m.shape[:-1]))


# --------------------------------------------------------------------------- geodesy
def geodetic_to_ecef(lat_rad: np.ndarray | float, lon_rad: np.ndarray | float,
                     h_km: np.ndarray | float) -> np.ndarray:
    """WGS84 geodetic latitude B, longitude L (rad, east +) and height H (km) -> ECEF (..., 3) km.

    The paper's Eq. 11: X = (N+H) cos B cos L, Y = (N+H) cos B sin L, Z = (N(1-e²)+H) sin B.
    """
    lat, lon, h = np.broadcast_arrays(*(np.asarray(x, dtype=float)
                                        for x in (lat_rad, lon_rad, h_km)))
    sl = np.sin(lat)
    n = WGS84_A_KM / np.sqrt(1.0 - WGS84_E2 * sl * sl)
    return np.stack([(n + h) * np.cos(lat) * np.cos(lon), (n + h) * np.cos(lat) * np.sin(lon),
                     (n * (1.0 - WGS84_E2) + h) * sl], axis=-1)


def ecef_to_geodetic(r_ecef: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """ECEF (..., 3) km -> WGS84 (lat rad, lon rad in (-π, π], h km); iterative, < 1 µm.

    Uses ``tan φ = (z + e² N sin φ)/p`` and ``h = p cos φ + z sin φ - a²/N``, stable at the
    poles and the equator.
    """
    r = np.asarray(r_ecef, dtype=float)
    x, y, z = r[..., 0], r[..., 1], r[..., 2]
    p = np.hypot(x, y)
    lon = np.arctan2(y, x)
    lat = np.arctan2(z, p * (1.0 - WGS84_E2))
    for _ in range(8):
        sl = np.sin(lat)
        n = WGS84_A_KM / np.sqrt(1.0 - WGS84_E2 * sl * sl)
        lat = np.arctan2(z + WGS84_E2 * n * sl, p)
    sl, cl = np.sin(lat), np.cos(lat)
    n = WGS84_A_KM / np.sqrt(1.0 - WGS84_E2 * sl * sl)
    h = p * cl + z * sl - WGS84_A_KM * WGS84_A_KM / n
    return lat, lon, h


def enu_matrix(lat_rad: float, lon_rad: float) -> np.ndarray:
    """(3, 3) matrix whose rows are the East, North, Up unit vectors in ECEF at a geodetic site.

    ``enu = enu_matrix(B, L) @ ecef_vector``; equals the paper's ``R⁻¹`` of Eq. 12.
    """
    sb, cb, sl, cl = np.sin(lat_rad), np.cos(lat_rad), np.sin(lon_rad), np.cos(lon_rad)
    return np.array([[-sl, cl, 0.0], [-sb * cl, -sb * sl, cb], [cb * cl, cb * sl, sb]])


def sez_matrix(lat_rad: float, lon_rad: float) -> np.ndarray:
    """(3, 3) rows = South, East, Zenith unit vectors in ECEF (Vallado's SEZ frame)."""
    e, n, u = enu_matrix(lat_rad, lon_rad)
    return np.array([-n, e, u])


def paper_R(lat_rad: float, lon_rad: float) -> np.ndarray:
    """The paper's Eq. 12 as printed: ``Rz(L) · Ry(90°-B) · P`` (columns = E, N, U in ECEF)."""
    cl, sl = np.cos(lon_rad), np.sin(lon_rad)
    c, s = np.cos(np.pi / 2 - lat_rad), np.sin(np.pi / 2 - lat_rad)
    rz = np.array([[cl, -sl, 0.0], [sl, cl, 0.0], [0.0, 0.0, 1.0]])
    ry = np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])
    p = np.array([[0.0, -1.0, 0.0], [1.0, 0.0, 0.0], [0.0, 0.0, 1.0]])
    return rz @ ry @ p


# --------------------------------------------------------------------------- look angles
@dataclass(frozen=True)
class TopocentricLook:
    """Look angles of targets from a site (arrays over time).

    ``az`` from north through east and ``el`` in radians, ``range_km``, ``range_rate_km_s``
    (positive = receding; NaN when no velocity was given) and ``enu_km`` (N, 3), the target's
    topocentric ENU position.
    """

    az: np.ndarray
    el: np.ndarray
    range_km: np.ndarray
    range_rate_km_s: np.ndarray
    enu_km: np.ndarray


def topocentric(r_ecef: np.ndarray, v_ecef: np.ndarray | None, site_ecef: np.ndarray,
                lat_rad: float, lon_rad: float) -> TopocentricLook:
    """Azimuth, elevation, range and range rate of Earth-fixed target(s) from a fixed site.

    ``r_ecef`` (N, 3) km, ``v_ecef`` (N, 3) km/s in the same Earth-fixed frame (or None),
    ``site_ecef`` (3,) km from :func:`geodetic_to_ecef` at the site's (lat, lon).
    """
    rho = np.asarray(r_ecef, dtype=float) - np.asarray(site_ecef, dtype=float)
    enu = rho @ enu_matrix(lat_rad, lon_rad).T
    rng = np.linalg.norm(rho, axis=-1)
    az = np.mod(np.arctan2(enu[..., 0], enu[..., 1]), _TAU)
    el = np.arctan2(enu[..., 2], np.hypot(enu[..., 0], enu[..., 1]))
    if v_ecef is None:
        rate = np.full_like(rng, np.nan)
    else:
        rate = np.einsum("...i,...i->...", rho, np.asarray(v_ecef, dtype=float)) / rng
    return TopocentricLook(az, el, rng, rate, enu)
