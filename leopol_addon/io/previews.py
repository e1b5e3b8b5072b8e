"""PNG previews of a Stokes image: intensity, DOP, AoP and the HSV fusion image.

matplotlib's object API with an Agg canvas (:func:`leopol_addon.io.plots.new_figure`), written
atomically. Each preview shows the image at up to ``MAX_PREVIEW_PX`` pixels on its longer side
with a colour bar or key:

* intensity: S0 in grey, linear from 0 to the ``value_percentile``-th percentile of S0 over
  pixels with signal (default 99.5 %; brighter pixels saturate), colour bar in S0 units;
* DOP: 0–1 (viridis), background (no signal) dark grey;
* AoP: −90°..90° on the cyclic 'twilight' map (−90° and 90° are one orientation, one colour),
  nearest-neighbour resampling (angles are not averaged), NaN (no signal or unpolarized)
  dark grey;
* fusion: hue = AoP, saturation = DOP, value = S0 normalised as the intensity preview
  (:meth:`StokesImage.fusion_rgb`), with an AoP × DOP key.
"""

from __future__ import annotations

import os
from pathlib import Path

import numpy as np
from matplotlib import colormaps

from ..errors import LeopolError
from ..imaging.image import StokesImage, hsv_to_rgb
from .plots import new_figure, save_figure

MAX_PREVIEW_PX = 1024
DPI = 100
BACKGROUND = "#303030"
PREVIEWS = ("intensity", "dop", "aop", "fusion")


def _figure_for(image: StokesImage, extra_width_px: int = 170):
    h, w = image.height, image.width
    scale = min(1.0, MAX_PREVIEW_PX / max(h, w))
    w_in = max(w * scale, 160) / DPI
    h_in = max(h * scale, 160) / DPI
    fig = new_figure(w_in + extra_width_px / DPI, h_in + 0.45)
    return fig


def _show(ax, data, **kw):
    ax.imshow(data, origin="upper", **kw)
    ax.set_xticks([])
    ax.set_yticks([])


def _title(image: StokesImage, what: str) -> str:
    render = image.metadata.get("render", {})
    wl = image.metadata.get("wavelength_nm")
    bits = [what]
    if wl is not None:
        bits.append(f"{wl:g} nm")
    if render.get("fidelity"):
        bits.append(render["fidelity"].replace("_", "-"))
    return ", ".join(bits)


def intensity_figure(image: StokesImage, value_percentile: float = 99.5,
                     s0_threshold: float | None = None):
    fig = _figure_for(image)
    ax = fig.add_subplot()
    vmax = image.fusion_value_scale(value_percentile, s0_threshold) or 1.0
    cmap = colormaps["gray"]
    im = ax.imshow(image.s0, origin="upper", cmap=cmap, vmin=0.0, vmax=vmax,
                   interpolation="antialiased")
    ax.set_xticks([])
    ax.set_yticks([])
    fig.colorbar(im, ax=ax, shrink=0.85, label="S0 (sr$^{-1}$ × irradiance)")
    ax.set_title(_title(image, "intensity S0"), fontsize=9)
    return fig


def dop_figure(image: StokesImage, s0_threshold: float | None = None, vmax: float = 1.0):
    fig = _figure_for(image)
    ax = fig.add_subplot()
    sig = image.signal(s0_threshold)
    data = np.ma.masked_array(image.dop(s0_threshold), mask=~sig)
    cmap = colormaps["viridis"].with_extremes(bad=BACKGROUND)
    im = ax.imshow(data, origin="upper", cmap=cmap, vmin=0.0, vmax=vmax,
                   interpolation="nearest")
    ax.set_xticks([])
    ax.set_yticks([])
    fig.colorbar(im, ax=ax, shrink=0.85, label="DOP (degree of linear polarization)")
    ax.set_title(_title(image, "DOP"), fontsize=9)
    return fig


def aop_figure(image: StokesImage, s0_threshold: float | None = None):
    fig = _figure_for(image)
    ax = fig.add_subplot()
    aop = image.aop_deg(s0_threshold)
    data = np.ma.masked_invalid(aop)
    cmap = colormaps["twilight"].with_extremes(bad=BACKGROUND)
    im = ax.imshow(data, origin="upper", cmap=cmap, vmin=-90.0, vmax=90.0,
                   interpolation="nearest")
    ax.set_xticks([])
    ax.set_yticks([])
    cb = fig.colorbar(im, ax=ax, shrink=0.85,
                      label="AoP (deg, counter-clockwise from image right)")
    cb.set_ticks([-90, -45, 0, 45, 90])
    ax.set_title(_title(image, "AoP"), fontsize=9)
    return fig


def fusion_figure(image: StokesImage, value_percentile: float = 99.5,
                  s0_threshold: float | None = None):
    fig = _figure_for(image, extra_width_px=190)
    gs = fig.add_gridspec(2, 2, width_ratios=[5, 1], height_ratios=[1, 2])
    ax = fig.add_subplot(gs[:, 0])
    _show(ax, image.fusion_rgb(value_percentile, s0_threshold), interpolation="nearest")
    ax.set_title(_title(image, "fusion: hue AoP, saturation DOP, value S0"), fontsize=9)
    key = fig.add_subplot(gs[0, 1])
    aop = np.linspace(-90, 90, 91)
    dop = np.linspace(0, 1, 21)
    hh, ss = np.meshgrid((aop + 90) / 180.0, dop)
    key.imshow(hsv_to_rgb(hh, ss, np.ones_like(hh)), origin="lower", aspect="auto",
               extent=(-90, 90, 0, 1))
    key.set_xticks([-90, 0, 90])
    key.set_yticks([0, 1])
    key.set_xlabel("AoP (deg)", fontsize=7)
    key.set_ylabel("DOP", fontsize=7)
    key.tick_params(labelsize=7)
    fig.add_subplot(gs[1, 1]).axis("off")
    return fig


def write_previews(image: StokesImage, out_dir: str | os.PathLike[str], stem: str = "leopol",
                   *, value_percentile: float = 99.5, s0_threshold: float | None = None,
                   which: tuple[str, ...] = PREVIEWS) -> dict[str, Path]:
    """Write ``<stem>_intensity.png``, ``_dop.png``, ``_aop.png``, ``_fusion.png`` into
    ``out_dir`` (atomically each); return {name: path}. LeopolError if unwritable."""
    unknown = set(which) - set(PREVIEWS)
    if unknown:
        raise LeopolError(f"unknown previews {sorted(unknown)} (choose from {PREVIEWS})")
    makers = {
        "intensity": lambda: intensity_figure(image, value_percentile, s0_threshold),
        "dop": lambda: dop_figure(image, s0_threshold),
        "aop": lambda: aop_figure(image, s0_threshold),
        "fusion": lambda: fusion_figure(image, value_percentile, s0_threshold),
    }
    out = Path(out_dir)
    paths: dict[str, Path] = {}
    for name in which:
        path = out / f"{stem}_{name}.png"
        fig = makers[name]()
        try:
            save_figure(fig, path, dpi=DPI)
        except OSError as err:
            raise LeopolError(f"cannot write the preview {str(path)!r}: {err}") from None
        paths[name] = path
    return paths
