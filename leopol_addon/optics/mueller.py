"""Jones and Mueller algebra (physics.md §4), vectorised over leading axes.

Jones matrices are ``J = [[Tss, Tps], [Tsp, Tpp]]`` with ``E_out = J @ E_in`` in (s, p) or (x, y)
bases; Stokes vectors are ``S = (|E1|²+|E2|², |E1|²-|E2|², 2 Re(E1 E2*), -2 Im(E1 E2*))``.
The Mueller matrix is ``M = A (J ⊗ J*) A⁻¹``. The seed paper's Eq. (3) is garbled and is not used.

Beam bases: a basis (x, y) of a beam propagating along ``k`` is right-handed with it
(x × y = k). :func:`beam_basis` builds one from a reference vector (the only place in leopol
that does, with its one fallback where the reference is parallel to the beam) and
:func:`basis_rotation` gives the Stokes rotation between two bases of one beam.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray

from . import _vec
from ._vec import Vec

#: Below this |ref × k| (unit vectors: the sine of their angle) the reference no longer defines
#: a plane with the beam, and :func:`beam_basis` falls back to a fixed axis.
BASIS_DEGENERATE = 1e-9

#: Maps the coherency vector E ⊗ E* = (E1E1*, E1E2*, E2E1*, E2E2*) to the Stokes vector.
A = np.array(
    [[1, 0, 0, 1], [1, 0, 0, -1], [0, 1, 1, 0], [0, 1j, -1j, 0]], dtype=complex
)
A_INV = np.linalg.inv(A)


def stokes_from_field(e: ArrayLike) -> NDArray[np.float64]:
    """Stokes vector (..., 4) of a fully polarized field with Jones vector e (..., 2)."""
    e = np.asarray(e, dtype=complex)
    e1, e2 = e[..., 0], e[..., 1]
    c = e1 * np.conj(e2)
    return np.stack(
        [np.abs(e1) ** 2 + np.abs(e2) ** 2, np.abs(e1) ** 2 - np.abs(e2) ** 2, 2 * c.real,
         -2 * c.imag],
        axis=-1,
    )


def jones_to_mueller_kron(jones: ArrayLike) -> NDArray[np.float64]:
    """Mueller matrix (..., 4, 4) as literally ``A (J ⊗ J*) A⁻¹`` (the defining form)."""
    j = np.asarray(jones, dtype=complex)
    kron = np.einsum("...ac,...bd->...abcd", j, np.conj(j)).reshape(j.shape[:-2] + (4, 4))
    return np.real(A @ kron @ A_INV)


def jones_to_mueller(jones: ArrayLike) -> NDArray[np.float64]:
    """Mueller matrix (..., 4, 4) of Jones matrices (..., 2, 2), element by element.

    Same result as :func:`jones_to_mueller_kron` (tested), written out so that it costs a few
    array products instead of two batched complex 4×4 matrix products.
    """
    j = np.asarray(jones, dtype=complex)
    tss, tps, tsp, tpp = j[..., 0, 0], j[..., 0, 1], j[..., 1, 0], j[..., 1, 1]
    a_ss, a_sp, a_ps, a_pp = (np.abs(t) ** 2 for t in (tss, tsp, tps, tpp))
    x1 = tss * np.conj(tps)
    x2 = tsp * np.conj(tpp)
    y1 = tss * np.conj(tsp)
    y2 = tps * np.conj(tpp)
    z1 = tss * np.conj(tpp)
    z2 = tps * np.conj(tsp)
    m = np.empty(j.shape[:-2] + (4, 4))
    m[..., 0, 0] = 0.5 * (a_ss + a_sp + a_ps + a_pp)
    m[..., 0, 1] = 0.5 * (a_ss + a_sp - a_ps - a_pp)
    m[..., 0, 2] = (x1 + x2).real
    m[..., 0, 3] = (x1 + x2).imag
    m[..., 1, 0] = 0.5 * (a_ss - a_sp + a_ps - a_pp)
    m[..., 1, 1] = 0.5 * (a_ss - a_sp - a_ps + a_pp)
    m[..., 1, 2] = (x1 - x2).real
    m[..., 1, 3] = (x1 - x2).imag
    m[..., 2, 0] = (y1 + y2).real
    m[..., 2, 1] = (y1 - y2).real
    m[..., 2, 2] = (z1 + z2).real
    m[..., 2, 3] = (z1 - z2).imag
    m[..., 3, 0] = -(y1 + y2).imag
    m[..., 3, 1] = -(y1 - y2).imag
    m[..., 3, 2] = -(z1 + z2).imag
    m[..., 3, 3] = (z1 - z2).real
    return m


def rotation_mueller_cs(cos_2psi: ArrayLike, sin_2psi: ArrayLike) -> NDArray[np.float64]:
    """:func:`rotation_mueller` from (cos 2ψ, sin 2ψ), e.g. of :func:`basis_rotation`."""
    c, s = np.broadcast_arrays(np.asarray(cos_2psi, dtype=float),
                               np.asarray(sin_2psi, dtype=float))
    m = np.zeros(c.shape + (4, 4))
    m[..., 0, 0] = 1.0
    m[..., 3, 3] = 1.0
    m[..., 1, 1] = c
    m[..., 1, 2] = s
    m[..., 2, 1] = -s
    m[..., 2, 2] = c
    return m


def rotation_mueller(psi: ArrayLike) -> NDArray[np.float64]:
    """Mueller matrix (..., 4, 4) that re-expresses a Stokes vector in a basis rotated by ψ.

    If the new basis is ``x' = cos ψ x + sin ψ y``, ``y' = -sin ψ x + cos ψ y`` (ψ counter-
    clockwise from x toward y, radians) then ``S' = rotation_mueller(ψ) @ S``: S1 and S2 turn
    by -2ψ, S0 and S3 are unchanged.
    """
    psi = np.asarray(psi, dtype=float)
    return rotation_mueller_cs(np.cos(2 * psi), np.sin(2 * psi))


def _fallback_reference(k: Vec) -> Vec:
    """The fallback reference of :func:`beam_basis`: the y axis, or the x axis for a beam
    within 26° of ±y (|k_y| >= 0.9)."""
    use_y = np.abs(k[1]) < 0.9
    one, zero = np.ones_like(use_y, dtype=float), np.zeros_like(use_y, dtype=float)
    return (np.where(use_y, zero, one), np.where(use_y, one, zero), zero)


def _beam_basis(k: Vec, ref: Vec) -> tuple[Vec, Vec]:
    """:func:`beam_basis` on component tuples (k unit)."""
    x, norm = _vec.unit(_vec.cross(ref, k))
    degenerate = norm <= BASIS_DEGENERATE * np.sqrt(_vec.dot(ref, ref))
    if np.any(degenerate):
        x = _vec.select(degenerate, _vec.unit(_vec.cross(_fallback_reference(k), k))[0], x)
    return x, _vec.cross(k, x)


def beam_basis(k: ArrayLike, ref: ArrayLike) -> tuple[NDArray, NDArray]:
    """The basis (x, y) of a beam propagating along the unit vector ``k`` (..., 3) with
    ``x = (ref × k)/|ref × k|`` and ``y = k × x`` (x × y = k), any frame.

    Every beam basis in leopol is one of these: the facet's s/p bases (``ref = k_s`` for the
    reflected beam k_v: x = s ∝ k_s × k_v), the paper's macro-surface bases (``ref`` = the
    surface normal: s_out ∝ n × k_v, s_in ∝ k_s × n), a camera's Stokes basis (``ref`` = the
    camera's up axis: x = image right). The one fallback: where ``ref`` is parallel to ``k``
    (|ref × k| <= BASIS_DEGENERATE·|ref|: backscatter for the facet basis, a beam along the
    normal for the macro basis) ``ref`` is replaced by the y axis, or by the x axis when
    |k_y| >= 0.9. Unpolarized light does not see the choice; a polarization angle is then
    relative to that basis (pass explicit bases to pin it down).
    """
    k = np.asarray(k, dtype=float)
    ref = np.asarray(ref, dtype=float)
    shape = np.broadcast_shapes(k.shape, ref.shape)
    x, y = _beam_basis(_vec.split3(np.broadcast_to(k, shape)),
                       _vec.split3(np.broadcast_to(ref, shape)))
    return _vec.stack3(x), _vec.stack3(y)


def _rotation_cs(to_x: Vec, from_x: Vec, from_y: Vec) -> tuple[NDArray, NDArray]:
    """:func:`basis_rotation` on component tuples."""
    c = _vec.dot(to_x, from_x)
    s = _vec.dot(to_x, from_y)
    return c * c - s * s, 2.0 * c * s


def basis_rotation(from_x: ArrayLike, from_y: ArrayLike,
                   to_x: ArrayLike) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(cos 2ψ, sin 2ψ) of the rotation that re-expresses a Stokes vector given in the beam
    basis (from_x, from_y) in the basis of the same beam whose x axis is ``to_x`` (unit, ⟂
    the beam; all (..., 3)): ψ is the angle of to_x from from_x toward from_y, and
    ``rotation_mueller_cs(cos 2ψ, sin 2ψ) @ S`` is S in the new basis."""
    return _rotation_cs(*(_vec.as_vec(v) for v in (to_x, from_x, from_y)))


def basis_change_jones(from_x: ArrayLike, from_y: ArrayLike, to_x: ArrayLike,
                       to_y: ArrayLike) -> NDArray[np.float64]:
    """Real 2×2 Jones matrix (..., 2, 2) re-expressing a transverse field given in the basis
    (from_x, from_y) in the basis (to_x, to_y): ``P[i, j] = to_i · from_j``. All (..., 3)."""
    fx, fy, tx, ty = (np.asarray(v, dtype=float) for v in (from_x, from_y, to_x, to_y))
    p = np.empty(np.broadcast_shapes(fx.shape, fy.shape, tx.shape, ty.shape)[:-1] + (2, 2))
    p[..., 0, 0] = np.sum(tx * fx, axis=-1)
    p[..., 0, 1] = np.sum(tx * fy, axis=-1)
    p[..., 1, 0] = np.sum(ty * fx, axis=-1)
    p[..., 1, 1] = np.sum(ty * fy, axis=-1)
    return p
