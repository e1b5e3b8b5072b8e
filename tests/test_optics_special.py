"""The vectorised Cody erf/erfc/erfcx against Python's math.erf/erfc (float64, correctly rounded
to within an ulp) on a dense grid including 0, the range boundaries and the tails."""

import math

import numpy as np
import pytest

from leopol_addon.optics.special import erf, erfc, erfcx

GRID = np.unique(np.concatenate([
    np.linspace(-30.0, 30.0, 240001),
    np.logspace(-320, 1.5, 4000), -np.logspace(-320, 1.5, 4000),
    [0.0, -0.0, 0.46875, -0.46875, np.nextafter(0.46875, 1), 4.0, np.nextafter(4.0, 5),
     -4.0, 26.543, 27.2, 27.3, 5e-324],
]))
TINY = 2.2250738585072014e-308  # smallest normal


def _within(got, want, ulps=2, rel=1e-15):
    """|got - want| <= ulps·ulp(want) or <= rel·|want|; in the subnormal range 3 ulp of 0."""
    err = np.abs(got - want)
    ulp = np.spacing(np.abs(want))
    ok = (err <= ulps * ulp) | (err <= rel * np.abs(want))
    sub = np.abs(want) < TINY
    return np.where(sub, err <= 3 * 5e-324, ok)


@pytest.mark.parametrize(("fn", "ref"), [(erf, math.erf), (erfc, math.erfc)])
def test_against_math_on_dense_grid(fn, ref):
    want = np.array([ref(float(x)) for x in GRID])
    got = fn(GRID)
    ok = _within(got, want)
    assert ok.all(), (GRID[~ok][:5], got[~ok][:5], want[~ok][:5])


def test_special_values_and_shapes():
    assert erf(0.0) == 0.0 and math.copysign(1, erf(-0.0)) == -1.0
    assert erf(np.inf) == 1.0 and erf(-np.inf) == -1.0
    assert erfc(np.inf) == 0.0 and erfc(-np.inf) == 2.0 and erfc(30.0) == 0.0
    assert np.isnan(erf(np.nan)) and np.isnan(erfc(np.nan)) and np.isnan(erfcx(np.nan))
    x = np.linspace(-3, 3, 24).reshape(2, 3, 4)
    assert erf(x).shape == (2, 3, 4) and np.ndim(erf(0.3)) == 0
    np.testing.assert_array_equal(erf(-x), -erf(x))  # odd


def test_erfcx_is_scaled_erfc_and_has_its_asymptote():
    x = np.linspace(-5, 25, 3001)
    want = np.array([math.exp(v * v) * math.erfc(v) for v in x])
    # exp(x²) amplifies the rounding of x² (x² up to 625: ~1.4e-13 relative) in the reference.
    np.testing.assert_allclose(erfcx(x), want, rtol=3e-13)
    big = np.array([1e3, 1e8, 1e150, 1e300])
    # erfcx(x) = 1/(x√π) · (1 - 1/(2x²) + 3/(4x⁴) - …) (the x⁻⁶ term: below 2e-18 here)
    inv2 = 1 / big / big
    asym = 1 / (big * math.sqrt(math.pi)) * (1 - 0.5 * inv2 + 0.75 * inv2 * inv2)
    np.testing.assert_allclose(erfcx(big), asym, rtol=1e-14)
    assert erfcx(np.inf) == 0.0 and erfcx(0.0) == 1.0
