"""StokesImage products: polarizer images, thresholds, the HSV fusion image."""

import colorsys

import numpy as np
import pytest

from leopol_addon.errors import LeopolError
from leopol_addon.imaging.image import S0_THRESHOLD_REL, StokesImage, hsv_to_rgb


def _random_image(seed=0, h=24, w=32) -> StokesImage:
    rng = np.random.default_rng(seed)
    s0 = rng.uniform(0.1, 2.0, (h, w))
    dop = rng.uniform(0, 1, (h, w))
    ang = rng.uniform(-np.pi / 2, np.pi / 2, (h, w))
    S = np.stack([s0, s0 * dop * np.cos(2 * ang), s0 * dop * np.sin(2 * ang),
                  np.zeros_like(s0)], axis=-1)
    S[:3] = 0.0  # background rows at the top
    return StokesImage.from_stokes(S)


def test_polarizer_images_round_trip_to_stokes():
    img = _random_image()
    i = img.polarizer_images()
    s0 = 0.5 * (i[0.0] + i[45.0] + i[90.0] + i[135.0])
    assert np.allclose(s0, img.S[..., 0])
    assert np.allclose(i[0.0] - i[90.0], img.S[..., 1])
    assert np.allclose(i[45.0] - i[135.0], img.S[..., 2])
    # Malus: a polarizer along the AoP passes (1 + DOP)/2 of S0.
    aop = np.nan_to_num(img.aop_deg())
    sig = img.signal()
    along = np.array([[img.polarizer(a)[r, c] for c, a in enumerate(row)]
                      for r, row in enumerate(aop)])
    assert np.allclose(along[sig], 0.5 * img.S[sig, 0] * (1 + img.dop()[sig]))


def test_dop_aop_and_threshold():
    S = np.zeros((2, 3, 4))
    S[0, 0] = [1.0, 0.0, 0.5, 0.0]     # AoP 45 deg, DOP 0.5
    S[0, 1] = [2.0, -1.0, 0.0, 0.2]    # AoP 90 deg, DOP 0.5, DoCP 0.1
    S[0, 2] = [1e-9, 1e-9, 0.0, 0.0]   # below the relative threshold
    S[1, 0] = [1.0, 0.0, 0.0, 0.0]     # unpolarized: AoP undefined
    img = StokesImage.from_stokes(S)
    assert img.threshold() == pytest.approx(S0_THRESHOLD_REL * 2.0)
    assert img.dop()[0, 0] == pytest.approx(0.5) and img.aop_deg()[0, 0] == pytest.approx(45)
    assert img.aop_deg()[0, 1] == pytest.approx(90.0) and img.docp()[0, 1] == pytest.approx(0.1)
    assert img.dop()[0, 2] == 0 and np.isnan(img.aop_deg()[0, 2])
    assert np.isnan(img.aop_deg()[1, 0]) and img.dop()[1, 0] == 0
    assert np.isnan(img.aop_deg()[1, 2])  # background
    assert img.dop(s0_threshold=0.0)[0, 2] == pytest.approx(1.0)  # absolute override


def test_fusion_image_ranges_and_normalisation():
    img = _random_image(3)
    rgb = img.fusion_rgb(value_percentile=90.0)
    assert rgb.shape == img.S.shape[:2] + (3,)
    assert rgb.min() >= 0 and rgb.max() <= 1
    assert np.all(rgb[:3] == 0)  # no signal: black
    # value = max(r, g, b) = clip(S0 / p90, 0, 1); saturation = DOP
    sig = img.signal()
    p90 = np.percentile(img.S[sig, 0], 90.0)
    assert img.fusion_value_scale(90.0) == pytest.approx(p90)
    value = rgb.max(axis=-1)
    assert np.allclose(value[sig], np.clip(img.S[sig, 0] / p90, 0, 1))
    assert np.mean(value[sig] == 1.0) == pytest.approx(0.1, abs=0.02)
    sat = np.where(value > 0, 1 - rgb.min(axis=-1) / np.where(value > 0, value, 1), 0)
    assert np.allclose(sat[sig], img.dop()[sig], atol=1e-9)
    # hue = (AoP + 90) / 180, checked through colorsys on a few pixels
    for r, c in [(5, 4), (10, 20), (23, 31)]:
        h, s, v = colorsys.rgb_to_hsv(*rgb[r, c])
        assert h == pytest.approx((img.aop_deg()[r, c] + 90) / 180 % 1.0, abs=1e-9)
    with pytest.raises(LeopolError, match="value_percentile"):
        img.fusion_rgb(value_percentile=0)


def test_hsv_to_rgb_matches_colorsys():
    rng = np.random.default_rng(1)
    hsv = rng.uniform(0, 1, (500, 3))
    mine = hsv_to_rgb(hsv[:, 0], hsv[:, 1], hsv[:, 2])
    ref = np.array([colorsys.hsv_to_rgb(*p) for p in hsv])
    assert np.allclose(mine, ref, atol=1e-12)


def test_shape_validation():
    with pytest.raises(LeopolError, match=r"\(H, W, 4\)"):
        StokesImage.from_stokes(np.zeros((4, 4, 3)))
    with pytest.raises(LeopolError, match="mask"):
        StokesImage(np.zeros((4, 4, 4)), np.zeros((3, 4)), np.zeros((4, 4)), np.zeros((4, 4)))


def test_products_are_computed_once_per_threshold_and_follow_a_new_S():
    """The writers of one render share the derived products (cached, read-only); assigning S
    (also ``image.S *= k``) drops them, so they always equal the closed forms of the S in use."""
    from leopol_addon.optics import stokes as st

    rng = np.random.default_rng(7)
    S = rng.normal(size=(6, 5, 4))
    S[..., 0] = np.abs(S[..., 0]) + 0.1
    image = StokesImage.from_stokes(S)
    t = image.threshold()
    assert image.dop() is image.dop() and not image.dop().flags.writeable
    np.testing.assert_array_equal(image.dop(), st.dolp(S, t))
    np.testing.assert_array_equal(image.aop_deg(0.2), st.aop_deg(S, 0.2))
    image.S *= 2.0  # a new S: threshold and products follow
    assert image.threshold() == pytest.approx(2 * t)
    np.testing.assert_array_equal(image.dop(), st.dolp(2 * S, 2 * t))
    image.S = S[::-1].copy()
    np.testing.assert_array_equal(image.signal(), S[::-1, :, 0] > image.threshold())
