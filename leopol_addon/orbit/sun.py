"""The Sun: apparent geocentric position (no ephemeris file), Earth's shadow, twilight, phase.

Solar theory: J. Meeus, *Astronomical Algorithms*, 2nd ed. (1998), ch. 25, the method of
"lower accuracy" (geometric mean longitude, mean anomaly, equation of the centre, eccentricity
of Earth's orbit; Meeus gives its accuracy as 0.01° in longitude), completed with the
abridged nutation of ch. 22 (Δψ to 0.5", Δε to 0.1"), the true obliquity, and the annual
aberration -20.4898"/R (ch. 25). The Sun's ecliptic latitude (< 1.2") is neglected. The result
is the *apparent* direction (light time and annual aberration included, as an observer on or
near Earth sees it), referred to the true equator and true equinox of date (TOD). Against
ERFA (``epv00`` + light time + ``ab`` aberration + IAU 2006/2000A ``pnm06a``) at 1500 random
dates of 1990-2050 the direction error is at most 0.0096° (rms 0.0037°), see
tests/test_orbit_sun.py. The distance is good to ~1e-4 AU (only used for the Sun's
apparent radius and the satellite-to-Sun parallax).

Frames: :func:`sun_position_teme` rotates TOD to TEME by the equation of the equinoxes
(``r_TEME = R3(EqEq) r_TOD``, EqEq = Δψ cos ε + 0.00264" sin Ω + 0.000063" sin 2Ω, the IAU 1994
form used with GMST 1982), so the Sun and SGP4's satellite share one frame, and
``R3(GMST) r_TEME = R3(GAST) r_TOD`` puts the Sun into ECEF consistently.

Shadow: the conical (penumbra + umbra) model of Montenbruck & Gill, *Satellite Orbits* (2000),
§3.4.2: the visible fraction of the solar disc is one minus the overlap of the Sun's disc
(angular radius ``a``) and the Earth's (``b``) seen from the satellite, with the planar
disc-overlap area. Here the Earth's limb is given its true curvature on the sky (a small
circle of angular radius ``b`` has geodesic radius of curvature tan b, which the planar formula
would take as ``b``), and the WGS84 oblateness is handled by scaling z by a/b (the ellipsoid
becomes a sphere; straight rays stay straight) with the Sun's angular radius measured along
the limb normal in the scaled sky. Against ray sampling of the solar disc (801² rays) the
fraction agrees to ~3e-5 for the sphere and the ellipsoid (tests/test_orbit_sun.py asserts
5e-4 with 501² rays). The atmosphere (refraction and absorption, which make the real shadow
~1-2 % larger) is neglected unless ``atmosphere_km`` is given.
"""

from __future__ import annotations

import numpy as np

from .frames import WGS84_A_KM, WGS84_B_KM
from .timescales import Epochs

__all__ = [
    "AU_KM",
    "SUN_RADIUS_KM",
    "TWILIGHT_LIMITS_DEG",
    "equation_of_equinoxes",
    "nutation_low",
    "phase_angle",
    "sun_position_teme",
    "sun_position_tod",
    "sunlit_fraction",
    "twilight",
]

#: Astronomical unit (IAU 2012), km.
AU_KM = 149_597_870.7
#: Nominal solar radius (IAU 2015 Resolution B3), km.
SUN_RADIUS_KM = 695_700.0
#: Sun elevation limits (deg) of day / civil / nautical / astronomical twilight / night.
#: "day" is Sun's upper limb above the horizon with standard refraction (-0.833°).
TWILIGHT_LIMITS_DEG = (("day", -0.833), ("civil", -6.0), ("nautical", -12.0),
                       ("astronomical", -18.0))

_DEG = np.pi / 180.0
_ARCSEC = _DEG / 3600.0


def nutation_low(t_tt: np.ndarray) -> tuple[np.ndarray, np.ndarray, np.ndarray, np.ndarray]:
    """Abridged IAU 1980 nutation (Meeus ch. 22): ``(Δψ, Δε, ε_mean, Ω)`` in radians.

    ``t_tt``: Julian centuries of TT since J2000.0. Accuracy 0.5" in Δψ, 0.1" in Δε.
    """
    t = np.asarray(t_tt, dtype=float)
    om = (125.04452 - 1934.136261 * t + 0.0020708 * t * t + t**3 / 450000.0) * _DEG
    ls = (280.4665 + 36000.7698 * t) * _DEG  # mean longitude of the Sun
    lm = (218.3165 + 481267.8813 * t) * _DEG  # mean longitude of the Moon
    dpsi = (-17.20 * np.sin(om) - 1.32 * np.sin(2 * ls) - 0.23 * np.sin(2 * lm)
            + 0.21 * np.sin(2 * om)) * _ARCSEC
    deps = (9.20 * np.cos(om) + 0.57 * np.cos(2 * ls) + 0.10 * np.cos(2 * lm)
            - 0.09 * np.cos(2 * om)) * _ARCSEC
    eps0 = (84381.448 - 46.8150 * t - 0.00059 * t * t + 0.001813 * t**3) * _ARCSEC
    return dpsi, deps, eps0, om


def equation_of_equinoxes(t_tt: np.ndarray) -> np.ndarray:
    """GAST - GMST (rad), IAU 1994 form with the abridged nutation (|error| < 0.5")."""
    dpsi, deps, eps0, om = nutation_low(t_tt)
    return dpsi * np.cos(eps0 + deps) + (0.00264 * np.sin(om) + 0.000063 * np.sin(2 * om)) * _ARCSEC


def sun_position_tod(epochs: Epochs) -> np.ndarray:
    """Apparent geocentric Sun (N, 3) km, true equator and equinox of date (Meeus ch. 25)."""
    t = epochs.centuries_tt()
    l0 = 280.46646 + (36000.76983 + 0.0003032 * t) * t
    m = (357.52911 + (35999.05029 - 0.0001537 * t) * t) * _DEG
    e = 0.016708634 - (0.000042037 + 0.0000001267 * t) * t
    c = ((1.914602 - (0.004817 + 0.000014 * t) * t) * np.sin(m)
         + (0.019993 - 0.000101 * t) * np.sin(2 * m) + 0.000289 * np.sin(3 * m))
    true_lon = (l0 + c) * _DEG
    nu = m + c * _DEG
    r_au = 1.000001018 * (1.0 - e * e) / (1.0 + e * np.cos(nu))
    dpsi, deps, eps0, _ = nutation_low(t)
    lam = true_lon + dpsi - 20.4898 * _ARCSEC / r_au
    eps = eps0 + deps
    r = r_au * AU_KM
    return np.stack([r * np.cos(lam), r * np.sin(lam) * np.cos(eps),
                     r * np.sin(lam) * np.sin(eps)], axis=-1)


def sun_position_teme(epochs: Epochs) -> np.ndarray:
    """Apparent geocentric Sun (N, 3) km in TEME (the SGP4 frame), see the module docstring."""
    r = sun_position_tod(epochs)
    q = equation_of_equinoxes(epochs.centuries_tt())
    c, s = np.cos(q), np.sin(q)
    return np.stack([c * r[:, 0] + s * r[:, 1], -s * r[:, 0] + c * r[:, 1], r[:, 2]], axis=-1)


def _unit3(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _disc_overlap(a: np.ndarray, b: np.ndarray, c: np.ndarray) -> np.ndarray:
    """Overlap area of planar discs of radii a, b with centre distance c (all >= 0)."""
    a, b, c = np.broadcast_arrays(a, b, c)
    out = np.zeros(a.shape)
    inner = c <= np.abs(a - b)
    out[inner] = np.pi * np.minimum(a, b)[inner] ** 2
    part = (c < a + b) & ~inner
    ap, bp, cp = a[part], b[part], c[part]
    x = (cp * cp + ap * ap - bp * bp) / (2.0 * cp)
    y = np.sqrt(np.clip(ap * ap - x * x, 0.0, None))
    out[part] = (ap * ap * np.arccos(np.clip(x / ap, -1.0, 1.0))
                 + bp * bp * np.arccos(np.clip((cp - x) / bp, -1.0, 1.0)) - cp * y)
    return out


def sunlit_fraction(r_sat_km: np.ndarray, r_sun_km: np.ndarray, *, oblate: bool = True,
                    atmosphere_km: float = 0.0) -> np.ndarray:
    """Fraction of the solar disc visible from the satellite, in [0, 1] (1 sunlit, 0 umbra).

    ``r_sat_km``, ``r_sun_km``: geocentric positions (N, 3) km in one frame whose z-axis is
    Earth's rotation axis (TEME or ECEF). ``oblate`` uses the WGS84 ellipsoid (else a sphere of
    the equatorial radius); ``atmosphere_km`` thickens the occulting body.
    """
    r = np.array(r_sat_km, dtype=float, copy=True)
    s = np.array(r_sun_km, dtype=float, copy=True)
    re = WGS84_A_KM + atmosphere_km
    a = np.arcsin(np.clip(SUN_RADIUS_KM / np.linalg.norm(s - r, axis=-1), 0.0, 1.0))
    if oblate:
        # Scale z by a/b: the ellipsoid becomes a sphere and straight rays stay straight. The
        # sky is stretched anisotropically by up to 0.34 %; the Sun's angular radius is taken
        # along the limb normal (the direction that decides the occulted fraction).
        k = re / (WGS84_B_KM + atmosphere_km)
        scale = np.array([1.0, 1.0, k])
        w = _unit3(s - r)
        m = -r - np.einsum("...i,...i->...", -r, w)[..., None] * w  # toward Earth's centre
        mn = np.linalg.norm(m, axis=-1, keepdims=True)
        m = np.where(mn > 0, m / np.where(mn > 0, mn, 1.0), 0.0)
        sw, sm = w * scale, m * scale
        swn = np.linalg.norm(sw, axis=-1)
        wp = sw / swn[..., None]
        perp = sm - np.einsum("...i,...i->...", sm, wp)[..., None] * wp
        stretch = np.linalg.norm(perp, axis=-1) / swn
        a = a * np.where(mn[..., 0] > 0, stretch, 1.0 / swn)
        r = r * scale
        s = s * scale
    d = s - r
    dn = np.linalg.norm(d, axis=-1)
    rn = np.linalg.norm(r, axis=-1)
    b = np.arcsin(np.clip(re / rn, 0.0, 1.0 - 1e-15))             # Earth's angular radius
    cosc = -np.einsum("...i,...i->...", r, d) / (rn * dn)
    c = np.arccos(np.clip(cosc, -1.0, 1.0))                       # Sun centre - Earth centre
    # Planar overlap with the limb's true curvature: radius tan b, same limb distance c - b.
    big_b = np.tan(b)
    big_c = np.maximum(big_b + (c - b), 0.0)
    frac = 1.0 - _disc_overlap(a, big_b, big_c) / (np.pi * a * a)
    frac = np.where(big_c <= big_b - a, 0.0, frac)  # umbra: exactly 0, not 1 - (1 ± ulp)
    return np.clip(frac, 0.0, 1.0)


def twilight(sun_el_deg: np.ndarray) -> np.ndarray:
    """Classify the observer's Sun elevation (deg): 'day', 'civil', 'nautical',
    'astronomical' (twilights, lower limits -6°, -12°, -18°) or 'night'."""
    el = np.asarray(sun_el_deg, dtype=float)
    out = np.full(el.shape, "night", dtype=object)
    for name, limit in reversed(TWILIGHT_LIMITS_DEG):
        out[el >= limit] = name
    return out


def phase_angle(k_s: np.ndarray, k_v: np.ndarray) -> np.ndarray:
    """Angle Sun-satellite-observer (rad) between unit vectors ``k_s`` and ``k_v`` (..., 3);
    0 = full phase (Sun behind the observer), π = the satellite is seen against the Sun."""
    cross = np.linalg.norm(np.cross(k_s, k_v), axis=-1)
    return np.arctan2(cross, np.einsum("...i,...i->...", k_s, k_v))
