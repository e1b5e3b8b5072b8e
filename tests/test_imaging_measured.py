"""Polarimetry from four noisy polarizer images: exactness, the low-signal DOP bias and its
correction against the Rayleigh closed form, saturation masking, bad input."""

import numpy as np
import pytest

from leopol_addon.errors import LeopolError
from leopol_addon.imaging.measured import SensorModel, analyse_frames, simulate_frames
from leopol_addon.optics.stokes import polarizer_images


def _uniform_stokes(shape, s0, p, aop_deg):
    a = np.radians(2 * aop_deg)
    s = np.zeros(shape + (4,))
    s[..., 0] = s0
    s[..., 1] = s0 * p * np.cos(a)
    s[..., 2] = s0 * p * np.sin(a)
    return s


def test_noise_free_frames_recover_dop_and_aop():
    rng = np.random.default_rng(0)
    s = _uniform_stokes((16, 16), 1.0, 1.0, 0.0)
    s[..., 0] = rng.uniform(1, 5, (16, 16))
    p = rng.uniform(0, 1, (16, 16))
    ang = rng.uniform(-89, 89, (16, 16))
    s[..., 1] = s[..., 0] * p * np.cos(np.radians(2 * ang))
    s[..., 2] = s[..., 0] * p * np.sin(np.radians(2 * ang))
    f = polarizer_images(s)
    res = analyse_frames(f[0.0], f[45.0], f[90.0], f[135.0])
    np.testing.assert_allclose(res.dop, p, atol=1e-12)
    np.testing.assert_allclose(res.aop_deg, ang, atol=1e-9)
    assert res.valid.all()


def test_low_signal_bias_matches_rayleigh_and_is_corrected():
    """Unpolarized light, 50 e⁻ per frame: P̂'s mean is σ_P sqrt(π/2) (Rayleigh) and the
    corrected P_c's mean is σ_P e^(-1/2) sqrt(π/2) (the same law, integrated in closed form)."""
    sensor = SensorModel(gain=1.0, read_noise_e=3.0)
    s = _uniform_stokes((400, 400), 100.0, 0.0, 0.0)  # I_θ = 50 e⁻
    frames = simulate_frames(s, sensor, rng=np.random.default_rng(1))
    res = analyse_frames(*(frames[a] for a in (0.0, 45.0, 90.0, 135.0)), sensor, snr_min=0)
    sigma_p = np.sqrt(2 * (50 + 9)) / 100.0  # var S1 = var I0 + var I90
    naive = res.dop_raw.mean()
    assert naive == pytest.approx(sigma_p * np.sqrt(np.pi / 2), rel=0.03)
    assert res.dop.mean() == pytest.approx(sigma_p * np.exp(-0.5) * np.sqrt(np.pi / 2), rel=0.03)
    # The predicted σ_P used by the estimator agrees with the closed form.
    assert np.median(res.dop_sigma) == pytest.approx(sigma_p, rel=0.05)


def test_correction_helps_at_moderate_snr():
    """P = 0.1 with σ_P = 0.05: the raw estimate is biased high, the corrected one is closer."""
    sensor = SensorModel(gain=1.0, read_noise_e=0.0)
    s = _uniform_stokes((300, 300), 400.0, 0.1, 10.0)  # var S1 = I0 + I90 = S0
    frames = simulate_frames(s, sensor, rng=np.random.default_rng(4))
    res = analyse_frames(*(frames[a] for a in (0.0, 45.0, 90.0, 135.0)), sensor, snr_min=0)
    assert res.dop_raw.mean() - 0.1 > 0.005
    assert abs(res.dop.mean() - 0.1) < 0.5 * (res.dop_raw.mean() - 0.1)


def test_polarized_signal_unbiased_at_high_snr():
    sensor = SensorModel(gain=2.0, read_noise_e=5.0)
    s = _uniform_stokes((200, 200), 2e5, 0.3, 30.0)
    frames = simulate_frames(s, sensor, rng=np.random.default_rng(2))
    res = analyse_frames(*(frames[a] for a in (0.0, 45.0, 90.0, 135.0)), sensor)
    assert res.dop.mean() == pytest.approx(0.3, abs=2e-3)
    assert np.nanmean(res.aop_deg) == pytest.approx(30.0, abs=0.2)


def test_saturated_and_dark_pixels_masked():
    sensor = SensorModel(gain=1.0, read_noise_e=2.0, full_well_adu=1000.0)
    s = _uniform_stokes((20, 20), 500.0, 0.5, 0.0)
    s[:5] *= 10.0  # overexposed rows: I0 clips, the DOP of those pixels would be wrong
    s[-5:] *= 0.001  # nearly dark rows: SNR below threshold
    frames = simulate_frames(s, sensor, rng=np.random.default_rng(3))
    res = analyse_frames(*(frames[a] for a in (0.0, 45.0, 90.0, 135.0)), sensor, snr_min=5)
    assert res.saturated[:5].all() and not res.valid[:5].any()
    assert not res.valid[-5:].any()
    assert res.valid[5:-5].all()
    assert np.all(np.isnan(res.aop_deg[~res.valid])) and np.all(res.dop[~res.valid] == 0)


def test_bad_input():
    a = np.ones((4, 4))
    with pytest.raises(LeopolError, match="shape"):
        analyse_frames(a, a, a, np.ones((4, 5)))
    with pytest.raises(LeopolError, match="NaN"):
        analyse_frames(a, a, a, np.full((4, 4), np.nan))
    with pytest.raises(LeopolError, match="gain"):
        SensorModel(gain=0)
