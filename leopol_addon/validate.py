"""One validation layer for every command and operator input (issue 16, item 2).

Each helper checks one value before any work starts and raises
:class:`~leopol_addon.errors.LeopolError` with a one-line message that names the parameter,
states the accepted range with its unit, and echoes the offending value at most
:data:`ECHO_LIMIT` characters long. Nothing is clamped: a value outside its range is refused.

::

    el = in_range("--min-el", args.min_el, -90.0, 90.0, "deg")
    n = integer_in("--spp", args.spp, 1, 16, "samples per pixel axis")
    check_allocation("hemisphere grid", n_points, 400, limit_bytes=None)

Allocation estimates (:func:`check_allocation`) refuse a request whose working memory would
exceed :func:`default_memory_limit_bytes`, stating the bytes it would need and the limit.
"""

from __future__ import annotations

import functools
import math
import os
from numbers import Integral, Real

from .errors import LeopolError

#: Longest echo of an input value in a message (characters, before the "... (N characters)").
ECHO_LIMIT = 80
#: Longest error message the entry points print (characters); longer ones are cut.
MESSAGE_LIMIT = 2000


def bounded_text(value: object, limit: int = ECHO_LIMIT) -> str:
    """``repr``-like text of ``value`` (strings quoted) cut to ``limit`` characters; a cut text
    ends in ``...`` and states the full length, so a 50 MB input echoes as ~100 characters."""
    text = repr(value) if isinstance(value, str) else str(value)
    if len(text) <= limit:
        return text
    full = len(value) if isinstance(value, str) else len(text)
    return f"{text[:max(limit - 3, 1)]}... ({full} characters)"


def bounded_message(message: str, limit: int = MESSAGE_LIMIT) -> str:
    """A message cut to ``limit`` characters and to its first line (an entry point's last
    guard: one bounded line whatever a lower layer put into the text)."""
    line = " ".join(str(message).split("\n"))
    if len(line) <= limit:
        return line
    return f"{line[:limit - 40]}... (message cut at {limit} characters)"


def _unit(unit: str) -> str:
    return f" {unit}" if unit else ""


def _number(name: str, value: object) -> float:
    if isinstance(value, bool) or not isinstance(value, Real):
        try:
            return float(value)  # type: ignore[arg-type]
        except (TypeError, ValueError, OverflowError):
            raise LeopolError(f"{name} must be a number (got {bounded_text(value)})") from None
    try:
        return float(value)
    except OverflowError:  # a huge int
        raise LeopolError(f"{name} must be a finite number (got {bounded_text(value)})") from None


def finite(name: str, value: object, unit: str = "") -> float:
    """``value`` as a finite float; LeopolError for NaN, ±inf or a non-number."""
    x = _number(name, value)
    if not math.isfinite(x):
        in_unit = f" in {unit}" if unit else ""
        raise LeopolError(f"{name} must be a finite number{in_unit} (got {bounded_text(value)})")
    return x


def _interval(lo: float | None, hi: float | None, inclusive: tuple[bool, bool]) -> str:
    left = "[" if inclusive[0] and lo is not None else "("
    right = "]" if inclusive[1] and hi is not None else ")"
    a = "-inf" if lo is None else f"{lo:g}"
    b = "inf" if hi is None else f"{hi:g}"
    return f"{left}{a}, {b}{right}"


def in_range(name: str, value: object, lo: float | None, hi: float | None, unit: str = "", *,
             inclusive: bool | tuple[bool, bool] = True) -> float:
    """``value`` as a finite float in ``[lo, hi]`` (``None``: unbounded on that side;
    ``inclusive`` per end, e.g. ``(True, False)`` for ``[lo, hi)``); else LeopolError stating
    the interval with its unit."""
    inc = (inclusive, inclusive) if isinstance(inclusive, bool) else tuple(inclusive)
    x = _number(name, value)
    ok = math.isfinite(x)
    if ok and lo is not None:
        ok = x >= lo if inc[0] else x > lo
    if ok and hi is not None:
        ok = x <= hi if inc[1] else x < hi
    if not ok:
        raise LeopolError(f"{name} must be in {_interval(lo, hi, inc)}{_unit(unit)} "
                          f"(got {bounded_text(value)})")
    return x


def positive(name: str, value: object, unit: str = "", *, maximum: float | None = None) -> float:
    """A finite float > 0 (and <= ``maximum`` when given)."""
    return in_range(name, value, 0.0, maximum, unit, inclusive=(False, True))


def non_negative(name: str, value: object, unit: str = "", *,
                 maximum: float | None = None) -> float:
    """A finite float >= 0 (and <= ``maximum`` when given)."""
    return in_range(name, value, 0.0, maximum, unit)


def integer_in(name: str, value: object, lo: int | None, hi: int | None, unit: str = "") -> int:
    """An integer (an int, or a float with an integral value) in ``[lo, hi]``."""
    if isinstance(value, bool):
        raise LeopolError(f"{name} must be an integer (got {bounded_text(value)})")
    if isinstance(value, Integral):
        n = int(value)
    else:
        x = _number(name, value)
        if not (math.isfinite(x) and x == math.floor(x)):
            raise LeopolError(f"{name} must be an integer (got {bounded_text(value)})")
        n = int(x)
    if (lo is not None and n < lo) or (hi is not None and n > hi):
        a = "-inf" if lo is None else str(lo)
        b = "inf" if hi is None else str(hi)
        raise LeopolError(f"{name} must be an integer in [{a}, {b}]{_unit(unit)} "
                          f"(got {bounded_text(value)})")
    return n


def format_bytes(n: float) -> str:
    """``n`` bytes as ``12.3 GiB`` / ``512 MiB`` / ``3 KiB`` / ``10 bytes`` (binary units)."""
    for unit, size in (("TiB", 2**40), ("GiB", 2**30), ("MiB", 2**20), ("KiB", 2**10)):
        if n >= size:
            return f"{n / size:.3g} {unit}"
    return f"{int(n)} bytes"


@functools.cache
def default_memory_limit_bytes() -> int:
    """min(8 GiB, half the physical memory), in bytes (8 GiB where it cannot be read)."""
    cap = 8 * 2**30
    try:
        phys = os.sysconf("SC_PAGE_SIZE") * os.sysconf("SC_PHYS_PAGES")
    except (ValueError, OSError, AttributeError):
        return cap
    return int(min(cap, phys // 2))


def check_allocation(name: str, n_elements: float, bytes_per: float,
                     limit_bytes: float | None = None) -> int:
    """Refuse a request of ``n_elements`` × ``bytes_per`` bytes above ``limit_bytes`` (None:
    :func:`default_memory_limit_bytes`) with a message stating both; returns the estimate.
    ``n_elements`` may be a float (a count computed before anything is allocated)."""
    limit = default_memory_limit_bytes() if limit_bytes is None else limit_bytes
    need = float(n_elements) * float(bytes_per)
    if not math.isfinite(need) or need > limit:
        shown = "more than 1e30 bytes" if not need < 1e30 else f"~{format_bytes(need)}"
        count = f"{n_elements:.4g}" if isinstance(n_elements, float) else f"{n_elements:,}"
        why = " (min(8 GiB, half the physical memory))" if limit_bytes is None else ""
        raise LeopolError(f"{name}: {count} elements would need {shown} of memory, more than "
                          f"the limit of {format_bytes(limit)}{why}: ask for fewer")
    return int(need)

