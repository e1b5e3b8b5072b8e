"""The paper's analyses on the pBRDF core: hemisphere maps (Figs. 2–3) and material contrasts
(Figs. 4–5, Eqs. 7–9).

Frame: the macro-surface frame, z = surface normal; the Sun at (θi, φi), the observer at
(θr, φr), both pointing away from the surface; the forward specular plane is φr = φi + 180°.
Angles are degrees at this module's interface, radians inside. The incident light is
unpolarized sunlight of unit irradiance, so every result is the first column of the Mueller
matrix (sr⁻¹): ``S = f · (1, 0, 0, 0)``.

All evaluations are vectorised over the whole grid (one call of the pBRDF per map).
"""

from __future__ import annotations

import math
from collections.abc import Mapping, Sequence
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import LeopolError
from .models import surface_angles, surface_stokes_unpolarized
from .pbrdf import PAPER_MODE, PBRDFOptions, macro_bases
from .spec import SurfaceOptics
from .stokes import aop_deg, dolp

#: S0 (sr⁻¹) at or below which a direction counts as unlit: DOP = 0 and AoP = NaN there (the
#: physics.md §6 convention) and HemisphereMap.lit is False. Far from the specular direction of
#: a smooth surface (σ = 0.05) the Gaussian lobe underflows: exp(−tan²α/2σ²) < 1e-300. The
#: floor stays well above the subnormal range (< 2.2e-308), where S1/S0 would lose precision.
S0_FLOOR = 1e-280
#: DOP below which the AoP is not reported (NaN): the E-vector orientation is undefined for
#: unpolarized light (e.g. exact backscatter, physics.md §4).
AOP_DOP_FLOOR = 1e-9
#: Contrast denominators below these floors are masked (NaN) instead of dividing by ~0.
#: C_P = |P_ref − P_i|/P_i is undefined where material i reflects (almost) unpolarized light
#: (P_i → 0, e.g. at exact backscatter or normal incidence of both beams); C_B likewise where
#: B_i → 0 (a beam at grazing incidence, f = 0).
DOP_FLOOR = 1e-6
BRDF_FLOOR = 1e-300
#: C_B's denominator floor relative to material i's own largest BRDF over θi: B_i below
#: BRDF_FLOOR_REL × max B_i is numerically zero for the ratio (a mirror-like OSR's 1e-15 sr⁻¹
#: off its specular peak would give C_B ~ 1e14).
BRDF_FLOOR_REL = 1e-6

_Z = np.array([0.0, 0.0, 1.0])


# --------------------------------------------------------------------------- validation
def check_zenith(name: str, value_deg: ArrayLike) -> NDArray[np.float64]:
    """Zenith angle(s) in degrees as a float array; LeopolError unless finite and in [0, 90]."""
    arr = np.asarray(value_deg, dtype=float)
    if arr.size == 0:
        raise LeopolError(f"{name} must not be empty")
    if not np.all(np.isfinite(arr)):
        raise LeopolError(f"{name} must be finite (got {_show(arr)})")
    if np.any(arr < 0.0) or np.any(arr > 90.0):
        raise LeopolError(f"{name} must be in [0, 90] degrees (got {_show(arr)})")
    return arr


def check_azimuth(name: str, value_deg: ArrayLike) -> NDArray[np.float64]:
    """Azimuth angle(s) in degrees as a float array; LeopolError unless finite (any value)."""
    arr = np.asarray(value_deg, dtype=float)
    if not np.all(np.isfinite(arr)):
        raise LeopolError(f"{name} must be finite (got {_show(arr)})")
    return arr


def _show(arr: NDArray[np.float64]) -> str:
    """The offending values (at most five) of an angle array, for an error message."""
    if arr.ndim == 0:
        return f"{float(arr):g}"
    flat = arr.ravel()
    bad = flat[~np.isfinite(flat) | (flat < 0.0) | (flat > 90.0)]
    return ", ".join(f"{v:g}" for v in (bad if bad.size else flat)[:5])


# --------------------------------------------------------------------------- geometry
def direction_deg(theta_deg: ArrayLike, phi_deg: ArrayLike) -> NDArray[np.float64]:
    """Unit vector(s) (..., 3) at zenith θ and azimuth φ (degrees) in the macro frame."""
    t = np.radians(np.asarray(theta_deg, dtype=float))
    p = np.radians(np.asarray(phi_deg, dtype=float))
    t, p = np.broadcast_arrays(t, p)
    st = np.sin(t)
    return np.stack([st * np.cos(p), st * np.sin(p), np.cos(t)], axis=-1)


def local_angles_deg(
    theta_i_deg: ArrayLike, phi_i_deg: ArrayLike, theta_r_deg: ArrayLike, phi_r_deg: ArrayLike
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """(β, α) in degrees: β from cos 2β = k_s·k_v, α from cos α = h·n (physics.md §1)."""
    ks = direction_deg(theta_i_deg, phi_i_deg)
    kv = direction_deg(theta_r_deg, phi_r_deg)
    cos2b = np.clip(np.sum(ks * kv, axis=-1), -1.0, 1.0)
    beta = 0.5 * np.arccos(cos2b)
    h = ks + kv
    norm = np.linalg.norm(h, axis=-1)
    with np.errstate(invalid="ignore", divide="ignore"):
        cos_a = np.where(norm > 0, h[..., 2] / np.where(norm > 0, norm, 1.0), 0.0)
    alpha = np.arccos(np.clip(cos_a, -1.0, 1.0))
    return np.degrees(beta), np.degrees(alpha)


# --------------------------------------------------------------------------- Stokes helpers
def dop_aop_from_stokes(
    stokes: NDArray[np.float64],
) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """DOP (Eq. 6, linear) and AoP (degrees, (−90, 90], from basis x toward y) of (..., 4).

    DOP = 0 where S0 <= S0_FLOOR (unlit); AoP = NaN there and where DOP <= AOP_DOP_FLOOR.
    """
    return (dolp(stokes, threshold=S0_FLOOR),
            aop_deg(stokes, threshold=S0_FLOOR, unpolarized_tol=AOP_DOP_FLOOR))


# --------------------------------------------------------------------------- one geometry
@dataclass(frozen=True, eq=False)
class GeometryResult:
    """The pBRDF at one (θi, φi, θr, φr) geometry, for the ``brdf`` command.

    mueller: 4×4 (sr⁻¹) in the macro-surface s/p bases of the two beams (s_in ∝ k_s × n,
    s_out ∝ n × k_v; at θ = 0 the azimuthal limit); f00 = mueller[0, 0]; dop and aop_deg
    (from s_out toward p_out) of the reflected light for unpolarized incident light.
    """

    optics: SurfaceOptics
    theta_i_deg: float
    phi_i_deg: float
    theta_r_deg: float
    phi_r_deg: float
    options: PBRDFOptions
    mueller: NDArray[np.float64]
    f00: float
    dop: float
    aop_deg: float
    beta_deg: float
    alpha_deg: float


def evaluate_geometry(
    optics: SurfaceOptics,
    theta_i_deg: float,
    phi_i_deg: float,
    theta_r_deg: float,
    phi_r_deg: float,
    *,
    options: PBRDFOptions = PAPER_MODE,
) -> GeometryResult:
    """Mueller matrix, f00, DOP, AoP, β and α at one geometry (degrees in, degrees out)."""
    ti = float(check_zenith("theta_i", theta_i_deg))
    tr = float(check_zenith("theta_r", theta_r_deg))
    pi_ = float(check_azimuth("phi_i", phi_i_deg))
    pr = float(check_azimuth("phi_r", phi_r_deg))
    # Evaluated as a batch of one (the core's array path), then unpacked.
    m = surface_angles(
        np.radians([ti]), np.radians([pi_]), np.radians([tr]), np.radians([pr]), optics,
        options=options)
    m = np.asarray(m, dtype=float).reshape(4, 4)
    dop, aop = dop_aop_from_stokes(m[:, 0])
    beta, alpha = local_angles_deg(ti, pi_, tr, pr)
    return GeometryResult(
        optics=optics, theta_i_deg=ti, phi_i_deg=pi_, theta_r_deg=tr, phi_r_deg=pr,
        options=options, mueller=m, f00=float(m[0, 0]), dop=float(dop), aop_deg=float(aop),
        beta_deg=float(beta), alpha_deg=float(alpha),
    )


# --------------------------------------------------------------------------- Figs. 2–3
@dataclass(frozen=True, eq=False)
class HemisphereMap:
    """DOP, scalar BRDF and AoP over the viewing hemisphere for one Sun direction.

    Grids in degrees: theta_r_deg (n_theta,) = 90·j/n_theta, i.e. [0, 90) in equal steps;
    phi_r_deg (n_phi,) = linspace(0, 360, n_phi), both ends included, so the mirror of
    column j about φr = 180° is column n_phi − 1 − j. Arrays dop, brdf (f00, sr⁻¹), aop_deg
    and lit have shape (n_theta, n_phi). ``lit`` is False where no light is reflected toward
    the direction (f00 <= S0_FLOOR: the lobe underflows far from specular for small σ); DOP is 0
    there by the physics.md §6 convention, so statistics and plots should use ``lit``. AoP is
    measured from s_out (∝ n × k_v, continued to the zenith along φr) toward
    p_out = k_v × s_out; NaN where DOP <= AOP_DOP_FLOOR or the point is unlit.
    """

    optics: SurfaceOptics
    theta_i_deg: float
    phi_i_deg: float
    options: PBRDFOptions
    theta_r_deg: NDArray[np.float64]
    phi_r_deg: NDArray[np.float64]
    dop: NDArray[np.float64]
    brdf: NDArray[np.float64]
    aop_deg: NDArray[np.float64]
    lit: NDArray[np.bool_]

    @property
    def shape(self) -> tuple[int, int]:
        return self.dop.shape  # type: ignore[return-value]

    def mesh_deg(self) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
        """(θr, φr) as (n_theta, n_phi) arrays, matching dop/brdf/aop_deg."""
        return np.meshgrid(self.theta_r_deg, self.phi_r_deg, indexing="ij")


def hemisphere_grid(n_theta: int, n_phi: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """θr = 90·j/n_theta (j < n_theta) and φr = linspace(0, 360, n_phi), degrees."""
    if int(n_theta) < 2:
        raise LeopolError(f"n_theta must be >= 2 (got {n_theta})")
    if int(n_phi) < 3:
        raise LeopolError(f"n_phi must be >= 3 (got {n_phi})")
    theta = 90.0 * np.arange(int(n_theta)) / int(n_theta)
    phi = np.linspace(0.0, 360.0, int(n_phi))
    return theta, phi


def hemisphere_map(
    optics: SurfaceOptics,
    theta_i_deg: float,
    phi_i_deg: float = 0.0,
    *,
    options: PBRDFOptions = PAPER_MODE,
    n_theta: int = 90,
    n_phi: int = 361,
) -> HemisphereMap:
    """DOP, f00 and AoP over the viewing hemisphere for unpolarized sunlight at (θi, φi).

    Default grid: 1° in θr (0..89°) and 1° in φr (0..360°). One vectorised pBRDF call.
    """
    ti = float(check_zenith("theta_i", theta_i_deg))
    pi_ = float(check_azimuth("phi_i", phi_i_deg))
    theta, phi = hemisphere_grid(n_theta, n_phi)
    tt, pp = np.meshgrid(theta, phi, indexing="ij")
    ks, kv, _, out_basis = macro_bases(
        math.radians(ti), math.radians(pi_), np.radians(tt), np.radians(pp))
    stokes = surface_stokes_unpolarized(ks, kv, _Z, optics, options=options,
                                        out_basis=out_basis)
    stokes = np.asarray(stokes, dtype=float)
    dop, aop = dop_aop_from_stokes(stokes)
    return HemisphereMap(
        optics=optics, theta_i_deg=ti, phi_i_deg=pi_, options=options,
        theta_r_deg=theta, phi_r_deg=phi, dop=dop, brdf=stokes[..., 0].copy(), aop_deg=aop,
        lit=stokes[..., 0] > S0_FLOOR,
    )


# --------------------------------------------------------------------------- Figs. 4–5
@dataclass(frozen=True, eq=False)
class ContrastResult:
    """BRDF B (f00, sr⁻¹) and DOP P versus θi per material at a fixed receiving direction, and
    the contrasts of every non-reference material i against the reference:

    - ``c_b[i] = |B_ref − B_i| / B_i`` (Eq. 7), ``c_p[i] = |P_ref − P_i| / P_i`` (Eq. 8),
    - ``delta_pct[i] = (C_P − C_B) · 100`` in percent (Eq. 9).

    Masking: C_P is NaN where P_i < DOP_FLOOR (the material reflects unpolarized light there, so
    the ratio is undefined), C_B is NaN where B_i <= ``brdf_floors[i]`` (BRDF_FLOOR_REL × the
    largest B_i over θi, sr⁻¹, at least BRDF_FLOOR; ``brdf_floor`` is the largest of them),
    Δ is NaN where either is;
    ``masked[i]`` is True exactly where Δ is NaN. Never inf.
    """

    names: tuple[str, ...]
    reference: str
    optics: tuple[SurfaceOptics, ...]
    options: PBRDFOptions
    theta_i_deg: NDArray[np.float64]
    theta_r_deg: float
    phi_r_deg: float
    phi_i_deg: float
    brdf: Mapping[str, NDArray[np.float64]]
    dop: Mapping[str, NDArray[np.float64]]
    c_b: Mapping[str, NDArray[np.float64]]
    c_p: Mapping[str, NDArray[np.float64]]
    delta_pct: Mapping[str, NDArray[np.float64]]
    masked: Mapping[str, NDArray[np.bool_]]
    dop_floor: float = DOP_FLOOR
    brdf_floor: float = BRDF_FLOOR
    brdf_floors: Mapping[str, float] = field(default_factory=dict)
    others: tuple[str, ...] = field(init=False)

    def __post_init__(self) -> None:
        object.__setattr__(self, "others", tuple(n for n in self.names if n != self.reference))

    def max_delta(self, name: str) -> tuple[float, float]:
        """(max Δ in %, θi in degrees where it occurs) for a non-reference material; NaNs
        are ignored, (nan, nan) if every θi is masked."""
        d = self.delta_pct[name]
        if not np.any(np.isfinite(d)):
            return math.nan, math.nan
        j = int(np.nanargmax(d))
        return float(d[j]), float(self.theta_i_deg[j])


def contrast(
    ref: ArrayLike, other: ArrayLike, floor: float
) -> tuple[NDArray[np.float64], NDArray[np.bool_]]:
    """|ref − other| / other (Eqs. 7–8) and the validity mask (other > floor, both finite)."""
    ref = np.asarray(ref, dtype=float)
    other = np.asarray(other, dtype=float)
    ok = np.isfinite(ref) & np.isfinite(other) & (other > floor)
    with np.errstate(invalid="ignore", divide="ignore"):
        c = np.where(ok, np.abs(ref - other) / np.where(ok, other, 1.0), np.nan)
    return c, ok


def material_contrast(
    optics_list: Sequence[SurfaceOptics],
    reference: str,
    theta_i_deg: ArrayLike | None = None,
    theta_r_deg: float = 45.0,
    phi_r_deg: float = 180.0,
    phi_i_deg: float = 0.0,
    options: PBRDFOptions = PAPER_MODE,
) -> ContrastResult:
    """B and P versus θi for each material at (θr, φr), and C_B, C_P, Δ against ``reference``.

    theta_i_deg defaults to 0, 1, …, 85° (the paper's Fig. 4). ``reference`` is the name of
    one of the materials. One vectorised pBRDF call per material.
    """
    optics_list = tuple(optics_list)
    if not optics_list:
        raise LeopolError("materials must not be empty")
    names = tuple(o.name for o in optics_list)
    if len(set(names)) != len(names):
        raise LeopolError(f"material names must be unique (got {', '.join(names)})")
    if reference not in names:
        raise LeopolError(
            f"reference {reference!r} is not among the materials ({', '.join(names)})")
    ti = np.atleast_1d(check_zenith(
        "theta_i", np.arange(0.0, 86.0) if theta_i_deg is None else theta_i_deg)).astype(float)
    if ti.ndim != 1:
        raise LeopolError("theta_i must be a 1-D list of angles")
    tr = float(check_zenith("theta_r", theta_r_deg))
    pr = float(check_azimuth("phi_r", phi_r_deg))
    pi_ = float(check_azimuth("phi_i", phi_i_deg))

    ks = direction_deg(ti, np.full_like(ti, pi_))
    kv = np.broadcast_to(direction_deg(tr, pr), ks.shape)
    brdf: dict[str, NDArray[np.float64]] = {}
    dop: dict[str, NDArray[np.float64]] = {}
    for o in optics_list:  # loop over materials only; each is one vectorised call over θi
        s = np.asarray(surface_stokes_unpolarized(ks, kv, _Z, o, options=options), dtype=float)
        brdf[o.name] = s[..., 0].copy()
        dop[o.name] = dop_aop_from_stokes(s)[0]

    c_b: dict[str, NDArray[np.float64]] = {}
    c_p: dict[str, NDArray[np.float64]] = {}
    delta: dict[str, NDArray[np.float64]] = {}
    masked: dict[str, NDArray[np.bool_]] = {}
    floors: dict[str, float] = {}
    for name in names:
        if name == reference:
            continue
        b = brdf[name]
        peak = float(np.nanmax(b)) if np.isfinite(b).any() else 0.0
        floors[name] = max(BRDF_FLOOR, BRDF_FLOOR_REL * peak)
        c_b[name], ok_b = contrast(brdf[reference], b, floors[name])
        c_p[name], ok_p = contrast(dop[reference], dop[name], DOP_FLOOR)
        ok = ok_b & ok_p
        delta[name] = np.where(ok, (c_p[name] - c_b[name]) * 100.0, np.nan)
        masked[name] = ~ok
    return ContrastResult(
        names=names, reference=reference, optics=optics_list, options=options,
        theta_i_deg=ti, theta_r_deg=tr, phi_r_deg=pr, phi_i_deg=pi_,
        brdf=brdf, dop=dop, c_b=c_b, c_p=c_p, delta_pct=delta, masked=masked,
        brdf_floor=max(floors.values(), default=BRDF_FLOOR), brdf_floors=floors,
    )


# --------------------------------------------------------------------------- energy
def directional_hemispherical_reflectance(
    optics: SurfaceOptics,
    theta_i_deg: ArrayLike,
    *,
    options: PBRDFOptions = PAPER_MODE,
    n_theta: int = 256,
    n_phi: int = 256,
) -> NDArray[np.float64]:
    """``ρ(θi) = ∫ f00 cos θr dω_r`` over the viewing hemisphere (unpolarized light; the
    white-furnace test: <= 1 for an energy-keeping model), for each θi (degrees, Sun at φi = 0).

    Quadrature over the half vector h (the facet normal mirroring k_s into k_v):
    ``k_v = 2 (k_s·h) h − k_s``, ``dω_r = 4 (k_s·h) dω_h``, so the narrow specular lobe, a
    Gaussian in tan θh of width ~σ whatever θi, is resolved at grazing incidence too (a grid in
    θr is not: there the lobe is squeezed against the horizon). θh: Gauss–Legendre (n_theta
    nodes) in s ∈ (0, 1) with ``tan θh = √2σ·s/(1 − s)``; φh: rectangle rule (n_phi, periodic).
    Directions k_v below the horizon contribute 0 (the model masks them)."""
    ti = np.atleast_1d(check_zenith("theta_i", theta_i_deg)).astype(float)
    if int(n_theta) < 8 or int(n_phi) < 8:
        raise LeopolError("n_theta and n_phi must be >= 8")
    a = math.sqrt(2.0) * max(float(optics.sigma), 1e-3)
    x, w = np.polynomial.legendre.leggauss(int(n_theta))
    u, wu = 0.5 * (x + 1.0), 0.5 * w
    th = np.arctan2(a * u, 1.0 - u)
    dth = wu * a / ((1.0 - u) ** 2 + (a * u) ** 2)
    ph = np.linspace(0.0, 2 * np.pi, int(n_phi), endpoint=False)
    tt, pp = np.meshgrid(th, ph, indexing="ij")
    h = np.stack([np.sin(tt) * np.cos(pp), np.sin(tt) * np.sin(pp), np.cos(tt)], axis=-1)
    d_omega_h = (np.sin(th) * dth)[:, None] * (2 * np.pi / int(n_phi))
    out = np.empty(ti.shape)
    for j, t in enumerate(ti):
        ks = direction_deg(t, 0.0)
        kh = h @ ks
        ok = kh > 0
        kv = 2.0 * kh[..., None] * h - ks
        kv[~ok] = _Z
        s0 = surface_stokes_unpolarized(ks, kv, _Z, optics, options=options)[..., 0]
        out[j] = float(np.sum(np.where(ok & (kv[..., 2] > 0), s0 * kv[..., 2] * 4.0 * kh, 0.0)
                              * d_omega_h))
    return out
