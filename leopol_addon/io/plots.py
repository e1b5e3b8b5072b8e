"""Plots of the paper's analyses: hemisphere maps (Figs. 2–3) and contrast curves (Figs. 4–5).

matplotlib is used through its object API with the Agg canvas attached to each figure
(``Figure`` + ``FigureCanvasAgg``): no ``pyplot``, no ``matplotlib.use``, no global state, so it
works headless, inside Blender and next to other code that uses pyplot. Files are written
atomically (:func:`leopol_addon.io.atomic.atomic_write`).

Polar maps: angle = φr (0° to the right, counter-clockwise), radius = θr in degrees (the zenith
at the centre, the horizon at the rim), the Sun's azimuth φi marked.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path

import numpy as np
from matplotlib import colormaps
from matplotlib.backends.backend_agg import FigureCanvasAgg
from matplotlib.colors import LogNorm, Normalize
from matplotlib.figure import Figure

from ..optics.analysis import BRDF_FLOOR_REL, ContrastResult, HemisphereMap
from ..optics.spec import SurfaceOptics
from .atomic import atomic_write

#: Dynamic range of the log colour scale of BRDF maps (decades below the maximum).
BRDF_DECADES = 4.0
DPI = 120


def new_figure(width_in: float, height_in: float) -> Figure:
    """A Figure with its own Agg canvas (no pyplot state)."""
    fig = Figure(figsize=(width_in, height_in), layout="constrained")
    FigureCanvasAgg(fig)
    return fig


def save_figure(fig: Figure, path: str | Path, dpi: int = DPI) -> Path:
    """Render ``fig`` to ``path`` atomically; the format follows the suffix (default PNG)."""
    path = Path(path)
    fmt = path.suffix.lstrip(".").lower() or "png"
    with atomic_write(path) as tmp:
        fig.savefig(tmp, format=fmt, dpi=dpi)
    return path


def optics_label(optics: SurfaceOptics, wavelength_nm: float | None = None) -> str:
    """"Al, n = 1.015 + 6.627i, λ = 550 nm, σ = 0.2" (wavelength omitted if unknown)."""
    parts = [optics.name, f"n = {optics.n:.4g} + {optics.k:.4g}i"]
    if wavelength_nm is not None:
        parts.append(f"λ = {wavelength_nm:g} nm")
    parts.append(f"σ = {optics.sigma:g}")
    if optics.diffuse_albedo > 0:
        parts.append(f"ρd = {optics.diffuse_albedo:g}")
    return ", ".join(parts)


def _options_label(options: object) -> str:
    shadowing = getattr(options, "shadowing", "none")
    diffuse = bool(getattr(options, "diffuse", False))
    if shadowing == "none" and not diffuse:
        return "Priest–Meier (paper mode)"
    extra = []
    if shadowing != "none":
        extra.append(f"{shadowing} shadowing")
    if diffuse:
        extra.append("diffuse term")
    return "Priest–Meier + " + " + ".join(extra)


_QUANTITIES = {
    "dop": ("DOP (DoLP, Eq. 6)", "DOP"),
    "brdf": ("scalar BRDF f00", "f00 (sr⁻¹)"),
    "aop": ("AoP (from s toward p of the reflected beam)", "AoP (deg)"),
}


def plot_hemisphere(
    maps: Sequence[HemisphereMap],
    path: str | Path,
    quantity: str = "dop",
    *,
    wavelength_nm: float | None = None,
    ncols: int = 2,
) -> Path:
    """Polar maps of one quantity ("dop", "brdf" or "aop") for several Sun angles of one
    material, on one shared colour scale (a 2×2 panel for four maps, as the paper's Figs. 2–3).

    DOP: linear, 0 to the largest value of all panels. BRDF: logarithmic, BRDF_DECADES below the
    largest value (lower values drawn in the lowest colour). AoP: cyclic, −90..90°. Unlit
    directions (``HemisphereMap.lit`` False) are grey.
    """
    if quantity not in _QUANTITIES:
        raise ValueError(f"quantity must be one of {sorted(_QUANTITIES)} (got {quantity!r})")
    if not maps:
        raise ValueError("plot_hemisphere needs at least one map")
    title, cbar_label = _QUANTITIES[quantity]
    ncols = max(1, min(ncols, len(maps)))
    nrows = math.ceil(len(maps) / ncols)
    fig = new_figure(4.2 * ncols + 0.8, 4.0 * nrows + 0.7)

    # Unlit directions (f00 <= S0_FLOOR, see HemisphereMap.lit) are masked: drawn grey.
    values = [np.ma.masked_where(~m.lit, _quantity(m, quantity)) for m in maps]
    peaks = [float(v.max()) if v.count() else 0.0 for v in values]
    vmax = max(peaks) if max(peaks) > 0 else 1.0
    if quantity == "dop":
        norm: Normalize = Normalize(vmin=0.0, vmax=vmax)
        cmap_name = "viridis"
    elif quantity == "brdf":
        norm = LogNorm(vmin=vmax * 10.0 ** (-BRDF_DECADES), vmax=vmax, clip=True)
        cmap_name = "magma"
    else:
        norm = Normalize(vmin=-90.0, vmax=90.0)
        cmap_name = "twilight"
    cmap = colormaps[cmap_name].with_extremes(bad="0.8")

    mesh = None
    for idx, (m, v) in enumerate(zip(maps, values, strict=True)):
        ax = fig.add_subplot(nrows, ncols, idx + 1, projection="polar")
        mesh = ax.pcolormesh(np.radians(m.phi_r_deg), m.theta_r_deg, v, shading="nearest",
                             cmap=cmap, norm=norm, rasterized=True)
        ax.set_ylim(0.0, 90.0)
        ax.set_yticks([30.0, 60.0, 90.0])
        ax.set_yticklabels(["30°", "60°", ""], fontsize=7)
        ax.set_rlabel_position(112.5)
        ax.tick_params(axis="x", labelsize=7)
        ax.plot([math.radians(m.phi_i_deg)] * 2, [0.0, 90.0], color="white", lw=0.6, ls="--")
        ax.plot([math.radians(m.phi_i_deg)], [m.theta_i_deg], marker="*", color="gold",
                markeredgecolor="black", ms=9, clip_on=False)
        peak = f" — max {peaks[idx]:.3g}" if quantity != "aop" else ""
        ax.set_title(f"({chr(ord('a') + idx)}) θi = {m.theta_i_deg:g}°, "
                     f"φi = {m.phi_i_deg:g}°{peak}", fontsize=9)
    first = maps[0]
    unlit = "; grey: unlit" if any(not np.all(m.lit) for m in maps) else ""
    fig.suptitle(f"{title} over the viewing hemisphere (radius θr, angle φr; ★ Sun{unlit})\n"
                 f"{optics_label(first.optics, wavelength_nm)} — {_options_label(first.options)}",
                 fontsize=10)
    fig.colorbar(mesh, ax=fig.axes, shrink=0.8, label=cbar_label)
    return save_figure(fig, path)


def _quantity(m: HemisphereMap, quantity: str) -> np.ndarray:
    return {"dop": m.dop, "brdf": m.brdf, "aop": m.aop_deg}[quantity]


def plot_contrast_curves(
    result: ContrastResult, path: str | Path, *, wavelength_nm: float | None = None
) -> Path:
    """The paper's Fig. 4: (a) scalar BRDF (log scale) and (b) DOP versus θi per material."""
    fig = new_figure(11.0, 4.4)
    ax_b, ax_p = fig.subplots(1, 2)
    for o in result.optics:
        style = {"lw": 2.2 if o.name == result.reference else 1.5}
        b = result.brdf[o.name]
        ax_b.plot(result.theta_i_deg, np.where(b > 0, b, np.nan), label=o.name, **style)
        ax_p.plot(result.theta_i_deg, result.dop[o.name], label=o.name, **style)
    ax_b.set_yscale("log")
    ax_b.set_ylabel("BRDF f00 (sr⁻¹)")
    ax_b.set_title("(a) BRDF")
    ax_p.set_ylabel("DOP")
    ax_p.set_title("(b) DOP")
    for ax in (ax_b, ax_p):
        ax.set_xlabel("incident zenith angle θi (deg)")
        ax.grid(True, alpha=0.3)
        ax.legend(fontsize=8)
    fig.suptitle(_wrap(_contrast_title(result, wavelength_nm), 90), fontsize=9)
    return save_figure(fig, path)


def plot_contrasts(
    result: ContrastResult, path: str | Path, *, wavelength_nm: float | None = None
) -> Path:
    """The paper's Fig. 5: (a) C_B (Eq. 7), (b) C_P (Eq. 8), (c) Δ (Eq. 9, %) versus θi for
    each non-reference material. Masked θi (P_i or B_i ~ 0) are gaps in the curves."""
    fig = new_figure(14.0, 4.4)
    ax_b, ax_p, ax_d = fig.subplots(1, 3)
    ref = result.reference
    for name in result.others:
        peak, where = result.max_delta(name)
        label_d = f"{name} (max {peak:.1f} % at θi = {where:g}°)" if math.isfinite(peak) else name
        ax_b.plot(result.theta_i_deg, result.c_b[name], label=name)
        ax_p.plot(result.theta_i_deg, result.c_p[name], label=name)
        (line,) = ax_d.plot(result.theta_i_deg, result.delta_pct[name], label=label_d)
        if math.isfinite(peak):
            ax_d.plot([where], [peak], "o", ms=4, color=line.get_color())
    ax_b.set_title(f"(a) C_B = |B_{ref} − B_i| / B_i", fontsize=10)
    ax_p.set_title(f"(b) C_P = |P_{ref} − P_i| / P_i", fontsize=10)
    ax_d.set_title("(c) Δ = (C_P − C_B) × 100 %", fontsize=10)
    ax_d.axhline(0.0, color="black", lw=0.6)
    # a symmetric-log axis where the curves span more than a decade beyond ±linthresh (every
    # curve visible whatever its range), else linear; the label says which
    for ax, name, lin, values in (
            (ax_b, "C_B", CONTRAST_LINTHRESH, result.c_b),
            (ax_p, "C_P", CONTRAST_LINTHRESH, result.c_p),
            (ax_d, "Δ (%)", 100.0 * CONTRAST_LINTHRESH, result.delta_pct)):
        finite = [np.abs(v[np.isfinite(v)]) for v in values.values()]
        peak = max((float(f.max()) for f in finite if f.size), default=0.0)
        if peak > 10.0 * lin:
            ax.set_yscale("symlog", linthresh=lin)
            ax.set_ylabel(f"{name} (symlog, linear within ±{lin:g})")
        else:
            ax.set_ylabel(f"{name} (linear)")
    for ax in (ax_b, ax_p, ax_d):
        ax.set_xlabel("incident zenith angle θi (deg)")
        ax.grid(True, alpha=0.3)
        if result.others:
            ax.legend(fontsize=8)
    masked = sum(int(np.sum(m)) for m in result.masked.values())
    note = (f"\ngaps: {masked} masked θi (B_i ≤ {BRDF_FLOOR_REL:g} × max B_i or "
            f"P_i < {result.dop_floor:g})" if masked else "")
    fig.suptitle(_wrap(_contrast_title(result, wavelength_nm)) + note, fontsize=9)
    return save_figure(fig, path)


#: Linear range of the contrast axes' symmetric-log scale (dimensionless ratio).
CONTRAST_LINTHRESH = 1.0


def _wrap(text: str, width: int = 110) -> str:
    """A long title over several lines so it fits the figure."""
    import textwrap

    return "\n".join(textwrap.wrap(text, width))


def _contrast_title(result: ContrastResult, wavelength_nm: float | None) -> str:
    wl = f", λ = {wavelength_nm:g} nm" if wavelength_nm is not None else ""
    sig = sorted({o.sigma for o in result.optics})
    sig_text = f"σ = {sig[0]:g}" if len(sig) == 1 else "σ = " + ", ".join(
        f"{o.name} {o.sigma:g}" for o in result.optics)
    return (f"{', '.join(result.names)} (reference {result.reference}){wl}, {sig_text}; "
            f"receiver θr = {result.theta_r_deg:g}°, φr = {result.phi_r_deg:g}°, "
            f"φi = {result.phi_i_deg:g}° — {_options_label(result.options)}")
