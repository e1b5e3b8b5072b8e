"""Stokes helpers: DOP, DoCP, AoP conventions and the four-polarizer relations."""

import numpy as np
import pytest

from leopol_addon.optics.stokes import (
    aop_deg,
    docp,
    dolp,
    polarizer_image,
    polarizer_images,
    stokes_from_polarizers,
)


def test_aop_range_and_orientation():
    # Linear polarization at angle θ: S = (1, cos 2θ, sin 2θ, 0); AoP = θ in (-90, 90].
    for theta in np.linspace(-89.5, 90, 60):
        s = np.array([1.0, np.cos(np.radians(2 * theta)), np.sin(np.radians(2 * theta)), 0.0])
        assert aop_deg(s) == pytest.approx(theta, abs=1e-9)
    assert aop_deg(np.array([1.0, -1.0, -0.0, 0.0])) == 90.0


def test_dolp_docp_partial():
    s = np.array([2.0, 0.6, -0.8, 0.5])
    assert dolp(s) == pytest.approx(0.5)
    assert docp(s) == pytest.approx(0.25)


def test_malus_law_and_round_trip():
    rng = np.random.default_rng(1)
    s0 = rng.uniform(0.1, 2, 100)
    p = rng.uniform(0, 1, 100)
    ang = rng.uniform(-np.pi / 2, np.pi / 2, 100)
    s = np.stack([s0, s0 * p * np.cos(2 * ang), s0 * p * np.sin(2 * ang), np.zeros(100)], -1)
    for theta in (0, 30, 45, 90, 135):
        # Malus for the polarized part plus half the unpolarized part.
        expected = s0 * p * np.cos(ang - np.radians(theta)) ** 2 + 0.5 * s0 * (1 - p)
        np.testing.assert_allclose(polarizer_image(s, theta), expected, rtol=1e-12)
    imgs = polarizer_images(s)
    back = stokes_from_polarizers(imgs[0.0], imgs[45.0], imgs[90.0], imgs[135.0])
    np.testing.assert_allclose(back, s, atol=1e-12)


def test_bad_shape():
    with pytest.raises(ValueError, match="length 4"):
        dolp(np.zeros((3, 3)))
