"""DOP versus solar phase angle of each preset under each model, against the DOP that ground
observers report for satellites (issue 17, item 4): ``docs/img/dop_phase.png``; and one
preset's hemisphere DOP maps under each model (:func:`write_hemisphere_models_figure`,
``docs/img/hemisphere_white_paint_models.png``).

The target is a sphere of the material (the disk-integrated light of a convex body with every
facet orientation: what a distant telescope sees of an unresolved object): for a phase angle g
(the angle between k_s and k_v at the target) the Stokes vectors of all facets that are both lit
and seen are summed with the weight ``cos θi · cos θr · dA`` (the irradiance on the facet and its
projected area), in one common basis of the observed beam (x ⟂ the scattering plane, so
``S1 < 0`` means polarization in the scattering plane), and DOP = |(S1, S2)|/S0. Facet normals:
a Fibonacci lattice over the sphere.

Reference band: ground-observed degrees of linear polarization of satellites of ~10–45 %, as
issue 17 quotes them from D. J. Sanchez et al., "Photopolarimetric measurements of geosynchronous
satellites", Proc. SPIE 4490 (2001) and K. Tippets, "Photopolarimetric measurements of the
International Space Station", thesis (2006). The per-paper values and their phase angles were not
digitised here: the band spans every phase angle and is drawn as the issue states it.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import LeopolError
from .materials import get_material
from .models import surface_stokes_unpolarized
from .pbrdf import MATERIAL_MODE, PAPER_MODE, PBRDFOptions
from .spec import MODELS, SurfaceOptics
from .stokes import dolp

#: The ground-observed DOP band (fraction): issue 17's "~10–45 %" (Sanchez et al. 2001, GEO;
#: Tippets 2006, ISS).
OBSERVED_DOP_BAND = (0.10, 0.45)
OBSERVED_DOP_SOURCE = ("ground-observed satellite DOP ~10–45 % (Sanchez et al. 2001, GEO; "
                       "Tippets 2006, ISS; range as quoted in issue 17, not digitised)")
#: The presets of the chart: the paper's body and panel and the four coating presets.
CHART_PRESETS = ("Al", "Si", "white_paint", "black_paint", "kapton_mli", "cover_glass")
DEFAULT_PHASES_DEG = np.arange(0.0, 161.0, 5.0)


def fibonacci_sphere(n: int) -> NDArray[np.float64]:
    """(n, 3) unit vectors of a Fibonacci lattice: equal areas 4π/n."""
    i = np.arange(int(n)) + 0.5
    z = 1.0 - 2.0 * i / int(n)
    r = np.sqrt(np.maximum(1.0 - z * z, 0.0))
    phi = math.pi * (3.0 - math.sqrt(5.0)) * i
    return np.stack([r * np.cos(phi), r * np.sin(phi), z], axis=-1)


@dataclass(frozen=True, eq=False)
class PhaseCurve:
    """Disk-integrated Stokes of a sphere of ``optics`` per phase angle (module docstring):
    ``phase_deg`` (P,), ``stokes`` (P, 4) (arbitrary units: Σ f cos θi cos θr ΔA per unit
    irradiance), ``dop`` (P,)."""

    optics: SurfaceOptics
    options: PBRDFOptions
    phase_deg: NDArray[np.float64]
    stokes: NDArray[np.float64]
    dop: NDArray[np.float64]


def sphere_phase_curve(optics: SurfaceOptics, phase_deg: ArrayLike = DEFAULT_PHASES_DEG, *,
                       options: PBRDFOptions = MATERIAL_MODE,
                       n_normals: int = 20000) -> PhaseCurve:
    """:class:`PhaseCurve` of a sphere of ``optics`` (phase angles in degrees, [0, 180))."""
    g = np.atleast_1d(np.asarray(phase_deg, dtype=float))
    if g.ndim != 1 or not np.all(np.isfinite(g)) or np.any((g < 0) | (g >= 180)):
        raise LeopolError("phase angles must be finite and in [0, 180) degrees")
    if int(n_normals) < 100:
        raise LeopolError(f"n_normals must be >= 100 (got {n_normals})")
    normals = fibonacci_sphere(int(n_normals))
    area = 4.0 * math.pi / int(n_normals)
    kv = np.array([0.0, 0.0, 1.0])
    out = np.zeros((len(g), 4))
    for j, gj in enumerate(np.radians(g)):
        ks = np.array([math.sin(gj), 0.0, math.cos(gj)])
        ci, cr = normals @ ks, normals @ kv
        sel = (ci > 0) & (cr > 0)
        m = int(sel.sum())
        # x ⟂ the scattering plane (x–z here): the y axis, y = k_v × x.
        x = np.broadcast_to([0.0, 1.0, 0.0], (m, 3))
        basis = (x, np.cross(kv, x))
        s = surface_stokes_unpolarized(np.broadcast_to(ks, (m, 3)), np.broadcast_to(kv, (m, 3)),
                                       normals[sel], optics, options=options, out_basis=basis)
        out[j] = np.sum(s * (ci[sel] * cr[sel] * area)[:, None], axis=0)
    return PhaseCurve(optics, options, g, out, dolp(out))


def chart_cases(presets: Sequence[str] = CHART_PRESETS, wavelength_nm: float = 550.0
                ) -> list[tuple[str, PBRDFOptions, list[SurfaceOptics]]]:
    """(panel title, options, surfaces) of the chart: paper mode (every model is pure
    Priest–Meier there), then each model under MATERIAL_MODE with every preset."""
    mats = [get_material(p) for p in presets]
    cases = [("paper mode (pure Priest–Meier)", PAPER_MODE,
              [m.optics(wavelength_nm) for m in mats])]
    for model in MODELS:
        cases.append((f"{model} (Smith, sub-surface on)", MATERIAL_MODE,
                      [m.optics(wavelength_nm, model=model) for m in mats]))
    return cases


def write_dop_phase_chart(path: str | Path, presets: Sequence[str] = CHART_PRESETS, *,
                          wavelength_nm: float = 550.0,
                          phase_deg: ArrayLike = DEFAULT_PHASES_DEG,
                          n_normals: int = 20000) -> dict[str, dict[str, list[float]]]:
    """Write the chart (PNG; one panel per model, a curve per preset, the observed band) and
    return the curves as {panel: {preset: DOP list}} (with "phase_deg")."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..io.atomic import atomic_write_bytes

    cases = chart_cases(presets, wavelength_nm)
    fig, axes = plt.subplots(1, len(cases), figsize=(4.2 * len(cases), 4.0), sharey=True)
    result: dict[str, dict[str, list[float]]] = {}
    for ax, (title, options, surfaces) in zip(axes, cases, strict=True):
        ax.axhspan(*OBSERVED_DOP_BAND, color="0.85", zorder=0,
                   label="observed 10–45 %" if ax is axes[0] else None)
        panel: dict[str, list[float]] = {}
        for o in surfaces:
            c = sphere_phase_curve(o, phase_deg, options=options, n_normals=n_normals)
            ax.plot(c.phase_deg, c.dop, label=o.name)
            panel[o.name] = [float(v) for v in c.dop]
            panel["phase_deg"] = [float(v) for v in c.phase_deg]
        result[title] = panel
        ax.set_title(title, fontsize=9)
        ax.set_xlabel("solar phase angle (deg)")
        ax.set_xlim(float(np.min(phase_deg)), float(np.max(phase_deg)))
        ax.set_ylim(0.0, 1.0)
        ax.grid(alpha=0.3)
    axes[0].set_ylabel("DOP of a sphere of the material")
    axes[-1].legend(fontsize=7, loc="upper left")
    fig.suptitle(f"DOP vs phase angle, {wavelength_nm:g} nm; grey: {OBSERVED_DOP_SOURCE}",
                 fontsize=8)
    fig.tight_layout()
    import io as _io

    buf = _io.BytesIO()
    fig.savefig(buf, format="png", dpi=110)
    plt.close(fig)
    atomic_write_bytes(Path(path), buf.getvalue())
    return result


def write_hemisphere_models_figure(path: str | Path, preset: str = "white_paint",
                                   theta_i_deg: float = 45.0, wavelength_nm: float = 550.0,
                                   n_theta: int = 45, n_phi: int = 121) -> dict[str, float]:
    """Polar maps of the DOP over the viewing hemisphere (Sun at θi, φi = 0) of one preset in
    paper mode and under each model (MATERIAL_MODE): PNG; returns each panel's max DOP over
    lit directions. Radius θr, angle φr (the forward specular plane at φr = 180°)."""
    import io as _io

    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from ..io.atomic import atomic_write_bytes
    from .analysis import hemisphere_map

    cases = chart_cases((preset,), wavelength_nm)
    fig, axes = plt.subplots(1, len(cases), figsize=(3.6 * len(cases), 3.6),
                             subplot_kw={"projection": "polar"})
    peaks: dict[str, float] = {}
    for ax, (title, options, (optics,)) in zip(axes, cases, strict=True):
        m = hemisphere_map(optics, theta_i_deg, options=options, n_theta=n_theta, n_phi=n_phi)
        tt, pp = m.mesh_deg()
        dop = np.where(m.lit, m.dop, np.nan)
        mesh = ax.pcolormesh(np.radians(pp), tt, dop, vmin=0.0, vmax=1.0, cmap="viridis",
                             shading="nearest")
        peaks[title] = float(np.nanmax(dop))
        ax.set_title(f"{title}\nmax DOP {peaks[title]:.2f}", fontsize=8)
        ax.set_yticklabels([])
        ax.set_xticks(np.radians([0.0, 90.0, 180.0, 270.0]))
        ax.tick_params(labelsize=7)
        ax.set_ylim(0, 90)
    fig.colorbar(mesh, ax=list(axes), shrink=0.7, label="DOP")
    fig.suptitle(f"{preset}: DOP over the viewing hemisphere, Sun at θi = {theta_i_deg:g}°, "
                 f"φi = 0°, {wavelength_nm:g} nm", fontsize=9)
    buf = _io.BytesIO()
    fig.savefig(buf, format="png", dpi=100)
    plt.close(fig)
    atomic_write_bytes(Path(path), buf.getvalue())
    return peaks
