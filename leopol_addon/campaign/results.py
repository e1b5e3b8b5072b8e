"""Campaign results for people: a per-task summary table (CSV) and light curves per variant.

Written by ``campaign run`` at the end (and read back by the Blender operator, whose Python
has neither pyarrow nor Dask): ``summary.csv`` — one row per finished task (index, id,
satellite, site, pass, first epoch UTC, attitude, material variant, wavelength nm, epochs,
S0 max and mean in m² sr⁻¹, DOP mean and max over lit epochs, rays) — and ``lightcurves.png``:
S0 and DOP against seconds from the pass start, one colour per variant (attitude × material ×
wavelength), every pass drawn.
"""

from __future__ import annotations

import csv
import io
from pathlib import Path

import numpy as np

from ._atomic import write_atomic, write_text_atomic
from .run import read_results

SUMMARY_COLUMNS = ("task_index", "task_id", "satellite", "site", "pass_index", "start_utc",
                   "attitude", "material_variant", "wavelength_nm", "epochs", "S0_max_m2_sr",
                   "S0_mean_m2_sr", "dop_mean", "dop_max", "rays")


def _variant(row: dict) -> str:
    return f"{row['attitude']} / {row['material_variant']} / {row['wavelength_nm']:g} nm"


def write_summary(out: str | Path, plot: bool = True) -> dict[str, Path]:
    """``summary.csv`` (and ``lightcurves.png`` when matplotlib is there) in ``out``."""
    out = Path(out)
    table = read_results(out)
    cols = {name: table.column(name).to_numpy(zero_copy_only=False)
            for name in ("task_index", "task_id", "satellite", "site", "pass_index",
                         "attitude", "material_variant", "wavelength_nm", "epoch",
                         "seconds", "S0_m2_sr", "dop", "rays")}
    times = table.column("time_utc").to_numpy()
    order = np.lexsort((cols["epoch"], cols["task_index"]))
    cols = {k: v[order] for k, v in cols.items()}
    times = times[order]
    starts = np.flatnonzero(np.r_[True, cols["task_index"][1:] != cols["task_index"][:-1]])
    ends = np.r_[starts[1:], len(order)]
    rows = []
    for a, b in zip(starts, ends, strict=True):
        s0, dop = cols["S0_m2_sr"][a:b], cols["dop"][a:b]
        lit = s0 > 0
        rows.append({
            "task_index": int(cols["task_index"][a]), "task_id": cols["task_id"][a],
            "satellite": cols["satellite"][a], "site": cols["site"][a],
            "pass_index": int(cols["pass_index"][a]),
            "start_utc": np.datetime_as_string(times[a].astype("datetime64[ms]"), "ms") + "Z",
            "attitude": cols["attitude"][a], "material_variant": cols["material_variant"][a],
            "wavelength_nm": float(cols["wavelength_nm"][a]), "epochs": int(b - a),
            "S0_max_m2_sr": float(s0.max()), "S0_mean_m2_sr": float(s0.mean()),
            "dop_mean": float(dop[lit].mean()) if lit.any() else 0.0,
            "dop_max": float(dop[lit].max()) if lit.any() else 0.0,
            "rays": int(cols["rays"][a:b].sum())})
    buf = io.StringIO()
    w = csv.DictWriter(buf, fieldnames=SUMMARY_COLUMNS, lineterminator="\n")
    w.writeheader()
    for r in rows:
        w.writerow({k: (f"{v:.6g}" if isinstance(v, float) else v) for k, v in r.items()})
    paths = {"summary": write_text_atomic(out / "summary.csv", buf.getvalue())}
    if plot:
        try:
            import matplotlib

            matplotlib.use("Agg")
            import matplotlib.pyplot as plt
        except ImportError:
            return paths
        variants = sorted({_variant(r) for r in rows})
        colours = plt.get_cmap("tab10")
        fig, (ax0, ax1) = plt.subplots(2, 1, figsize=(9, 6.5), sharex=True)
        for (a, b), r in zip(zip(starts, ends, strict=True), rows, strict=True):
            c = colours(variants.index(_variant(r)) % 10)
            t = cols["seconds"][a:b]
            ax0.plot(t, cols["S0_m2_sr"][a:b], color=c, lw=0.8, alpha=0.7)
            ax1.plot(t, cols["dop"][a:b], color=c, lw=0.8, alpha=0.7)
        for i, v in enumerate(variants):
            ax0.plot([], [], color=colours(i % 10), label=v)
        ax0.set_ylabel("S0, m² sr⁻¹")
        ax1.set_ylabel("DOP")
        ax1.set_xlabel("seconds from the pass start")
        ax0.legend(fontsize=7, loc="upper right")
        ax0.set_title(f"{len(rows)} light curves, {len(variants)} variants", fontsize=9)
        fig.tight_layout()
        paths["plot"] = write_atomic(out / "lightcurves.png",
                                     lambda p: fig.savefig(p, dpi=90, format="png"))
        plt.close(fig)
    return paths
