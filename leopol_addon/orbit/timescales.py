"""Time handling for the orbit core: UTC instants, ISO 8601, Julian dates, UT1 and TT.

Instants are numpy ``datetime64[ns]`` values on the UTC time line (numpy ignores leap seconds, as
POSIX time does, so an instant *inside* a leap second, ``23:59:60``, cannot be written; every
other UTC instant can). Julian dates are returned as two float64 parts ``(whole, fraction)``
whose sum is the date, so that no precision is lost near the epoch of interest (the ``sgp4``
package and ERFA use the same convention).

Time scales:

- **UTC** - civil time; TLE epochs and SGP4's time argument are UTC (AIAA 2006-6753 §"Time").
- **UT1** = UTC + ΔUT1. ΔUT1 (IERS Bulletin A, ``UT1-UTC``, |ΔUT1| < 0.9 s) is a parameter,
  default 0; it enters Greenwich sidereal time (1 s of ΔUT1 moves a LEO satellite's
  topocentric direction by up to ~0.004°).
- **TT** = TAI + 32.184 s, TAI = UTC + (TAI-UTC) from :data:`LEAP_SECONDS`, a copy of the
  IERS table (Bulletin C) from 1972 to the last leap second, 2017-01-01, since when
  TAI-UTC = 37 s. Update the table when the IERS announces a new leap second. Before 1972
  UTC was not an integer-second offset from TAI; there we use 10 s (good to ~2 s, far below
  what the Sun's position or SGP4 need). TDB - TT (< 2 ms) is neglected.
"""

from __future__ import annotations

import datetime as _dt
from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np

from ..errors import LeopolError

__all__ = [
    "LEAP_SECONDS",
    "TT_MINUS_TAI_S",
    "Epochs",
    "as_utc_array",
    "format_utc",
    "jd_parts",
    "parse_utc",
    "tai_minus_utc",
    "time_grid",
]

#: TT - TAI in seconds (exact, by definition).
TT_MINUS_TAI_S = 32.184
#: Seconds per day.
DAY_S = 86400.0
#: Julian date of the Unix epoch 1970-01-01T00:00:00 UTC.
_JD_UNIX = 2440587.5
_NS_PER_DAY = 86_400 * 1_000_000_000

#: (first UTC day, TAI-UTC in seconds) from IERS Bulletin C; valid from that date on.
LEAP_SECONDS: tuple[tuple[str, int], ...] = (
    ("1972-01-01", 10), ("1972-07-01", 11), ("1973-01-01", 12), ("1974-01-01", 13),
    ("1975-01-01", 14), ("1976-01-01", 15), ("1977-01-01", 16), ("1978-01-01", 17),
    ("1979-01-01", 18), ("1980-01-01", 19), ("1981-07-01", 20), ("1982-07-01", 21),
    ("1983-07-01", 22), ("1985-07-01", 23), ("1988-01-01", 24), ("1990-01-01", 25),
    ("1991-01-01", 26), ("1992-07-01", 27), ("1993-07-01", 28), ("1994-07-01", 29),
    ("1996-01-01", 30), ("1997-07-01", 31), ("1999-01-01", 32), ("2006-01-01", 33),
    ("2009-01-01", 34), ("2012-07-01", 35), ("2015-07-01", 36), ("2017-01-01", 37),
)
_LEAP_DATES = np.array([d for d, _ in LEAP_SECONDS], dtype="datetime64[ns]")
_LEAP_VALUES = np.array([v for _, v in LEAP_SECONDS], dtype=float)

#: Largest |ΔUT1| accepted (the IERS keeps |UT1-UTC| < 0.9 s; a small margin on top).
MAX_ABS_DUT1_S = 1.0


def parse_utc(text: str, name: str = "time") -> np.datetime64:
    """Parse an ISO 8601 UTC time, e.g. ``2024-03-01T12:00:00Z``, to ``datetime64[ns]``.

    Accepts a trailing ``Z``, no zone (taken as UTC), or a numeric offset such as ``+02:00``
    (converted to UTC); a space instead of ``T``; fractional seconds; a bare date (midnight).
    ``name`` is the parameter named in the error message.
    """
    if isinstance(text, np.datetime64):
        return text.astype("datetime64[ns]")
    if isinstance(text, _dt.datetime):
        value = text
    else:
        s = str(text).strip()
        if not s:
            raise LeopolError(f"{name}: empty time (expected ISO 8601 UTC, "
                              "e.g. 2024-03-01T12:00:00Z)")
        if ":60" in s:
            raise LeopolError(f"{name}: {s!r} is inside a leap second, which leopol cannot "
                              "represent")
        try:
            value = _dt.datetime.fromisoformat(s.replace("z", "Z"))
        except ValueError:
            raise LeopolError(
                f"{name}: {s!r} is not an ISO 8601 time (expected e.g. 2024-03-01T12:00:00Z)"
            ) from None
    if value.tzinfo is not None:
        value = value.astimezone(_dt.UTC).replace(tzinfo=None)
    return np.datetime64(value, "us").astype("datetime64[ns]")


def as_utc_array(times: object, name: str = "times") -> np.ndarray:
    """Convert one time or a sequence (ISO strings, ``datetime``, ``datetime64``) to a 1-D
    ``datetime64[ns]`` array (UTC)."""
    if isinstance(times, np.ndarray) and np.issubdtype(times.dtype, np.datetime64):
        return np.atleast_1d(times.astype("datetime64[ns]"))
    if isinstance(times, (str, _dt.datetime, np.datetime64)):
        return np.array([parse_utc(times, name)], dtype="datetime64[ns]")
    if not isinstance(times, Iterable):
        raise LeopolError(f"{name}: expected ISO 8601 time(s), got {type(times).__name__}")
    out = [parse_utc(t, f"{name}[{i}]") for i, t in enumerate(times)]
    return np.array(out, dtype="datetime64[ns]")


def format_utc(times: np.ndarray | np.datetime64, unit: str = "ms") -> list[str] | str:
    """ISO 8601 UTC text with a ``Z`` suffix (``unit`` = "s", "ms" or "us" precision)."""
    text = np.datetime_as_string(np.asarray(times, dtype="datetime64[ns]"), unit=unit)
    if np.ndim(text) == 0:
        return str(text) + "Z"
    return [str(t) + "Z" for t in text]


def time_grid(start: object, end: object, step_s: float, max_epochs: int = 1_000_000) -> np.ndarray:
    """Regular UTC grid ``start, start+step, ...`` up to and including ``end`` (datetime64[ns]).

    ``end`` is included when it falls on the grid; ``step_s`` > 0 in seconds (ms resolution).
    """
    t0, t1 = parse_utc(start, "start"), parse_utc(end, "end")
    step = float(step_s)
    if not np.isfinite(step) or step <= 0.0:
        raise LeopolError(f"step_s must be > 0 seconds (got {step_s})")
    if t1 < t0:
        raise LeopolError(f"end ({format_utc(t1)}) is before start ({format_utc(t0)})")
    step_ns = int(round(step * 1e9))
    if step_ns == 0:
        raise LeopolError(f"step_s must be at least 1 ns (got {step_s})")
    n = int((t1 - t0).astype(np.int64) // step_ns) + 1
    if n > max_epochs:
        raise LeopolError(
            f"the time grid has {n} epochs (more than {max_epochs}); use a larger step_s or a "
            "shorter interval"
        )
    return t0 + np.arange(n, dtype=np.int64) * np.timedelta64(step_ns, "ns")


def jd_parts(utc: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Julian date of UTC instants as ``(whole, fraction)``: whole ends in .5 (0h UTC),
    0 <= fraction < 1 (exact to the nanosecond)."""
    ns = np.asarray(utc, dtype="datetime64[ns]").astype(np.int64)
    days, rem = np.divmod(ns, _NS_PER_DAY)
    return _JD_UNIX + days.astype(float), rem.astype(float) / _NS_PER_DAY


def tai_minus_utc(utc: np.ndarray) -> np.ndarray:
    """TAI - UTC in seconds for UTC instants (leap-second table; 10 s before 1972)."""
    idx = np.searchsorted(_LEAP_DATES, np.asarray(utc, dtype="datetime64[ns]"), side="right") - 1
    return np.where(idx >= 0, _LEAP_VALUES[np.clip(idx, 0, None)], _LEAP_VALUES[0])


def _check_dut1(dut1_s: float) -> float:
    d = float(dut1_s)
    if not np.isfinite(d) or abs(d) > MAX_ABS_DUT1_S:
        raise LeopolError(
            f"dut1 (UT1-UTC) must be a number of seconds with |dut1| <= {MAX_ABS_DUT1_S} "
            f"(got {dut1_s}); take it from IERS Bulletin A"
        )
    return d


@dataclass(frozen=True)
class Epochs:
    """A 1-D array of UTC instants with its UT1 and TT Julian dates (two-part, days).

    Build with :meth:`from_utc`. ``dut1_s`` is UT1-UTC in seconds (one value for the array).
    """

    utc: np.ndarray
    dut1_s: float = 0.0
    jd_utc: tuple[np.ndarray, np.ndarray] = field(init=False, repr=False)
    jd_ut1: tuple[np.ndarray, np.ndarray] = field(init=False, repr=False)
    jd_tt: tuple[np.ndarray, np.ndarray] = field(init=False, repr=False)

    def __post_init__(self) -> None:
        utc = np.atleast_1d(np.asarray(self.utc, dtype="datetime64[ns]"))
        if utc.ndim != 1:
            raise LeopolError(f"times must be a 1-D array (got shape {utc.shape})")
        dut1 = _check_dut1(self.dut1_s)
        whole, frac = jd_parts(utc)
        object.__setattr__(self, "utc", utc)
        object.__setattr__(self, "dut1_s", dut1)
        object.__setattr__(self, "jd_utc", (whole, frac))
        object.__setattr__(self, "jd_ut1", (whole, frac + dut1 / DAY_S))
        tt = (tai_minus_utc(utc) + TT_MINUS_TAI_S) / DAY_S
        object.__setattr__(self, "jd_tt", (whole, frac + tt))

    @classmethod
    def from_utc(cls, times: object, dut1_s: float = 0.0) -> Epochs:
        """From ISO strings / datetimes / datetime64 (one or many) and ΔUT1 in seconds."""
        return cls(as_utc_array(times), dut1_s)

    def __len__(self) -> int:
        return int(self.utc.shape[0])

    def iso(self, unit: str = "ms") -> list[str]:
        """The instants as ISO 8601 UTC strings with ``Z``."""
        out = format_utc(self.utc, unit)
        return out if isinstance(out, list) else [out]

    def centuries_tt(self) -> np.ndarray:
        """Julian centuries of TT since J2000.0 (JD 2451545.0 TT)."""
        whole, frac = self.jd_tt
        return ((whole - 2451545.0) + frac) / 36525.0
