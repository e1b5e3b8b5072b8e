"""Complex Fresnel reflection amplitudes of a facet (physics.md §2).

Conventions: the user gives ``n`` and ``k >= 0`` as tabulated (n + ik); internally the complex
index is ``N = n - ik`` (time dependence exp(+iωt), as Mitsuba). ``w = sqrt(N² - sin²β)`` is
taken on the branch ``Re w >= 0, Im w <= 0`` (forced: a plain complex sqrt may pick the other
branch for metals with n < 1). With ``a_p = (N² cos β - w)/(N² cos β + w)`` the two amplitudes
satisfy ``a_p = -a_s`` at normal incidence, so an ideal mirror has Mueller ``R·diag(1,1,-1,-1)``.
"""

from __future__ import annotations

import numpy as np
from numpy.typing import ArrayLike, NDArray


def branch_sqrt(z: NDArray[np.complex128]) -> NDArray[np.complex128]:
    """sqrt(z) on the branch Re >= 0, Im <= 0 (the root whose wave decays into the medium).

    Physical inputs have Im z = -2nk <= 0. The imaginary part is forced to carry a negative
    sign (also for -0.0 vs +0.0, which decides the root of a negative real z, e.g. k = 0 and
    n < sin β), then the principal root has Re >= 0 and Im <= 0.
    """
    z = np.asarray(z, dtype=complex)
    forced = np.empty_like(z)
    forced.real = z.real
    forced.imag = -np.abs(z.imag)  # -0.0 where Im z == 0
    return np.sqrt(forced)


def complex_index(n: ArrayLike, k: ArrayLike) -> NDArray[np.complex128]:
    """N = n - ik from the tabulated n + ik (k >= 0)."""
    return np.asarray(n, dtype=float) - 1j * np.asarray(k, dtype=float)


def fresnel_amplitudes(
    cos_beta: ArrayLike, n: ArrayLike, k: ArrayLike
) -> tuple[NDArray[np.complex128], NDArray[np.complex128]]:
    """Reflection amplitudes (a_s, a_p) at local incidence angle β.

    cos_beta: cos β in [0, 1] (clipped); n, k: broadcastable to cos_beta. Returns complex
    arrays of the broadcast shape. ``|a_s|² = Rs``, ``|a_p|² = Rp``.
    """
    c = np.clip(np.asarray(cos_beta, dtype=float), 0.0, 1.0)
    eta = complex_index(n, k)
    eta2 = eta * eta
    sin2 = 1.0 - c * c
    w = branch_sqrt(eta2 - sin2)
    a_s = (c - w) / (c + w)
    a_p = (eta2 * c - w) / (eta2 * c + w)
    return a_s, a_p


def half_sum_diff_one_beta(cos_beta: float, n: NDArray, k: NDArray) -> NDArray[np.float64]:
    """``[0.5 (Rs + Rp), 0.5 (Rs - Rp)]`` (2, ...) at one β for arrays of n, k (k >= 0 finite).

    For the pBRDF's trusted entry: bitwise the values of :func:`fresnel_amplitudes` with
    ``Rs = a_s.real² + a_s.imag²`` (likewise Rp) at ``cos_beta`` (a float in [0, 1]) broadcast
    to n's shape — the same IEEE operations on the same values, a_s and a_p evaluated as one
    (2, ...) array, the branch forced in place (tests/test_optics_pbrdf_trusted.py)."""
    eta = complex_index(n, k)
    eta2 = eta * eta
    z = eta2 - (1.0 - cos_beta * cos_beta)
    zi = z.imag
    np.abs(zi, out=zi)
    np.negative(zi, out=zi)  # branch_sqrt: Im forced to -|Im|
    w = np.sqrt(z)
    top = np.empty((2,) + z.shape, dtype=complex)
    top[0] = cos_beta
    np.multiply(eta2, cos_beta, out=top[1])
    amp = np.subtract(top, w)
    amp /= np.add(top, w, out=top)  # (a_s, a_p)
    r = np.square(amp.real)
    r += np.square(amp.imag)
    half = np.empty_like(r)
    np.add(r[0], r[1], out=half[0])
    np.subtract(r[0], r[1], out=half[1])
    half *= 0.5
    return half


def fresnel_reflectance(
    cos_beta: ArrayLike, n: ArrayLike, k: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Intensity reflectances (Rs, Rp) at local incidence angle β."""
    a_s, a_p = fresnel_amplitudes(cos_beta, n, k)
    return np.abs(a_s) ** 2, np.abs(a_p) ** 2


def normal_reflectance(n: ArrayLike, k: ArrayLike) -> NDArray[np.float64]:
    """R0 = ((n-1)² + k²)/((n+1)² + k²), the closed form at β = 0."""
    n = np.asarray(n, dtype=float)
    k = np.asarray(k, dtype=float)
    return ((n - 1) ** 2 + k**2) / ((n + 1) ** 2 + k**2)
