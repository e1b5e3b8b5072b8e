"""Vectorised float64 error function (the Smith masking term needs it; physics.md §3).

W. J. Cody, "Rational Chebyshev approximations for the error function", Math. Comp. 23 (1969)
631–637, as implemented in his SPECFUN routine CALERF (netlib): three ranges of |x| with
rational approximations whose own error is below 1e-18; in float64 the result is within a few
ulp of the correctly rounded value (tests/test_optics_special.py: at most 2 ulp or 1e-15
relative against :func:`math.erf` / :func:`math.erfc`, tails and 0 included). numpy only; no
new dependency.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

# CALERF coefficients. |x| <= 0.46875: erf(x) = x · A(x²)/B(x²).
_A = (3.16112374387056560e00, 1.13864154151050156e02, 3.77485237685302021e02,
      3.20937758913846947e03, 1.85777706184603153e-1)
_B = (2.36012909523441209e01, 2.44024637934444173e02, 1.28261652607737228e03,
      2.84423683343917062e03)
# 0.46875 < |x| <= 4: erfc(x) = exp(-x²) · C(x)/D(x).
_C = (5.64188496988670089e-1, 8.88314979438837594e00, 6.61191906371416295e01,
      2.98635138197400131e02, 8.81952221241769090e02, 1.71204761263407058e03,
      2.05107837782607147e03, 1.23033935479799725e03, 2.15311535474403846e-8)
_D = (1.57449261107098347e01, 1.17693950891312499e02, 5.37181101862009858e02,
      1.62138957456669019e03, 3.29079923573345963e03, 4.36261909014324716e03,
      3.43936767414372164e03, 1.23033935480374942e03)
# |x| > 4: erfc(x) = exp(-x²)/|x| · (1/√π + z P(z)/Q(z)), z = 1/x².
_P = (3.05326634961232344e-1, 3.60344899949804439e-1, 1.25781726111229246e-1,
      1.60837851487422766e-2, 6.58749161529837803e-4, 1.63153871373020978e-2)
_Q = (2.56852019228982242e00, 1.87295284992346047e00, 5.27905102951428412e-1,
      6.05183413124413191e-2, 2.33520497626869185e-3)
_SQRPI = 5.6418958354775628695e-1  # 1/√π
_THRESH = 0.46875
#: erfc(x) underflows to 0 in float64 (below 2⁻¹⁰⁷⁴) above this.
_XBIG = 27.3


def _horner_ratio(t: NDArray, num_c: tuple, den_c: tuple, lead: float) -> NDArray:
    """(((lead·t + n0)·t + n1)·t + … + n_last) / ((((t + d0)·t + d1)·t + …) + d_last) — CALERF's
    evaluation order; ``num_c`` has one more coefficient than ``den_c`` is long minus one."""
    num = t * lead
    den = t.copy()
    for a, b in zip(num_c[:-1], den_c[:-1], strict=True):
        num += a
        num *= t
        den += b
        den *= t
    num += num_c[-1]
    den += den_c[-1]
    num /= den
    return num


def _erf_small(x: NDArray) -> NDArray:
    """erf(x) for |x| <= 0.46875."""
    r = _horner_ratio(x * x, _A[:4], _B, _A[4])
    r *= x
    return r


def _exp_minus_square(y: NDArray) -> NDArray:
    """exp(-y²) with y² split as ⌊16y⌋²/256 + (y - ⌊16y⌋/16)(y + ⌊16y⌋/16): the rounding of y²
    is not amplified by the exponential (CALERF's device)."""
    head = np.trunc(y * 16.0)
    head *= 0.0625
    rest = np.subtract(y, head)
    rest *= np.add(y, head)
    np.negative(rest, out=rest)
    np.exp(rest, out=rest)
    np.multiply(head, head, out=head)
    np.negative(head, out=head)
    np.exp(head, out=head)
    head *= rest
    return head


def _erfcx_large(y: NDArray) -> NDArray:
    """exp(y²)·erfc(y) for y > 0.46875 (inf gives 0, NaN propagates): the rational parts of
    CALERF's two outer ranges, no exponential."""
    mid = y <= 4.0
    if np.all(mid):
        return _horner_ratio(y, _C[:8], _D, _C[8])
    out = np.empty_like(y)
    if np.any(mid):
        out[mid] = _horner_ratio(y[mid], _C[:8], _D, _C[8])
    tail = ~mid
    yt = y[tail]
    with np.errstate(divide="ignore", over="ignore"):
        z = 1.0 / (yt * yt)
    r = _horner_ratio(z, _P[:5], _Q, _P[5])
    r *= z
    np.subtract(_SQRPI, r, out=r)
    r /= yt
    out[tail] = r
    return out


def _erfc_large(y: NDArray) -> NDArray:
    """erfc(y) for y > 0.46875 (0 above 27.3, NaN propagates)."""
    out = _erfcx_large(y)
    big = y >= _XBIG
    if np.any(big):
        out[big] = 0.0
        y = np.where(big, 0.0, y)
    out *= _exp_minus_square(y)
    return out


def erf(x: ArrayLike) -> NDArray[np.float64]:
    """The error function erf(x) = 2/√π ∫₀ˣ exp(-t²) dt, element-wise (float64, any shape)."""
    x = np.asarray(x, dtype=float)
    flat = np.atleast_1d(x).ravel()
    y = np.abs(flat)
    small = y <= _THRESH
    if np.all(small):
        return _erf_small(flat).reshape(x.shape)
    out = np.empty_like(flat)
    if np.any(small):
        out[small] = _erf_small(flat[small])
        large = ~small
        r = _erfc_large(y[large])
    else:
        large = slice(None)
        r = _erfc_large(y)
    np.subtract(0.5, r, out=r)
    r += 0.5
    out[large] = np.copysign(r, flat[large], out=r)
    return out.reshape(x.shape)


def _complement(flat: NDArray, large_fn, small_fn) -> NDArray:
    y = np.abs(flat)
    small = y <= _THRESH
    if np.any(small):
        out = np.empty_like(flat)
        out[small] = small_fn(flat[small])
        large = ~small
        out[large] = large_fn(y[large])
        return out
    return large_fn(y)


def erfc(x: ArrayLike) -> NDArray[np.float64]:
    """The complementary error function erfc(x) = 1 - erf(x), accurate relative to its own
    value also where it is tiny (0 above x = 27.3, where it underflows), element-wise."""
    x = np.asarray(x, dtype=float)
    flat = np.atleast_1d(x).ravel()
    out = _complement(flat, _erfc_large, lambda t: 1.0 - _erf_small(t))
    negative = flat < -_THRESH  # erfc(-y) = 2 - erfc(y) outside the small range
    if np.any(negative):
        out[negative] = 2.0 - out[negative]
    return out.reshape(x.shape)


def erfcx(x: ArrayLike) -> NDArray[np.float64]:
    """The scaled complementary error function exp(x²)·erfc(x), element-wise: finite and
    ≈ 1/(x√π) for large x where erfc underflows (the Smith masking term uses it);
    overflows to inf for x below about -26.6."""
    x = np.asarray(x, dtype=float)
    flat = np.atleast_1d(x).ravel()
    with np.errstate(over="ignore"):
        out = _complement(flat, _erfcx_large,
                          lambda t: np.exp(t * t) * (1.0 - _erf_small(t)))
        negative = flat < -_THRESH
        if np.any(negative):
            t = flat[negative]
            out[negative] = 2.0 * np.exp(t * t) - out[negative]
    return out.reshape(x.shape)
