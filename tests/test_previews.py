"""PNG previews drawn with numpy: colour tables, the PNG writer, the four previews' colours."""

from __future__ import annotations

import io
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest
from conftest import require

from leopol_addon.errors import LeopolError
from leopol_addon.imaging.image import StokesImage, hsv_to_rgb
from leopol_addon.io import previews
from leopol_addon.io.colormaps import CYCLIC, LUTS, apply_cyclic, apply_linear, lut
from leopol_addon.io.png import encode_png

ROOT = Path(__file__).resolve().parents[1]


def srgb_luminance(rgb: np.ndarray) -> np.ndarray:
    """Relative luminance Y of sRGB uint8 colours (IEC 61966-2-1 transfer, Rec. 709 weights)."""
    c = np.asarray(rgb, float) / 255.0
    lin = np.where(c <= 0.04045, c / 12.92, ((c + 0.055) / 1.055) ** 2.4)
    return lin @ np.array([0.2126, 0.7152, 0.0722])


def read_png(data: bytes) -> tuple[np.ndarray, dict]:
    image_mod = require("PIL.Image")
    im = image_mod.open(io.BytesIO(data))
    im.load()
    return np.asarray(im), dict(im.text)


# --------------------------------------------------------------------------- colour tables
def test_tables_match_matplotlib():
    mpl = require("matplotlib")
    for name in ("viridis", "twilight", "magma", "gray"):
        x = np.arange(256) / 256.0 if name in CYCLIC else np.linspace(0.0, 1.0, 256)
        ref = np.rint(np.asarray(mpl.colormaps[name](x))[:, :3] * 255.0)
        assert np.max(np.abs(lut(name).astype(float) - ref)) <= 1.0, name


def test_table_endpoints_and_luminance():
    # viridis runs from #440154 to #FDE725 (its published end colours), magma from near black
    # to near white; grey is the identity.
    assert tuple(lut("viridis")[0]) == (0x44, 0x01, 0x54)
    assert tuple(lut("viridis")[255]) == (0xFD, 0xE7, 0x25)
    assert srgb_luminance(lut("magma")[0]) < 0.01 < 0.9 < srgb_luminance(lut("magma")[255])
    assert np.array_equal(lut("gray")[:, 0], np.arange(256))
    for name in ("viridis", "magma", "gray"):
        y = srgb_luminance(lut(name))
        assert np.all(np.diff(y) > -5e-4), name  # 8-bit rounding only
        assert np.all(np.diff(y[::8]) > 0), name  # rising over every 8 entries
    with pytest.raises(KeyError, match="unknown colour map 'jet'"):
        lut("jet")
    assert all(not t.flags.writeable for t in LUTS.values())


def test_aop_map_is_cyclic():
    tw = lut("twilight").astype(int)
    # neighbouring entries differ by a few levels; the last is as close to the first
    step = np.abs(np.diff(tw, axis=0)).max()
    assert np.abs(tw[255] - tw[0]).max() <= step
    c = apply_cyclic(np.array([-90.0, 90.0, 0.0, 45.0, -135.0]), "twilight", -90.0, 90.0)
    assert np.array_equal(c[0], c[1])  # one orientation, one colour
    assert np.array_equal(c[3], c[4])  # 45° and -135° are one orientation too
    assert np.array_equal(c[2], lut("twilight")[128])
    assert not np.array_equal(c[0], c[2])


def test_linear_map_clips_and_handles_nan():
    c = apply_linear(np.array([-1.0, 0.0, 0.5, 1.0, 2.0, np.nan]), "viridis", 0.0, 1.0)
    v = lut("viridis")
    assert np.array_equal(c, v[[0, 0, 128, 255, 255, 0]])


# --------------------------------------------------------------------------- PNG writer
@pytest.mark.parametrize("channels", [0, 1, 3, 4])
@pytest.mark.parametrize("level", [0, 3, 9])
def test_png_round_trip_through_pillow(channels, level):
    rng = np.random.default_rng(channels * 10 + level)
    shape = (37, 53) if channels == 0 else (37, 53, channels)
    a = rng.integers(0, 256, shape, dtype=np.uint8)
    a[5:20, 10:40] = 7  # a flat patch (the "up" filter's zero rows)
    got, text = read_png(encode_png(a, level=level, text={"Title": "AoP, 550 nm"}))
    assert np.array_equal(got, a.reshape(got.shape))
    assert text == {"Title": "AoP, 550 nm"}


def test_png_rejects_bad_pixels():
    with pytest.raises(LeopolError, match="uint8"):
        encode_png(np.zeros((4, 4, 3)))
    with pytest.raises(LeopolError, match=r"\(H, W\)"):
        encode_png(np.zeros((4, 4, 2), np.uint8))


# --------------------------------------------------------------------------- previews
def test_hsv_to_uint8_matches_hsv_to_rgb():
    rng = np.random.default_rng(3)
    h, s, v = rng.random((3, 4000))
    h[:6] = [0.0, 1 / 6, 0.5, 5 / 6, 1.0, 0.999999]
    ref = np.rint(hsv_to_rgb(h, s, v) * 255.0)
    assert np.max(np.abs(previews.hsv_to_uint8(h, s, v) - ref)) <= 1.0


def stokes_pixels(values: list[tuple[float, float, float]]) -> StokesImage:
    """A 1 × N image of (S0, DOP, AoP degrees) pixels."""
    S = np.zeros((1, len(values), 4))
    for i, (s0, dop, aop) in enumerate(values):
        t = np.radians(2.0 * aop)
        S[0, i] = (s0, s0 * dop * np.cos(t), s0 * dop * np.sin(t), 0.0)
    return StokesImage.from_stokes(S)


def test_fusion_colours_of_known_pixels():
    # S0 = 1 everywhere: the 99.5th percentile is 1, value 1 on every lit pixel.
    img = stokes_pixels([(1.0, 1.0, 0.0), (1.0, 1.0, 90.0), (1.0, 1.0, -45.0),
                         (1.0, 0.5, 45.0), (1.0, 0.0, 0.0), (0.0, 0.0, 0.0)])
    rgb = previews.Products(img).fusion_rgb()[0]
    assert tuple(rgb[0]) == (0, 255, 255)  # AoP 0° → hue 0.5: cyan
    assert tuple(rgb[1]) == (255, 0, 0)  # AoP 90° → hue 1 ≡ 0: red
    assert tuple(rgb[2]) == (128, 255, 0)  # AoP −45° → hue 0.25 (yellow-green)
    assert tuple(rgb[3]) == (191, 128, 255)  # AoP 45° → hue 0.75 (violet), saturation 0.5
    assert tuple(rgb[4]) == (255, 255, 255)  # unpolarized: white at full value
    assert tuple(rgb[5]) == (0, 0, 0)  # no signal: black
    ref = np.rint(img.fusion_rgb() * 255.0)[0]
    assert np.max(np.abs(rgb - ref)) <= 1.0


def panel(px: np.ndarray, img: StokesImage) -> np.ndarray:
    top, left, h, w = previews.panel_box(img)
    return px[top:top + h, left:left + w]


def test_aop_preview_marks_unpolarized_and_background():
    img = stokes_pixels([(1.0, 0.3, 30.0), (1.0, 0.0, 0.0), (0.0, 0.0, 0.0), (1.0, 0.3, -90.0),
                         (1.0, 0.3, 90.0)])
    px, _ = previews.aop_pixels(img)
    p = panel(px, img)
    k = p.shape[1] // 5  # enlarged by an integer factor
    centre = p[p.shape[0] // 2, k // 2::k]
    assert np.array_equal(centre[0], apply_cyclic(np.array(30.0), "twilight", -90, 90))
    assert tuple(centre[1]) == previews.UNPOLARIZED
    assert tuple(centre[2]) == previews.BACKGROUND
    assert np.array_equal(centre[3], centre[4])


def test_dop_and_intensity_previews():
    img = stokes_pixels([(2.0, 0.0, 0.0), (2.0, 0.5, 10.0), (2.0, 1.0, 10.0), (0.0, 0.0, 0.0)])
    p = panel(previews.dop_pixels(img)[0], img)
    k = p.shape[1] // 4
    centre = p[p.shape[0] // 2, k // 2::k]
    assert np.array_equal(centre[:3], lut("viridis")[[0, 128, 255]])
    assert tuple(centre[3]) == previews.BACKGROUND
    q = panel(previews.intensity_pixels(img)[0], img)
    assert np.array_equal(q[q.shape[0] // 2, k // 2::k, 0], [255, 255, 255, 0])


def test_large_image_reduced_intensity_averaged():
    n = 2 * previews.MAX_PREVIEW_PX
    S = np.zeros((n, n, 4))
    S[..., 0] = 1.0
    S[::2, ::2, 0] = S[1::2, 1::2, 0] = 3.0  # checkerboard 1/3: the block mean is 2
    img = StokesImage.from_stokes(S)
    top, left, h, w = previews.panel_box(img)
    assert (h, w) == (previews.MAX_PREVIEW_PX, previews.MAX_PREVIEW_PX)
    q = panel(previews.intensity_pixels(img)[0], img)[..., 0]
    assert np.all(q == round(255 * 2.0 / 3.0))  # vmax = 3 (the percentile), mean 2 → 170


def test_write_previews_files_and_skip(tmp_path):
    img = stokes_pixels([(1.0, 0.4, 20.0), (0.5, 0.1, -60.0), (0.0, 0.0, 0.0)])
    img.metadata.update(wavelength_nm=550.0, render={"fidelity": "per_face"})
    paths = previews.write_previews(img, tmp_path, "sat")
    assert set(paths) == set(previews.PREVIEWS)
    for path in paths.values():
        px, text = read_png(path.read_bytes())
        assert px.ndim == 3 and px.shape[2] == 3 and min(px.shape[:2]) >= 40
        assert text["Title"].endswith("550 nm, per-face")
        assert "leopol.scale" in text
    assert sorted(p.name for p in tmp_path.iterdir()) == sorted(p.name for p in paths.values())
    skipped = tmp_path / "none"
    assert previews.write_previews(img, skipped, "sat", which=()) == {}
    assert not skipped.exists()


def test_previews_need_no_matplotlib(tmp_path):
    code = ("import sys; import numpy as np\n"
            "from leopol_addon.imaging.image import StokesImage\n"
            "from leopol_addon.io.previews import write_previews\n"
            "S = np.zeros((8, 8, 4)); S[2:6, 2:6] = (1.0, 0.3, 0.1, 0.0)\n"
            f"write_previews(StokesImage.from_stokes(S), {str(tmp_path)!r})\n"
            "assert 'matplotlib' not in sys.modules and 'PIL' not in sys.modules\n")
    run = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True, text=True)
    assert run.returncode == 0, run.stderr
    assert len(list(tmp_path.glob("leopol_*.png"))) == 4


def test_text_mask_geometry():
    m = previews.text_mask("-90°", 2)
    assert m.shape == (14, (4 * 6 - 1) * 2)
    assert m[:, :10].any() and not m[:, 10:12].any()  # a blank column between glyphs
    assert np.array_equal(previews.text_mask("dop"), previews.text_mask("DOP"))


def test_previews_of_an_image_with_a_small_target():
    """Only the target's bounding box is computed; the rest of the panel is background."""
    S = np.zeros((300, 400, 4))
    S[100:120, 200:260] = (2.0, 1.0, 0.0, 0.0)  # DOP 0.5, AoP 0°
    S[250, 30] = (2.0, 0.0, 0.0, 0.0)  # a lone unpolarized pixel far from it
    img = StokesImage.from_stokes(S)
    dop = panel(previews.dop_pixels(img)[0], img)
    assert np.all(dop[100:120, 200:260] == lut("viridis")[128])
    assert tuple(dop[250, 30]) == tuple(lut("viridis")[0])
    rest = np.ones((300, 400), bool)
    rest[100:120, 200:260] = False
    rest[250, 30] = False
    assert np.all(dop[rest] == previews.BACKGROUND)
    aop = panel(previews.aop_pixels(img)[0], img)
    assert np.all(aop[100:120, 200:260] == lut("twilight")[128])
    assert tuple(aop[250, 30]) == previews.UNPOLARIZED and np.all(aop[rest] == previews.BACKGROUND)
    for maker in (previews.intensity_pixels, previews.fusion_pixels):
        q = panel(maker(img)[0], img)
        assert np.all(q[rest] == 0) and np.all(q[100:120, 200:260].max(axis=-1) == 255)
