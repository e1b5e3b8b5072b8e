"""Report files of the paper's analyses: PNG plots plus the numbers as CSV / NPZ / JSON.

- :func:`write_hemisphere_report` (Figs. 2–3): per material a DOP and a BRDF 2×2 polar panel,
  one long CSV (``material, theta_i_deg, theta_r_deg, phi_r_deg, dop, brdf_sr, aop_deg, lit``),
  an NPZ with the same arrays on the grid, and a JSON with metadata and per-map statistics.
- :func:`write_contrast_report` (Figs. 4–5): Fig. 4 and Fig. 5 plots, a long CSV
  (``material, theta_i_deg, theta_r_deg, phi_r_deg, brdf_sr, dop, c_b, c_p, delta_pct``) and a
  JSON with inputs, curves, contrasts and the maximum Δ per material.

Units: angles in degrees, BRDF in sr⁻¹, DOP dimensionless, Δ in percent. In CSV a missing value
is ``nan`` (contrast columns of the reference material; masked contrasts); in JSON it is
``null``. The files of one report appear together or not at all
(:class:`~.transaction.OutputTransaction`; ``prefix`` must be a plain visible file name). The
Blender operators call the two ``write_*`` functions; their signatures are part of the
project's contract.
"""

from __future__ import annotations

import importlib
import io
import json
import math
import re
import warnings
from collections.abc import Iterable, Sequence
from pathlib import Path
from typing import Any

import numpy as np

from .. import __version__
from ..errors import LeopolError
from ..optics.analysis import (
    BRDF_FLOOR,
    BRDF_FLOOR_REL,
    DOP_FLOOR,
    S0_FLOOR,
    ContrastResult,
    HemisphereMap,
    hemisphere_map,
    material_contrast,
)
from ..optics.pbrdf import PAPER_MODE, PBRDFOptions
from ..optics.spec import SurfaceOptics
from .atomic import atomic_write, atomic_write_text
from .transaction import OutputTransaction, check_name

HEMISPHERE_CSV_COLUMNS = ("material", "theta_i_deg", "theta_r_deg", "phi_r_deg", "dop",
                          "brdf_sr", "aop_deg", "lit")
CONTRAST_CSV_COLUMNS = ("material", "theta_i_deg", "theta_r_deg", "phi_r_deg", "brdf_sr", "dop",
                        "c_b", "c_p", "delta_pct")
_FLOAT = "%.10g"

CONTRAST_MASK_RULE = (
    f"C_P (Eq. 8) is null where P_i < {DOP_FLOOR:g} (material i reflects unpolarized light, "
    f"the ratio is undefined); C_B (Eq. 7) is null where B_i <= brdf_floors_sr[i] = "
    f"{BRDF_FLOOR_REL:g} x material i's largest BRDF over theta_i (sr^-1, at least "
    f"{BRDF_FLOOR:g}); "
    "delta_pct (Eq. 9) is null where either is. The reference material has no contrasts.")


# --------------------------------------------------------------------------- helpers
def _plotting(plots: bool | None) -> tuple[Any, str | None]:
    """(the plots module or None, why plots are skipped). plots: True = required (LeopolError
    if matplotlib cannot be imported), False = skip, None = if matplotlib is available (the
    Debian Blender binary's Python has numpy but no matplotlib: the numbers are still written,
    and the JSON says why the PNGs are missing)."""
    if plots is False:
        return None, "plots disabled"
    try:
        module = importlib.import_module(".plots", __package__)
    except ImportError as err:
        if plots:
            raise LeopolError(f"plots need matplotlib, which cannot be imported ({err})") from None
        warnings.warn(f"leopol: PNG plots skipped, matplotlib cannot be imported ({err})",
                      RuntimeWarning, stacklevel=3)
        return None, f"skipped: matplotlib cannot be imported ({err})"
    return module, None


def safe_name(name: str) -> str:
    """A material name as a file-name fragment (letters, digits, ``_.-``)."""
    cleaned = re.sub(r"[^A-Za-z0-9_.-]+", "_", name.strip()).strip("._")
    return cleaned or "material"


def _csv_field(text: str) -> str:
    if any(c in text for c in ',"\n\r'):
        return '"' + text.replace('"', '""') + '"'
    return text


def _row_format(name: str, n_numbers: int) -> str:
    """A printf format for np.savetxt: the (quoted) name, then n_numbers floats."""
    return _csv_field(name).replace("%", "%%") + ("," + _FLOAT) * n_numbers


def _write_long_csv(path: Path, columns: Sequence[str],
                    blocks: Iterable[tuple[str, np.ndarray]]) -> Path:
    """A CSV (atomically): the header ``columns``, then the rows of each (np.savetxt format,
    2-D array) block in turn."""
    with atomic_write(path) as tmp, open(tmp, "w", encoding="utf-8", newline="") as fh:
        fh.write(",".join(columns) + "\n")
        for fmt, block in blocks:
            buf = io.StringIO()
            np.savetxt(buf, block, fmt=fmt)
            fh.write(buf.getvalue())
    return path


def _jsonable(value: Any) -> Any:
    """Arrays and numpy scalars to lists and floats; NaN and inf to None (strict JSON)."""
    if isinstance(value, dict):
        return {str(k): _jsonable(v) for k, v in value.items()}
    if isinstance(value, (list, tuple)):
        return [_jsonable(v) for v in value]
    if isinstance(value, np.ndarray):
        return _jsonable(value.tolist())
    if isinstance(value, (np.bool_, bool)):
        return bool(value)
    if isinstance(value, (np.integer, int)):
        return int(value)
    if isinstance(value, (np.floating, float)):
        f = float(value)
        return f if math.isfinite(f) else None
    return value


def write_json(path: str | Path, data: Any) -> Path:
    """Strict JSON (no NaN: null), indented, atomically."""
    return atomic_write_text(path, json.dumps(_jsonable(data), indent=2, allow_nan=False) + "\n")


def _optics_record(o: SurfaceOptics) -> dict[str, Any]:
    return {"name": o.name, "n": o.n, "k": o.k, "sigma": o.sigma,
            "diffuse_albedo": o.diffuse_albedo}


def _options_record(options: PBRDFOptions) -> dict[str, Any]:
    return {"shadowing": options.shadowing, "diffuse": bool(options.diffuse),
            "paper_mode": options == PAPER_MODE}


def _check_optics_list(optics_list: Sequence[SurfaceOptics]) -> tuple[SurfaceOptics, ...]:
    optics = tuple(optics_list)
    if not optics:
        raise LeopolError("materials must not be empty")
    for o in optics:
        if not isinstance(o, SurfaceOptics):
            raise LeopolError(f"materials must be SurfaceOptics records (got {type(o).__name__})")
    names = [o.name for o in optics]
    if len(set(names)) != len(names):
        raise LeopolError(f"material names must be unique (got {', '.join(names)})")
    files = [safe_name(n) for n in names]
    if len(set(files)) != len(files):
        raise LeopolError(f"material names must differ as file names (got {', '.join(names)})")
    return optics


# --------------------------------------------------------------------------- Figs. 2–3
def hemisphere_statistics(m: HemisphereMap) -> dict[str, float]:
    """Summary numbers of one map, over its lit directions.

    dop_max/dop_min: range of DOP; theta_r/phi_r_at_dop_max: where the maximum is (degrees);
    dop_specular: DOP at the grid point nearest the specular direction (θi, φi + 180°);
    symmetry_max_abs: max |DOP(θr, φr) − DOP(θr, 360° − φr)| about the plane φr = φi + 180°
    (for φi = 0 the grid's own mirror, else NaN); brdf_max (sr⁻¹); lit_fraction.
    """
    lit = m.lit
    dop = np.where(lit, m.dop, np.nan)
    stats: dict[str, float] = {"lit_fraction": float(lit.mean())}
    if not lit.any():
        return {**stats, "dop_max": math.nan, "dop_min": math.nan, "dop_specular": math.nan,
                "theta_r_at_dop_max": math.nan, "phi_r_at_dop_max": math.nan,
                "symmetry_max_abs": math.nan, "brdf_max": 0.0}
    j, i = np.unravel_index(int(np.nanargmax(dop)), dop.shape)
    stats.update(dop_max=float(dop[j, i]), dop_min=float(np.nanmin(dop)),
                 theta_r_at_dop_max=float(m.theta_r_deg[j]),
                 phi_r_at_dop_max=float(m.phi_r_deg[i]), brdf_max=float(m.brdf.max()))
    js = int(np.argmin(np.abs(m.theta_r_deg - m.theta_i_deg)))
    dphi = (m.phi_r_deg - (m.phi_i_deg + 180.0) + 180.0) % 360.0 - 180.0
    stats["dop_specular"] = float(m.dop[js, int(np.argmin(np.abs(dphi)))])
    if m.phi_i_deg % 360.0 == 0.0:
        both = lit & lit[:, ::-1]
        diff = np.abs(m.dop - m.dop[:, ::-1])
        stats["symmetry_max_abs"] = float(diff[both].max()) if both.any() else math.nan
    else:
        stats["symmetry_max_abs"] = math.nan
    return stats


def compute_hemisphere_maps(
    optics_list: Sequence[SurfaceOptics],
    theta_i_list_deg: Sequence[float],
    *,
    phi_i_deg: float = 0.0,
    options: PBRDFOptions = PAPER_MODE,
    n_theta: int = 90,
    n_phi: int = 181,
) -> dict[str, list[HemisphereMap]]:
    """{material name: [map per θi]} for every material and Sun zenith angle."""
    optics = _check_optics_list(optics_list)
    thetas = [float(t) for t in np.atleast_1d(np.asarray(theta_i_list_deg, dtype=float))]
    if not thetas:
        raise LeopolError("theta_i must list at least one angle")
    return {o.name: [hemisphere_map(o, t, phi_i_deg, options=options, n_theta=n_theta,
                                    n_phi=n_phi) for t in thetas] for o in optics}


def write_hemisphere_files(
    maps: dict[str, list[HemisphereMap]],
    out_dir: str | Path,
    *,
    prefix: str = "hemisphere",
    wavelength_nm: float | None = None,
    plots: bool | None = None,
) -> list[Path]:
    """Write the plots, CSV, NPZ and JSON of precomputed maps (see the module docstring), all
    or none (one :class:`~.transaction.OutputTransaction`); returns the final paths."""
    check_name(prefix, "prefix")
    plotting, plot_note = _plotting(plots)
    with OutputTransaction(out_dir, param="out_dir", kind="hemisphere") as tx:
        paths = _hemisphere_files(maps, tx.staging, prefix, wavelength_nm, plotting, plot_note)
    return [tx.final(p) for p in paths]


def _hemisphere_files(maps: dict[str, list[HemisphereMap]], out: Path, prefix: str,
                      wavelength_nm: float | None, plotting: Any, plot_note: str | None
                      ) -> list[Path]:
    paths: list[Path] = []
    for name, mlist in maps.items():
        for quantity in ("dop", "brdf") if plotting else ():
            paths.append(plotting.plot_hemisphere(
                mlist, out / f"{prefix}_{safe_name(name)}_{quantity}.png", quantity,
                wavelength_nm=wavelength_nm))

    def blocks():
        for name, mlist in maps.items():
            fmt = _row_format(name, len(HEMISPHERE_CSV_COLUMNS) - 2) + ",%d"
            for m in mlist:
                tt, pp = m.mesh_deg()
                yield fmt, np.column_stack([
                    np.full(tt.size, m.theta_i_deg), tt.ravel(), pp.ravel(), m.dop.ravel(),
                    m.brdf.ravel(), m.aop_deg.ravel(), m.lit.ravel().astype(float)])

    paths.append(_write_long_csv(out / f"{prefix}.csv", HEMISPHERE_CSV_COLUMNS, blocks()))

    first = next(iter(maps.values()))[0]
    names = list(maps)
    npz_path = out / f"{prefix}.npz"
    arrays = {
        "materials": np.array(names),
        "theta_i_deg": np.array([m.theta_i_deg for m in maps[names[0]]]),
        "phi_i_deg": np.array(first.phi_i_deg),
        "theta_r_deg": first.theta_r_deg,
        "phi_r_deg": first.phi_r_deg,
        "dop": np.stack([[m.dop for m in maps[n]] for n in names]),
        "brdf_sr": np.stack([[m.brdf for m in maps[n]] for n in names]),
        "aop_deg": np.stack([[m.aop_deg for m in maps[n]] for n in names]),
        "lit": np.stack([[m.lit for m in maps[n]] for n in names]),
    }
    with atomic_write(npz_path) as tmp:
        np.savez_compressed(tmp, **arrays)
    paths.append(npz_path)

    meta = {
        "kind": "leopol.hemisphere", "leopol_version": __version__,
        "description": "DOP (Eq. 6), scalar BRDF f00 and AoP over the viewing hemisphere for "
                       "unpolarized sunlight (the paper's Figs. 2-3)",
        "wavelength_nm": wavelength_nm,
        "options": _options_record(first.options),
        "materials": [_optics_record(mlist[0].optics) for mlist in maps.values()],
        "phi_i_deg": first.phi_i_deg,
        "theta_i_deg": arrays["theta_i_deg"],
        "grid": {"theta_r_deg": "90*j/n_theta, j < n_theta", "n_theta": len(first.theta_r_deg),
                 "phi_r_deg": "linspace(0, 360, n_phi)", "n_phi": len(first.phi_r_deg)},
        "aop_basis": "from s_out (n x k_v, azimuthal limit at the zenith) toward "
                     "p_out = k_v x s_out",
        "unlit_rule": f"lit = f00 > {S0_FLOOR:g} sr^-1; DOP = 0 and AoP = NaN where unlit",
        "csv_columns": HEMISPHERE_CSV_COLUMNS,
        "plots": plot_note or "written",
        "statistics": {name: [{"theta_i_deg": m.theta_i_deg, **hemisphere_statistics(m)}
                              for m in mlist] for name, mlist in maps.items()},
        "files": [p.name for p in paths],
    }
    json_path = out / f"{prefix}.json"
    write_json(json_path, meta)
    paths.append(json_path)
    return paths


def write_hemisphere_report(
    optics_list: Sequence[SurfaceOptics],
    theta_i_list_deg: Sequence[float],
    out_dir: str | Path,
    options: PBRDFOptions = PAPER_MODE,
    prefix: str = "hemisphere",
    *,
    phi_i_deg: float = 0.0,
    wavelength_nm: float | None = None,
    n_theta: int = 90,
    n_phi: int = 181,
    plots: bool | None = None,
) -> list[Path]:
    """Hemisphere maps of every material at every Sun zenith angle θi (degrees) → files.

    Writes ``{prefix}_{material}_dop.png`` and ``_brdf.png`` (2×2 panels for four θi),
    ``{prefix}.csv`` (long format), ``{prefix}.npz`` and ``{prefix}.json`` into ``out_dir``;
    returns their paths. Grid: θr = 90·j/n_theta, φr = linspace(0, 360, n_phi) (degrees).
    ``wavelength_nm`` only labels the plots and JSON (the optics already hold n, k).
    ``plots``: True requires matplotlib, False skips the PNGs, None (default) writes them if
    matplotlib can be imported (the JSON records which).
    """
    maps = compute_hemisphere_maps(optics_list, theta_i_list_deg, phi_i_deg=phi_i_deg,
                                   options=options, n_theta=n_theta, n_phi=n_phi)
    return write_hemisphere_files(maps, out_dir, prefix=prefix, wavelength_nm=wavelength_nm,
                                  plots=plots)


# --------------------------------------------------------------------------- Figs. 4–5
def contrast_record(result: ContrastResult, wavelength_nm: float | None = None) -> dict[str, Any]:
    """The JSON content of a contrast report (NaN kept as NaN; :func:`write_json` nulls it)."""
    return {
        "kind": "leopol.contrast", "leopol_version": __version__,
        "description": "scalar BRDF B and DOP P versus theta_i at a fixed receiving direction; "
                       "C_B = |B_ref - B_i|/B_i (Eq. 7), C_P = |P_ref - P_i|/P_i (Eq. 8), "
                       "delta = (C_P - C_B) x 100 % (Eq. 9) (the paper's Figs. 4-5)",
        "wavelength_nm": wavelength_nm,
        "reference": result.reference,
        "materials": [_optics_record(o) for o in result.optics],
        "options": _options_record(result.options),
        "geometry": {"theta_r_deg": result.theta_r_deg, "phi_r_deg": result.phi_r_deg,
                     "phi_i_deg": result.phi_i_deg},
        "theta_i_deg": result.theta_i_deg,
        "brdf_sr": dict(result.brdf),
        "dop": dict(result.dop),
        "c_b": dict(result.c_b),
        "c_p": dict(result.c_p),
        "delta_pct": dict(result.delta_pct),
        "masked": dict(result.masked),
        "mask_rule": CONTRAST_MASK_RULE,
        "brdf_floors_sr": dict(result.brdf_floors), "dop_floor": result.dop_floor,
        "max_delta": {name: dict(zip(("delta_pct", "theta_i_deg"), result.max_delta(name),
                                     strict=True)) for name in result.others},
        "csv_columns": CONTRAST_CSV_COLUMNS,
    }


def write_contrast_files(
    result: ContrastResult,
    out_dir: str | Path,
    *,
    prefix: str = "contrast",
    wavelength_nm: float | None = None,
    plots: bool | None = None,
) -> list[Path]:
    """Write the Fig. 4 and Fig. 5 plots, CSV and JSON of a computed contrast result, all or
    none (one :class:`~.transaction.OutputTransaction`); returns the final paths."""
    check_name(prefix, "prefix")
    plotting, plot_note = _plotting(plots)
    with OutputTransaction(out_dir, param="out_dir", kind="contrast") as tx:
        paths = _contrast_files(result, tx.staging, prefix, wavelength_nm, plotting, plot_note)
    return [tx.final(p) for p in paths]


def _contrast_files(result: ContrastResult, out: Path, prefix: str,
                    wavelength_nm: float | None, plotting: Any, plot_note: str | None
                    ) -> list[Path]:
    paths: list[Path] = []
    if plotting:
        paths += [
            plotting.plot_contrast_curves(result, out / f"{prefix}_fig4_brdf_dop.png",
                                          wavelength_nm=wavelength_nm),
            plotting.plot_contrasts(result, out / f"{prefix}_fig5_contrasts.png",
                                    wavelength_nm=wavelength_nm),
        ]
    def blocks():
        ti = result.theta_i_deg
        nan = np.full(ti.shape, np.nan)
        for name in result.names:
            yield _row_format(name, len(CONTRAST_CSV_COLUMNS) - 1), np.column_stack([
                ti, np.full(ti.shape, result.theta_r_deg), np.full(ti.shape, result.phi_r_deg),
                result.brdf[name], result.dop[name], result.c_b.get(name, nan),
                result.c_p.get(name, nan), result.delta_pct.get(name, nan)])

    paths.append(_write_long_csv(out / f"{prefix}.csv", CONTRAST_CSV_COLUMNS, blocks()))
    json_path = out / f"{prefix}.json"
    record = contrast_record(result, wavelength_nm)
    record["plots"] = plot_note or "written"
    record["files"] = [p.name for p in paths] + [json_path.name]
    write_json(json_path, record)
    paths.append(json_path)
    return paths


def write_contrast_report(
    optics_list: Sequence[SurfaceOptics],
    reference_name: str,
    out_dir: str | Path,
    theta_i_deg: Sequence[float] | np.ndarray | None = None,
    theta_r_deg: float = 45.0,
    phi_r_deg: float = 180.0,
    options: PBRDFOptions = PAPER_MODE,
    *,
    phi_i_deg: float = 0.0,
    wavelength_nm: float | None = None,
    prefix: str = "contrast",
    plots: bool | None = None,
) -> list[Path]:
    """Material contrasts (Eqs. 7–9) versus θi at (θr, φr) → files; returns their paths.

    theta_i_deg defaults to 0..85° in 1° steps. Writes ``{prefix}_fig4_brdf_dop.png``,
    ``{prefix}_fig5_contrasts.png``, ``{prefix}.csv`` and ``{prefix}.json`` into ``out_dir``
    (``plots`` as in :func:`write_hemisphere_report`).
    """
    optics = _check_optics_list(optics_list)
    result = material_contrast(optics, reference_name, theta_i_deg=theta_i_deg,
                               theta_r_deg=theta_r_deg, phi_r_deg=phi_r_deg,
                               phi_i_deg=phi_i_deg, options=options)
    return write_contrast_files(result, out_dir, prefix=prefix, wavelength_nm=wavelength_nm,
                                plots=plots)
