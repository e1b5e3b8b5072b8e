"""The Priest–Meier pBRDF: seed Eq. 2 oracles, closed forms, independent Jones path, options."""

import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from leopol_addon.optics.mueller import A_INV, A, stokes_from_field
from leopol_addon.optics.pbrdf import (
    PBRDFOptions,
    facet_geometry,
    macro_bases,
    pbrdf_angles,
    pbrdf_mueller,
    pbrdf_stokes_unpolarized,
    slope_distribution,
    smith_g1,
)
from leopol_addon.optics.stokes import aop_deg, dolp

AL = (1.015, 6.627)
R = np.radians
Z = np.array([0.0, 0.0, 1.0])


# ----------------------------------------------------------------- independent references
def fresnel_ref(cos_b, n, k):
    """Textbook Fresnel with N = n - ik, written independently of the module (scalar)."""
    eta = complex(n, -k)
    sin2 = 1 - cos_b**2
    w = complex(np.sqrt(complex(eta * eta - sin2)))
    if w.real < 0 or (w.real == 0 and w.imag > 0):
        w = -w
    a_s = (cos_b - w) / (cos_b + w)
    a_p = (eta * eta * cos_b - w) / (eta * eta * cos_b + w)
    return a_s, a_p


def seed_eq2_f00(ti, pi, tr, pr, n, k, sigma):
    """Seed Eq. 2 with M00 = (Rs + Rp)/2, from angles only (spherical trigonometry)."""
    cos2b = math.cos(ti) * math.cos(tr) + math.sin(ti) * math.sin(tr) * math.cos(pr - pi)
    beta = 0.5 * math.acos(cos2b)
    alpha = math.acos((math.cos(ti) + math.cos(tr)) / (2 * math.cos(beta)))
    a_s, a_p = fresnel_ref(math.cos(beta), n, k)
    m00 = 0.5 * (abs(a_s) ** 2 + abs(a_p) ** 2)
    pref = 1 / ((2 * math.pi) * (4 * sigma**2) * math.cos(alpha) ** 4)
    f = pref * math.exp(-math.tan(alpha) ** 2 / (2 * sigma**2)) / (math.cos(ti) * math.cos(tr))
    dol = abs(abs(a_s) ** 2 - abs(a_p) ** 2) / (abs(a_s) ** 2 + abs(a_p) ** 2)
    return f * m00, dol, math.degrees(beta), math.degrees(alpha)


def random_unit(rng, n=None):
    v = rng.normal(size=(3,) if n is None else (n, 3))
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def right_handed_basis(rng, k_prop):
    """A random basis (x, y) with x × y = k_prop."""
    x = np.cross(k_prop, random_unit(rng))
    x /= np.linalg.norm(x)
    return x, np.cross(k_prop, x)


# ----------------------------------------------------------------- oracles (physics.md §5)
@pytest.mark.parametrize(
    ("n", "k", "f00", "dolp_ref"),
    [(1.015, 6.627, 0.899412, 0.016472), (1.5, 0.0, 0.041872, 0.495358)],
)
def test_oracle_geometry(n, k, f00, dolp_ref):
    m = pbrdf_angles(R(30), 0.0, R(40), R(150), n, k, 0.2)
    assert m[0, 0] == pytest.approx(f00, abs=1e-6)
    assert dolp(m[:, 0]) == pytest.approx(dolp_ref, abs=1e-6)
    ref_f, ref_dolp, beta, alpha = seed_eq2_f00(R(30), 0.0, R(40), R(150), n, k, 0.2)
    assert m[0, 0] == pytest.approx(ref_f, rel=1e-12)
    assert dolp(m[:, 0]) == pytest.approx(ref_dolp, rel=1e-10)
    assert beta == pytest.approx(33.6757, abs=1e-4)
    assert alpha == pytest.approx(11.3078, abs=1e-4)
    g = facet_geometry(*macro_bases(R(30), 0.0, R(40), R(150))[:2], Z)
    assert slope_distribution(g.cos_alpha, 0.2) == pytest.approx(2.610655, abs=1e-6)


def test_specular_oracle():
    m = pbrdf_angles(R(45), 0.0, R(45), R(180), *AL, 0.2)
    a_s, a_p = fresnel_ref(math.cos(R(45)), *AL)
    fres = 0.5 * (abs(a_s) ** 2 + abs(a_p) ** 2)
    assert m[0, 0] == pytest.approx(fres / (4 * math.pi * 0.2**2), rel=1e-12)
    assert m[0, 0] == pytest.approx(1.81313, abs=1e-5)


def test_specular_normal_incidence_is_mirror_in_macro_bases():
    m = pbrdf_angles(0.0, 0.0, 0.0, 0.0, *AL, 0.2)
    np.testing.assert_allclose(m / m[0, 0], np.diag([1, 1, -1, -1]), atol=1e-12)


@pytest.mark.parametrize("sigma", [0.05, 0.1, 0.2, 0.5, 1.0])
def test_slope_distribution_normalised(sigma):
    alpha = np.linspace(0, np.pi / 2, 400001)
    integrand = slope_distribution(np.cos(alpha), sigma) * np.cos(alpha) * np.sin(alpha)
    integral = 0.5 * np.sum((integrand[1:] + integrand[:-1]) * np.diff(alpha))  # trapezoid
    assert 2 * np.pi * integral == pytest.approx(1.0, abs=1e-6)


def test_random_geometries_match_seed_eq2():
    rng = np.random.default_rng(7)
    ti, tr = rng.uniform(0, R(80), (2, 200))
    pi, pr = rng.uniform(0, 2 * np.pi, (2, 200))
    sig = rng.uniform(0.05, 0.6, 200)
    m = pbrdf_angles(ti, pi, tr, pr, 0.806, 4.933, sig)
    for j in range(200):
        ref_f, ref_dolp, _, _ = seed_eq2_f00(ti[j], pi[j], tr[j], pr[j], 0.806, 4.933, sig[j])
        assert m[j, 0, 0] == pytest.approx(ref_f, rel=1e-9, abs=1e-300)
        if ref_f < 1e-200:  # the lobe underflows: S0 -> 0 is masked to DOP 0 (tested elsewhere)
            continue
        assert dolp(m[j, :, 0]) == pytest.approx(ref_dolp, rel=1e-8, abs=1e-12)


# ----------------------------------------------------------------- independent Jones path
def test_full_mueller_equals_kron_of_jones_chain():
    """M/f_scalar = A (J⊗J*) A⁻¹ with J = P_out diag(a_s, a_p) P_in, built here from vectors."""
    rng = np.random.default_rng(3)
    compared = 0
    for _ in range(120):
        n_vec = random_unit(rng)
        k_s, k_v = random_unit(rng), random_unit(rng)
        k_s = k_s if k_s @ n_vec > 0.05 else -k_s
        k_v = k_v if k_v @ n_vec > 0.05 else -k_v
        if k_s @ n_vec <= 0.05 or k_v @ n_vec <= 0.05:
            continue
        nn, kk, sig = rng.uniform(0.1, 3), rng.uniform(0, 6), rng.uniform(0.05, 0.5)
        b_in = right_handed_basis(rng, -k_s)
        b_out = right_handed_basis(rng, k_v)
        m = pbrdf_mueller(k_s, k_v, n_vec, nn, kk, sig, in_basis=b_in, out_basis=b_out)
        s = np.cross(k_s, k_v)
        s /= np.linalg.norm(s)
        p_in, p_out = np.cross(-k_s, s), np.cross(k_v, s)
        cos_b = math.sqrt((1 + k_s @ k_v) / 2)
        a_s, a_p = fresnel_ref(cos_b, nn, kk)
        p_o = np.array([[b_out[0] @ s, b_out[0] @ p_out], [b_out[1] @ s, b_out[1] @ p_out]])
        p_i = np.array([[s @ b_in[0], s @ b_in[1]], [p_in @ b_in[0], p_in @ b_in[1]]])
        jones = p_o @ np.diag([a_s, a_p]) @ p_i
        m_ref = np.real(A @ np.kron(jones, np.conj(jones)) @ A_INV)
        h = (k_s + k_v) / np.linalg.norm(k_s + k_v)
        ca = h @ n_vec
        d = math.exp(-(1 - ca**2) / ca**2 / (2 * sig**2)) / (2 * math.pi * sig**2 * ca**4)
        scale = d / (4 * (k_s @ n_vec) * (k_v @ n_vec))
        if scale < 1e-200:  # far outside the lobe: denormal range, nothing to compare
            continue
        np.testing.assert_allclose(m, scale * m_ref, rtol=1e-12, atol=1e-14 * scale)
        # Non-depolarizing: Σ Mij² = 4 M00².
        assert np.sum(m**2) == pytest.approx(4 * m[0, 0] ** 2, rel=1e-9)
        compared += 1
    assert compared >= 20


@settings(max_examples=150, deadline=None)
@given(
    st.floats(0, 85), st.floats(0, 360), st.floats(0, 85), st.floats(0, 360),
    st.floats(0.05, 5), st.floats(0, 8), st.floats(0.01, 1.0),
    st.floats(-1, 1), st.floats(-1, 1), st.floats(-1, 1), st.floats(-1, 1),
)
def test_realizability_random_geometry(ti, pi, tr, pr, n, k, sig, e1r, e1i, e2r, e2i):
    """Output DOP <= 1 for any fully polarized input (with and without the diffuse term)."""
    e = np.array([e1r + 1j * e1i, e2r + 1j * e2i])
    if np.abs(e).max() < 1e-3:
        return
    s_in = stokes_from_field(e)
    for opts, rho in ((PBRDFOptions(), 0.0), (PBRDFOptions("smith", True), 0.3)):
        m = pbrdf_angles(R(ti), R(pi), R(tr), R(pr), n, k, sig, diffuse_albedo=rho, options=opts)
        s_out = m @ s_in
        assert np.all(np.isfinite(s_out))
        if s_out[0] > 1e-300:
            assert np.linalg.norm(s_out[1:]) <= s_out[0] * (1 + 1e-9)


# ----------------------------------------------------------------- closed forms (physics.md §5)
def test_dolp_independent_of_sigma_and_facet_orientation():
    rng = np.random.default_rng(11)
    k_s, k_v = random_unit(rng), random_unit(rng)
    normals = random_unit(rng, 400)
    ok = (normals @ k_s > 0.02) & (normals @ k_v > 0.02)
    normals = normals[ok]
    sig = rng.uniform(0.02, 1.0, len(normals))
    s = pbrdf_stokes_unpolarized(k_s, k_v, normals, 1.5, 0.0, sig)
    cos_b = math.sqrt((1 + k_s @ k_v) / 2)
    a_s, a_p = fresnel_ref(cos_b, 1.5, 0.0)
    rs, rp = abs(a_s) ** 2, abs(a_p) ** 2
    closed = abs(rs - rp) / (rs + rp)
    np.testing.assert_allclose(dolp(s), closed, rtol=1e-10)
    np.testing.assert_allclose(s[:, 3], 0.0, atol=1e-15)


def test_e_vector_perpendicular_to_scattering_plane():
    rng = np.random.default_rng(5)
    compared = 0
    for _ in range(200):
        n_vec = random_unit(rng)
        k_s, k_v = random_unit(rng), random_unit(rng)
        if k_s @ n_vec < 0.05 or k_v @ n_vec < 0.05:
            continue
        basis = right_handed_basis(rng, k_v)
        s = pbrdf_stokes_unpolarized(k_s, k_v, n_vec, 1.5, 0.0, 0.3, out_basis=basis)
        if dolp(s) < 1e-6:
            continue
        ang = np.radians(aop_deg(s))
        e_vec = np.cos(ang) * basis[0] + np.sin(ang) * basis[1]
        perp = np.cross(k_s, k_v)
        perp /= np.linalg.norm(perp)
        assert abs(e_vec @ perp) == pytest.approx(1.0, abs=1e-9)  # Rs > Rp for a dielectric
        compared += 1
    assert compared >= 20


def test_stokes_unpolarized_is_first_column():
    rng = np.random.default_rng(2)
    k_s, k_v = random_unit(rng, 50), random_unit(rng, 50)
    normals = random_unit(rng, 50)
    m = pbrdf_mueller(k_s, k_v, normals, *AL, 0.3, diffuse_albedo=0.2,
                      options=PBRDFOptions(diffuse=True))
    s = pbrdf_stokes_unpolarized(k_s, k_v, normals, *AL, 0.3, diffuse_albedo=0.2,
                                 options=PBRDFOptions(diffuse=True))
    np.testing.assert_allclose(s, m[..., :, 0], rtol=1e-13, atol=1e-15)


# ----------------------------------------------------------------- options
def smith_g1_ref(theta, sigma):
    a = 1 / (math.sqrt(2) * sigma * math.tan(theta))
    lam = 0.5 * (math.erf(a) - 1) + math.exp(-a * a) / (2 * a * math.sqrt(math.pi))
    return 1 / (1 + lam)


@pytest.mark.parametrize("sigma", [0.05, 0.2, 0.6])
def test_smith_against_erf_closed_form(sigma):
    for th in np.radians([1, 20, 45, 70, 85, 89]):
        assert smith_g1(math.cos(th), sigma) == pytest.approx(smith_g1_ref(th, sigma), rel=1e-14)
    assert smith_g1(1.0, sigma) == 1.0
    assert smith_g1(0.0, sigma) == 0.0


def test_smith_option_scales_by_both_g1():
    ti, tr = R(60), R(70)
    plain = pbrdf_angles(ti, 0.0, tr, R(170), *AL, 0.3)
    shadowed = pbrdf_angles(ti, 0.0, tr, R(170), *AL, 0.3, options=PBRDFOptions("smith"))
    g = smith_g1_ref(ti, 0.3) * smith_g1_ref(tr, 0.3)
    np.testing.assert_allclose(shadowed, plain * g, rtol=1e-13)


def test_diffuse_term_dilutes_dolp():
    rho = 0.5
    geo = (R(40), 0.0, R(30), R(90))
    spec = pbrdf_angles(*geo, 1.5, 0.0, 0.2)
    both = pbrdf_angles(*geo, 1.5, 0.0, 0.2, diffuse_albedo=rho,
                        options=PBRDFOptions(diffuse=True))
    assert both[0, 0] == pytest.approx(spec[0, 0] + rho / np.pi, rel=1e-12)
    np.testing.assert_allclose(both[1:, :], spec[1:, :], atol=1e-15)
    expected = dolp(spec[:, 0]) * spec[0, 0] / (spec[0, 0] + rho / np.pi)
    assert dolp(both[:, 0]) == pytest.approx(expected, rel=1e-12)
    off = pbrdf_angles(*geo, 1.5, 0.0, 0.2, diffuse_albedo=rho)  # paper mode ignores ρd
    np.testing.assert_allclose(off, spec)
