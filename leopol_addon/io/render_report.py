"""The report written beside a rendered Stokes image: per-material polarization statistics,
the whole target's integrated Stokes vector, and what the renderer did (JSON + Markdown).

Per material (pixels whose centre sample hit a face of that material, ``MaterialIndex``):
pixel count, lit pixels (S0 above the image threshold), mean S0 over lit pixels (sr⁻¹ per unit
irradiance), the mean of the per-pixel DOP over lit pixels, and the DOP and AoP of the
material's summed Stokes vector (what an unresolved detector would see of that part alone).
The "target" row sums every pixel. This answers the paper's Sec. V question — which parts does
the DOP image separate that the intensity image does not — with numbers.
"""

from __future__ import annotations

import json
import os
from collections.abc import Mapping
from pathlib import Path
from typing import Any

import numpy as np

from ..imaging.image import StokesImage
from ..optics.stokes import aop_deg, dolp
from .atomic import atomic_write_text
from .metadata import jsonable


def _row(total: np.ndarray, pixels: int, lit: int, s0_lit: float, dop_lit: float) -> dict:
    aop = aop_deg(total)
    return {
        "pixels": pixels,
        "lit_pixels": lit,
        "mean_s0_lit": s0_lit / lit if lit else 0.0,
        "mean_pixel_dop_lit": dop_lit / lit if lit else 0.0,
        "summed_stokes": [float(x) for x in total],
        "summed_dop": float(dolp(total)),
        "summed_aop_deg": None if np.isnan(aop) else float(aop),
    }


def render_report(image: StokesImage, record: Mapping[str, Any] | None = None
                  ) -> dict[str, Any]:
    """The report as a JSON-able dict (module docstring); ``record``: the job's serialised
    metadata (:func:`.metadata.serialise_metadata`'s ``report``), stored as ``"record"`` —
    the same record as the EXR header and the Blender image's properties.

    The per-material sums are one :func:`numpy.bincount` pass per quantity over the hit
    pixels (not one mask per material)."""
    S = np.asarray(image.S, dtype=float)
    hit = (np.asarray(image.mask) > 0).ravel()
    lit = image.signal().ravel() & hit
    dop_map = image.dop().ravel()
    s_flat = S.reshape(-1, 4)
    mat = np.asarray(image.material_index).ravel()
    names = [m.get("name", f"material {i}")
             for i, m in enumerate(image.metadata.get("materials", []))]
    # Bin 0: hit pixels without a material (index -1); bin i + 1: material i.
    idx = np.where(hit, np.maximum(mat, -1) + 1, 0)[hit]
    nbin = int(idx.max()) + 1 if idx.size else 1
    lit_h = lit[hit]
    count = np.bincount(idx, minlength=nbin)
    n_lit = np.bincount(idx, weights=lit_h, minlength=nbin)
    s0_lit = np.bincount(idx, weights=np.where(lit_h, s_flat[hit, 0], 0.0), minlength=nbin)
    dop_lit = np.bincount(idx, weights=np.where(lit_h, dop_map[hit], 0.0), minlength=nbin)
    sums = np.stack([np.bincount(idx, weights=s_flat[hit, c], minlength=nbin)
                     for c in range(4)], axis=-1)
    materials = []
    present = sorted(int(i) for i in np.unique(mat[mat >= 0]))
    for m in present:
        b = m + 1
        row = {"index": m, "name": names[m] if m < len(names) else f"material {m}"}
        row.update(_row(sums[b], int(count[b]), int(n_lit[b]), float(s0_lit[b]),
                        float(dop_lit[b])))
        materials.append(row)
    stats = image.stats
    return {
        "image": {"width": image.width, "height": image.height},
        "target": _row(sums.sum(axis=0), int(hit.sum()), int(lit.sum()),
                       float(s0_lit.sum()), float(dop_lit.sum())),
        "materials": materials,
        "render": image.metadata.get("render", {}),
        "fidelity": getattr(stats, "fidelity", None),
        "rays": None if stats is None else {"primary": stats.rays_primary,
                                            "shadow": stats.rays_shadow},
        "metadata": {k: v for k, v in image.metadata.items() if k != "render"},
        **({} if record is None else {"record": jsonable(record)}),
    }


def report_markdown(report: dict[str, Any]) -> str:
    """A short human-readable table of :func:`render_report`."""
    img = report["image"]
    lines = [
        f"# leopol render report ({img['width']}×{img['height']})",
        "",
        f"Fidelity: {report.get('fidelity')}; rays: {report.get('rays')}.",
        "",
        "| part | pixels | lit | mean S0 (sr⁻¹) | mean pixel DOP | DOP of summed S "
        "| AoP of summed S |",
        "|---|---:|---:|---:|---:|---:|---:|",
    ]
    rows = [*report["materials"], {"name": "**whole target**", **report["target"]}]
    for r in rows:
        aop = "—" if r["summed_aop_deg"] is None else f"{r['summed_aop_deg']:.2f}°"
        lines.append(f"| {r['name']} | {r['pixels']} | {r['lit_pixels']} | "
                     f"{r['mean_s0_lit']:.4g} | {r['mean_pixel_dop_lit']:.4f} | "
                     f"{r['summed_dop']:.4f} | {aop} |")
    return "\n".join(lines) + "\n"


def write_render_report(image: StokesImage, out_dir: str | os.PathLike[str],
                        stem: str = "leopol", record: Mapping[str, Any] | None = None
                        ) -> list[Path]:
    """Write ``<stem>_report.json`` (strict JSON) and ``<stem>_report.md`` (atomically, into
    ``out_dir`` — a job's staging folder, :mod:`.transaction`); return the paths."""
    report = jsonable(render_report(image, record))
    out = Path(out_dir)
    paths = [out / f"{stem}_report.json", out / f"{stem}_report.md"]
    atomic_write_text(paths[0], json.dumps(report, indent=2, allow_nan=False))
    atomic_write_text(paths[1], report_markdown(report))
    return paths
