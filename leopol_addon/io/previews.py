"""PNG previews of a Stokes image: intensity, DOP, AoP and the HSV fusion image.

Drawn with numpy into one uint8 canvas per preview and written by :mod:`.png` (no matplotlib,
no figure per render): a title line, the image at up to ``MAX_PREVIEW_PX`` pixels on its longer
side (small images are enlarged by an integer factor to at least ``MIN_PREVIEW_PX``), and on the
right a colour bar or key with tick labels in a built-in 5×7 bitmap font (upper case):

* intensity: S0 in grey, linear from 0 to the ``value_percentile``-th percentile of S0 over
  pixels with signal (default 99.5 %; brighter pixels saturate), area-averaged when reduced;
  colour bar in S0 units (sr⁻¹ per unit irradiance);
* DOP: 0–1 on viridis; no signal: dark grey ``BACKGROUND``;
* AoP: −90°..90°, counter-clockwise from image right, on the cyclic 'twilight' map (−90° and
  90° are one orientation, one colour); nearest-pixel reduction (angles are not averaged); no
  signal: ``BACKGROUND``, signal but unpolarized (AoP undefined): mid grey ``UNPOLARIZED``;
* fusion: hue = AoP, saturation = DOP, value = S0 normalised as the intensity preview
  (:meth:`StokesImage.fusion_rgb`), with an AoP × DOP key.

The colour tables are :mod:`.colormaps`. Each file is written atomically and carries tEXt
chunks (``Title``, ``Software``, ``leopol.scale``: the value range of the colour bar).
``write_previews(..., which=())`` writes none (batch work that needs only the EXR).
"""

from __future__ import annotations

import math
import os
from concurrent.futures import ThreadPoolExecutor
from pathlib import Path

import numpy as np
from numpy.typing import NDArray

from .. import __version__
from ..errors import LeopolError
from ..imaging.image import StokesImage
from .atomic import atomic_write
from .colormaps import apply_cyclic, apply_linear, cyclic_index, linear_index, lut
from .png import encode_png

MAX_PREVIEW_PX = 1024
MIN_PREVIEW_PX = 160
PREVIEWS = ("intensity", "dop", "aop", "fusion")
#: zlib level of the preview PNGs (speed over size: flat backgrounds compress well at 1–3).
PNG_LEVEL = 3
#: RGB of pixels without signal (DOP, AoP) and of signal without polarization (AoP).
BACKGROUND = (48, 48, 48)
UNPOLARIZED = (140, 140, 140)
PAPER = (255, 255, 255)
INK = (0, 0, 0)

# 5×7 glyphs, one 5-bit row per entry (bit 4 = leftmost column); lower case draws as upper.
_GLYPHS: dict[str, tuple[int, ...]] = {
    "A": (14, 17, 17, 17, 31, 17, 17), "B": (30, 17, 17, 30, 17, 17, 30),
    "C": (14, 17, 16, 16, 16, 17, 14), "D": (28, 18, 17, 17, 17, 18, 28),
    "E": (31, 16, 16, 30, 16, 16, 31), "F": (31, 16, 16, 30, 16, 16, 16),
    "G": (14, 17, 16, 23, 17, 17, 15), "H": (17, 17, 17, 31, 17, 17, 17),
    "I": (14, 4, 4, 4, 4, 4, 14), "J": (7, 2, 2, 2, 2, 18, 12),
    "K": (17, 18, 20, 24, 20, 18, 17), "L": (16, 16, 16, 16, 16, 16, 31),
    "M": (17, 27, 21, 21, 17, 17, 17), "N": (17, 17, 25, 21, 19, 17, 17),
    "O": (14, 17, 17, 17, 17, 17, 14), "P": (30, 17, 17, 30, 16, 16, 16),
    "Q": (14, 17, 17, 17, 21, 18, 13), "R": (30, 17, 17, 30, 20, 18, 17),
    "S": (15, 16, 16, 14, 1, 1, 30), "T": (31, 4, 4, 4, 4, 4, 4),
    "U": (17, 17, 17, 17, 17, 17, 14), "V": (17, 17, 17, 17, 17, 10, 4),
    "W": (17, 17, 17, 21, 21, 21, 10), "X": (17, 17, 10, 4, 10, 17, 17),
    "Y": (17, 17, 17, 10, 4, 4, 4), "Z": (31, 1, 2, 4, 8, 16, 31),
    "0": (14, 17, 19, 21, 25, 17, 14), "1": (4, 12, 4, 4, 4, 4, 14),
    "2": (14, 17, 1, 2, 4, 8, 31), "3": (31, 2, 4, 2, 1, 17, 14),
    "4": (2, 6, 10, 18, 31, 2, 2), "5": (31, 16, 30, 1, 1, 17, 14),
    "6": (6, 8, 16, 30, 17, 17, 14), "7": (31, 1, 2, 4, 8, 8, 8),
    "8": (14, 17, 17, 14, 17, 17, 14), "9": (14, 17, 17, 15, 1, 2, 12),
    "-": (0, 0, 0, 31, 0, 0, 0), "+": (0, 4, 4, 31, 4, 4, 0), ".": (0, 0, 0, 0, 0, 12, 12),
    ",": (0, 0, 0, 0, 12, 4, 8), ":": (0, 12, 12, 0, 12, 12, 0), "=": (0, 0, 31, 0, 31, 0, 0),
    "(": (2, 4, 8, 8, 8, 4, 2), ")": (8, 4, 2, 2, 2, 4, 8), "/": (0, 1, 2, 4, 8, 16, 0),
    "°": (12, 18, 18, 12, 0, 0, 0), "×": (0, 17, 10, 4, 10, 17, 0), "%": (24, 25, 2, 4, 8, 19, 3),
    " ": (0, 0, 0, 0, 0, 0, 0), "?": (14, 17, 1, 2, 4, 0, 4),
}
_GLYPH_BITS = {c: np.array([[(row >> (4 - i)) & 1 for i in range(5)] for row in rows], bool)
               for c, rows in _GLYPHS.items()}


def text_mask(text: str, scale: int = 1) -> NDArray[np.bool_]:
    """(7·scale, (6·len − 1)·scale) bool: ``text`` in the 5×7 font, one blank column between
    glyphs; unknown characters draw as '?'."""
    if not text:
        return np.zeros((7 * scale, 0), bool)
    cols = []
    for i, ch in enumerate(text.upper()):
        if i:
            cols.append(np.zeros((7, 1), bool))
        cols.append(_GLYPH_BITS.get(ch, _GLYPH_BITS["?"]))
    mask = np.concatenate(cols, axis=1)
    return np.repeat(np.repeat(mask, scale, axis=0), scale, axis=1)


class _Canvas:
    """An RGB uint8 drawing surface (row 0 at the top) with clipped blits."""

    def __init__(self, height: int, width: int, scale: int) -> None:
        self.px = np.empty((height, width, 3), np.uint8)
        self.s = scale
        self.fill(0, 0, height, width, PAPER)

    def blit(self, top: int, left: int, rgb: NDArray[np.uint8]) -> None:
        h, w = rgb.shape[:2]
        H, W = self.px.shape[:2]
        h2, w2 = min(h, H - top), min(w, W - left)
        if h2 > 0 and w2 > 0:
            self.px[top:top + h2, left:left + w2] = rgb[:h2, :w2]

    def fill(self, top: int, left: int, h: int, w: int, colour) -> None:
        region = self.px[max(top, 0):max(top + h, 0), max(left, 0):max(left + w, 0)]
        # a grey is one byte value: a scalar fill is a memset, a colour tuple a strided loop
        region[...] = colour[0] if colour[0] == colour[1] == colour[2] else colour

    def text(self, top: int, left: int, text: str, colour=INK, anchor: str = "left") -> int:
        """Draw ``text`` with its top at ``top``; anchor 'left', 'centre' or 'right' of
        ``left``; returns the width drawn (pixels)."""
        m = text_mask(text, self.s)
        w = m.shape[1]
        if anchor == "centre":
            left -= w // 2
        elif anchor == "right":
            left -= w
        H, W = self.px.shape[:2]
        r0, c0 = max(top, 0), max(left, 0)
        r1, c1 = min(top + m.shape[0], H), min(left + w, W)
        if r1 > r0 and c1 > c0:
            sub = m[r0 - top:r1 - top, c0 - left:c1 - left]
            self.px[r0:r1, c0:c1][sub] = colour
        return w


# --------------------------------------------------------------------------- sizes
def _factors(h: int, w: int) -> tuple[int, int]:
    """(reduce, enlarge) integer factors for the displayed image."""
    longest = max(h, w)
    if longest > MAX_PREVIEW_PX:
        return math.ceil(longest / MAX_PREVIEW_PX), 1
    return 1, max(1, math.ceil(MIN_PREVIEW_PX / longest))


def _resize(a: NDArray, reduce: int, enlarge: int, average: bool) -> NDArray:
    """Reduce by ``reduce`` (block mean if ``average``, else the top-left pixel of each block)
    or enlarge by ``enlarge`` (pixel repetition). Works on (H, W) and (H, W, C)."""
    if reduce > 1:
        if average:
            h, w = (a.shape[0] // reduce) * reduce, (a.shape[1] // reduce) * reduce
            b = a[:h, :w].reshape(h // reduce, reduce, w // reduce, reduce, *a.shape[2:])
            return b.mean(axis=(1, 3))
        return a[::reduce, ::reduce]
    if enlarge > 1:
        return np.repeat(np.repeat(a, enlarge, axis=0), enlarge, axis=1)
    return a


def _fmt(v: float) -> str:
    if v == 0:
        return "0"
    a = abs(v)
    return f"{v:.3g}" if 1e-2 <= a < 1e4 else f"{v:.2e}".replace("e-0", "e-").replace("e+0", "e")


def _title(image: StokesImage, what: str) -> str:
    render = image.metadata.get("render", {}) or {}
    wl = image.metadata.get("wavelength_nm")
    bits = [what]
    if wl is not None:
        bits.append(f"{wl:g} nm")
    if render.get("fidelity"):
        bits.append(str(render["fidelity"]).replace("_", "-"))
    return ", ".join(bits)


# --------------------------------------------------------------------------- layout
class _Layout:
    """Title band, image panel and right margin of one preview."""

    def __init__(self, image: StokesImage, margin_glyphs: int = 15) -> None:
        self.reduce, self.enlarge = _factors(image.height, image.width)
        if self.reduce > 1:
            self.h, self.w = image.height // self.reduce, image.width // self.reduce
        else:
            self.h, self.w = image.height * self.enlarge, image.width * self.enlarge
        s = 1 if max(self.h, self.w) < 400 else 2
        self.s = s
        self.pad = 4 * s
        self.line = 9 * s  # text line height
        self.top = self.pad + self.line  # image top
        self.left = self.pad
        self.margin_left = self.left + self.w + 3 * self.pad
        width = self.margin_left + margin_glyphs * 6 * s + self.pad
        height = self.top + self.h + self.pad + self.line + self.pad
        self.canvas = _Canvas(height, width, s)

    def panel(self, rgb: NDArray[np.uint8], title: str, footer: str,
              window: tuple[int, int] = (0, 0), fill=None) -> None:
        """The image panel: ``fill`` everywhere (if given), then ``rgb`` with its top-left
        pixel at ``window`` (row, column) of the panel; title above, footer below."""
        c = self.canvas
        if fill is not None:
            c.fill(self.top, self.left, self.h, self.w, fill)
        c.blit(self.top + window[0], self.left + window[1], rgb)
        c.text(self.pad // 2, self.left, title)
        c.text(self.top + self.h + self.pad, self.left, footer)

    def colour_bar(self, colours: NDArray[np.uint8], ticks: list[tuple[float, str]],
                   bar_fraction: float = 0.7) -> int:
        """A vertical bar of ``colours`` (N, 3), entry 0 at the bottom; ticks (fraction 0..1
        from the bottom, label). Returns the row below the bar."""
        c, s = self.canvas, self.s
        bar_h = max(int(self.h * bar_fraction), 40 * s)
        bar_w = 10 * s
        top, left = self.top, self.margin_left
        idx = np.clip(((bar_h - 1 - np.arange(bar_h)) * len(colours)) // bar_h, 0,
                      len(colours) - 1)
        c.blit(top, left, np.repeat(colours[idx][:, None, :], bar_w, axis=1))
        for frac, label in ticks:
            row = top + int(round((1.0 - frac) * (bar_h - 1)))
            c.fill(row, left + bar_w, max(s, 1), 3 * s, INK)
            c.text(row - 3 * s, left + bar_w + 5 * s, label)
        return top + bar_h

    def swatches(self, top: int, items: list[tuple[tuple[int, int, int], str]]) -> None:
        c, s = self.canvas, self.s
        for i, (colour, label) in enumerate(items):
            row = top + 2 * self.pad + i * self.line
            c.fill(row, self.margin_left, 7 * s, 7 * s, colour)
            c.text(row, self.margin_left + 10 * s, label)


def panel_box(image: StokesImage) -> tuple[int, int, int, int]:
    """(top, left, height, width) in pixels of the image panel inside each preview of
    ``image`` (the four previews share the layout)."""
    lay = _Layout(image)
    return lay.top, lay.left, lay.h, lay.w


def _coloured(index: NDArray[np.intp], name: str,
              masks: list[tuple[NDArray[np.bool_], tuple]]) -> NDArray[np.uint8]:
    """Colours of table entries ``index`` of map ``name``; where a mask is True, its colour
    instead (later masks win), in one gather from the table extended by the mask colours."""
    table = np.concatenate([lut(name), np.array([c for _, c in masks], np.uint8)
                            .reshape(-1, 3)])
    for i, (m, _) in enumerate(masks):
        index = np.where(m, 256 + i, index)
    return table[index]


# --------------------------------------------------------------------------- the four previews
class Products:
    """The per-pixel quantities the previews share, computed once per image: S0 threshold,
    signal mask, DOP, AoP (degrees, NaN where undefined) and the S0 that maps to full value.
    The arrays cover :attr:`window` onward: the bounding box of the pixels with signal when
    the preview shows the image pixel for pixel, else the whole image."""

    def __init__(self, image: StokesImage, value_percentile: float = 99.5,
                 s0_threshold: float | None = None) -> None:
        if not 0 < value_percentile <= 100:
            raise LeopolError(f"value_percentile must be in (0, 100] (got {value_percentile})")
        self.image = image
        self.threshold = image.threshold(s0_threshold)
        s0 = np.asarray(image.s0)
        signal = s0 > self.threshold
        reduce, enlarge = _factors(image.height, image.width)
        rows, cols = np.flatnonzero(signal.any(axis=1)), np.flatnonzero(signal.any(axis=0))
        if reduce == 1 and enlarge == 1 and len(rows):
            # only the signal's bounding box is computed; the rest is background
            r0, r1, c0, c1 = rows[0], rows[-1] + 1, cols[0], cols[-1] + 1
        else:
            r0, r1, c0, c1 = 0, image.height, 0, image.width
        #: (row, column) of the computed window's top-left pixel in the image
        self.window = (int(r0), int(c0))
        sub = StokesImage(image.S[r0:r1, c0:c1], image.mask[r0:r1, c0:c1],
                          image.material_index[r0:r1, c0:c1], image.face_index[r0:r1, c0:c1])
        self.s0 = s0[r0:r1, c0:c1]
        self.signal = signal[r0:r1, c0:c1]
        self.dop = sub.dop(self.threshold)
        self.aop = sub.aop_deg(self.threshold)
        self.value_scale = (float(np.percentile(self.s0[self.signal], value_percentile))
                            if self.signal.any() else 0.0)

    def fusion_rgb(self) -> NDArray[np.uint8]:
        """(H, W, 3) uint8 of :meth:`StokesImage.fusion_rgb` (hue = (AoP + 90°)/180°,
        saturation = DOP clipped to [0, 1], value = S0 / value_scale clipped, 0 without signal;
        AoP undefined: saturation 0), in float32."""
        undefined = np.isnan(self.aop)
        hue = np.where(undefined, 0.0, (np.nan_to_num(self.aop) + 90.0) / 180.0) % 1.0
        sat = np.where(undefined, 0.0, np.clip(self.dop, 0.0, 1.0))
        if self.value_scale > 0:
            val = np.clip(self.s0 / self.value_scale, 0.0, 1.0)
        else:
            val = np.zeros(self.s0.shape)
        val = np.where(self.signal, val, 0.0)
        return hsv_to_uint8(hue, sat, val)


def hsv_to_uint8(h: NDArray, s: NDArray, v: NDArray) -> NDArray[np.uint8]:
    """(..., 3) uint8 of HSV in [0, 1] (hue periodic), float32 arithmetic: channel
    c_n = v − v·s·clip(min(k, 4 − k), 0, 1) with k = (n + 6h) mod 6 and n = 5, 3, 1 for R, G,
    B — the same colours as :func:`~leopol_addon.imaging.image.hsv_to_rgb` (tested)."""
    h6 = (np.asarray(h, np.float32) % np.float32(1.0)) * np.float32(6.0)
    vs = np.asarray(v, np.float32) * np.asarray(s, np.float32)
    v = np.asarray(v, np.float32)
    out = np.empty(h6.shape + (3,), np.uint8)
    for i, n in enumerate((5.0, 3.0, 1.0)):
        k = (h6 + np.float32(n)) % np.float32(6.0)
        ramp = np.clip(np.minimum(k, np.float32(4.0) - k), 0.0, 1.0)
        out[..., i] = np.clip(np.rint((v - vs * ramp) * np.float32(255.0)), 0, 255)
    return out


def _products(image: StokesImage | Products, value_percentile: float,
              s0_threshold: float | None) -> Products:
    return image if isinstance(image, Products) else Products(image, value_percentile,
                                                              s0_threshold)


def intensity_pixels(image: StokesImage | Products, value_percentile: float = 99.5,
                     s0_threshold: float | None = None) -> tuple[NDArray[np.uint8], str]:
    """(canvas RGB, scale text) of the intensity preview (module docstring)."""
    p = _products(image, value_percentile, s0_threshold)
    lay = _Layout(p.image)
    vmax = p.value_scale or 1.0
    s0 = _resize(np.asarray(p.s0, np.float64), lay.reduce, lay.enlarge, average=True)
    lay.panel(apply_linear(s0, "gray", 0.0, vmax), _title(p.image, "intensity S0"),
              "S0 (sr-1 per unit irradiance)", p.window, fill=INK)
    ramp = apply_linear(np.linspace(0.0, 1.0, 256), "gray", 0.0, 1.0)
    lay.colour_bar(ramp, [(f, _fmt(f * vmax)) for f in (0.0, 0.25, 0.5, 0.75, 1.0)])
    return lay.canvas.px, f"S0 0..{vmax:.6g} (grey, saturating above)"


def dop_pixels(image: StokesImage | Products, s0_threshold: float | None = None,
               vmax: float = 1.0) -> tuple[NDArray[np.uint8], str]:
    """(canvas RGB, scale text) of the DOP preview."""
    p = _products(image, 99.5, s0_threshold)
    lay = _Layout(p.image)
    dop = _resize(p.dop, lay.reduce, lay.enlarge, average=False)
    sig = _resize(p.signal, lay.reduce, lay.enlarge, average=False)
    rgb = _coloured(linear_index(dop, 0.0, vmax), "viridis", [(~sig, BACKGROUND)])
    lay.panel(rgb, _title(p.image, "DOP"), "DOP (degree of linear polarization)", p.window,
              fill=BACKGROUND)
    ramp = apply_linear(np.linspace(0.0, vmax, 256), "viridis", 0.0, vmax)
    below = lay.colour_bar(ramp, [(f, _fmt(f * vmax)) for f in (0.0, 0.25, 0.5, 0.75, 1.0)])
    lay.swatches(below, [(BACKGROUND, "no signal")])
    return lay.canvas.px, f"DOP 0..{vmax:g} (viridis)"


def aop_pixels(image: StokesImage | Products,
               s0_threshold: float | None = None) -> tuple[NDArray[np.uint8], str]:
    """(canvas RGB, scale text) of the AoP preview."""
    p = _products(image, 99.5, s0_threshold)
    lay = _Layout(p.image)
    aop = _resize(p.aop, lay.reduce, lay.enlarge, average=False)
    sig = _resize(p.signal, lay.reduce, lay.enlarge, average=False)
    undefined = np.isnan(aop)
    rgb = _coloured(cyclic_index(aop, -90.0, 90.0), "twilight",
                    [(undefined & sig, UNPOLARIZED), (~sig, BACKGROUND)])
    lay.panel(rgb, _title(p.image, "AoP"), "AoP (deg, counter-clockwise from image right)",
              p.window, fill=BACKGROUND)
    ramp = apply_cyclic(np.linspace(-90.0, 90.0, 257)[:-1], "twilight", -90.0, 90.0)
    below = lay.colour_bar(ramp, [((a + 90.0) / 180.0, f"{a:d}°")
                                  for a in (-90, -45, 0, 45, 90)])
    lay.swatches(below, [(UNPOLARIZED, "unpolarized"), (BACKGROUND, "no signal")])
    return lay.canvas.px, "AoP -90..90 deg (twilight, cyclic)"


def fusion_pixels(image: StokesImage | Products, value_percentile: float = 99.5,
                  s0_threshold: float | None = None) -> tuple[NDArray[np.uint8], str]:
    """(canvas RGB, scale text) of the fusion preview with its AoP × DOP key."""
    p = _products(image, value_percentile, s0_threshold)
    lay = _Layout(p.image)
    rgb = _resize(p.fusion_rgb(), lay.reduce, lay.enlarge, average=False)
    lay.panel(rgb, _title(p.image, "fusion"), "hue AoP, saturation DOP, value S0", p.window,
              fill=INK)
    c, s = lay.canvas, lay.s
    kw, kh = 60 * s, 40 * s
    left, top = lay.margin_left + 4 * 6 * s, lay.top + lay.line
    hue = (np.arange(kw) + 0.5) / kw  # AoP -90..90 -> hue 0..1
    dop = 1.0 - (np.arange(kh) + 0.5) / kh  # DOP 1 at the top
    hh, ss = np.meshgrid(hue, dop)
    c.blit(top, left, hsv_to_uint8(hh, ss, np.ones_like(hh)))
    c.text(top - lay.line, left + kw // 2, "AoP (deg)", anchor="centre")
    c.text(top + kh + s, left, "-90")
    c.text(top + kh + s, left + kw // 2, "0", anchor="centre")
    c.text(top + kh + s, left + kw, "90", anchor="right")
    c.text(top, left - 2 * s, "DOP 1", anchor="right")
    c.text(top + kh - 7 * s, left - 2 * s, "0", anchor="right")
    c.text(top + kh + lay.line + 2 * s, lay.margin_left, f"V=1: S0 {_fmt(p.value_scale)}")
    return c.px, f"hue AoP -90..90 deg, saturation DOP 0..1, value S0 0..{p.value_scale:.6g}"


def write_previews(image: StokesImage, out_dir: str | os.PathLike[str], stem: str = "leopol",
                   *, value_percentile: float = 99.5, s0_threshold: float | None = None,
                   which: tuple[str, ...] = PREVIEWS) -> dict[str, Path]:
    """Write ``<stem>_<name>.png`` for each name in ``which`` (default all of
    :data:`PREVIEWS`; ``()`` writes none) into ``out_dir``, atomically each; return
    {name: path}. LeopolError for an unknown name or an unwritable file."""
    unknown = set(which) - set(PREVIEWS)
    if unknown:
        raise LeopolError(f"unknown previews {sorted(unknown)} (choose from {PREVIEWS})")
    if not which:
        return {}
    products = Products(image, value_percentile, s0_threshold)
    makers = {"intensity": intensity_pixels, "dop": dop_pixels, "aop": aop_pixels,
              "fusion": fusion_pixels}
    titles = {"intensity": "intensity S0", "dop": "DOP", "aop": "AoP", "fusion": "fusion"}
    out = Path(out_dir)

    def one(name: str) -> Path:
        path = out / f"{stem}_{name}.png"
        px, scale = makers[name](products)
        data = encode_png(px, level=PNG_LEVEL, text={
            "Title": _title(image, titles[name]), "Software": f"leopol {__version__}",
            "leopol.scale": scale})
        try:
            with atomic_write(path) as tmp:
                tmp.write_bytes(data)
        except OSError as err:
            raise LeopolError(f"cannot write the preview {str(path)!r}: {err}") from None
        return path

    # numpy's array loops and zlib release the GIL: the previews are drawn side by side
    workers = max(1, min(len(which), os.cpu_count() or 1, 4))
    if workers == 1:
        return {name: one(name) for name in which}
    with ThreadPoolExecutor(max_workers=workers, thread_name_prefix="leopol-preview") as pool:
        futures = {name: pool.submit(one, name) for name in which}
        return {name: f.result() for name, f in futures.items()}
