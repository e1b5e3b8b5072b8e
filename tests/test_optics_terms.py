"""The named terms of the pBRDF and their composition: each against an independent form, and
pbrdf_mueller / pbrdf_stokes_unpolarized as their product (to 1e-12 relative)."""

import math

import numpy as np
import pytest

from leopol_addon.errors import LeopolError
from leopol_addon.optics.fresnel import fresnel_amplitudes, fresnel_mueller
from leopol_addon.optics.mueller import (
    BASIS_DEGENERATE,
    basis_rotation,
    beam_basis,
    jones_to_mueller_kron,
    rotation_mueller_cs,
    stokes_from_field,
)
from leopol_addon.optics.pbrdf import (
    PBRDFOptions,
    facet_geometry,
    macro_bases,
    microfacet_scale,
    pbrdf_mueller,
    pbrdf_stokes_unpolarized,
    slope_distribution,
    smith_g1,
)
from leopol_addon.optics.spec import SIGMA_FLOOR, effective_sigma


def _unit(v):
    return v / np.linalg.norm(v, axis=-1, keepdims=True)


def _sample(rng, rows):
    """Random k_s, k_v, normals with both beams above the surface for most rows."""
    normal = _unit(rng.normal(size=(rows, 3)))
    k_s = _unit(normal + rng.normal(size=(rows, 3)) * 0.8)
    k_v = _unit(normal + rng.normal(size=(rows, 3)) * 0.8)
    return k_s, k_v, normal


def test_fresnel_mueller_is_kron_of_diagonal_jones():
    rng = np.random.default_rng(1)
    c = rng.uniform(0, 1, 300)
    n, k = rng.uniform(0.05, 5, 300), rng.uniform(0, 8, 300)
    k[::4] = 0.0
    a_s, a_p = fresnel_amplitudes(c, n, k)
    jones = np.zeros((300, 2, 2), dtype=complex)
    jones[:, 0, 0], jones[:, 1, 1] = a_s, a_p
    np.testing.assert_allclose(fresnel_mueller(c, n, k), jones_to_mueller_kron(jones),
                               rtol=1e-13, atol=1e-15)


def test_beam_basis_right_handed_and_from_reference():
    rng = np.random.default_rng(2)
    k = _unit(rng.normal(size=(200, 3)))
    ref = _unit(rng.normal(size=(200, 3)))
    x, y = beam_basis(k, ref)
    np.testing.assert_allclose(np.cross(x, y), k, atol=1e-14)
    np.testing.assert_allclose(np.linalg.norm(x, axis=-1), 1.0, atol=1e-14)
    np.testing.assert_allclose(x, _unit(np.cross(ref, k)), atol=1e-13)


@pytest.mark.parametrize("k", [[0, 0, 1.0], [0, 0, -1.0], [0, 1.0, 0], [0.6, 0.8, 0]])
def test_beam_basis_one_fallback_for_parallel_reference(k):
    """ref ∥ k: the reference becomes the y axis, or x when |k_y| >= 0.9 (documented)."""
    k = np.array(k)
    for ref in (k, -3 * k, k + BASIS_DEGENERATE / 10 * np.array([1.0, 2.0, 3.0])):
        x, y = beam_basis(k, ref)
        axis = np.array([0, 1.0, 0]) if abs(k[1]) < 0.9 else np.array([1.0, 0, 0])
        np.testing.assert_allclose(x, _unit(np.cross(axis, k)), atol=1e-12)
        np.testing.assert_allclose(np.cross(x, y), k, atol=1e-14)


def test_basis_rotation_matches_projected_fields():
    """Rotating the Stokes vector of a field equals the Stokes vector of the field projected
    onto the new basis (built independently from the 3-vector field)."""
    rng = np.random.default_rng(3)
    for _ in range(50):
        k = _unit(rng.normal(size=3))
        x1, y1 = beam_basis(k, _unit(rng.normal(size=3)))
        x2, y2 = beam_basis(k, _unit(rng.normal(size=3)))
        e = rng.normal(size=2) + 1j * rng.normal(size=2)
        field = e[0] * x1 + e[1] * y1
        s1 = stokes_from_field(e)
        s2 = stokes_from_field(np.array([field @ x2, field @ y2]))
        rot = rotation_mueller_cs(*basis_rotation(x1, y1, x2))
        np.testing.assert_allclose(rot @ s1, s2, atol=1e-13 * s1[0])


def test_macro_bases_are_beam_bases_of_the_normal():
    rng = np.random.default_rng(4)
    ti, tr = rng.uniform(0.01, 1.5, (2, 100))
    pi, pr = rng.uniform(-4, 4, (2, 100))
    k_s, k_v, b_in, b_out = macro_bases(ti, pi, tr, pr)
    z = np.array([0.0, 0.0, 1.0])
    np.testing.assert_allclose(b_in[0], beam_basis(-k_s, z)[0], atol=1e-13)
    np.testing.assert_allclose(b_out[0], beam_basis(k_v, z)[0], atol=1e-13)
    np.testing.assert_allclose(b_out[1], beam_basis(k_v, z)[1], atol=1e-13)


@pytest.mark.parametrize("opts", [PBRDFOptions(), PBRDFOptions("smith", diffuse=True)])
def test_mueller_is_product_of_named_terms(opts):
    """pbrdf_mueller = microfacet_scale · R_out · fresnel_mueller · R_in (+ ρ/π in M00), the
    factors from the public functions and multiplied as 4×4 matrices here."""
    rng = np.random.default_rng(5)
    k_s, k_v, normal = _sample(rng, 400)
    n, k, sigma, rho = rng.uniform(0.1, 4, 400), rng.uniform(0, 8, 400), \
        rng.uniform(1e-3, 1, 400), rng.uniform(0, 1, 400)
    b_in = beam_basis(-k_s, _unit(rng.normal(size=(400, 3))))
    b_out = beam_basis(k_v, _unit(rng.normal(size=(400, 3))))
    m = pbrdf_mueller(k_s, k_v, normal, n, k, sigma, diffuse_albedo=rho, options=opts,
                      in_basis=b_in, out_basis=b_out)
    g = facet_geometry(k_s, k_v, normal)
    s, p_out = beam_basis(k_v, k_s)  # the facet basis: s ∝ k_s × k_v
    r_out = rotation_mueller_cs(*basis_rotation(s, p_out, b_out[0]))
    r_in = rotation_mueller_cs(*basis_rotation(b_in[0], b_in[1], s))  # beam basis -> facet s/p
    scale = microfacet_scale(g, effective_sigma(sigma), smith=opts.shadowing == "smith")
    ref = scale[:, None, None] * (r_out @ fresnel_mueller(g.cos_beta, n, k) @ r_in)
    if opts.diffuse:
        ref[:, 0, 0] += np.where(g.valid, rho / np.pi, 0.0)
    assert np.all(np.abs(m - ref) <= 1e-12 * np.abs(ref[:, :1, :1]))  # relative to M00
    assert np.any(g.valid) and np.any(~g.valid)


def test_scale_is_d_g_over_four_cosines():
    rng = np.random.default_rng(6)
    k_s, k_v, normal = _sample(rng, 300)
    g = facet_geometry(k_s, k_v, normal)
    sig = rng.uniform(0.05, 0.8, 300)
    ref = slope_distribution(g.cos_alpha, sig) * smith_g1(g.cos_i, sig) * smith_g1(
        g.cos_r, sig) / (4 * g.cos_i * g.cos_r)
    got = microfacet_scale(g, sig, smith=True)
    ok = g.valid & (g.cos_i > 1e-6) & (g.cos_r > 1e-6)
    np.testing.assert_allclose(got[ok], ref[ok], rtol=1e-14)
    assert np.all(got[~g.valid] == 0)


@pytest.mark.parametrize("one_beta", [True, False])
@pytest.mark.parametrize("opts", [PBRDFOptions(), PBRDFOptions("smith", diffuse=True)])
def test_material_index_equals_per_row_constants(one_beta, opts):
    rng = np.random.default_rng(7)
    rows, mats = 500, 7
    k_s, k_v, normal = _sample(rng, rows)
    if one_beta:  # the renderer's per-face call: one k_s, one k_v, one out-basis
        k_s, k_v = k_s[:1], k_v[:1]
    basis = beam_basis(k_v, np.array([0.0, 1.0, 0.0]))
    n, k = rng.uniform(0.1, 4, mats), rng.uniform(0, 8, mats)
    idx = rng.integers(0, mats, rows)
    sigma, rho = rng.uniform(1e-3, 1, rows), rng.uniform(0, 1, rows)
    a = pbrdf_stokes_unpolarized(k_s, k_v, normal, n, k, sigma, diffuse_albedo=rho,
                                 options=opts, out_basis=basis, material_index=idx)
    b = pbrdf_stokes_unpolarized(k_s, k_v, normal, n[idx], k[idx], sigma, diffuse_albedo=rho,
                                 options=opts, out_basis=basis)
    c = pbrdf_mueller(np.broadcast_to(k_s, (rows, 3)), np.broadcast_to(k_v, (rows, 3)), normal,
                      n[idx], k[idx], sigma, diffuse_albedo=rho, options=opts,
                      out_basis=tuple(np.broadcast_to(v, (rows, 3)) for v in basis))[..., 0]
    assert a.shape == b.shape == c.shape == (rows, 4)
    np.testing.assert_allclose(a, b, rtol=1e-14, atol=0)
    tol = 1e-13 * np.abs(c[:, :1])
    assert np.all(np.abs(a - c) <= tol)


def test_material_index_validated():
    z = np.array([0.0, 0.0, 1.0])
    with pytest.raises(LeopolError, match="material_index"):
        pbrdf_stokes_unpolarized(z, z, z, [1.5, 2.0], [0.0, 0.0], 0.2, material_index=[2])
    with pytest.raises(LeopolError, match="material_index"):
        pbrdf_stokes_unpolarized(z, z, z, [1.5, 2.0], [0.0, 0.0], 0.2, material_index=[0.5])
    with pytest.raises(LeopolError, match="n and k"):
        pbrdf_stokes_unpolarized(z, z, z, 1.5, 0.0, 0.2, material_index=[0])


def test_effective_sigma_is_the_documented_floor():
    np.testing.assert_array_equal(effective_sigma([1e-12, SIGMA_FLOOR, 0.3]),
                                  [SIGMA_FLOOR, SIGMA_FLOOR, 0.3])
    z = np.array([0.0, 0.0, 1.0])
    k = np.array([math.sin(0.3), 0.0, math.cos(0.3)])
    below = pbrdf_stokes_unpolarized(k, k * [-1, 1, 1], z, 1.5, 0.0, 1e-9)
    at = pbrdf_stokes_unpolarized(k, k * [-1, 1, 1], z, 1.5, 0.0, SIGMA_FLOOR)
    np.testing.assert_array_equal(below, at)
