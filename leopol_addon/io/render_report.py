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


def _stats(S: np.ndarray, hit: np.ndarray, lit: np.ndarray, dop_map: np.ndarray) -> dict:
    total = S[hit].sum(axis=0) if hit.any() else np.zeros(4)
    aop = aop_deg(total)
    return {
        "pixels": int(hit.sum()),
        "lit_pixels": int(lit.sum()),
        "mean_s0_lit": float(S[lit, 0].mean()) if lit.any() else 0.0,
        "mean_pixel_dop_lit": float(dop_map[lit].mean()) if lit.any() else 0.0,
        "summed_stokes": [float(x) for x in total],
        "summed_dop": float(dolp(total)),
        "summed_aop_deg": None if np.isnan(aop) else float(aop),
    }


def render_report(image: StokesImage, record: Mapping[str, Any] | None = None
                  ) -> dict[str, Any]:
    """The report as a JSON-able dict (module docstring); ``record``: the job's serialised
    metadata (:func:`.metadata.serialise_metadata`'s ``report``), stored as ``"record"`` —
    the same record as the EXR header and the Blender image's properties."""
    S = np.asarray(image.S, dtype=float)
    hit_any = np.asarray(image.mask) > 0
    lit_any = image.signal()
    dop_map = image.dop()
    mat = np.asarray(image.material_index)
    names = [m.get("name", f"material {i}")
             for i, m in enumerate(image.metadata.get("materials", []))]
    materials = []
    for idx in sorted(int(i) for i in np.unique(mat[mat >= 0])):
        sel = mat == idx
        row = {"index": idx, "name": names[idx] if idx < len(names) else f"material {idx}"}
        row.update(_stats(S, sel & hit_any, sel & lit_any, dop_map))
        materials.append(row)
    stats = image.stats
    return {
        "image": {"width": image.width, "height": image.height},
        "target": _stats(S, hit_any, lit_any, dop_map),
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
