"""Extreme optical constants (issue 16 item 5) and a property-based test over the whole input
domain: directions anywhere on the sphere (grazing, exact backscatter, along the normal),
n in (0, 1e300], k in [0, 1e300], σ from far below its floor to 1e300, ρd in [0, 1], every
option. Asserted: finite everywhere, S0 >= 0, DOP in [0, 1], Σ Mij² <= 4 M00² and the Cloude
coherency matrix positive semi-definite (Mueller realizability) where M00 is above underflow."""

import math
import warnings

import numpy as np
import pytest
from hypothesis import assume, given, settings
from hypothesis import strategies as st

from leopol_addon.optics import fresnel
from leopol_addon.optics.fresnel import (
    fresnel_amplitudes,
    fresnel_mueller_terms,
    fresnel_reflectance,
    normal_reflectance,
)
from leopol_addon.optics.mueller import A_INV, A, jones_to_mueller_kron
from leopol_addon.optics.pbrdf import (
    PBRDFOptions,
    facet_geometry,
    microfacet_scale,
    pbrdf_mueller,
    pbrdf_stokes_unpolarized,
)
from leopol_addon.optics.stokes import dolp

OPTIONS = [PBRDFOptions(), PBRDFOptions("smith"), PBRDFOptions(diffuse=True),
           PBRDFOptions("smith", diffuse=True)]
HUGE = [1e100, 1.0000001e100, 1.35e154, 1e200, 1e300, 1.7e308]


def coherency_eigenvalues(m):
    """Eigenvalues of the Cloude coherency matrix of Mueller matrices (..., 4, 4): with
    W = A⁻¹ M A = Σ J⊗J* (physics.md §4), C[(a,c),(b,d)] = W[(a,b),(c,d)] = Σ vec(J) vec(J)ᴴ
    is Hermitian positive semi-definite iff M is a realizable (sum of non-depolarizing) one."""
    w = A_INV @ m @ A
    lead = w.shape[:-2]
    c = w.reshape(lead + (2, 2, 2, 2)).swapaxes(-3, -2).reshape(lead + (4, 4))
    return np.linalg.eigvalsh(0.5 * (c + np.conj(np.swapaxes(c, -1, -2))))


def test_coherency_check_can_fail():
    """The realizability test accepts a Jones-derived matrix and a depolarizer, rejects a
    non-physical 'Mueller' matrix with DOP-preserving but too large off-diagonal terms."""
    rng = np.random.default_rng(0)
    j = rng.normal(size=(2, 2)) + 1j * rng.normal(size=(2, 2))
    m = jones_to_mueller_kron(j)
    assert coherency_eigenvalues(m).min() >= -1e-12 * m[0, 0]
    assert coherency_eigenvalues(np.diag([1.0, 0, 0, 0])).min() >= 0
    assert coherency_eigenvalues(np.diag([1.0, 1.0, 1.0, -1.0])).min() < -0.1  # not physical


@pytest.mark.parametrize("n", [*HUGE, 1.0, 5e-324])
@pytest.mark.parametrize("k", [0.0, *HUGE])
def test_fresnel_finite_and_bounded_for_any_finite_constants(n, k):
    c = np.array([0.0, 1e-300, 1e-8, 0.3, 0.7, 1.0])
    a_s, a_p = fresnel_amplitudes(c, n, k)
    rs, rp = fresnel_reflectance(c, n, k)
    assert np.all(np.isfinite(a_s)) and np.all(np.isfinite(a_p))
    assert np.all((rs >= 0) & (rs <= 1 + 1e-12) & (rp >= 0) & (rp <= 1 + 1e-12))
    r0 = normal_reflectance(n, k)
    assert np.isfinite(r0) and 0 <= r0 <= 1
    if max(n, k) >= 1e100:  # the perfect-conductor limit (physics.md §2: a_p = -a_s at β = 0)
        np.testing.assert_allclose(a_s[2:], -1.0, atol=1e-7)
        np.testing.assert_allclose(a_p[2:], 1.0, atol=1e-7)
        assert r0 == pytest.approx(1.0, abs=1e-90)
        mirror = fresnel_mueller_terms(c[2:], n, k).matrix()  # physics.md §2: R·diag(1,1,-1,-1)
        np.testing.assert_allclose(mirror, np.broadcast_to(np.diag([1.0, 1, -1, -1]),
                                                           mirror.shape), atol=1e-7)


def test_inverse_form_agrees_with_direct_form(monkeypatch):
    """The 1/N evaluation used above NK_LARGE, moved down to where the direct form is exact,
    agrees with it (w = N is then good to sin²β/|N|² <= 1e-16)."""
    rng = np.random.default_rng(1)
    c = rng.uniform(0, 1, 400)
    n, k = 10 ** rng.uniform(8, 12, 400), 10 ** rng.uniform(-3, 12, 400)
    direct = fresnel_mueller_terms(c, n, k)
    monkeypatch.setattr(fresnel, "NK_LARGE", 1e7)
    inverse = fresnel_mueller_terms(c, n, k)
    for a, b in zip((direct.half_sum, direct.cross_re, direct.cross_im),
                    (inverse.half_sum, inverse.cross_re, inverse.cross_im), strict=True):
        np.testing.assert_allclose(b, a, rtol=1e-13, atol=1e-15)
    # (Rs - Rp)/2 = O(1/|N|) is a difference of two numbers near 1: both forms carry its
    # rounding, ~1e-16 absolute.
    np.testing.assert_allclose(inverse.half_diff, direct.half_diff, rtol=0, atol=2e-15)


def test_zero_over_zero_limits():
    # |N| below the underflow of N² at normal incidence: a_p = -a_s = (N - 1)/(N + 1) -> -1.
    a_s, a_p = fresnel_amplitudes(1.0, 5e-324, 0.0)
    assert a_s == pytest.approx(1.0) and a_p == pytest.approx(-1.0)
    # n = 1, k = 0 at grazing incidence: no interface, both amplitudes vanish (as for c > 0).
    a_s, a_p = fresnel_amplitudes(0.0, 1.0, 0.0)
    assert a_s == 0 and a_p == 0
    assert fresnel_amplitudes(1e-3, 1.0, 0.0)[0] == pytest.approx(0.0, abs=1e-15)


@pytest.mark.parametrize("n", [1e300, 1.5e154, 1e-300])
def test_pbrdf_of_perfect_conductor_is_the_mirror(n):
    """n or k ≥ 1.35e154 gave NaN (n² overflowed). Now: the perfect-conductor limit, a mirror
    with f00 = D/(4 cos θi cos θr), DoLP = 0, M = f00·R_out·diag(1, 1, -1, -1)·R_in."""
    normal = np.array([0.0, 0.0, 1.0])
    k_s = np.array([0.3, -0.2, 0.9]) / np.linalg.norm([0.3, -0.2, 0.9])
    k_v = np.array([-0.4, 0.1, 0.8]) / np.linalg.norm([-0.4, 0.1, 0.8])
    k = 1e300 if n < 1 else 0.0
    m = pbrdf_mueller(k_s, k_v, normal, n, k, 0.3)
    g = facet_geometry(k_s, k_v, normal)
    f00 = microfacet_scale(g, 0.3)
    assert m[0, 0] == pytest.approx(f00, rel=1e-12)
    assert dolp(m[:, 0]) == pytest.approx(0.0, abs=1e-12)
    assert np.sum(m**2) == pytest.approx(4 * m[0, 0] ** 2, rel=1e-12)


# ------------------------------------------------------------------ the property-based test
def _unit_or_none(x, y, z):
    v = np.array([x, y, z])
    nrm = np.linalg.norm(v)
    return None if not nrm > 1e-6 else v / nrm


coord = st.floats(-1.0, 1.0)
vectors = st.tuples(coord, coord, coord)
# How the directions relate: independent, exact backscatter, forward, along the normal,
# grazing (in the surface plane), and the light on the reflected side of the specular facet.
relation = st.sampled_from(["free", "backscatter", "forward", "along_normal", "grazing_s",
                            "grazing_v", "specular"])
n_values = st.one_of(st.floats(5e-324, 1e300), st.sampled_from([5e-324, 1e-300, 1.0, 1e300]),
                     st.floats(0.05, 5.0))
k_values = st.one_of(st.floats(0.0, 1e300), st.sampled_from([0.0, 1e-300, 1e300]),
                     st.floats(0.0, 10.0))
sigma_values = st.one_of(st.floats(1e-300, 1e300), st.floats(1e-4, 2.0),
                         st.sampled_from([1e-300, 0.005, 1e300]))


def _geometry(rel, a, b, c):
    normal, k_s, k_v = (_unit_or_none(*v) for v in (a, b, c))
    if normal is None or k_s is None or k_v is None:
        return None
    if rel == "backscatter":
        k_v = k_s.copy()
    elif rel == "forward":
        k_v = -k_s
    elif rel == "along_normal":
        k_s = normal.copy()
    elif rel == "grazing_s":
        k_s = np.cross(normal, k_s)
    elif rel == "grazing_v":
        k_v = np.cross(normal, k_v)
    elif rel == "specular":
        k_v = 2 * (k_s @ normal) * normal - k_s
    k_s, k_v = (_unit_or_none(*v) for v in (k_s, k_v))
    if k_s is None or k_v is None:
        return None
    return k_s, k_v, normal


def check_invariants(m, s, rho_min):
    """The asserted properties, on (R, 4, 4) Mueller matrices and their (R, 4) Stokes columns."""
    assert np.all(np.isfinite(m)) and np.all(np.isfinite(s))
    m00 = m[..., 0, 0]
    assert np.all(m00 >= 0) and np.all(s[..., 0] >= 0)
    d = dolp(s)
    assert np.all(np.isfinite(d)) and np.all((d >= 0) & (d <= 1 + 1e-12))
    assert np.all(np.abs(s - m[..., :, 0]) <= 1e-13 * m00[..., None])
    assert np.all(m00 >= rho_min * (1 - 1e-15))
    above = m00 > 1e-300  # above underflow: realizability of the normalised matrices
    mn = m[above] / m00[above][:, None, None]
    assert np.all(np.sum(mn**2, axis=(-2, -1)) <= 4 * (1 + 1e-9))
    assert np.all(coherency_eigenvalues(mn).min(axis=-1) >= -1e-9)
    for s_in in ([1, 1, 0, 0], [1, 0, 1, 0], [1, 0, 0, 1], [1, -1, 0, 0]):
        out = mn @ np.array(s_in, dtype=float)
        assert np.all(np.linalg.norm(out[:, 1:], axis=-1) <= out[:, 0] * (1 + 1e-9) + 1e-12)
    return int(above.sum())


def _log_uniform(rng, lo, hi, size):
    return 10 ** rng.uniform(np.log10(lo), np.log10(hi), size)


@pytest.mark.parametrize("opts", OPTIONS)
def test_whole_input_domain_dense(opts):
    """20,000 random samples per option: directions anywhere on the sphere with a quarter
    of them at exact backscatter, grazing or along the normal; n, k, σ log-uniform over
    [1e-300, 1e300] (k = 0 and σ far below its floor included); ρd uniform in [0, 1]."""
    rng = np.random.default_rng(8)
    rows = 20000
    normal, k_s, k_v = (rng.normal(size=(rows, 3)) for _ in range(3))
    q = rows // 16
    k_v[:q] = k_s[:q]  # exact backscatter
    k_s[q:2 * q] = np.cross(normal[q:2 * q], k_s[q:2 * q])  # grazing incidence
    k_s[2 * q:3 * q] = normal[2 * q:3 * q]  # Sun along the normal
    k_v[3 * q:4 * q] = normal[3 * q:4 * q]  # observer along the normal
    normal, k_s, k_v = (v / np.linalg.norm(v, axis=-1, keepdims=True) for v in (normal, k_s,
                                                                                k_v))
    n = _log_uniform(rng, 1e-300, 1e300, rows)
    k = _log_uniform(rng, 1e-300, 1e300, rows)
    k[::5] = 0.0
    n[1::7] = rng.uniform(0.05, 5, len(n[1::7]))  # and the physical range, densely
    k[2::7] = rng.uniform(0, 10, len(k[2::7]))
    sigma = _log_uniform(rng, 1e-300, 1e300, rows)
    sigma[::3] = rng.uniform(1e-3, 1.0, len(sigma[::3]))
    rho = rng.uniform(0, 1, rows)
    with warnings.catch_warnings():
        warnings.simplefilter("error")
        m = pbrdf_mueller(k_s, k_v, normal, n, k, sigma, diffuse_albedo=rho, options=opts)
        s = pbrdf_stokes_unpolarized(k_s, k_v, normal, n, k, sigma, diffuse_albedo=rho,
                                     options=opts)
    valid = facet_geometry(k_s, k_v, normal).valid
    rho_min = np.where(valid, rho / math.pi, 0.0) if opts.diffuse else 0.0
    assert check_invariants(m, s, rho_min) > rows // 10


@settings(max_examples=300, deadline=None)
@given(relation, vectors, vectors, vectors, n_values, k_values, sigma_values,
       st.floats(0.0, 1.0), st.sampled_from(OPTIONS))
def test_whole_input_domain(rel, a, b, c, n, k, sigma, rho, opts):
    geo = _geometry(rel, a, b, c)
    assume(geo is not None)
    k_s, k_v, normal = geo
    with warnings.catch_warnings():  # no overflow or invalid operation reaches the caller
        warnings.simplefilter("error")
        m = pbrdf_mueller(k_s, k_v, normal, n, k, sigma, diffuse_albedo=rho, options=opts)
        s = pbrdf_stokes_unpolarized(k_s, k_v, normal, n, k, sigma, diffuse_albedo=rho,
                                     options=opts)
    valid = bool(facet_geometry(k_s, k_v, normal).valid)
    check_invariants(m[None], s[None], rho / math.pi if opts.diffuse and valid else 0.0)
