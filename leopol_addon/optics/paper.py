"""The paper's cases (Sections III–IV, Figs. 2–5) run end to end, with its claims checked.

:func:`run_paper` computes the hemisphere maps of the solar panel (Si) and the main body (Al)
for the Sun at θi = 15/30/45/60°, φi = 0° (Figs. 2–3), the Al/Mg/Ti contrasts at θr = 45°,
φr = 180°, θi = 0–85° (Figs. 4–5), and evaluates each of the paper's claims from the numbers,
with the tolerance stated next to it. :func:`write_paper_report` writes the plots, tables,
``summary.md`` and ``summary.json``.

The paper states no wavelength for Figs. 2–3 and no σ anywhere; leopol uses 550 nm for all
cases (the paper's Fig. 4 wavelength) and each material's default σ (in paper mode the DOP is
independent of σ, and with one σ for Al, Mg and Ti so are Eqs. 7–9).
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from .. import __version__
from ..errors import LeopolError
from ..io.atomic import atomic_write_text
from ..io.reports import (
    compute_hemisphere_maps,
    hemisphere_statistics,
    write_contrast_files,
    write_hemisphere_files,
    write_json,
)
from .analysis import S0_FLOOR, ContrastResult, HemisphereMap, material_contrast
from .materials import get_material
from .pbrdf import PAPER_MODE, PBRDFOptions
from .spec import SurfaceOptics

PAPER_TITLE = "Optical Polarization Characteristics of Low-Earth-Orbit Space Targets"
PANEL, BODY = "Si", "Al"
THETA_I_HEMISPHERE = (15.0, 30.0, 45.0, 60.0)
CONTRAST_MATERIALS = ("Al", "Mg", "Ti")
CONTRAST_REFERENCE = "Al"
CONTRAST_THETA_R, CONTRAST_PHI_R, CONTRAST_PHI_I = 45.0, 180.0, 0.0
CONTRAST_THETA_I = np.arange(0.0, 86.0)

# Tolerances of the verdicts (fixed before looking at the results).
SYMMETRY_TOL = 1e-9          # max |DOP(φr) − DOP(360° − φr)|, absolute
RANGE_MIN_TOL = 0.05         # both ranges start at ~0: min DOP <= this
PANEL_MAX_CLAIM, PANEL_MAX_TOL = 0.9, 0.1   # panel max DOP in 0.9 ± 0.1
BODY_MAX_CLAIM, BODY_MAX_TOL = 0.1, 0.05    # body max DOP in 0.1 ± 0.05
DELTA_CLAIM_PCT, DELTA_TOL_PCT = 25.0, 10.0  # Ti max Δ in 25 ± 10 %


@dataclass(frozen=True)
class Claim:
    """One claim of the paper next to the computed value and the verdict."""

    key: str
    paper: str
    computed: str
    tolerance: str
    reproduced: bool
    numbers: dict[str, Any] = field(default_factory=dict)

    @property
    def verdict(self) -> str:
        return "reproduced" if self.reproduced else "not reproduced"


@dataclass(frozen=True, eq=False)
class PaperResult:
    """Everything :func:`run_paper` computed."""

    wavelength_nm: float
    options: PBRDFOptions
    maps: dict[str, list[HemisphereMap]]
    statistics: dict[str, list[dict[str, float]]]
    contrast: ContrastResult
    claims: tuple[Claim, ...]


def paper_optics(wavelength_nm: float) -> tuple[list[SurfaceOptics], list[SurfaceOptics]]:
    """(hemisphere materials [Si, Al], contrast materials [Al, Mg, Ti]) at the wavelength,
    each with its library σ; the contrast set uses one common σ (the reference's) if they
    differ, so that Eq. 7 compares reflectances, not roughnesses."""
    hemi = [get_material(n).optics(wavelength_nm) for n in (PANEL, BODY)]
    ref_sigma = get_material(CONTRAST_REFERENCE).sigma
    cont = [get_material(n).optics(wavelength_nm, sigma=ref_sigma) for n in CONTRAST_MATERIALS]
    return hemi, cont


def _cell(text: str) -> str:
    """Text for a markdown table cell (pipes escaped)."""
    return text.replace("|", "\\|")


def _fmt_seq(values: Sequence[float], digits: int = 3) -> str:
    return ", ".join(f"{v:.{digits}f}" for v in values)


def evaluate_claims(
    statistics: dict[str, list[dict[str, float]]],
    theta_i: Sequence[float],
    contrast: ContrastResult,
) -> tuple[Claim, ...]:
    """The four claims of Sections III–IV with verdicts computed from the numbers."""
    claims: list[Claim] = []
    ti = [float(t) for t in theta_i]

    # 1. Symmetry about φr = 180° for φi = 0°.
    asym = {m: max(s["symmetry_max_abs"] for s in st) for m, st in statistics.items()}
    worst = max(asym.values())
    claims.append(Claim(
        key="symmetry",
        paper="The DOP is distributed symmetrically about φr = 180° (φi = 0°) for the solar "
              "panel and the main body (Sec. III, item 1).",
        computed="max |DOP(θr, φr) − DOP(θr, 360° − φr)| over the hemisphere and θi = "
                 + ", ".join(f"{m}: {v:.2e}" for m, v in asym.items()),
        tolerance=f"≤ {SYMMETRY_TOL:g} (absolute)",
        reproduced=bool(math.isfinite(worst) and worst <= SYMMETRY_TOL),
        numbers={"max_abs_asymmetry": asym},
    ))

    # 2. DOP rises with θi (hemisphere maximum and specular value).
    rising: dict[str, dict[str, list[float]]] = {}
    ok = True
    for m, st in statistics.items():
        mx = [s["dop_max"] for s in st]
        sp = [s["dop_specular"] for s in st]
        rising[m] = {"dop_max": mx, "dop_specular": sp}
        ok = ok and bool(np.all(np.diff(mx) > 0) and np.all(np.diff(sp) > 0))
    claims.append(Claim(
        key="dop_rises_with_theta_i",
        paper="The DOP of the solar panel and of the main body increases with the Sun's "
              "zenith angle θi (Sec. III, item 3).",
        computed="; ".join(
            f"{m} at θi = {', '.join(f'{t:g}' for t in ti)}°: max DOP {_fmt_seq(v['dop_max'])},"
            f" specular DOP {_fmt_seq(v['dop_specular'])}" for m, v in rising.items()),
        tolerance="both sequences strictly increasing for both materials",
        reproduced=ok,
        numbers={"theta_i_deg": ti, **rising},
    ))

    # 3. Panel DOP range 0–0.9 versus body 0–0.1.
    def rng(m: str) -> tuple[float, float]:
        return (min(s["dop_min"] for s in statistics[m]),
                max(s["dop_max"] for s in statistics[m]))

    p_lo, p_hi = rng(PANEL)
    b_lo, b_hi = rng(BODY)
    ok = (p_lo <= RANGE_MIN_TOL and b_lo <= RANGE_MIN_TOL
          and abs(p_hi - PANEL_MAX_CLAIM) <= PANEL_MAX_TOL
          and abs(b_hi - BODY_MAX_CLAIM) <= BODY_MAX_TOL)
    claims.append(Claim(
        key="dop_ranges",
        paper="The DOP ranges are 0–0.9 for the solar panel and 0–0.1 for the main body "
              "(θi = 15–60°; Sec. III, item 3, Figs. 2–3).",
        computed=f"panel ({PANEL}) {p_lo:.3f}–{p_hi:.3f}, body ({BODY}) {b_lo:.3f}–{b_hi:.3f} "
                 f"(ratio of maxima {p_hi / b_hi:.1f})",
        tolerance=f"min ≤ {RANGE_MIN_TOL:g} for both; panel max {PANEL_MAX_CLAIM:g} ± "
                  f"{PANEL_MAX_TOL:g}; body max {BODY_MAX_CLAIM:g} ± {BODY_MAX_TOL:g}",
        reproduced=bool(ok),
        numbers={"panel": [p_lo, p_hi], "body": [b_lo, b_hi]},
    ))

    # 4. DOP-over-BRDF contrast gain ≈ 25 % (Ti).
    per = {}
    for m in contrast.others:
        peak, where = contrast.max_delta(m)
        d = contrast.delta_pct[m]
        per[m] = {"max_delta_pct": peak, "theta_i_at_max_deg": where,
                  "min_delta_pct": float(np.nanmin(d)) if np.any(np.isfinite(d)) else math.nan,
                  "masked_count": int(contrast.masked[m].sum())}
    ti_peak = per.get("Ti", {}).get("max_delta_pct", math.nan)
    claims.append(Claim(
        key="contrast_gain",
        paper="The contrast enhancement of DOP against BRDF, Δ = (C_P − C_B)·100 % "
              "(Eq. 9, reference Al, θr = 45°, φr = 180°), is nearly 25 % (Sec. IV, Fig. 5c).",
        computed="; ".join(
            f"{m}: max Δ = {v['max_delta_pct']:.1f} % at θi = {v['theta_i_at_max_deg']:g}°, "
            f"min {v['min_delta_pct']:.1f} %" for m, v in per.items()),
        tolerance=f"Ti max Δ in {DELTA_CLAIM_PCT:g} ± {DELTA_TOL_PCT:g} %",
        reproduced=bool(math.isfinite(ti_peak)
                        and abs(ti_peak - DELTA_CLAIM_PCT) <= DELTA_TOL_PCT),
        numbers=per,
    ))
    return tuple(claims)


def run_paper(
    wavelength_nm: float = 550.0,
    *,
    options: PBRDFOptions = PAPER_MODE,
    n_theta: int = 90,
    n_phi: int = 181,
) -> PaperResult:
    """Compute the paper's cases and evaluate its claims (nothing is written)."""
    hemi, cont = paper_optics(wavelength_nm)
    maps = compute_hemisphere_maps(hemi, THETA_I_HEMISPHERE, phi_i_deg=0.0, options=options,
                                   n_theta=n_theta, n_phi=n_phi)
    stats = {m: [hemisphere_statistics(x) for x in ml] for m, ml in maps.items()}
    contrast = material_contrast(cont, CONTRAST_REFERENCE, theta_i_deg=CONTRAST_THETA_I,
                                 theta_r_deg=CONTRAST_THETA_R, phi_r_deg=CONTRAST_PHI_R,
                                 phi_i_deg=CONTRAST_PHI_I, options=options)
    claims = evaluate_claims(stats, THETA_I_HEMISPHERE, contrast)
    return PaperResult(wavelength_nm=float(wavelength_nm), options=options, maps=maps,
                       statistics=stats, contrast=contrast, claims=claims)


def summary_markdown(result: PaperResult, files: Sequence[Path] = ()) -> str:
    """The human-readable summary: claims next to computed values, verdicts, details."""
    wl = result.wavelength_nm
    opt = result.options
    mode = opt.describe()
    mode_note = ("Paper mode is an explicit switch (`PAPER_MODE`): every material is pure "
                 "Priest–Meier here whatever its own model; renders and light curves default "
                 "to the materials as modelled (`MATERIAL_MODE`: Smith shadowing, diffuse and "
                 "sub-surface terms)." if opt.is_paper_mode else
                 "Not paper mode: the paper's claims are stated for pure Priest–Meier "
                 "(`PAPER_MODE`), so verdicts here are outside the paper's model.")
    lines = [
        "# leopol: the paper's analyses",
        "",
        f"Paper: *{PAPER_TITLE}*, Sections III–IV (Figs. 2–5, Eqs. 6–9).  ",
        f"Computed by leopol {__version__} (`python -m leopol_addon paper`), Priest–Meier "
        f"pBRDF, {mode}, unpolarized sunlight, λ = {wl:g} nm. Every verdict below is computed "
        "from the numbers with the stated tolerance.",
        "",
        mode_note,
        "",
        "| material | role | n | k | σ |",
        "|---|---|---|---|---|",
    ]
    roles = {PANEL: "solar panel (Fig. 2)", BODY: "main body (Fig. 3)"}
    for ml in result.maps.values():
        o = ml[0].optics
        lines.append(f"| {o.name} | {roles.get(o.name, '')} | {o.n:.4f} | {o.k:.4f} | "
                     f"{o.sigma:g} |")
    for o in result.contrast.optics:
        role = "contrast reference (Figs. 4–5)" if o.name == result.contrast.reference else \
            "contrast material (Figs. 4–5)"
        lines.append(f"| {o.name} | {role} | {o.n:.4f} | {o.k:.4f} | {o.sigma:g} |")
    lines += ["", "## Claims", "", "| # | paper | computed | tolerance | verdict |",
              "|---|---|---|---|---|"]
    for i, c in enumerate(result.claims, start=1):
        cells = (c.paper, c.computed, c.tolerance)
        lines.append(f"| {i} | " + " | ".join(_cell(x) for x in cells) + f" | **{c.verdict}** |")
    n_ok = sum(c.reproduced for c in result.claims)
    lines += ["", f"{n_ok} of {len(result.claims)} claims reproduced.", ""]

    m0 = next(iter(result.maps.values()))[0]
    lines += ["## Hemisphere maps (Figs. 2–3)", "",
              f"θr = 0–{m0.theta_r_deg[-1]:g}° ({m0.theta_r_deg[1]:g}° steps), φr = 0–360° "
              f"({m0.phi_r_deg[1]:g}° steps). Statistics over lit directions (f00 > "
              f"{S0_FLOOR:g} sr⁻¹: far from specular the smooth Si lobe, σ = 0.05, underflows). "
              "In paper mode the DOP of a direction is the Fresnel value at the local incidence "
              "angle β, so the maximum lies where β is largest: at the horizon of the grid on the "
              "forward side (φr = 180°).", "",
              "| material | θi (°) | DOP min | DOP max | at (θr, φr) | specular DOP | "
              "max asymmetry | max f00 (sr⁻¹) | lit |",
              "|---|---|---|---|---|---|---|---|---|"]
    for name, st in result.statistics.items():
        for m, s in zip(result.maps[name], st, strict=True):
            lines.append(
                f"| {name} | {m.theta_i_deg:g} | {s['dop_min']:.4f} | {s['dop_max']:.4f} | "
                f"({s['theta_r_at_dop_max']:g}°, {s['phi_r_at_dop_max']:g}°) | "
                f"{s['dop_specular']:.4f} | {s['symmetry_max_abs']:.1e} | {s['brdf_max']:.4g} | "
                f"{100 * s['lit_fraction']:.0f} % |")
    c = result.contrast
    lines += ["", "## Material contrasts (Figs. 4–5)", "",
              f"Reference {c.reference}; receiver θr = {c.theta_r_deg:g}°, φr = "
              f"{c.phi_r_deg:g}°; Sun φi = {c.phi_i_deg:g}°, θi = {c.theta_i_deg[0]:g}–"
              f"{c.theta_i_deg[-1]:g}°.", ""]
    picks = [t for t in (0.0, 15.0, 30.0, 45.0, 60.0, 75.0, 85.0) if t in set(c.theta_i_deg)]
    idx = [int(np.flatnonzero(c.theta_i_deg == t)[0]) for t in picks]
    header = "| quantity | " + " | ".join(f"θi = {t:g}°" for t in picks) + " |"
    lines += [header, "|---|" + "---|" * len(picks)]
    for name in c.names:
        lines.append(f"| B {name} (sr⁻¹) | " + " | ".join(f"{c.brdf[name][j]:.4g}" for j in idx)
                     + " |")
        lines.append(f"| P {name} | " + " | ".join(f"{c.dop[name][j]:.4f}" for j in idx) + " |")
    for name in c.others:
        for label, arr, fmt in (("C_B", c.c_b, ".4f"), ("C_P", c.c_p, ".4f"),
                                ("Δ (%)", c.delta_pct, ".2f")):
            lines.append(f"| {label} {name} | " + " | ".join(
                f"{arr[name][j]:{fmt}}" for j in idx) + " |")
    if files:
        lines += ["", "## Files", ""] + [f"- `{Path(p).name}`" for p in files]
    return "\n".join(lines) + "\n"


def write_paper_report(
    out_dir: str | Path,
    wavelength_nm: float = 550.0,
    *,
    options: PBRDFOptions = PAPER_MODE,
) -> tuple[list[Path], PaperResult]:
    """Run the paper's cases and write plots, CSV/NPZ/JSON, ``summary.md``, ``summary.json``."""
    if not math.isfinite(float(wavelength_nm)) or wavelength_nm <= 0:
        raise LeopolError(f"wavelength must be a positive number of nm (got {wavelength_nm})")
    out = Path(out_dir)
    result = run_paper(wavelength_nm, options=options)
    paths = write_hemisphere_files(result.maps, out, prefix="hemisphere",
                                   wavelength_nm=wavelength_nm)
    paths += write_contrast_files(result.contrast, out, prefix="contrast",
                                  wavelength_nm=wavelength_nm)
    summary_json = out / "summary.json"
    summary_md = out / "summary.md"
    write_json(summary_json, {
        "kind": "leopol.paper", "leopol_version": __version__, "paper": PAPER_TITLE,
        "wavelength_nm": wavelength_nm,
        "options": {"shadowing": options.shadowing, "diffuse": options.diffuse},
        "paper_mode": options.is_paper_mode,
        "claims": [{"key": c.key, "paper": c.paper, "computed": c.computed,
                    "tolerance": c.tolerance, "verdict": c.verdict,
                    "reproduced": c.reproduced, "numbers": c.numbers} for c in result.claims],
        "hemisphere_statistics": {m: [{"theta_i_deg": x.theta_i_deg, **s}
                                      for x, s in zip(result.maps[m], st, strict=True)]
                                  for m, st in result.statistics.items()},
        "files": [p.name for p in paths] + [summary_md.name, summary_json.name],
    })
    paths.append(summary_json)
    atomic_write_text(summary_md, summary_markdown(result, paths + [summary_md]))
    paths.append(summary_md)
    return paths, result
