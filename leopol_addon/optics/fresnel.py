"""Complex Fresnel reflection amplitudes of a facet (physics.md §2).

Conventions: the user gives ``n`` and ``k >= 0`` as tabulated (n + ik); internally the complex
index is ``N = n - ik`` (time dependence exp(+iωt), as Mitsuba). ``w = sqrt(N² - sin²β)`` is
taken on the branch ``Re w >= 0, Im w <= 0`` (forced: a plain complex sqrt may pick the other
branch for metals with n < 1). With ``a_p = (N² cos β - w)/(N² cos β + w)`` the two amplitudes
satisfy ``a_p = -a_s`` at normal incidence, so an ideal mirror has Mueller ``R·diag(1,1,-1,-1)``.

Extreme constants (any n in (0, 1.8e308), k in [0, 1.8e308)) are evaluated without overflow:
above :data:`NK_LARGE` the amplitudes are computed from ``u = 1/N`` (N² would overflow near
1.3e154), ``a_s = (u cos β - 1)/(u cos β + 1)``, ``a_p = (cos β - u)/(cos β + u)`` — the
perfect-conductor limit is ``a_s = -1``, ``a_p = +1`` (Rs = Rp = 1, mirror Mueller).

The facet's Fresnel Mueller matrix in its own s/p bases is (physics.md §4 with J = diag(a_s, a_p))
``M_F = [[A, B, 0, 0], [B, A, 0, 0], [0, 0, C, S], [0, 0, -S, C]]`` with ``A = (Rs + Rp)/2``,
``B = (Rs - Rp)/2``, ``C + iS = a_s a_p*`` (:func:`fresnel_mueller_terms`, :func:`fresnel_mueller`).
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

#: Above this max(n, k) the amplitudes are evaluated from 1/N (|N|² ≥ 1e200 there, so cos β and
#: sin²β are far below the rounding of N² and w = N to double precision): no overflow.
NK_LARGE = 1e100


def branch_sqrt(z: NDArray[np.complex128]) -> NDArray[np.complex128]:
    """sqrt(z) on the branch Re >= 0, Im <= 0 (the root whose wave decays into the medium).

    Physical inputs have Im z = -2nk <= 0. The imaginary part is forced to carry a negative
    sign (also for -0.0 vs +0.0, which decides the root of a negative real z, e.g. k = 0 and
    n < sin β), then the principal root has Re >= 0 and Im <= 0.
    """
    z = np.asarray(z, dtype=complex)
    return _branch_sqrt_parts(z.real, -np.abs(z.imag))  # -0.0 where Im z == 0


def _branch_sqrt_parts(re: NDArray, im_nonpositive: NDArray) -> NDArray[np.complex128]:
    """:func:`branch_sqrt` of re + i·im given an imaginary part already <= 0 (incl. -0.0)."""
    forced = np.empty(np.broadcast_shapes(np.shape(re), np.shape(im_nonpositive)), dtype=complex)
    forced.real = re
    forced.imag = im_nonpositive
    return np.sqrt(forced)


def complex_index(n: ArrayLike, k: ArrayLike) -> NDArray[np.complex128]:
    """N = n - ik from the tabulated n + ik (k >= 0)."""
    return np.asarray(n, dtype=float) - 1j * np.asarray(k, dtype=float)


def fresnel_amplitudes(
    cos_beta: ArrayLike, n: ArrayLike, k: ArrayLike
) -> tuple[NDArray[np.complex128], NDArray[np.complex128]]:
    """Reflection amplitudes (a_s, a_p) at local incidence angle β (physics.md §2).

    cos_beta: cos β in [0, 1] (clipped); n > 0, k >= 0 (finite, any magnitude): broadcastable
    to cos_beta. Returns complex arrays of the broadcast shape; ``|a_s|² = Rs``, ``|a_p|² = Rp``.
    Where a quotient is 0/0 its limit is returned: ``a_p = -a_s`` at normal incidence with N²
    below underflow (|N| < 1e-154), and 0 at grazing incidence on n = 1, k = 0 (no interface).
    """
    c = np.clip(np.asarray(cos_beta, dtype=float), 0.0, 1.0)
    n = np.asarray(n, dtype=float)
    k = np.asarray(k, dtype=float)
    large = np.maximum(n, k) > NK_LARGE
    if np.any(large):
        a_s, a_p = _amplitudes_direct(c, np.where(large, 1.0, n), np.where(large, 0.0, k))
        big_s, big_p = _amplitudes_inverse(c, np.where(large, n, 1.0), np.where(large, k, 0.0))
        return np.where(large, big_s, a_s), np.where(large, big_p, a_p)
    return _amplitudes_direct(c, n, k)


def _amplitudes_direct(c: NDArray, n: NDArray, k: NDArray):
    """physics.md §2 as written, for max(n, k) <= NK_LARGE (c already in [0, 1])."""
    c2 = c * c
    # w = branch_sqrt(N² - sin²β) with Im(N² - sin²β) = -2nk and the real part evaluated
    # without cancelling the rounding of 1 - cos²β where cos β is small:
    # ((n - 1)(n + 1) - k²) + cos²β there, (n² - k²) - (1 - cos²β) elsewhere.
    re = np.where(c2 < 0.5, ((n - 1.0) * (n + 1.0) - k * k) + c2, (n * n - k * k) - (1.0 - c2))
    im = -2.0 * n * k  # <= 0; -0.0 for k = 0 (n > 0)
    w = _branch_sqrt_parts(re, im)
    eta = complex_index(n, k)
    top_p = (eta * eta) * c
    zero_w = (re == 0) & (im == 0)
    if not np.any(zero_w):
        return (c - w) / (c + w), (top_p - w) / (top_p + w)
    den_s = c + w
    den_p = top_p + w
    zero_s = den_s == 0
    zero_p = den_p == 0
    a_s = np.where(zero_s, 0.0, (c - w) / np.where(zero_s, 1.0, den_s))
    a_p = (top_p - w) / np.where(zero_p, 1.0, den_p)
    # 0/0 limits: |N| -> 0 at normal incidence (a_p = (N - 1)/(N + 1) = -a_s); n = 1, k = 0 at
    # grazing incidence (c = w = 0: both amplitudes vanish for every c > 0).
    return a_s, np.where(zero_p, np.where(c > 0, -a_s, 0.0), a_p)


def _amplitudes_inverse(c: NDArray, n: NDArray, k: NDArray):
    """The amplitudes from u = 1/N for max(n, k) > NK_LARGE: a_s = (c - w)/(c + w) and
    a_p = (N² c - w)/(N² c + w) with w = N exactly (the neglected sin²β/N² <= 1e-200), divided
    through by N and by N² respectively. numpy's complex division is scaled (no overflow)."""
    scale = np.maximum(n, k)  # 1/N = (1/(N/scale))/scale: no overflow up to 1.8e308
    with np.errstate(under="ignore"):
        u = 1.0 / complex_index(n / scale, k / scale) / scale
        cu = c * u
        return (cu - 1.0) / (cu + 1.0), (c - u) / (c + u)


def fresnel_reflectance(
    cos_beta: ArrayLike, n: ArrayLike, k: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Intensity reflectances (Rs, Rp) at local incidence angle β."""
    a_s, a_p = fresnel_amplitudes(cos_beta, n, k)
    return np.abs(a_s) ** 2, np.abs(a_p) ** 2


@dataclass(frozen=True)
class FresnelMuellerTerms:
    """The four distinct elements of the facet's Fresnel Mueller matrix in its s/p bases
    (dimensionless; arrays of the broadcast shape): ``half_sum = (Rs + Rp)/2`` (M00 = M11),
    ``half_diff = (Rs - Rp)/2`` (M01 = M10), ``cross_re = Re(a_s a_p*)`` (M22 = M33) and
    ``cross_im = Im(a_s a_p*)`` (M23 = -M32). ``cross_*`` are None when not asked for."""

    half_sum: NDArray[np.float64]
    half_diff: NDArray[np.float64]
    cross_re: NDArray[np.float64] | None = None
    cross_im: NDArray[np.float64] | None = None

    def matrix(self) -> NDArray[np.float64]:
        """The (..., 4, 4) Mueller matrix."""
        if self.cross_re is None or self.cross_im is None:
            raise ValueError("the Mueller matrix needs the cross terms (cross=True)")
        a, b, c, s = np.broadcast_arrays(self.half_sum, self.half_diff, self.cross_re,
                                         self.cross_im)
        m = np.zeros(a.shape + (4, 4))
        m[..., 0, 0] = m[..., 1, 1] = a
        m[..., 0, 1] = m[..., 1, 0] = b
        m[..., 2, 2] = m[..., 3, 3] = c
        m[..., 2, 3] = s
        m[..., 3, 2] = -s
        return m

    def take(self, index: NDArray) -> FresnelMuellerTerms:
        """The terms gathered along the last axis (per-material terms to per-row terms)."""
        def pick(a: NDArray | None) -> NDArray | None:
            return None if a is None else np.take(a, index, axis=-1)

        return FresnelMuellerTerms(pick(self.half_sum), pick(self.half_diff),
                                   pick(self.cross_re), pick(self.cross_im))


def fresnel_mueller_terms(cos_beta: ArrayLike, n: ArrayLike, k: ArrayLike,
                          cross: bool = True) -> FresnelMuellerTerms:
    """:class:`FresnelMuellerTerms` at local incidence angle β (arguments as
    :func:`fresnel_amplitudes`); ``cross=False`` skips Re/Im(a_s a_p*) (enough for unpolarized
    input, which sees only the first column)."""
    a_s, a_p = fresnel_amplitudes(cos_beta, n, k)
    rs = a_s.real * a_s.real + a_s.imag * a_s.imag
    rp = a_p.real * a_p.real + a_p.imag * a_p.imag
    if not cross:
        return FresnelMuellerTerms(0.5 * (rs + rp), 0.5 * (rs - rp))
    x = a_s * np.conj(a_p)
    return FresnelMuellerTerms(0.5 * (rs + rp), 0.5 * (rs - rp), x.real, x.imag)


def fresnel_mueller(cos_beta: ArrayLike, n: ArrayLike, k: ArrayLike) -> NDArray[np.float64]:
    """The facet's Fresnel Mueller matrix (..., 4, 4) in its own s/p bases (incident basis
    (s, p_in), reflected basis (s, p_out), physics.md §4): ``A (J⊗J*) A⁻¹`` of
    ``J = diag(a_s, a_p)``. Dimensionless; arguments as :func:`fresnel_amplitudes`."""
    return fresnel_mueller_terms(cos_beta, n, k).matrix()


def normal_reflectance(n: ArrayLike, k: ArrayLike) -> NDArray[np.float64]:
    """R0 = ((n-1)² + k²)/((n+1)² + k²), the closed form at β = 0 (evaluated with numerator
    and denominator scaled by max(n + 1, k)², so that it stays finite for any finite n, k)."""
    n = np.asarray(n, dtype=float)
    k = np.asarray(k, dtype=float)
    m = np.maximum(n + 1.0, k)
    return (((n - 1) / m) ** 2 + (k / m) ** 2) / (((n + 1) / m) ** 2 + (k / m) ** 2)


def fresnel_transmission_terms(cos_theta: ArrayLike, n: ArrayLike,
                               k: ArrayLike) -> FresnelMuellerTerms:
    """The Mueller terms of the smooth interface's transmission at (external) incidence angle
    θ, in the s/p bases of the two beams (dimensionless): ``Ts = 1 − Rs``, ``Tp = 1 − Rp``
    (:func:`fresnel_reflectance`: the fraction of the power that crosses the interface),
    ``half_sum = (Ts + Tp)/2``, ``half_diff = (Ts − Tp)/2``, ``cross_re = √(Ts Tp)``,
    ``cross_im = 0`` — for k = 0 this is Mitsuba 3's ``mueller::specular_transmission``
    (``[[A, B, 0, 0], [B, A, 0, 0], [0, 0, C, 0], [0, 0, 0, C]]``), and by reciprocity the
    same matrix applies to the way out at the internal angle that refracts into θ. For k > 0
    the power entering the absorbing medium (its phase is not modelled: cross_im = 0)."""
    rs, rp = fresnel_reflectance(cos_theta, n, k)
    ts = np.clip(1.0 - rs, 0.0, 1.0)
    tp = np.clip(1.0 - rp, 0.0, 1.0)
    return FresnelMuellerTerms(0.5 * (ts + tp), 0.5 * (ts - tp), np.sqrt(ts * tp),
                               np.zeros_like(ts))
