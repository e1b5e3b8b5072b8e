"""Fresnel amplitudes against closed forms and physics.md §2 reference values."""

import numpy as np
import pytest

from leopol_addon.optics.fresnel import (
    branch_sqrt,
    fresnel_amplitudes,
    fresnel_reflectance,
    normal_reflectance,
)

AL_550 = (1.015, 6.627)


@pytest.mark.parametrize(
    ("theta", "rs", "rp", "dolp"),
    [(0, 0.91538, 0.91538, 0.0), (45, 0.93971, 0.88305, 0.03108),
     (60, 0.95709, 0.84360, 0.06303), (80, 0.98492, 0.73463, 0.14555)],
)
def test_aluminium_reference_table(theta, rs, rp, dolp):
    r_s, r_p = fresnel_reflectance(np.cos(np.radians(theta)), *AL_550)
    assert r_s == pytest.approx(rs, abs=1e-5)
    assert r_p == pytest.approx(rp, abs=1e-5)
    assert abs(r_s - r_p) / (r_s + r_p) == pytest.approx(dolp, abs=1e-5)


def test_glass_45_and_brewster():
    r_s, r_p = fresnel_reflectance(np.cos(np.radians(45)), 1.5, 0.0)
    assert r_s == pytest.approx(0.09201, abs=1e-5)
    assert r_p == pytest.approx(0.00847, abs=1e-5)
    brewster = np.arctan(1.5)
    assert np.degrees(brewster) == pytest.approx(56.31, abs=5e-3)
    r_s, r_p = fresnel_reflectance(np.cos(brewster), 1.5, 0.0)
    assert r_p < 1e-20
    assert (r_s - r_p) / (r_s + r_p) == pytest.approx(1.0, abs=1e-12)


def test_dielectric_closed_form_snell():
    """For k = 0 the amplitudes equal the textbook forms with Snell's law."""
    n = 1.7
    theta = np.radians(np.linspace(0, 89, 50))
    ct = np.sqrt(1 - (np.sin(theta) / n) ** 2)
    ci = np.cos(theta)
    rs_ref = ((ci - n * ct) / (ci + n * ct)) ** 2
    rp_ref = ((n * ci - ct) / (n * ci + ct)) ** 2
    r_s, r_p = fresnel_reflectance(ci, n, 0.0)
    np.testing.assert_allclose(r_s, rs_ref, rtol=1e-12, atol=1e-15)
    np.testing.assert_allclose(r_p, rp_ref, rtol=1e-12, atol=1e-15)


@pytest.mark.parametrize(("n", "k"), [AL_550, (0.806, 4.933), (0.184, 3.431), (4.077, 0.028)])
def test_normal_incidence(n, k):
    a_s, a_p = fresnel_amplitudes(1.0, n, k)
    assert abs(a_s) ** 2 == pytest.approx(float(normal_reflectance(n, k)), rel=1e-12)
    # physics.md §2 sign convention: a_p = -a_s at normal incidence.
    assert a_p == pytest.approx(-a_s, abs=1e-14)


def test_metal_reflectance_closed_form_born_wolf():
    """|a_s|², |a_p|² against the real-arithmetic closed form for absorbing media (Born & Wolf):
    with N² = ε = ε1 - iε2, 2u² = √((ε1-sin²)² + ε2²) + (ε1-sin²), 2v² = √(...) - (ε1-sin²)."""
    n, k = 0.184, 3.431  # Au at 632.8 nm, n < 1
    theta = np.radians(np.linspace(0, 89, 40))
    s2, c = np.sin(theta) ** 2, np.cos(theta)
    e1, e2 = n * n - k * k, 2 * n * k
    root = np.sqrt((e1 - s2) ** 2 + e2**2)
    u = np.sqrt(0.5 * (root + e1 - s2))
    v = np.sqrt(0.5 * (root - (e1 - s2)))
    rs = ((c - u) ** 2 + v**2) / ((c + u) ** 2 + v**2)
    rp = rs * ((u - np.sin(theta) * np.tan(theta)) ** 2 + v**2) / (
        (u + np.sin(theta) * np.tan(theta)) ** 2 + v**2)
    r_s, r_p = fresnel_reflectance(c, n, k)
    np.testing.assert_allclose(r_s, rs, rtol=1e-10)
    np.testing.assert_allclose(r_p, rp, rtol=1e-9, atol=1e-14)


def test_branch_of_square_root_for_metals_below_unity():
    """Re w >= 0, Im w <= 0 for n < 1 metals and for n < sin β with k = 0 (the ±0 case)."""
    for n, k in [(0.05, 4.0), (0.184, 3.431), (0.5, 0.0), (0.806, 4.933)]:
        beta = np.radians(np.linspace(0, 89.9, 200))
        eta = n - 1j * k
        w = branch_sqrt(eta**2 - np.sin(beta) ** 2 + 0j)
        assert np.all(w.real >= 0)
        assert np.all(w.imag <= 0)
        r_s, r_p = fresnel_reflectance(np.cos(beta), n, k)
        assert np.all((r_s <= 1 + 1e-12) & (r_p <= 1 + 1e-12))
    # A plain complex sqrt of a negative real with +0.0 imaginary part picks +i: ours must not.
    assert branch_sqrt(np.array([-0.65 + 0.0j])).imag[0] < 0
