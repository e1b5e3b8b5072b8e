"""Jones → Mueller against independent formulations and the physics invariants."""

import numpy as np
from hypothesis import given, settings
from hypothesis import strategies as st

from leopol_addon.optics.mueller import (
    basis_change_jones,
    jones_to_mueller,
    jones_to_mueller_kron,
    rotation_mueller,
    stokes_from_field,
)

RNG = np.random.default_rng(12345)


def _random_jones(n):
    return RNG.normal(size=(n, 2, 2)) + 1j * RNG.normal(size=(n, 2, 2))


def _mueller_by_propagation(j):
    """Independent construction: column by column from propagated fields.

    The Mueller matrix is linear in S; the Stokes vectors of the four fields (1,0), (0,1),
    (1,1)/√2 and (1,-i)/√2 (S = (1,±1,0,0), (1,0,1,0), (1,0,0,1)) span R⁴.
    """
    fields = np.array([[1, 0], [0, 1], [1, 1], [1, -1j]], dtype=complex)
    fields[2:] /= np.sqrt(2)
    s_in = stokes_from_field(fields)  # (4, 4) rows = inputs
    s_out = stokes_from_field(np.einsum("ij,kj->ki", j, fields))
    return np.linalg.solve(s_in, s_out).T


def test_element_formulas_equal_kron_definition():
    j = _random_jones(500)
    np.testing.assert_allclose(jones_to_mueller(j), jones_to_mueller_kron(j), atol=1e-12)


def test_element_formulas_equal_field_propagation():
    for j in _random_jones(50):
        np.testing.assert_allclose(jones_to_mueller(j), _mueller_by_propagation(j), atol=1e-10)


def test_frobenius_identity_non_depolarizing():
    m = jones_to_mueller(_random_jones(200))
    np.testing.assert_allclose(np.sum(m**2, axis=(-1, -2)), 4 * m[:, 0, 0] ** 2, rtol=1e-12)


def test_ideal_mirror_normal_incidence():
    r = 0.7
    a = np.sqrt(r) * np.exp(0.3j)
    m = jones_to_mueller(np.array([[a, 0], [0, -a]]))
    np.testing.assert_allclose(m, r * np.diag([1, 1, -1, -1]), atol=1e-14)


def test_diattenuator_between_rotations_has_no_m03_m30():
    """J = R(ψ2) diag(a, b) R(ψ1) with real rotations and real a, b gives M03 = M30 = 0."""
    for _ in range(20):
        p1, p2 = RNG.uniform(0, np.pi, 2)
        rot = lambda p: np.array([[np.cos(p), np.sin(p)], [-np.sin(p), np.cos(p)]])  # noqa: E731
        j = rot(p2) @ np.diag([0.9, -0.4]) @ rot(p1)
        m = jones_to_mueller(j)
        assert abs(m[0, 3]) < 1e-14 and abs(m[3, 0]) < 1e-14


def test_rotation_mueller_matches_basis_change():
    for psi in RNG.uniform(-np.pi, np.pi, 10):
        x, y = np.array([1.0, 0, 0]), np.array([0, 1.0, 0])
        x2 = np.cos(psi) * x + np.sin(psi) * y
        y2 = -np.sin(psi) * x + np.cos(psi) * y
        p = basis_change_jones(x, y, x2, y2)
        np.testing.assert_allclose(jones_to_mueller(p), rotation_mueller(psi), atol=1e-12)


@settings(max_examples=200, deadline=None)
@given(st.lists(st.floats(-3, 3, allow_nan=False), min_size=12, max_size=12))
def test_realizability_output_dop_le_one(vals):
    """Any Jones matrix maps fully polarized light to fully polarized light: |S1..3| = S0
    (DOP = 1 <= 1), to rounding — the product M·S cancels down to S0 from terms of size
    max|M|·S0_in, so the tolerance is a few ulps of that, not of the (possibly tiny) S0."""
    v = np.array(vals)
    j = (v[:4] + 1j * v[4:8]).reshape(2, 2)
    if np.abs(j).max() < 1e-6:
        return
    e = v[8:10] + 1j * v[10:12]
    if np.abs(e).max() < 1e-6:
        return
    m, s_in = jones_to_mueller(j), stokes_from_field(e)
    s_out = m @ s_in
    tol = 64 * np.finfo(float).eps * np.abs(m).max() * s_in[0]
    assert s_out[0] >= -tol
    assert abs(np.linalg.norm(s_out[1:]) - s_out[0]) <= tol
