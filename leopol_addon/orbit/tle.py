"""Two-line element sets: parsing, validation and SGP4 propagation (TEME, km, km/s).

Input text holds any number of sets, each two lines (``1 ...``, ``2 ...``) optionally preceded
by a name line (a leading ``0 `` as in Space-Track's 3LE format is removed). Blank lines and
lines starting with ``#`` are ignored. Every line 1/2 is checked for: 69 characters (trailing
blanks and CR are removed first), the line number, the blank separator columns, each numeric
field (and the usual value ranges), the satellite number agreeing between the two lines, and
the mod-10 checksum in column 69 (digits count their value, ``-`` counts 1).

Every problem raises :class:`~leopol_addon.errors.LeopolError` whose message names the
satellite (name and catalog number), the TLE line (1 or 2) and, for files, the file and its
line number, e.g. ``TLE 'ISS (ZARYA)' (#25544) line 2 (iss.tle:3): wrong checksum: expected 5,
found 7``.

Propagation uses the ``sgp4`` package (Vallado's SGP4/SDP4, WGS72 constants as the element
sets are fitted with), vectorised with ``Satrec.sgp4_array``; the TLE epoch and the time
argument are UTC. Requests farther than ``max_epoch_age_days`` from the epoch are refused, and
SGP4's error codes (e.g. a decayed orbit) are translated into text.
"""

from __future__ import annotations

import re
from collections.abc import Iterable
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np
from sgp4.api import WGS72, Satrec

from ..errors import LeopolError
from ..validate import bounded_text, positive
from .timescales import as_utc_array, format_utc, jd_parts

__all__ = [
    "DEFAULT_MAX_EPOCH_AGE_DAYS",
    "SGP4_ERROR_TEXT",
    "TLE",
    "load_tle_file",
    "parse_tle",
    "parse_tle_text",
    "propagate_teme",
    "select_tle",
    "tle_checksum",
]

#: Default limit (days) between a TLE's epoch and a requested time.
DEFAULT_MAX_EPOCH_AGE_DAYS = 30.0
TLE_LINE_LENGTH = 69

#: SGP4 error codes (Vallado's ``sgp4`` return values) as plain text.
SGP4_ERROR_TEXT: dict[int, str] = {
    1: "mean eccentricity left the range 0 <= e < 1 (the elements are no longer physical)",
    2: "mean motion became negative (the elements are no longer physical)",
    3: "perturbed eccentricity left the range 0 <= e <= 1",
    4: "semi-latus rectum became negative (the orbit is no longer physical)",
    5: "the satellite is below the Earth's surface (code 5, no longer used by SGP4)",
    6: "the orbit has decayed (mean orbital radius below one Earth radius)",
}

_SATNUM = re.compile(r"^(?:[ 0-9]{4}[0-9]|[A-HJ-NP-Z][0-9]{4})$")  # digits or Alpha-5
_EXP = re.compile(r"^[ +-][0-9 ]{5}[+-][0-9]$")  # e.g. " 12345-4" = 0.12345e-4
_INT_OR_BLANK = re.compile(r"^ *[0-9]* *$")

# (first column, last column, field name) of the blank separators, 1-based inclusive.
_BLANKS1 = ((2, 2), (9, 9), (18, 18), (33, 33), (44, 44), (53, 53), (62, 62), (64, 64))
_BLANKS2 = ((2, 2), (8, 8), (17, 17), (26, 26), (34, 34), (43, 43), (52, 52))


def tle_checksum(line: str) -> int:
    """Mod-10 checksum of columns 1-68: the sum of the digits, plus 1 for each ``-``."""
    return sum(int(ch) if ch.isdigit() else (1 if ch == "-" else 0) for ch in line[:68]) % 10


def _label(name: str | None, satnum: str | None) -> str:
    num = f"#{satnum}" if satnum else "#?"
    return f"{bounded_text(name, 40)} ({num})" if name else num


@dataclass(frozen=True)
class TLE:
    """One validated element set.

    ``name`` (None for a two-line set), ``line1``/``line2`` (69 characters each), ``satnum``
    (catalog number text, Alpha-5 allowed), ``epoch`` (UTC ``datetime64[ns]``), ``source``
    (file path or None) and ``line_numbers`` (file line numbers of lines 1 and 2, or None).
    ``satrec`` is the initialised ``sgp4`` model.
    """

    name: str | None
    line1: str
    line2: str
    satnum: str
    epoch: np.datetime64
    source: str | None = None
    line_numbers: tuple[int, int] | None = None
    satrec: Satrec = field(default=None, repr=False, compare=False)  # type: ignore[assignment]

    @property
    def label(self) -> str:
        """``'NAME' (#NNNNN)`` or ``#NNNNN`` for messages and tables."""
        return _label(self.name, self.satnum)

    def where(self, line: int | None = None) -> str:
        """Location text for messages: ``line 1 (file.tle:4)``, or ``lines 1-2 (...)``."""
        if line is None:
            text = "lines 1-2"
            if self.source and self.line_numbers:
                text += f" ({self.source}:{self.line_numbers[0]}-{self.line_numbers[1]})"
            return text
        text = f"line {line}"
        if self.source and self.line_numbers:
            text += f" ({self.source}:{self.line_numbers[line - 1]})"
        return text

    def error(self, problem: str, line: int | None = None) -> LeopolError:
        """A LeopolError naming this satellite and line."""
        return LeopolError(f"TLE {self.label} {self.where(line)}: {problem}")

    def propagate(self, times: object,
                  max_epoch_age_days: float | None = DEFAULT_MAX_EPOCH_AGE_DAYS
                  ) -> tuple[np.ndarray, np.ndarray]:
        """TEME position (N, 3) km and velocity (N, 3) km/s at UTC ``times``
        (see :func:`propagate_teme`)."""
        return propagate_teme(self, times, max_epoch_age_days=max_epoch_age_days)


class _LineError(Exception):
    """Internal: a problem in one line, decorated with the satellite later."""

    def __init__(self, line: int, problem: str) -> None:
        super().__init__(problem)
        self.line = line
        self.problem = problem


def _field(text: str, first: int, last: int) -> str:
    return text[first - 1:last]


def _parse_float(line_no: int, text: str, first: int, last: int, what: str,
                 lo: float | None = None, hi: float | None = None,
                 hi_open: bool = False) -> float:
    raw = _field(text, first, last)
    try:
        if not raw.strip() or " " in raw.strip():
            raise ValueError
        value = float(raw)
    except ValueError:
        raise _LineError(line_no,
                         f"columns {first}-{last} ({what}) {raw!r} is not a number") from None
    too_high = hi is not None and (value >= hi if hi_open else value > hi)
    if (lo is not None and value < lo) or too_high:
        rng = f"[{lo}, {hi})" if hi_open else f"[{lo}, {hi}]"
        raise _LineError(line_no, f"columns {first}-{last} ({what}) = {value} is outside {rng}")
    return value


def _check_exp(line_no: int, text: str, first: int, last: int, what: str) -> None:
    raw = _field(text, first, last)
    if not _EXP.match(raw):
        raise _LineError(line_no, f"columns {first}-{last} ({what}) {raw!r} is not in the "
                                  "TLE exponent format (e.g. ' 12345-4')")


def _check_line(line_no: int, text: str) -> str:
    """Common checks of one TLE line; returns its satellite-number field (stripped)."""
    if not text.isascii():
        raise _LineError(line_no, "contains non-ASCII characters")
    if len(text) != TLE_LINE_LENGTH:
        raise _LineError(line_no, f"wrong length: {len(text)} characters, a TLE line has "
                                  f"{TLE_LINE_LENGTH}")
    if text[0] != str(line_no):
        raise _LineError(line_no, f"column 1 is {text[0]!r}, expected the line number {line_no}")
    for first, last in _BLANKS1 if line_no == 1 else _BLANKS2:
        if _field(text, first, last).strip():
            raise _LineError(line_no, f"column {first} should be blank (got {text[first - 1]!r}); "
                                      "are the columns shifted?")
    satnum = _field(text, 3, 7)
    if not _SATNUM.match(satnum):
        raise _LineError(line_no, f"columns 3-7 (satellite number) {satnum!r} is not a catalog "
                                  "number")
    found = text[68]
    if not found.isdigit():
        raise _LineError(line_no, f"column 69 (checksum) is {found!r}, not a digit")
    expected = tle_checksum(text)
    if int(found) != expected:
        raise _LineError(line_no, f"wrong checksum: expected {expected}, found {found} "
                                  "(mod-10 sum of columns 1-68)")
    return satnum.strip()


def _check_fields(l1: str, l2: str) -> np.datetime64:
    """Column checks of both lines; returns the epoch (UTC)."""
    if l1[7] not in "UCS ":
        raise _LineError(1, f"column 8 (classification) is {l1[7]!r}, expected U, C or S")
    yy = _field(l1, 19, 20)
    if not yy.isdigit():
        raise _LineError(1, f"columns 19-20 (epoch year) {yy!r} is not a two-digit year")
    day = _parse_float(1, l1, 21, 32, "epoch day of year", 1.0, 367.0, hi_open=True)
    _parse_float(1, l1, 34, 43, "first derivative of mean motion")
    _check_exp(1, l1, 45, 52, "second derivative of mean motion")
    _check_exp(1, l1, 54, 61, "BSTAR drag term")
    if l1[62] not in " 0123456789":
        raise _LineError(1, f"column 63 (ephemeris type) is {l1[62]!r}, not a digit")
    if not _INT_OR_BLANK.match(_field(l1, 65, 68)):
        raise _LineError(1, f"columns 65-68 (element set number) {_field(l1, 65, 68)!r} is not "
                            "a number")
    _parse_float(2, l2, 9, 16, "inclination, deg", 0.0, 180.0)
    _parse_float(2, l2, 18, 25, "right ascension of the ascending node, deg", 0.0, 360.0)
    ecc = _field(l2, 27, 33)
    if not ecc.isdigit():
        raise _LineError(2, f"columns 27-33 (eccentricity, implied leading '0.') {ecc!r} is not "
                            "seven digits")
    _parse_float(2, l2, 35, 42, "argument of perigee, deg", 0.0, 360.0)
    _parse_float(2, l2, 44, 51, "mean anomaly, deg", 0.0, 360.0)
    mm = _parse_float(2, l2, 53, 63, "mean motion, rev/day")
    if mm <= 0.0:
        raise _LineError(2, f"columns 53-63 (mean motion, rev/day) = {mm} must be > 0")
    if not _INT_OR_BLANK.match(_field(l2, 64, 68)):
        raise _LineError(2, f"columns 64-68 (revolution number) {_field(l2, 64, 68)!r} is not "
                            "a number")
    year = int(yy) + (1900 if int(yy) >= 57 else 2000)
    jan1 = np.datetime64(f"{year:04d}-01-01T00:00:00", "ns")
    return jan1 + np.timedelta64(int(round((day - 1.0) * 86400e9)), "ns")


def parse_tle(line1: str, line2: str, name: str | None = None, *, source: str | None = None,
              line_numbers: tuple[int, int] | None = None) -> TLE:
    """Validate one element set and initialise SGP4 (WGS72). Raises LeopolError."""
    l1, l2 = line1.rstrip(" \r\n"), line2.rstrip(" \r\n")
    name = name.strip() if name else None
    satnum = _field(l1, 3, 7).strip() or None
    probe = TLE(name, l1, l2, satnum or "?", np.datetime64("NaT", "ns"), source, line_numbers)
    try:
        n1 = _check_line(1, l1)
        probe = TLE(name, l1, l2, n1, probe.epoch, source, line_numbers)
        n2 = _check_line(2, l2)
        if n1 != n2:
            raise _LineError(2, f"satellite number {n2} does not match line 1's {n1}")
        epoch = _check_fields(l1, l2)
    except _LineError as err:
        raise probe.error(err.problem, err.line) from None
    try:
        satrec = Satrec.twoline2rv(l1, l2, WGS72)
    except (ValueError, RuntimeError) as err:  # anything our checks did not anticipate
        raise probe.error(f"sgp4 cannot read the set: {err}") from None
    tle = TLE(name, l1, l2, n1, epoch, source, line_numbers, satrec)
    if satrec.error:
        raise tle.error(f"SGP4 initialisation error {satrec.error}: "
                        f"{SGP4_ERROR_TEXT.get(satrec.error, 'unknown error')}")
    return tle


def parse_tle_text(text: str, source: str | None = None) -> list[TLE]:
    """All element sets in ``text`` (2- or 3-line, any number). ``source`` (a file name) is
    quoted with file line numbers in error messages."""
    lines = text.splitlines()
    out: list[TLE] = []
    name: str | None = None
    name_at = 0
    i = 0

    def err(msg: str, k: int) -> LeopolError:
        where = f" ({source}:{k})" if source else f" (text line {k})"
        who = f"TLE {bounded_text(name, 40)}" if name else "TLE"
        return LeopolError(f"{who}{where}: {msg}")

    while i < len(lines):
        raw = lines[i].rstrip(" \r\n\t")
        i += 1
        if not raw.strip() or raw.lstrip().startswith("#"):
            continue
        if raw.startswith("1 "):
            j = i
            while j < len(lines) and not lines[j].strip():
                j += 1
            if j >= len(lines) or not lines[j].startswith("2"):
                nxt = "the end of the text" if j >= len(lines) else repr(lines[j][:20])
                raise err(f"line 1 of #{raw[2:7].strip()} is followed by {nxt}, not line 2", i)
            out.append(parse_tle(raw, lines[j], name, source=source,
                                 line_numbers=(i, j + 1) if source else None))
            name = None
            i = j + 1
        elif raw.startswith("2 "):
            raise err(f"line 2 of #{raw[2:7].strip()} without a preceding line 1", i)
        else:
            if name is not None:
                raise err(f"name line {bounded_text(name)} (line {name_at}) is followed by "
                          f"{bounded_text(raw.strip())} "
                          "instead of TLE line 1", i)
            name = raw[2:].strip() if raw.startswith("0 ") else raw.strip()
            name_at = i
    if name is not None:
        raise err(f"name line {bounded_text(name)} is not followed by TLE lines", name_at)
    if not out:
        raise LeopolError(f"no TLE found in {source or 'the text'}")
    return out


def load_tle_file(path: str | Path) -> list[TLE]:
    """All element sets in a text file (error messages quote ``path`` and line numbers)."""
    p = Path(path)
    try:
        text = p.read_text(encoding="ascii", errors="strict")
    except FileNotFoundError:
        raise LeopolError(f"TLE file {str(p)!r} does not exist") from None
    except UnicodeDecodeError as e:
        raise LeopolError(f"TLE file {str(p)!r} is not ASCII text ({e.reason} at byte "
                          f"{e.start})") from None
    except OSError as e:
        raise LeopolError(f"TLE file {str(p)!r} cannot be read: {e.strerror}") from None
    return parse_tle_text(text, source=str(p))


def select_tle(tles: Iterable[TLE], name: str | None = None) -> TLE:
    """Pick one set by name (case-insensitive, exact, then a unique substring) or catalog
    number (``25544`` or ``#25544``); with ``name=None`` the text must hold exactly one set."""
    tles = list(tles)
    names = ", ".join(t.label for t in tles[:12]) + (" ..." if len(tles) > 12 else "")
    if name is None:
        if len(tles) == 1:
            return tles[0]
        raise LeopolError(f"name: the TLE text holds {len(tles)} satellites ({names}); choose one")
    key = name.strip().lstrip("#").strip()
    num = key.lstrip("0") or "0"
    hits = [t for t in tles if (t.name or "").lower() == key.lower()
            or (t.satnum.lstrip("0") or "0") == num]
    if not hits:
        hits = [t for t in tles if key.lower() in (t.name or "").lower()]
    if len(hits) == 1:
        return hits[0]
    if not hits:
        raise LeopolError(f"name: no satellite {bounded_text(name)} in the TLE text "
                          f"(it holds {names})")
    shown = ", ".join(t.label for t in hits[:12]) + (" ..." if len(hits) > 12 else "")
    raise LeopolError(f"name: {bounded_text(name)} matches {len(hits)} satellites "
                      f"({shown}); be more specific")


def propagate_teme(tle: TLE, times: object,
                   max_epoch_age_days: float | None = DEFAULT_MAX_EPOCH_AGE_DAYS
                   ) -> tuple[np.ndarray, np.ndarray]:
    """SGP4 TEME position (N, 3) km and velocity (N, 3) km/s at UTC ``times`` (ISO strings,
    datetimes or datetime64). Raises LeopolError for a time farther than
    ``max_epoch_age_days`` (None: no limit) from the epoch, or an SGP4 error."""
    if max_epoch_age_days is not None:
        positive("max_epoch_age_days", max_epoch_age_days, "days")
    utc = as_utc_array(times)
    if max_epoch_age_days is not None and len(utc):
        age = (utc - tle.epoch).astype(np.int64) / 86400e9
        worst = int(np.argmax(np.abs(age)))
        if abs(age[worst]) > max_epoch_age_days:
            raise tle.error(
                f"epoch {format_utc(tle.epoch)} is {abs(age[worst]):.1f} days from the requested "
                f"time {format_utc(utc[worst])} (limit {max_epoch_age_days:g} days); use a TLE "
                "closer to that time or raise max_epoch_age_days", line=1)
    whole, frac = jd_parts(utc)
    code, r, v = tle.satrec.sgp4_array(whole, frac)
    bad = np.flatnonzero(code)
    if bad.size:
        k = int(bad[0])
        c = int(code[k])
        minutes = float((utc[k] - tle.epoch).astype(np.int64)) / 60e9
        raise tle.error(f"SGP4 error {c} at {format_utc(utc[k])} ({minutes:+.1f} min from "
                        f"epoch): {SGP4_ERROR_TEXT.get(c, 'unknown error')}")
    return np.asarray(r, dtype=float), np.asarray(v, dtype=float)
