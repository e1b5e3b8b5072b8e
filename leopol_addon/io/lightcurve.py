"""Light-curve reports: CSV, JSON and a plot PNG of a :class:`~..imaging.lightcurve.LightCurve`.

Files (``<stem>`` default ``lightcurve``):

* ``<stem>.csv`` — one row per epoch: the caller's leading columns (e.g. ``frame``,
  ``time_utc``, ``az_deg``, ``el_deg``, ``range_km``, ``phase_angle_deg``, ``visible``), then
  ``S0_m2_sr, S1_m2_sr, S2_m2_sr, S3_m2_sr`` (integrated Stokes, radiant intensity per unit
  solar irradiance, m² sr⁻¹, camera basis), ``dop``, ``aop_deg`` (empty where undefined),
  ``sunlit_fraction``, ``projected_area_m2``, ``lit_area_m2``, ``pixel_size_m``, ``rays``; and,
  when ``range_km`` is given, ``irradiance_ratio`` = S0 / r² (the irradiance at the observer per
  unit solar irradiance, r in metres, no atmosphere) and ``v_mag_approx`` =
  ``M_SUN_V − 2.5 log10(irradiance_ratio)`` — an *approximate* V magnitude that treats the
  single-wavelength pBRDF as the V-band response (M_SUN_V = −26.76, Willmer 2018, ApJS 236, 47).
* ``<stem>.json`` — the light curve's ``info`` (backend, options, rays, timings), the caller's
  metadata, the column list and the file names.
* ``<stem>.png`` — S0 (effective area per steradian; logarithmic over at most
  :data:`LOG_DECADES` when it varies more than 20-fold), DOP, the normalised Stokes q = S1/S0,
  u = S2/S0 and AoP versus time; epochs the caller marks not visible are shaded. Needs
  matplotlib (``plots=None``: skipped with a note when it cannot be imported, as in
  :mod:`.reports`).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .. import __version__
from ..errors import LeopolError
from ..imaging.lightcurve import LightCurve
from .atomic import atomic_write_text
from .reports import _plotting, write_json
from .transaction import OutputTransaction, check_name

#: Decades below the peak shown on the S0 axis when it is logarithmic.
LOG_DECADES = 8.0
#: Apparent V magnitude of the Sun (Willmer 2018, ApJS 236, 47, Table 3).
M_SUN_V = -26.76


def derived_columns(lc: LightCurve, range_km: Sequence[float] | None) -> dict[str, np.ndarray]:
    """``irradiance_ratio`` and ``v_mag_approx`` (module docstring) if ``range_km`` is given."""
    if range_km is None:
        return {}
    r = np.asarray(range_km, dtype=float) * 1000.0
    if r.shape != (len(lc),):
        raise LeopolError(f"range_km must have one value per epoch ({len(lc)})")
    ratio = lc.S[:, 0] / (r * r)
    with np.errstate(divide="ignore"):
        mag = np.where(ratio > 0, M_SUN_V - 2.5 * np.log10(np.where(ratio > 0, ratio, 1.0)),
                       np.nan)
    return {"irradiance_ratio": ratio, "v_mag_approx": mag}


def _fmt(value: Any) -> str:
    if isinstance(value, (bool, np.bool_)):
        return "1" if value else "0"
    if isinstance(value, (int, np.integer)):
        return str(int(value))
    if isinstance(value, (float, np.floating)):
        f = float(value)
        return "" if not math.isfinite(f) else f"{f:.10g}"
    text = str(value)
    if any(c in text for c in ',"\n\r'):
        return '"' + text.replace('"', '""') + '"'
    return text


def light_curve_table(lc: LightCurve, leading: dict[str, Sequence[Any]] | None = None
                      ) -> tuple[list[str], list[list[str]]]:
    """(header, rows) of the CSV (module docstring)."""
    leading = dict(leading or {})
    n = len(lc)
    for name, col in leading.items():
        if len(col) != n:
            raise LeopolError(f"column {name!r} has {len(col)} values for {n} epochs")
    cols: dict[str, Sequence[Any]] = dict(leading)
    cols.update(lc.columns())
    cols.update(derived_columns(lc, leading.get("range_km")))  # type: ignore[arg-type]
    header = list(cols)
    rows = [[_fmt(cols[h][i]) for h in header] for i in range(n)]
    return header, rows


def light_curve_csv(lc: LightCurve, leading: dict[str, Sequence[Any]] | None = None) -> str:
    """The CSV text (header + one row per epoch)."""
    header, rows = light_curve_table(lc, leading)
    return "\n".join([",".join(header)] + [",".join(r) for r in rows]) + "\n"


def plot_light_curve(lc: LightCurve, path: str | Path, seconds: Sequence[float], *,
                     visible: Sequence[bool] | None = None, title: str = "",
                     time_label: str = "time (s)") -> Path:
    """The plot PNG (module docstring); ``seconds``: the x values (s since the first epoch)."""
    from .plots import new_figure, save_figure

    t = np.asarray(seconds, dtype=float)
    s0 = lc.S[:, 0]
    fig = new_figure(8.0, 7.5)
    axes = fig.subplots(3, 1, sharex=True)
    pos = s0 > 0
    with np.errstate(divide="ignore", invalid="ignore"):
        q = np.where(pos, lc.S[:, 1] / np.where(pos, s0, 1.0), np.nan)
        u = np.where(pos, lc.S[:, 2] / np.where(pos, s0, 1.0), np.nan)
    axes[0].plot(t, s0, color="k", lw=1.2)
    axes[0].set_ylabel("S0 (m² sr⁻¹)\nintensity / solar irradiance")
    if np.any(pos) and s0[pos].max() > 20 * s0[pos].min():
        axes[0].set_yscale("log")  # show LOG_DECADES below the peak (pure Priest-Meier lobes
        top = s0[pos].max()        # fall off by tens of decades away from the glints)
        axes[0].set_ylim(max(s0[pos].min(), top * 10.0 ** -LOG_DECADES) / 2.0, top * 2.0)
    axes[1].plot(t, np.where(pos, lc.dop, np.nan), color="C3", lw=1.4, label="DOP")
    axes[1].plot(t, q, color="C0", lw=0.9, label="q = S1/S0")
    axes[1].plot(t, u, color="C2", lw=0.9, label="u = S2/S0")
    axes[1].axhline(0.0, color="0.6", lw=0.6)
    axes[1].set_ylabel("polarization")
    axes[1].legend(loc="best", fontsize=8, ncols=3)
    axes[2].plot(t, lc.aop_deg, ".", color="C4", ms=2.5)
    axes[2].set_ylim(-90, 90)
    axes[2].set_yticks([-90, -45, 0, 45, 90])
    axes[2].set_ylabel("AoP (deg from image right)")
    axes[2].set_xlabel(time_label)
    if visible is not None:
        vis = np.asarray(visible, dtype=bool)
        for ax in axes:
            ymin, ymax = ax.get_ylim()
            ax.fill_between(t, ymin, ymax, where=~vis, color="0.85", lw=0, step="mid",
                            label=None)
            ax.set_ylim(ymin, ymax)
    for ax in axes:
        ax.grid(True, lw=0.4, alpha=0.5)
    fig.suptitle(title or "polarimetric light curve", fontsize=10)
    return save_figure(fig, path)


def write_light_curve(lc: LightCurve, out_dir: str | Path, *, stem: str = "lightcurve",
                      leading: dict[str, Sequence[Any]] | None = None,
                      seconds: Sequence[float] | None = None,
                      visible: Sequence[bool] | None = None, title: str = "",
                      time_label: str = "time (s)", metadata: dict[str, Any] | None = None,
                      plots: bool | None = None) -> dict[str, Path]:
    """Write ``<stem>.csv``, ``<stem>.json`` and (if plotting) ``<stem>.png`` into ``out_dir``
    together or not at all (one :class:`~.transaction.OutputTransaction`, joined when
    ``out_dir`` is an open one's staging folder, e.g. with the frame EXRs); returns {"csv":
    ..., "json": ..., "png": ...} (final paths). ``seconds`` default: the epoch index."""
    check_name(stem, "stem")
    header, _ = light_curve_table(lc, leading)
    csv_text = light_curve_csv(lc, leading)
    plotting, note = _plotting(plots)
    with OutputTransaction(out_dir, param="out_dir", kind="lightcurve") as tx:
        out = tx.staging
        paths: dict[str, Path] = {"csv": atomic_write_text(out / f"{stem}.csv", csv_text)}
        if plotting is not None:
            x = np.arange(len(lc), dtype=float) if seconds is None else seconds
            paths["png"] = plot_light_curve(lc, out / f"{stem}.png", x, visible=visible,
                                            title=title, time_label=time_label)
        meta = {"kind": "leopol.lightcurve", "leopol_version": __version__,
                "columns": header, "plots": note or "written", **lc.info,
                **(metadata or {}),
                "files": [p.name for p in paths.values()] + [f"{stem}.json"]}
        paths["json"] = write_json(out / f"{stem}.json", meta)
    return {k: tx.final(p) for k, p in paths.items()}
