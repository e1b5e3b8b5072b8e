"""The instrument's optics: Bessel functions against their integral representation, the Airy
pattern (first zero at 1.22 λ/D, Rayleigh's encircled energy), an obscured aperture against an
independent FFT-of-the-pupil computation, the pixel-integrated seeing kernel's second moment,
flux conservation of the FFT convolution and of the plate-scale rebinning, bad input.

poppy (the issue's suggested reference) is not used: installing it into the project's venv
pulls numpy 2 / astropy 8 / scipy and breaks bpy's numpy<2 pin, so the obscured aperture is
checked against a numerical Fraunhofer integral (FFT of the sampled annular pupil) instead.
"""

import math

import numpy as np
import pytest
from conftest import require

from leopol_addon.errors import LeopolError
from leopol_addon.imaging.instrument.observe import Atmosphere, Telescope, rebin
from leopol_addon.imaging.instrument.psf import (
    ARCSEC,
    airy_encircled_energy,
    airy_intensity,
    bessel_j0,
    bessel_j1,
    convolve_fft,
    psf_kernel,
)

LAM = 550e-9
D = 0.5


def _trap(y, x):
    """Trapezoid rule along the last axis (numpy 1/2 agnostic)."""
    return np.sum(0.5 * (y[..., 1:] + y[..., :-1]) * np.diff(x), axis=-1)


def test_bessel_against_integral_representation():
    # J_n(x) = (1/π) ∫_0^π cos(nτ − x sin τ) dτ (trapezoid on a periodic integrand: exact to
    # round-off at this resolution)
    x = np.linspace(0.0, 60.0, 3001)
    tau = np.linspace(0.0, math.pi, 20001)
    for n, fn in ((0, bessel_j0), (1, bessel_j1)):
        ref = _trap(np.cos(n * tau[None] - x[:, None] * np.sin(tau[None])), tau) \
            / math.pi
        assert np.max(np.abs(fn(x) - ref)) < 2e-7


def test_airy_first_zero_at_1_22_lambda_over_d():
    theta = np.linspace(1.0, 1.4, 400001) * LAM / D
    i = airy_intensity(theta, LAM, D)
    first_zero = theta[np.argmin(i)] * D / LAM
    assert first_zero == pytest.approx(1.21967, abs=2e-5)
    # peak per steradian: π D² / (4 λ²) for unit energy
    assert airy_intensity(0.0, LAM, D) == pytest.approx(math.pi * D**2 / (4 * LAM**2))


@pytest.mark.parametrize("radius_ld", [0.61, 1.22, 2.23, 5.0])
def test_airy_energy_against_rayleigh_encircled_energy(radius_ld):
    # radial integral 2π ∫ I(θ) θ dθ of the normalised pattern vs 1 − J0² − J1²
    r = radius_ld * LAM / D
    theta = np.linspace(0.0, r, 200001)
    ee = _trap(2 * math.pi * theta * airy_intensity(theta, LAM, D), theta)
    assert ee == pytest.approx(float(airy_encircled_energy(r, LAM, D)), abs=2e-6)


def test_obscured_aperture_against_fft_of_the_pupil():
    eps = 0.35
    n, q = 2048, 8                 # grid, samples per λ/D in the focal plane
    pupil_d = n // q               # pupil diameter in samples
    y, x = np.mgrid[:n, :n] - n / 2 + 0.5
    rho = np.hypot(x, y) / (pupil_d / 2)
    pupil = ((rho <= 1) & (rho >= eps)).astype(float)
    field = np.fft.fftshift(np.fft.fft2(pupil))
    num = np.abs(field) ** 2
    num /= num.sum()                 # unit energy over the focal-plane samples
    step = LAM / D / q             # angular size of a focal-plane sample
    prof = num[n // 2, n // 2:n // 2 + 5 * q] / step**2     # per steradian along a row
    theta = np.arange(prof.size) * step
    ana = airy_intensity(theta, LAM, D, eps)
    # the sampled annulus's area differs from π(1-ε²)D²/4 by its pixelation: compare shapes
    # (normalised to the peak) and the peak itself to 1 %
    assert prof[0] == pytest.approx(ana[0], rel=0.01)
    assert np.max(np.abs(prof / prof[0] - ana / ana[0])) < 3e-3
    # and the obscuration moves energy out of the core: first zero inside 1.22 λ/D
    fine = np.linspace(0.8, 1.3, 50001) * LAM / D
    assert fine[np.argmin(airy_intensity(fine, LAM, D, eps))] * D / LAM < 1.2


def test_kernel_unit_energy_and_gaussian_second_moment():
    pixel = 0.2 * ARCSEC
    fwhm = 1.2 * ARCSEC
    # a 100 m aperture: diffraction negligible; Gaussian seeing of known σ
    k = psf_kernel(pixel, 100.0, LAM, seeing_fwhm_rad=fwhm, seeing_profile_name="gaussian",
                   oversample=9, half_width=30)
    assert k.kernel.sum() == pytest.approx(1.0, abs=1e-12)
    h = k.half_width
    c = (np.arange(2 * h + 1) - h)
    m2 = float((k.kernel.sum(axis=0) * c**2).sum())          # pixels²
    sigma_px = fwhm / pixel / (2 * math.sqrt(2 * math.log(2)))
    # pixel integration adds the box's variance 1/12 pixel²
    assert m2 == pytest.approx(sigma_px**2 + 1.0 / 12.0, rel=2e-3)


def test_convolution_conserves_flux():
    rng = np.random.default_rng(1)
    k = psf_kernel(0.3 * ARCSEC, 0.5, LAM, obscuration=0.3, seeing_fwhm_rad=1.5 * ARCSEC)
    h = k.half_width
    img = np.zeros((3, 30 + 2 * h + 4, 25 + 2 * h + 6))
    img[:, h + 2:h + 32, h + 3:h + 28] = rng.uniform(0, 1, (3, 30, 25))
    out = convolve_fft(img, k.kernel)
    assert np.allclose(out.sum(axis=(1, 2)), img.sum(axis=(1, 2)), rtol=1e-12)
    # a point source becomes the kernel
    pt = np.zeros((1, 2 * h + 11, 2 * h + 11))
    pt[0, h + 5, h + 5] = 1.0
    got = convolve_fft(pt, k.kernel)[0, 5:2 * h + 6, 5:2 * h + 6]
    assert np.allclose(got, k.kernel, atol=1e-14)


@pytest.mark.parametrize("ratio", [1.0, 0.37, 2.5, 3.0])
def test_rebin_conserves_flux_and_constant(ratio):
    rng = np.random.default_rng(2)
    img = np.zeros((2, 40, 50))
    img[:, 10:30, 12:40] = rng.uniform(0, 1, (2, 20, 28))
    shape = (2 * math.ceil(40 / ratio / 2) + 2, 2 * math.ceil(50 / ratio / 2) + 2)
    out = rebin(img, ratio, shape)
    assert np.allclose(out.sum(axis=(1, 2)), img.sum(axis=(1, 2)), rtol=1e-12)
    flat = rebin(np.ones((1, 40, 50)), ratio, (4, 4))
    assert np.allclose(flat, ratio**2)    # interior output pixels cover ratio² render pixels


def test_bad_optics_inputs_are_clear():
    with pytest.raises(LeopolError, match="aperture must be > 0"):
        Telescope(aperture_m=0.0)
    with pytest.raises(LeopolError, match="obscuration"):
        Telescope(obscuration=1.0)
    with pytest.raises(LeopolError, match="seeing FWHM must be >= 0"):
        Atmosphere(seeing_fwhm_arcsec=-1.0)
    with pytest.raises(LeopolError, match="seeing FWHM must be >= 0"):
        psf_kernel(1e-6, 0.5, LAM, seeing_fwhm_rad=-1e-6)
    with pytest.raises(LeopolError, match="aperture must be > 0"):
        airy_intensity(0.0, LAM, 0.0)


def test_fourier_shift_and_smear_against_direct():
    from leopol_addon.imaging.instrument.psf import padded_shape, shift_transfer

    y, x = np.mgrid[:48, :48].astype(float)

    def blob(cx, cy):
        return np.exp(-0.5 * ((x - cx) ** 2 + (y - cy) ** 2) / 2.0**2)

    img = np.stack([blob(20.0, 24.0), blob(20.0, 24.0)])
    pad = padded_shape((48, 48), 1, margin=10)
    tr = shift_transfer(pad, np.array([[3.4, -2.7], [0.0, 0.0]]),
                        np.array([[0.0, 0.0], [6.0, 0.0]]))
    out = convolve_fft(img, np.ones((1, 1)), tr, margin=10)
    # a shift of (3.4 right, 2.7 up) is the Gaussian moved there
    assert np.max(np.abs(out[0] - blob(23.4, 21.3))) < 1e-6
    # a 6-pixel smear along x is the mean of the Gaussian over the segment
    ref = np.mean([blob(20.0 + u, 24.0) for u in np.linspace(-3, 3, 4001)], axis=0)
    assert np.max(np.abs(out[1] - ref)) < 3e-4      # peak 1: band-limited box
    assert out.sum(axis=(1, 2)) == pytest.approx(img.sum(axis=(1, 2)), rel=1e-9)


def test_obscured_aperture_kernel_against_poppy():
    """leopol's pixel-integrated kernel of a 0.5 m aperture with a 35 % central obscuration
    against poppy's (an independent Fraunhofer propagation of the sampled pupil: poppy 1.1,
    PyPI) on the same 0.05" pixels, both normalised over the same ±1" box (measured: 1.4e-5
    of the peak)."""
    require("poppy")
    import poppy

    d, eps, lam, pix_as, h = 0.5, 0.35, 550e-9, 0.05, 20
    osys = poppy.OpticalSystem(oversample=5, npix=1024)
    osys.add_pupil(poppy.CircularAperture(radius=d / 2))
    osys.add_pupil(poppy.SecondaryObscuration(secondary_radius=eps * d / 2, n_supports=0))
    osys.add_detector(pixelscale=pix_as, fov_arcsec=(2 * h + 1) * pix_as)
    fine = osys.calc_psf(lam)[0].data  # oversampled 5x: blocks of 5x5 are detector pixels
    ref = fine.reshape(2 * h + 1, 5, 2 * h + 1, 5).sum(axis=(1, 3))
    ref /= ref.sum()
    k = psf_kernel(pix_as * ARCSEC, d, lam, obscuration=eps, oversample=5, half_width=h)
    assert k.kernel.shape == ref.shape
    peak = ref.max()
    assert k.kernel.max() == pytest.approx(peak, rel=1e-4)
    assert np.max(np.abs(k.kernel - ref)) < 1e-4 * peak
    # the obscured aperture's first ring is brighter than the clear aperture's (energy moves
    # out of the core): both codes agree on it, and leopol's clear kernel differs from both
    clear = psf_kernel(pix_as * ARCSEC, d, lam, obscuration=0.0, oversample=5, half_width=h)
    assert np.max(np.abs(clear.kernel - ref)) > 10 * np.max(np.abs(k.kernel - ref))
