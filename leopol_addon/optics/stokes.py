"""Stokes-vector helpers (physics.md §6): DOP (= DoLP, the paper's Eq. 6), DoCP, AoP, and the
four-polarizer relations. Stokes arrays have the components on the last axis (..., 4).

Where ``S0 <= threshold`` (background or unlit) DOP and DoCP are 0 and AoP is NaN; AoP is also
NaN where the light is unpolarized (``S1 = S2 = 0``), since no angle exists there. Values are
not clipped: DOP from noisy measured images can exceed 1 and is reported as it is.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

#: Polarizer angles of the four-image scheme, degrees from image right toward image up.
POLARIZER_ANGLES_DEG = (0.0, 45.0, 90.0, 135.0)


def _split(stokes: ArrayLike) -> tuple[NDArray, ...]:
    s = np.asarray(stokes, dtype=float)
    if s.shape[-1:] != (4,):
        raise ValueError(f"Stokes arrays need a last axis of length 4 (got shape {s.shape})")
    return s[..., 0], s[..., 1], s[..., 2], s[..., 3]


def dolp(stokes: ArrayLike, threshold: float = 0.0) -> NDArray[np.float64]:
    """Degree of linear polarization sqrt(S1² + S2²)/S0; 0 where S0 <= threshold."""
    s0, s1, s2, _ = _split(stokes)
    lit = s0 > threshold
    return np.where(lit, np.hypot(s1, s2) / np.where(lit, s0, 1.0), 0.0)


#: The paper's "DOP" (Eq. 6) is the degree of linear polarization.
dop = dolp


def docp(stokes: ArrayLike, threshold: float = 0.0) -> NDArray[np.float64]:
    """Degree of circular polarization |S3|/S0; 0 where S0 <= threshold."""
    s0, _, _, s3 = _split(stokes)
    lit = s0 > threshold
    return np.where(lit, np.abs(s3) / np.where(lit, s0, 1.0), 0.0)


def aop_deg(stokes: ArrayLike, threshold: float = 0.0,
            unpolarized_tol: float = 1e-12) -> NDArray[np.float64]:
    """Angle of polarization ½ atan2(S2, S1) in degrees, in (-90, 90], counter-clockwise from
    the basis x axis toward y. NaN where S0 <= threshold or sqrt(S1²+S2²) <= tol·S0."""
    s0, s1, s2, _ = _split(stokes)
    ang = 0.5 * np.degrees(np.arctan2(s2, s1))
    ang = np.where(ang <= -90.0, ang + 180.0, ang)
    defined = (s0 > threshold) & (np.hypot(s1, s2) > unpolarized_tol * np.abs(s0))
    return np.where(defined, ang, np.nan)


def polarizer_image(stokes: ArrayLike, angle_deg: float) -> NDArray[np.float64]:
    """Intensity behind an ideal linear polarizer at ``angle_deg``:
    ``I = ½ (S0 + S1 cos 2θ + S2 sin 2θ)``."""
    s0, s1, s2, _ = _split(stokes)
    t = np.radians(angle_deg)
    return 0.5 * (s0 + s1 * np.cos(2 * t) + s2 * np.sin(2 * t))


def polarizer_images(stokes: ArrayLike) -> dict[float, NDArray[np.float64]]:
    """The four images I0, I45, I90, I135 keyed by angle in degrees."""
    return {a: polarizer_image(stokes, a) for a in POLARIZER_ANGLES_DEG}


def stokes_from_polarizers(i0: ArrayLike, i45: ArrayLike, i90: ArrayLike,
                           i135: ArrayLike) -> NDArray[np.float64]:
    """Linear Stokes (..., 4) from four polarizer images (S3 = 0: not measurable this way):
    ``S0 = ½ (I0 + I45 + I90 + I135)``, ``S1 = I0 - I90``, ``S2 = I45 - I135``."""
    i0, i45, i90, i135 = np.broadcast_arrays(*(np.asarray(x, dtype=float)
                                               for x in (i0, i45, i90, i135)))
    return np.stack([0.5 * (i0 + i45 + i90 + i135), i0 - i90, i45 - i135, np.zeros_like(i0)],
                    axis=-1)
