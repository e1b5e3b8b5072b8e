"""Per-epoch observing geometry of a satellite from an observatory, and a pass finder.

:func:`pass_geometry` is the one entry point the Blender layer and the light-curve renderer
call: TLE + site + UTC times (+ ΔUT1, attitude) -> a :class:`PassGeometry` of arrays over the
epochs, including ``k_s`` and ``k_v`` in the satellite's body frame. The ``pass`` CLI command
prints its :meth:`PassGeometry.records`. :func:`find_passes` finds rise / culmination / set.

Observatories are :class:`Observatory` records (WGS84 geodetic, degrees and metres); named
presets live in ``leopol_addon/orbit/data/observatories.json`` (:func:`get_observatory`), inside
the core so that an installed add-on has them (``sample_scenes/`` is not packaged).
"""

from __future__ import annotations

import json
import math
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import LeopolError
from ..validate import in_range
from .attitude import AttitudeSpec, attitude_state, to_body
from .frames import (
    ecef_to_teme,
    enu_matrix,
    geodetic_to_ecef,
    gmst82,
    teme_to_ecef,
    teme_to_ecef_matrix,
    topocentric,
)
from .sun import phase_angle, sun_position_teme, sunlit_fraction, twilight
from .timescales import Epochs, as_utc_array, format_utc, parse_utc, time_grid
from .tle import DEFAULT_MAX_EPOCH_AGE_DAYS, TLE, propagate_teme

__all__ = [
    "OBSERVATORIES_FILE",
    "Observatory",
    "PassEvent",
    "PassGeometry",
    "find_passes",
    "get_observatory",
    "load_observatories",
    "pass_geometry",
    "time_grid",
]

#: The presets file, shipped with the core (``leopol_addon/orbit/data/``).
OBSERVATORIES_FILE = Path(__file__).resolve().parent / "data" / "observatories.json"
_DEG = math.pi / 180.0


@dataclass(frozen=True)
class Observatory:
    """An observing site: WGS84 geodetic latitude and longitude (deg, north and east
    positive) and height above the ellipsoid (m)."""

    name: str
    lat_deg: float
    lon_deg: float
    height_m: float = 0.0

    def __post_init__(self) -> None:
        for key, lo, hi in (("lat_deg", -90.0, 90.0), ("lon_deg", -180.0, 360.0),
                            ("height_m", -500.0, 10000.0)):
            value = getattr(self, key)
            try:
                v = float(value)
            except (TypeError, ValueError):
                raise LeopolError(f"{key} must be a number (got {value!r})") from None
            if not (lo <= v <= hi) or not math.isfinite(v):
                raise LeopolError(f"{key} must be in [{lo:g}, {hi:g}] (got {value})")
            object.__setattr__(self, key, v)
        if self.lon_deg > 180.0:
            object.__setattr__(self, "lon_deg", self.lon_deg - 360.0)

    @property
    def lat_rad(self) -> float:
        return self.lat_deg * _DEG

    @property
    def lon_rad(self) -> float:
        return self.lon_deg * _DEG

    def ecef_km(self) -> np.ndarray:
        """Earth-fixed position (3,) km (the paper's Eq. 11)."""
        return geodetic_to_ecef(self.lat_rad, self.lon_rad, self.height_m / 1000.0)

    def enu(self) -> np.ndarray:
        """(3, 3) rows = East, North, Up in ECEF (the paper's R⁻¹, Eq. 12)."""
        return enu_matrix(self.lat_rad, self.lon_rad)


def load_observatories(path: str | Path | None = None) -> dict[str, Observatory]:
    """Named presets from a JSON file (default :data:`OBSERVATORIES_FILE`), keyed by the
    lower-case name and aliases."""
    p = Path(path) if path is not None else OBSERVATORIES_FILE
    try:
        data = json.loads(p.read_text(encoding="utf-8"))
    except FileNotFoundError:
        raise LeopolError(f"observatories file {str(p)!r} does not exist") from None
    except json.JSONDecodeError as e:
        raise LeopolError(f"observatories file {str(p)!r} is not valid JSON: {e}") from None
    out: dict[str, Observatory] = {}
    for i, entry in enumerate(data.get("observatories", [])):
        try:
            obs = Observatory(entry["name"], entry["lat_deg"], entry["lon_deg"],
                              entry.get("height_m", 0.0))
        except KeyError as e:
            raise LeopolError(f"observatories file {str(p)!r} entry {i} lacks {e}") from None
        for key in [entry["name"], *entry.get("aliases", [])]:
            out[key.lower()] = obs
    return out


def get_observatory(name: str, path: str | Path | None = None) -> Observatory:
    """A preset by name or alias (case-insensitive)."""
    table = load_observatories(path)
    obs = table.get(name.strip().lower())
    if obs is None:
        names = sorted({o.name for o in table.values()})
        raise LeopolError(f"site: unknown observatory {name!r} (known: {', '.join(names)})")
    return obs


@dataclass(frozen=True)
class PassGeometry:
    """Geometry per epoch (arrays of length N; angles in degrees, distances in km).

    Look angles of the satellite from the site: ``az_deg`` (from north through east), ``el_deg``
    (geometric), ``range_km``, ``range_rate_km_s`` (positive receding). Sun at the site:
    ``sun_az_deg``, ``sun_el_deg``, ``twilight`` ('day', 'civil', 'nautical',
    'astronomical', 'night'). At the satellite: ``phase_angle_deg`` (Sun-satellite-observer),
    ``sunlit_fraction`` (visible fraction of the solar disc, 0 in umbra), ``visible``
    (el > min_el_deg, sunlit_fraction > 0 and sun_el_deg < max_sun_el_deg).

    Directions (unit vectors, (N, 3)): ``k_s`` satellite -> Sun and ``k_v`` satellite -> observer
    in the **body frame** of the attitude mode (physics.md §1); the same in TEME as
    ``k_s_teme``/``k_v_teme``. ``body_to_teme`` (N, 3, 3) has the body axes as columns.
    For ``sun_pointing``: ``wing_angle_deg`` (rotation about body +Y, see
    :mod:`.attitude`) and ``k_s_wing``/``k_v_wing`` in the wing frame; otherwise None.

    States: ``r_sat_teme``, ``v_sat_teme``, ``r_sun_teme``, ``r_site_teme`` (N, 3), and
    ``teme_to_ecef`` (N, 3, 3); ``epochs`` carries the UTC/UT1/TT dates.
    """

    site: Observatory
    satellite: str
    attitude: str
    epochs: Epochs
    az_deg: np.ndarray
    el_deg: np.ndarray
    range_km: np.ndarray
    range_rate_km_s: np.ndarray
    sun_az_deg: np.ndarray
    sun_el_deg: np.ndarray
    twilight: np.ndarray
    phase_angle_deg: np.ndarray
    sunlit_fraction: np.ndarray
    visible: np.ndarray
    k_s: np.ndarray
    k_v: np.ndarray
    k_s_teme: np.ndarray
    k_v_teme: np.ndarray
    body_to_teme: np.ndarray
    wing_angle_deg: np.ndarray | None
    k_s_wing: np.ndarray | None
    k_v_wing: np.ndarray | None
    r_sat_teme: np.ndarray
    v_sat_teme: np.ndarray
    r_sun_teme: np.ndarray
    r_site_teme: np.ndarray
    teme_to_ecef: np.ndarray

    def __len__(self) -> int:
        return len(self.epochs)

    @property
    def time(self) -> list[str]:
        """ISO 8601 UTC strings of the epochs (ms precision, ``Z``)."""
        return self.epochs.iso()

    def records(self, visible_only: bool = False) -> list[dict[str, Any]]:
        """One JSON-ready dict per epoch: ``time``, ``az_deg``, ``el_deg``, ``range_km``,
        ``range_rate_km_s``, ``sun_az_deg``, ``sun_el_deg``, ``phase_angle_deg``,
        ``sunlit_fraction``, ``twilight``, ``visible``, ``k_s``, ``k_v`` (3-lists, body
        frame) and ``wing_angle_deg`` (sun_pointing only, else null)."""
        times = self.time
        out = []
        for i in range(len(times)):
            if visible_only and not self.visible[i]:
                continue
            out.append({
                "time": times[i],
                "az_deg": round(float(self.az_deg[i]), 6),
                "el_deg": round(float(self.el_deg[i]), 6),
                "range_km": round(float(self.range_km[i]), 6),
                "range_rate_km_s": round(float(self.range_rate_km_s[i]), 9),
                "sun_az_deg": round(float(self.sun_az_deg[i]), 6),
                "sun_el_deg": round(float(self.sun_el_deg[i]), 6),
                "phase_angle_deg": round(float(self.phase_angle_deg[i]), 6),
                "sunlit_fraction": round(float(self.sunlit_fraction[i]), 6),
                "twilight": str(self.twilight[i]),
                "visible": bool(self.visible[i]),
                "k_s": [round(float(x), 9) for x in self.k_s[i]],
                "k_v": [round(float(x), 9) for x in self.k_v[i]],
                "wing_angle_deg": (None if self.wing_angle_deg is None
                                   else round(float(self.wing_angle_deg[i]), 6)),
            })
        return out


def _unit(v: np.ndarray) -> np.ndarray:
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def pass_geometry(tle: TLE, site: Observatory, times: object, *, dut1_s: float = 0.0,
                  attitude: AttitudeSpec | str = "nadir",
                  max_epoch_age_days: float | None = DEFAULT_MAX_EPOCH_AGE_DAYS,
                  min_el_deg: float = 0.0, max_sun_el_deg: float = -6.0,
                  oblate_shadow: bool = True, xp_arcsec: float = 0.0,
                  yp_arcsec: float = 0.0) -> PassGeometry:
    """Observing geometry of ``tle`` from ``site`` at UTC ``times``.

    Parameters
    ----------
    tle : a validated :class:`~.tle.TLE` (``load_tle_file`` / ``parse_tle_text`` + ``select_tle``).
    site : :class:`Observatory` (WGS84; ``get_observatory(name)`` for presets).
    times : ISO 8601 UTC strings, datetimes or a ``datetime64`` array (e.g. ``time_grid``).
    dut1_s : UT1 - UTC in seconds (IERS Bulletin A), enters GMST.
    attitude : ``"nadir"``, ``"sun_pointing"`` or an :class:`~.attitude.AttitudeSpec`
        (``inertial`` with a quaternion; ``blender`` with body -> world matrices per epoch).
    max_epoch_age_days : refuse times farther from the TLE epoch (None: no limit).
    min_el_deg, max_sun_el_deg : the ``visible`` criterion (satellite above ``min_el_deg``,
        Sun at the site below ``max_sun_el_deg``, default -6°: nautical twilight or darker).
    oblate_shadow : WGS84 ellipsoid (True) or sphere for the Earth's shadow.
    xp_arcsec, yp_arcsec : polar motion (default 0: PEF is used as the Earth-fixed frame).

    Returns a :class:`PassGeometry`. Raises LeopolError for bad input (TLE too old, SGP4
    error, bad ΔUT1, bad attitude).
    """
    in_range("min_el_deg", min_el_deg, -90.0, 90.0, "deg")
    in_range("max_sun_el_deg", max_sun_el_deg, -90.0, 90.0, "deg")
    spec = AttitudeSpec(attitude) if isinstance(attitude, str) else attitude
    epochs = Epochs(as_utc_array(times), dut1_s)
    if len(epochs) == 0:
        raise LeopolError("times: no epochs given")
    r_sat, v_sat = propagate_teme(tle, epochs.utc, max_epoch_age_days)
    m = teme_to_ecef_matrix(gmst82(epochs.jd_ut1)[0], xp_arcsec, yp_arcsec)
    r_ecef, v_ecef = teme_to_ecef(r_sat, v_sat, epochs.jd_ut1, xp_arcsec, yp_arcsec)
    site_ecef = site.ecef_km()
    look = topocentric(r_ecef, v_ecef, site_ecef, site.lat_rad, site.lon_rad)

    r_sun = sun_position_teme(epochs)
    sun_ecef, _ = teme_to_ecef(r_sun, None, epochs.jd_ut1, xp_arcsec, yp_arcsec)
    sun_look = topocentric(sun_ecef, None, site_ecef, site.lat_rad, site.lon_rad)
    r_site = ecef_to_teme(site_ecef, epochs.jd_ut1, xp_arcsec, yp_arcsec)

    k_s_teme = _unit(r_sun - r_sat)
    k_v_teme = _unit(r_site - r_sat)
    lit = sunlit_fraction(r_sat, r_sun, oblate=oblate_shadow)
    phase = np.rad2deg(phase_angle(k_s_teme, k_v_teme))
    state = attitude_state(spec, r_sat, v_sat, sun_teme=k_s_teme, teme_to_ecef=m,
                           ecef_to_enu=site.enu())
    k_s = to_body(state.body_to_teme, k_s_teme)
    k_v = to_body(state.body_to_teme, k_v_teme)
    wing_deg = k_s_wing = k_v_wing = None
    if state.wing_angle is not None and state.wing_to_body is not None:
        wing_deg = np.rad2deg(state.wing_angle)
        k_s_wing = to_body(state.wing_to_body, k_s)
        k_v_wing = to_body(state.wing_to_body, k_v)

    el_deg = np.rad2deg(look.el)
    sun_el = np.rad2deg(sun_look.el)
    visible = (el_deg > min_el_deg) & (lit > 0.0) & (sun_el < max_sun_el_deg)
    return PassGeometry(
        site=site, satellite=tle.label, attitude=spec.mode, epochs=epochs,
        az_deg=np.rad2deg(look.az), el_deg=el_deg, range_km=look.range_km,
        range_rate_km_s=look.range_rate_km_s, sun_az_deg=np.rad2deg(sun_look.az),
        sun_el_deg=sun_el, twilight=twilight(sun_el), phase_angle_deg=phase,
        sunlit_fraction=lit, visible=visible, k_s=k_s, k_v=k_v, k_s_teme=k_s_teme,
        k_v_teme=k_v_teme, body_to_teme=state.body_to_teme, wing_angle_deg=wing_deg,
        k_s_wing=k_s_wing, k_v_wing=k_v_wing, r_sat_teme=r_sat, v_sat_teme=v_sat,
        r_sun_teme=r_sun, r_site_teme=r_site, teme_to_ecef=m,
    )


# --------------------------------------------------------------------------- pass finder
@dataclass(frozen=True)
class PassEvent:
    """One pass above ``min_el_deg``: UTC ``rise``, ``culmination`` and ``set``
    (``datetime64``; rise/set are None when the pass is cut by the search window), the
    azimuths there (deg) and the maximum elevation (deg)."""

    rise: np.datetime64 | None
    culmination: np.datetime64
    set: np.datetime64 | None
    rise_az_deg: float | None
    culmination_az_deg: float
    set_az_deg: float | None
    max_el_deg: float

    def as_dict(self) -> dict[str, Any]:
        """JSON-ready summary (ISO times, degrees)."""
        def iso(t: np.datetime64 | None) -> str | None:
            return None if t is None else str(format_utc(t))
        return {"rise": iso(self.rise), "culmination": iso(self.culmination),
                "set": iso(self.set), "rise_az_deg": self.rise_az_deg,
                "culmination_az_deg": self.culmination_az_deg, "set_az_deg": self.set_az_deg,
                "max_el_deg": self.max_el_deg}


def _look_at(tle: TLE, site: Observatory, t0: np.datetime64, sec: np.ndarray, dut1_s: float,
             max_age: float | None) -> tuple[np.ndarray, np.ndarray]:
    """(az, el) in degrees at ``t0 + sec`` seconds."""
    utc = t0 + np.round(np.asarray(sec, dtype=float) * 1e9).astype(np.int64).astype("m8[ns]")
    ep = Epochs(utc, dut1_s)
    r, v = propagate_teme(tle, ep.utc, max_age)
    r_ecef, _ = teme_to_ecef(r, None, ep.jd_ut1)
    look = topocentric(r_ecef, None, site.ecef_km(), site.lat_rad, site.lon_rad)
    return np.rad2deg(look.az), np.rad2deg(look.el)


def find_passes(tle: TLE, site: Observatory, start: object, end: object, *,
                dut1_s: float = 0.0, min_el_deg: float = 0.0, step_s: float = 30.0,
                max_epoch_age_days: float | None = DEFAULT_MAX_EPOCH_AGE_DAYS
                ) -> list[PassEvent]:
    """Passes of ``tle`` over ``site`` between UTC ``start`` and ``end``.

    Elevation is sampled every ``step_s`` seconds (a pass shorter than that above
    ``min_el_deg`` can be missed), crossings are refined by bisection and the culmination by
    golden-section search (both to < 1 ms).
    """
    in_range("min_el_deg", min_el_deg, -90.0, 90.0, "deg")
    t0, t1 = parse_utc(start, "start"), parse_utc(end, "end")
    grid = time_grid(t0, t1, step_s)
    sec = (grid - t0).astype(np.int64) / 1e9
    _, el = _look_at(tle, site, t0, sec, dut1_s, max_epoch_age_days)
    above = el > min_el_deg
    if not above.any():
        return []
    edges = np.diff(above.astype(np.int8))
    starts = list(np.flatnonzero(edges == 1) + 1)
    ends = list(np.flatnonzero(edges == -1))
    if above[0]:
        starts.insert(0, 0)
    if above[-1]:
        ends.append(len(above) - 1)

    def cross(lo: np.ndarray, hi: np.ndarray, rising: bool) -> np.ndarray:
        lo, hi = lo.astype(float), hi.astype(float)
        for _ in range(40):
            mid = 0.5 * (lo + hi)
            up = _look_at(tle, site, t0, mid, dut1_s, max_epoch_age_days)[1] > min_el_deg
            move_lo = up != rising  # rising: below -> advance lo; setting: above -> advance lo
            lo, hi = np.where(move_lo, mid, lo), np.where(move_lo, hi, mid)
            if np.max(hi - lo, initial=0.0) < 1e-4:
                break
        return 0.5 * (lo + hi)

    s_idx, e_idx = np.array(starts), np.array(ends)
    has_rise = s_idx > 0
    has_set = e_idx < len(above) - 1
    rise_s = np.full(len(s_idx), np.nan)
    set_s = np.full(len(e_idx), np.nan)
    if has_rise.any():
        rise_s[has_rise] = cross(sec[s_idx[has_rise] - 1], sec[s_idx[has_rise]], True)
    if has_set.any():
        set_s[has_set] = cross(sec[e_idx[has_set]], sec[e_idx[has_set] + 1], False)
    # Culmination: golden-section search around the highest sample of each pass.
    peak = np.array([s + int(np.argmax(el[s:e + 1])) for s, e in zip(s_idx, e_idx, strict=True)])
    a = sec[np.clip(peak - 1, 0, None)].astype(float)
    b = sec[np.clip(peak + 1, None, len(sec) - 1)].astype(float)
    g = (math.sqrt(5.0) - 1.0) / 2.0
    for _ in range(60):
        c, d = b - g * (b - a), a + g * (b - a)
        _, e2 = _look_at(tle, site, t0, np.concatenate([c, d]), dut1_s, max_epoch_age_days)
        left = e2[: len(c)] > e2[len(c):]
        a, b = np.where(left, a, c), np.where(left, d, b)
        if np.max(b - a) < 1e-4:
            break
    culm = 0.5 * (a + b)

    def at(s: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        return _look_at(tle, site, t0, np.nan_to_num(s), dut1_s, max_epoch_age_days)

    az_r, _ = at(rise_s)
    az_s, _ = at(set_s)
    az_c, el_c = at(culm)

    def t(s: float) -> np.datetime64:
        return t0 + np.timedelta64(int(round(s * 1e9)), "ns")

    out = []
    for i in range(len(s_idx)):
        out.append(PassEvent(
            rise=t(rise_s[i]) if has_rise[i] else None,
            culmination=t(culm[i]),
            set=t(set_s[i]) if has_set[i] else None,
            rise_az_deg=float(az_r[i]) if has_rise[i] else None,
            culmination_az_deg=float(az_c[i]),
            set_az_deg=float(az_s[i]) if has_set[i] else None,
            max_el_deg=float(el_c[i]),
        ))
    return out
