"""Commands of the optics sub-system: ``brdf``, ``hemisphere``, ``contrast``, ``paper``.

Angles in degrees, wavelengths in nm, BRDF values in sr⁻¹. Every bad input raises
:class:`~leopol_addon.errors.LeopolError`, which the dispatcher turns into one line on stderr
and exit status 2.

Surfaces are given either as library materials (``--material NAME`` at ``--wavelength NM``),
as material files (``--material-file PATH``, the CSV format of :mod:`.materials`), or as
constants (``--n N --k K --sigma S``). ``--sigma`` overrides a material's default rms slope.
The model is the paper's (pure Priest–Meier: no shadowing, no diffuse term) unless
``--shadowing smith`` or ``--diffuse RHO|material`` is given. ``--model NAME`` evaluates the
surfaces with that scattering model (:data:`~.spec.MODELS`; ``material``: each material's own)
and switches to the materials-as-modelled defaults (Smith on, each material's diffuse and
sub-surface terms) unless ``--shadowing``/``--diffuse`` say otherwise; ``--paper-mode`` forces
the paper's model.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import sys
from pathlib import Path
from typing import Any

import numpy as np

from ..errors import LeopolError
from ..validate import check_allocation, finite, integer_in, positive
from .materials import get_material, load_material_file
from .pbrdf import PAPER_MODE, PBRDFOptions
from .spec import MODELS, SIGMA_FLOOR, SurfaceOptics

DEFAULT_WAVELENGTH_NM = 550.0
CONTRAST_DEFAULT_MATERIALS = ("Al", "Mg", "Ti")
#: Working memory of one hemisphere grid point (bytes): the transient pBRDF evaluation
#: (~284 B measured with tracemalloc) plus, per map kept until the report is written, DOP,
#: BRDF, AoP and lit (~25 B), with margin.
HEMISPHERE_BYTES_PER_POINT = 320
HEMISPHERE_BYTES_PER_POINT_PER_MAP = 32
#: Working memory of one θi sample of ``contrast`` (bytes): ~315 B measured for three materials,
#: with margin.
CONTRAST_BYTES_PER_SAMPLE = 128
CONTRAST_BYTES_PER_SAMPLE_PER_MATERIAL = 96


# --------------------------------------------------------------------------- argument helpers
def _diffuse_arg(text: str) -> float | str:
    """argparse type of --diffuse: a number (validated later, as LeopolError) or 'material'."""
    if text.strip().lower() == "material":
        return "material"
    return float(text)


def _add_surface_args(p: argparse.ArgumentParser, *, many: bool) -> None:
    g = p.add_argument_group("surface")
    if many:
        g.add_argument("--material", "--materials", dest="material", nargs="+", metavar="NAME",
                       help="library material(s), e.g. Si Al (contrast default: Al Mg Ti)")
    else:
        g.add_argument("--material", metavar="NAME", help="library material, e.g. Al")
    g.add_argument("--material-file", action="append", default=[], metavar="PATH",
                   help="material CSV file (wavelength_nm,n,k with '# sigma:' header); "
                        "repeatable")
    g.add_argument("--wavelength", type=float, default=None, metavar="NM",
                   help=f"wavelength in nm for library materials (default "
                        f"{DEFAULT_WAVELENGTH_NM:g})")
    g.add_argument("--n", type=float, default=None, help="refractive index n (n + ik)")
    g.add_argument("--k", type=float, default=None, help="extinction coefficient k >= 0")
    g.add_argument("--name", default="custom", help="label of the --n/--k surface")
    g.add_argument("--sigma", type=float, default=None,
                   help="rms facet slope (> 0); default: the material's")


def _add_model_args(p: argparse.ArgumentParser, *, diffuse: bool = True) -> None:
    g = p.add_argument_group("model (default: the paper's Priest-Meier model)")
    g.add_argument("--shadowing", choices=("none", "smith"), default=None,
                   help="Smith shadowing-masking (Beckmann) or none (paper; the default "
                        "without --model)")
    if not diffuse:
        p.set_defaults(diffuse=None, model=None, volume_albedo=None, paper_mode=False)
        return
    g.add_argument("--diffuse", type=_diffuse_arg, default=None, metavar="RHO|material",
                   help="add the diffuse term with albedo RHO in [0, 1], or 'material' for "
                        "each material's own albedo")
    g.add_argument("--model", choices=("material", *MODELS), default=None,
                   help="scattering model of the surfaces ('material': each material's own; "
                        "priest_meier, maxwell_beard, pplastic); implies Smith shadowing and "
                        "the materials' diffuse/sub-surface terms unless --shadowing/--diffuse "
                        "are given")
    g.add_argument("--volume-albedo", type=float, default=None, metavar="RHO_V",
                   help="Maxwell-Beard volumetric albedo ρv in [0, 1/(4π)] (with --model "
                        "maxwell_beard)")
    g.add_argument("--paper-mode", action="store_true",
                   help="force the paper's pure Priest-Meier model (no shadowing, no diffuse)")


def _options(args: argparse.Namespace) -> PBRDFOptions:
    model = getattr(args, "model", None)
    if getattr(args, "paper_mode", False):
        if args.shadowing == "smith" or args.diffuse is not None or model not in (None,
                                                                                  "priest_meier"):
            raise LeopolError("--paper-mode is pure Priest-Meier: it excludes --shadowing "
                              "smith, --diffuse and --model other than priest_meier")
        return PAPER_MODE
    shadowing = args.shadowing or ("smith" if model is not None else "none")
    return PBRDFOptions(shadowing=shadowing,
                        diffuse=args.diffuse is not None or model is not None)


def _apply_model(o: SurfaceOptics, args: argparse.Namespace) -> SurfaceOptics:
    """The surface with --model and --volume-albedo applied (validated by SurfaceOptics)."""
    model = getattr(args, "model", None)
    rho_v = getattr(args, "volume_albedo", None)
    if rho_v is not None:
        finite("--volume-albedo", rho_v)
        if (model or o.model) != "maxwell_beard":
            raise LeopolError("--volume-albedo is a Maxwell-Beard parameter: give --model "
                              "maxwell_beard")
    if model in (None, "material") and rho_v is None:
        return o
    new_model = o.model if model in (None, "material") else model
    volume = rho_v if rho_v is not None else (o.volume_albedo
                                              if new_model == "maxwell_beard" else 0.0)
    return dataclasses.replace(o, model=new_model, volume_albedo=volume)


def _check_wavelength(value: float | None) -> float:
    wl = DEFAULT_WAVELENGTH_NM if value is None else float(value)
    if not (math.isfinite(wl) and wl > 0):
        raise LeopolError(f"wavelength must be a finite number of nm > 0 (got {value})")
    return wl


def _apply_diffuse(o: SurfaceOptics, diffuse: float | str | None) -> SurfaceOptics:
    if diffuse is None or diffuse == "material":
        return o
    return dataclasses.replace(o, diffuse_albedo=float(diffuse))  # validated by SurfaceOptics


def _resolve_surfaces(args: argparse.Namespace, *, many: bool) -> list[SurfaceOptics]:
    """SurfaceOptics for the surface flags; LeopolError for contradictory or bad input."""
    names = args.material if many else ([args.material] if args.material else [])
    names = list(names or [])
    files = list(args.material_file or [])
    has_nk = args.n is not None or args.k is not None
    if has_nk and (names or files):
        raise LeopolError("give either --material/--material-file or --n/--k, not both")
    if args.sigma is not None:
        positive("--sigma", args.sigma, "(rms facet slope)")
    if args.diffuse not in (None, "material"):
        finite("--diffuse", args.diffuse)
    surfaces: list[SurfaceOptics] = []
    if has_nk:
        if args.n is None or args.k is None:
            raise LeopolError("--n and --k must be given together")
        if args.sigma is None:
            raise LeopolError("--sigma is required with --n/--k")
        rho = 0.0 if args.diffuse in (None, "material") else float(args.diffuse)
        surfaces.append(SurfaceOptics(name=args.name, n=args.n, k=args.k, sigma=args.sigma,
                                      diffuse_albedo=rho))
    else:
        wl = _check_wavelength(args.wavelength)
        materials = [get_material(n) for n in names] + [load_material_file(f) for f in files]
        if not materials:
            raise LeopolError("no surface given: use --material NAME, --material-file PATH "
                              "or --n N --k K --sigma S")
        surfaces = [m.optics(wl, sigma=args.sigma) for m in materials]
    surfaces = [_apply_model(_apply_diffuse(o, args.diffuse), args) for o in surfaces]
    if not many and len(surfaces) != 1:
        raise LeopolError("brdf evaluates one surface: give one --material or --material-file")
    seen = [o.name for o in surfaces]
    if len(set(seen)) != len(seen):
        raise LeopolError(f"materials must be different (got {', '.join(seen)})")
    return surfaces


def _wavelength_label(args: argparse.Namespace) -> float | None:
    """The wavelength to print on plots (None for --n/--k surfaces without --wavelength)."""
    if args.n is not None or args.k is not None:
        return args.wavelength
    return _check_wavelength(args.wavelength)


def effective_sigma(sigma: float) -> float:
    """The rms slope the model evaluates: σ, or :data:`~.spec.SIGMA_FLOOR` below it."""
    return max(float(sigma), SIGMA_FLOOR)


def sigma_notes(surfaces: list[SurfaceOptics]) -> list[str]:
    """One line per surface whose σ is below the model's floor (the σ actually used)."""
    return [f"note: {o.name}: sigma = {o.sigma:g} is below the model's floor; evaluated with "
            f"sigma = {SIGMA_FLOOR:g} (the Sun's angular radius, spec.SIGMA_FLOOR)"
            for o in surfaces if o.sigma < SIGMA_FLOOR]


def _json_value(value: Any) -> Any:
    if isinstance(value, float) and not math.isfinite(value):
        return None
    if isinstance(value, np.ndarray):
        return [_json_value(v) for v in value.tolist()]
    if isinstance(value, list):
        return [_json_value(v) for v in value]
    return value


# --------------------------------------------------------------------------- brdf
def cmd_brdf(args: argparse.Namespace) -> int:
    from .analysis import evaluate_geometry

    (optics,) = _resolve_surfaces(args, many=False)
    options = _options(args)
    r = evaluate_geometry(optics, args.theta_i, args.phi_i, args.theta_r, args.phi_r,
                          options=options)
    wl = _wavelength_label(args)
    if args.json:
        out = {
            "material": optics.name, "n": optics.n, "k": optics.k, "sigma": optics.sigma,
            "sigma_effective": effective_sigma(optics.sigma),
            "diffuse_albedo": optics.diffuse_albedo if options.diffuse else 0.0,
            "model": "priest_meier" if options.is_paper_mode else optics.model,
            "volume_albedo": optics.volume_albedo if options.diffuse else 0.0,
            "wavelength_nm": wl,
            "options": {"shadowing": options.shadowing, "diffuse": options.diffuse},
            "theta_i_deg": r.theta_i_deg, "phi_i_deg": r.phi_i_deg,
            "theta_r_deg": r.theta_r_deg, "phi_r_deg": r.phi_r_deg,
            "beta_deg": r.beta_deg, "alpha_deg": r.alpha_deg,
            "f00": r.f00,
            "mueller": [[float(x) for x in row] for row in r.mueller],
            "stokes_unpolarized": [float(x) for x in r.mueller[:, 0]],
            "dop": r.dop, "aop_deg": r.aop_deg,
            "units": {"f00": "sr^-1", "mueller": "sr^-1", "angles": "deg"},
            "bases": "macro-surface s/p bases of the two beams: s_in ~ k_s x n, "
                     "s_out ~ n x k_v (azimuthal limit at theta = 0); aop_deg from s_out "
                     "toward p_out = k_v x s_out",
        }
        print(json.dumps({k: _json_value(v) for k, v in out.items()}, indent=2,
                         allow_nan=False))
        return 0
    wl_text = f" at {wl:g} nm" if wl is not None else ""
    aop = "undefined (unpolarized)" if math.isnan(r.aop_deg) else f"{r.aop_deg:.4f} deg"
    mode = "paper mode" if options.is_paper_mode else (
        f"model {optics.model}, shadowing {options.shadowing}, "
        f"diffuse {'on' if options.diffuse else 'off'}")
    lines = [
        f"surface  {optics.name}: n = {optics.n:.6g}, k = {optics.k:.6g}{wl_text}, "
        f"sigma = {optics.sigma:g}"
        + (f" (evaluated with the model's floor {SIGMA_FLOOR:g})"
           if optics.sigma < SIGMA_FLOOR else "")
        + (f", diffuse albedo {optics.diffuse_albedo:g}" if options.diffuse else "")
        + (f", volume albedo {optics.volume_albedo:g}"
           if options.diffuse and optics.volume_albedo else "")
        + f" ({mode})",
        f"geometry theta_i = {r.theta_i_deg:g}, phi_i = {r.phi_i_deg:g}, "
        f"theta_r = {r.theta_r_deg:g}, phi_r = {r.phi_r_deg:g} deg",
        f"facet    beta = {r.beta_deg:.4f} deg, alpha = {r.alpha_deg:.4f} deg",
        f"f00      {r.f00:.6g} sr^-1",
        f"DOP      {r.dop:.6f}   AoP {aop} (unpolarized sunlight; from s_out toward p_out)",
        "Mueller matrix (sr^-1, macro-surface s/p bases of the two beams):",
    ]
    lines += ["  " + " ".join(f"{x:13.6e}" for x in row) for row in r.mueller]
    print("\n".join(lines))
    return 0


# --------------------------------------------------------------------------- hemisphere
def cmd_hemisphere(args: argparse.Namespace) -> int:
    from ..io.reports import write_hemisphere_report

    n_theta = integer_in("--n-theta", args.n_theta, 2, None, "samples")
    n_phi = integer_in("--n-phi", args.n_phi, 3, None, "samples")
    _check_outputs(args)
    surfaces = _resolve_surfaces(args, many=True)
    n_maps = len(surfaces) * len(args.theta_i)
    check_allocation(f"hemisphere maps (--n-theta {n_theta} x --n-phi {n_phi}, {n_maps} maps)",
                     n_theta * n_phi,
                     HEMISPHERE_BYTES_PER_POINT + HEMISPHERE_BYTES_PER_POINT_PER_MAP * n_maps)
    for line in sigma_notes(surfaces):
        print(line)
    paths = write_hemisphere_report(
        surfaces, args.theta_i, args.out, options=_options(args), prefix=args.prefix,
        phi_i_deg=args.phi_i, wavelength_nm=_wavelength_label(args),
        n_theta=args.n_theta, n_phi=args.n_phi)
    _print_paths(paths)
    return 0


# --------------------------------------------------------------------------- contrast
def cmd_contrast(args: argparse.Namespace) -> int:
    from ..io.reports import write_contrast_report
    from .analysis import check_zenith

    _check_outputs(args)
    if not args.material and not args.material_file and args.n is None and args.k is None:
        args.material = list(CONTRAST_DEFAULT_MATERIALS)
    surfaces = _resolve_surfaces(args, many=True)
    if len(surfaces) < 2:
        raise LeopolError("contrast needs at least two materials")
    names = [o.name for o in surfaces]
    reference = names[0] if args.reference is None else _match_name(args.reference, names)
    tmax = float(check_zenith("theta_i_max", args.theta_i_max))
    step = positive("--theta-i-step", args.theta_i_step, "deg")
    n_samples = tmax / step + 1.0  # float: a subnormal step must not overflow an int
    check_allocation(f"contrast curves (--theta-i-max {tmax:g} / --theta-i-step {step:g} deg, "
                     f"{len(surfaces)} materials)", n_samples,
                     CONTRAST_BYTES_PER_SAMPLE
                     + CONTRAST_BYTES_PER_SAMPLE_PER_MATERIAL * len(surfaces))
    for line in sigma_notes(surfaces):
        print(line)
    theta_i = np.arange(0.0, tmax + 0.5 * args.theta_i_step, args.theta_i_step)
    theta_i = theta_i[theta_i <= tmax + 1e-9]
    paths = write_contrast_report(
        surfaces, reference, args.out, theta_i_deg=theta_i, theta_r_deg=args.theta_r,
        phi_r_deg=args.phi_r, options=_options(args), phi_i_deg=args.phi_i,
        wavelength_nm=_wavelength_label(args), prefix=args.prefix)
    _print_paths(paths)
    with open(paths[-1], encoding="utf-8") as fh:
        record = json.load(fh)
    for name, v in record["max_delta"].items():
        if v["delta_pct"] is None:
            print(f"{name}: delta undefined at every theta_i (masked)")
        else:
            print(f"{name}: max delta = {v['delta_pct']:.2f} % at theta_i = "
                  f"{v['theta_i_deg']:g} deg (reference {reference})")
    return 0


def _match_name(name: str, names: list[str]) -> str:
    for n in names:
        if n.lower() == name.strip().lower():
            return n
    raise LeopolError(f"reference {name!r} is not among the materials ({', '.join(names)})")


# --------------------------------------------------------------------------- paper
def cmd_paper(args: argparse.Namespace) -> int:
    from ..io.transaction import OutputTransaction
    from .paper import write_paper_report

    _check_outputs(args)
    wavelength = _check_wavelength(args.wavelength)
    with OutputTransaction(args.out, param="--out", kind="paper") as tx:  # all files or none
        staged, result = write_paper_report(tx.staging, wavelength, options=_options(args))
    paths = [tx.final(p) for p in staged]
    _print_paths(paths)
    for c in result.claims:
        print(f"{c.key}: {c.verdict} ({c.computed})")
    return 0


def _check_outputs(args: argparse.Namespace) -> None:
    """``--out`` writable and ``--prefix`` a plain file name, before any work starts
    (:mod:`..io.transaction`); the files are then written all together or not at all."""
    from ..io.transaction import check_name, check_output_dir

    check_output_dir(args.out, "--out")
    if getattr(args, "prefix", None) is not None:
        check_name(args.prefix, "--prefix")


# --------------------------------------------------------------------------- dop-phase
def cmd_dop_phase(args: argparse.Namespace) -> int:
    from ..io.reports import write_json
    from .dop_phase import OBSERVED_DOP_BAND, OBSERVED_DOP_SOURCE, write_dop_phase_chart

    n_normals = integer_in("--n-normals", args.n_normals, 100, 2_000_000, "facet normals")
    names = [get_material(n).name for n in args.material]
    from ..io.transaction import OutputTransaction, check_name

    out = Path(args.out)
    wavelength = _check_wavelength(args.wavelength)
    check_name(out.name, "--out")
    # The chart and its record together or not at all (io.transaction).
    with OutputTransaction(out.parent, param="--out", kind="dop-phase") as tx:
        curves = write_dop_phase_chart(tx.path(out.name, "--out"), names,
                                       wavelength_nm=wavelength, n_normals=n_normals)
        write_json(tx.path(out.with_suffix(".json").name, "--out"),
                   {"kind": "leopol.dop_phase", "observed_dop_band": OBSERVED_DOP_BAND,
                    "observed_dop_source": OBSERVED_DOP_SOURCE, "curves": curves})
    _print_paths(tx.files)
    return 0


def _print_paths(paths: list[Path]) -> None:
    for p in paths:
        print(f"wrote {p}")
    sys.stdout.flush()


# --------------------------------------------------------------------------- registration
def _add_geometry_args(p: argparse.ArgumentParser, *, receiver: bool) -> None:
    g = p.add_argument_group("geometry (degrees, macro-surface frame, z = normal)")
    if receiver:
        g.add_argument("--theta-i", type=float, required=True,
                       help="Sun zenith angle θi in [0, 90]")
    g.add_argument("--phi-i", type=float, default=0.0, help="Sun azimuth φi")
    if receiver:
        g.add_argument("--theta-r", type=float, required=True,
                       help="observer zenith angle θr in [0, 90]")
        g.add_argument("--phi-r", type=float, required=True, help="observer azimuth φr")


def register(subparsers: argparse._SubParsersAction) -> None:
    """Add the optics commands to the ``python -m leopol_addon`` dispatcher."""
    p = subparsers.add_parser(
        "brdf", help="the pBRDF at one geometry",
        description="Priest-Meier pBRDF at one geometry: f00, the Mueller matrix, DOP and AoP "
                    "of unpolarized sunlight, β and α.")
    _add_surface_args(p, many=False)
    _add_geometry_args(p, receiver=True)
    _add_model_args(p)
    p.add_argument("--json", action="store_true", help="print JSON instead of text")
    p.set_defaults(func=cmd_brdf)

    p = subparsers.add_parser(
        "hemisphere", help="DOP and BRDF over the viewing hemisphere (Figs. 2-3)",
        description="Polar maps of DOP and BRDF over the viewing hemisphere for each material "
                    "and Sun zenith angle, as PNG plus CSV/NPZ/JSON.")
    _add_surface_args(p, many=True)
    g = p.add_argument_group("geometry (degrees)")
    g.add_argument("--theta-i", type=float, nargs="+", default=[15.0, 30.0, 45.0, 60.0],
                   help="Sun zenith angle(s) θi (default 15 30 45 60)")
    g.add_argument("--phi-i", type=float, default=0.0, help="Sun azimuth φi")
    g.add_argument("--n-theta", type=int, default=90, help="θr samples in [0, 90) (default 90)")
    g.add_argument("--n-phi", type=int, default=181,
                   help="φr samples in [0, 360], both ends (default 181)")
    _add_model_args(p)
    p.add_argument("--out", type=Path, default=Path("out/hemisphere"), help="output folder")
    p.add_argument("--prefix", default="hemisphere", help="file-name prefix")
    p.set_defaults(func=cmd_hemisphere)

    p = subparsers.add_parser(
        "contrast", help="BRDF/DOP contrasts between materials (Figs. 4-5, Eqs. 7-9)",
        description="BRDF and DOP versus θi at a fixed receiver for each material, and "
                    "C_B, C_P, Δ against a reference material, as PNG plus CSV and JSON.")
    _add_surface_args(p, many=True)
    g = p.add_argument_group("geometry (degrees)")
    g.add_argument("--reference", default=None, help="reference material (default: the first)")
    g.add_argument("--theta-r", type=float, default=45.0, help="receiver zenith θr")
    g.add_argument("--phi-r", type=float, default=180.0, help="receiver azimuth φr")
    g.add_argument("--phi-i", type=float, default=0.0, help="Sun azimuth φi")
    g.add_argument("--theta-i-max", type=float, default=85.0,
                   help="largest Sun zenith angle θi (from 0, default 85)")
    g.add_argument("--theta-i-step", type=float, default=1.0, help="θi step (default 1)")
    _add_model_args(p)
    p.add_argument("--out", type=Path, default=Path("out/contrast"), help="output folder")
    p.add_argument("--prefix", default="contrast", help="file-name prefix")
    p.set_defaults(func=cmd_contrast)

    p = subparsers.add_parser(
        "paper", help="run the paper's cases and write summary.md",
        description="Si panel and Al body hemisphere maps at θi = 15/30/45/60°, Al/Mg/Ti "
                    "contrasts at θr = 45°, φr = 180°, θi = 0-85°, and summary.md comparing "
                    "the paper's claims with the computed values.")
    p.add_argument("--out", type=Path, default=Path("out/paper"), help="output folder")
    p.add_argument("--wavelength", type=float, default=DEFAULT_WAVELENGTH_NM,
                   metavar="NM", help="wavelength in nm (default 550)")
    _add_model_args(p, diffuse=False)
    p.set_defaults(func=cmd_paper)

    from .dop_phase import CHART_PRESETS

    p = subparsers.add_parser(
        "dop-phase", help="DOP versus phase angle of presets under each model (PNG + JSON)",
        description="Disk-integrated DOP of a sphere of each material versus the solar phase "
                    "angle, one panel per model (paper mode, priest_meier, maxwell_beard, "
                    "pplastic), with the ground-observed satellite DOP band.")
    p.add_argument("--material", "--materials", dest="material", nargs="+",
                   default=list(CHART_PRESETS), metavar="NAME", help="library materials")
    p.add_argument("--wavelength", type=float, default=DEFAULT_WAVELENGTH_NM, metavar="NM",
                   help="wavelength in nm (default 550)")
    p.add_argument("--n-normals", type=int, default=20000,
                   help="facet normals on the sphere (default 20000)")
    p.add_argument("--out", type=Path, default=Path("out/dop_phase.png"), help="PNG path")
    p.set_defaults(func=cmd_dop_phase)
