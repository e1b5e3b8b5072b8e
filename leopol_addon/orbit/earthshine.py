"""Earthshine: the sunlit Earth as a second, extended, unpolarized light source.

Model: a spherical Earth (mean radius :data:`R_EARTH_KM`) reflecting sunlight as a Lambertian
surface of albedo ``a`` (default 0.3, per band: :attr:`..optics.spectral.Band.earth_albedo`),
unpolarized. A point P of the Earth with outward normal n_P has radiance
``L = a · E☉ · max(0, n_P · ŝ) / π`` (ŝ: toward the Sun, the same for the satellite and the
Earth: the Sun is distant); the terminator is where n_P · ŝ = 0 (the Sun direction of the epoch,
:mod:`.sun`). All quantities here are **per unit solar irradiance** (E☉ = 1).

Quadrature (:func:`earth_cap`): directions ω from the satellite over the Earth's disc, a cone of
half-angle ρ = asin(R/r) about nadir (r: the satellite's geocentric distance). With
u = cos θ (θ from nadir) the solid angle is dω = du dφ; the limb's square-root behaviour is
removed by u = cos ρ + (1 − cos ρ) s². On a ring of fixed u the Earth point's n_P · ŝ is
A + B cos(φ − φ0) (closed form), so the terminator crosses a ring at two azimuths, and the
rings change from all sunlit to a sunlit arc (or from an arc to dark) at one radius, also in
closed form (:func:`_terminator_ring`). The rule: Gauss–Legendre in s with ``n_theta``
nodes shared among the pieces of [0, 1] on either side of that radius that are not dark (in
proportion to their lengths), times, on each ring, ``n_phi``
azimuths: the midpoint rule over a whole sunlit ring, else Gauss–Legendre over its sunlit
arc only. No node falls on the night side and the terminator's kinks fall on the ends of the
pieces and arcs, not inside them (on the sample pass, at 12 × 24 nodes, the error of the
target's earthshine S0 against a 96 × 192 rule fell 4 to 3000 times from the full-disc
rule's). Node j carries the weight ``W_j = L_j dω_j`` (sr, per unit solar irradiance), so
the irradiance on a plate of normal n is ``Σ_j W_j max(0, n · ω_j)`` and the reflected
Stokes of a face is
``Σ_j f(ω_j, k_v) max(0, n · ω_j) W_j`` (the full pBRDF).
Error: the same sums with half the nodes per axis; their difference is reported
(:attr:`EarthCap.coarse`).

Frame: whatever frame ``nadir`` and ``k_sun`` are given in (the body frame in light curves);
``directions`` come out in it.
"""

from __future__ import annotations

import functools
import math
from collections.abc import Sequence
from dataclasses import dataclass

import numpy as np
from numpy.typing import ArrayLike, NDArray

from ..errors import LeopolError
from ..optics.spectral import check_albedo as _check_albedo

#: Mean radius of the Earth (IUGG R1 = (2a + b)/3 of WGS84), km.
R_EARTH_KM = 6371.0088
#: Default Lambertian albedo of the Earth (about its Bond albedo).
DEFAULT_ALBEDO = 0.3
#: Default quadrature resolution (nodes in s = the radial variable, and in azimuth):
#: bench/bench_spectral.py measures 5e-6 of the peak against a 96 × 192 rule.
DEFAULT_N_THETA = 12
DEFAULT_N_PHI = 24


@functools.cache
def _gauss_legendre(n: int) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    return np.polynomial.legendre.leggauss(n)


def check_albedo(albedo: float) -> float:
    """The Earth's albedo as a float in [0, 1], else LeopolError
    (:func:`..optics.spectral.check_albedo`)."""
    return _check_albedo(albedo, "earthshine albedo")


@dataclass(frozen=True)
class EarthCap:
    """The Earth's disc seen from a satellite as quadrature nodes (module docstring).

    ``directions`` (J, 3): unit vectors from the satellite toward Earth points (input frame);
    ``weights`` (J,): ``L dω`` per unit solar irradiance (sr·sr⁻¹ = dimensionless) — 0 on the
    night side; ``albedo``; ``half_angle_rad`` ρ; ``distance_km`` r; ``coarse``: the same cap
    with half the nodes per axis (for the error estimate; None for a coarse cap itself).
    From :func:`earth_cap` also its geometry (``nadir``, ``k_sun`` (None: uniformly lit),
    ``radius_km``) and nodes (``n_theta``, ``n_phi``), so that :meth:`with_nodes` can build the
    same cap with other nodes (None, 0 for a cap made otherwise).
    """

    directions: NDArray[np.float64]
    weights: NDArray[np.float64]
    albedo: float
    half_angle_rad: float
    distance_km: float
    coarse: EarthCap | None = None
    nadir: NDArray[np.float64] | None = None
    k_sun: NDArray[np.float64] | None = None
    radius_km: float = R_EARTH_KM
    n_theta: int = 0
    n_phi: int = 0

    def with_nodes(self, n_theta: int, n_phi: int, with_error: bool = False) -> EarthCap:
        """This cap's Earth and Sun with ``n_theta`` × ``n_phi`` nodes (:func:`earth_cap`)."""
        if self.nadir is None:
            raise LeopolError("this Earth cap has no geometry to rebuild with other nodes "
                              "(make it with orbit.earthshine.earth_cap)")
        return earth_cap(self.nadir, self.distance_km, self.k_sun, self.albedo,
                         n_theta=n_theta, n_phi=n_phi, radius_km=self.radius_km,
                         with_error=with_error)

    @property
    def lit(self) -> NDArray[np.bool_]:
        """(J,) nodes on the sunlit side."""
        return self.weights > 0

    def irradiance(self, normals: ArrayLike) -> NDArray[np.float64]:
        """Earthshine irradiance (per unit solar irradiance) on plates of unit ``normals``
        (..., 3), no obstruction: Σ_j W_j max(0, n · ω_j)."""
        n = np.asarray(normals, dtype=float)
        return np.clip(n @ self.directions.T, 0.0, None) @ self.weights

    def irradiance_error(self, normals: ArrayLike) -> NDArray[np.float64]:
        """|fine − coarse| estimate of :meth:`irradiance`'s quadrature error."""
        if self.coarse is None:
            raise LeopolError("this cap has no coarse rule to estimate its error")
        return np.abs(self.irradiance(normals) - self.coarse.irradiance(normals))

    def describe(self) -> dict:
        return {"model": "spherical Lambertian Earth, unpolarized", "albedo": self.albedo,
                "radius_km": self.radius_km, "distance_km": self.distance_km,
                "half_angle_deg": math.degrees(self.half_angle_rad),
                "nodes": int(len(self.weights)), "lit_nodes": int(np.count_nonzero(self.lit)),
                "n_theta": self.n_theta, "n_phi": self.n_phi}


def dot_pairs(a: ArrayLike, b: ArrayLike) -> NDArray[np.float64]:
    """(F, J) dot products a_f · b_j of (F, 3) and (J, 3) vectors — or with ``b`` (F, J, 3),
    a table per row, a_f · b_fj —, elementwise: no BLAS, whose threads (two on this machine)
    keep spinning after such small products."""
    a, b = np.asarray(a, dtype=float), np.asarray(b, dtype=float)
    b = b if b.ndim == 3 else b[None]
    return a[:, None, 0] * b[..., 0] + a[:, None, 1] * b[..., 1] + a[:, None, 2] * b[..., 2]


def direction_cdf(normals: ArrayLike, directions: ArrayLike, weights: ArrayLike
                  ) -> tuple[NDArray[np.float64], NDArray[np.float64]]:
    """Per plate of unit ``normals`` (U, 3): the cumulative distribution (U, J) over the cap
    nodes ``directions`` (J, 3) of their irradiance ``max(0, n · ω_j) W_j`` (last entry 1),
    and its total (U,) (the running sum's last: nodes of weight 0 appended change neither) —
    what shadow rays toward the Earth draw their directions from (:func:`draw_nodes`).
    ``directions`` (U, J, 3) and ``weights`` (U, J): a table per plate."""
    cum = np.cumsum(np.clip(dot_pairs(normals, directions), 0.0, None)
                    * np.asarray(weights, dtype=float), axis=1)
    total = cum[:, -1].copy()
    cum /= np.where(total > 0, total, 1.0)[:, None]
    cum[:, -1] = 1.0
    return cum, total


def draw_nodes(cum: NDArray, rows: NDArray, u: NDArray) -> NDArray[np.int64]:
    """The node index drawn for each of R draws: row ``rows`` (R,) of the cumulative
    distributions ``cum`` (U, J) (:func:`direction_cdf`) at the uniform variates ``u`` (R,)
    in [0, 1): one ``searchsorted`` over the rows laid end to end (row r offset by r)."""
    j_count = cum.shape[1]
    flat = (cum + np.arange(len(cum))[:, None]).reshape(-1)
    idx = np.searchsorted(flat, rows + u, side="left")
    return np.clip(idx - rows * j_count, 0, j_count - 1)


def _ray_length(u: NDArray, r: float, radius_km: float) -> NDArray:
    """Distance (km) from the satellite to the Earth point along a direction at cos θ = u
    from nadir: t = r u − sqrt(R² − r² (1 − u²))."""
    return r * u - np.sqrt(np.maximum(radius_km ** 2 - r * r * (1.0 - u * u), 0.0))


def _terminator_ring(sz: float, r: float, radius_km: float, c: float) -> list[float]:
    """The s of the one ring where the sunlit part of the rings changes kind, if any: the ring
    of directions at θ from nadir sees Earth points at the central angle γ from the
    sub-satellite point, with tan θ = R sin γ / (r − R cos γ); with ψ the Sun's angle from the
    sub-satellite zenith (cos ψ = −ŝ · nadir) the ring is all sunlit for γ < π/2 − ψ and dark
    for γ < ψ − π/2, so the change is at γ = |π/2 − ψ| (within the disc: γ < acos(R/r))."""
    gamma = abs(0.5 * math.pi - math.acos(max(-1.0, min(1.0, -sz))))
    if not 0.0 < gamma < math.acos(radius_km / r):
        return []
    u = math.cos(math.atan2(radius_km * math.sin(gamma), r - radius_km * math.cos(gamma)))
    return [math.sqrt(max(0.0, (u - c) / (1.0 - c)))]


def _rows_unit(name: str, v: ArrayLike) -> NDArray[np.float64]:
    """(E, 3) unit rows of ``v`` ((3,) or (E, 3)), each scaled by its largest component first
    (no overflow for any finite vector); LeopolError for a zero or non-finite one."""
    a = np.asarray(v, dtype=float)
    a = a.reshape(1, 3) if a.shape == (3,) else a
    if a.ndim != 2 or a.shape[1:] != (3,):
        raise LeopolError(f"{name} must be a finite non-zero 3-vector (got {v!r})")
    big = np.max(np.abs(a), axis=1)
    if not np.all(np.isfinite(big) & (big > 0)):
        raise LeopolError(f"{name} must be a finite non-zero 3-vector (got {v!r})")
    b = a / big[:, None]
    return b / np.sqrt(np.sum(b * b, axis=1))[:, None]


def _cross_rows(a: NDArray, b: NDArray) -> NDArray:
    """Row-wise a × b of (E, 3) arrays (np.cross's axis handling costs more than the
    product at these sizes)."""
    return np.stack([a[:, 1] * b[:, 2] - a[:, 2] * b[:, 1], a[:, 2] * b[:, 0] - a[:, 0] * b[:, 2],
                     a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0]], axis=1)


def _ring_ratio(u: NDArray, r: NDArray, radius_km: float, sz: NDArray, s_xy: NDArray
                ) -> NDArray:
    """−A/B of the rings at cos θ = ``u`` ((E, ...), the epochs' parameters (E,)): on a ring
    the Earth point's n_P · ŝ = A + B cos(φ − φ0) with A = ŝ_z (t u − r)/R and
    B = t sin θ |ŝ_xy|/R, so it is lit on the arc |φ − φ0| < acos(−A/B), all of it where
    −A/B <= −1, none where −A/B >= 1 (±inf where B = 0)."""
    shape = (-1,) + (1,) * (u.ndim - 1)
    r_, sz_, sxy_ = (np.reshape(a, shape) for a in (r, sz, s_xy))
    t = _ray_length(u, r_, radius_km)
    big_a = sz_ * (t * u - r_) / radius_km
    big_b = t * np.sqrt(np.maximum(1.0 - u * u, 0.0)) * sxy_ / radius_km
    with np.errstate(divide="ignore", invalid="ignore"):
        return np.where(big_b > 0, -big_a / np.where(big_b > 0, big_b, 1.0),
                        np.where(big_a > 0, -np.inf, np.inf))


def _radial_rules(n: int, cut: NDArray, keep: NDArray) -> tuple[NDArray, NDArray, NDArray]:
    """Nodes and weights (E, n) in s ∈ [0, 1] of the epochs' radial rules, and which epochs'
    discs are all on the night side (E,) (then one node of weight 0 stands for the rule):
    Gauss–Legendre with ``n`` nodes, or, split at the terminator ring ``cut`` (E,) (NaN:
    none, :func:`_terminator_ring`), Gauss–Legendre on each of the two pieces that is not
    dark — ``keep`` (E, 2): which have a sunlit arc (:func:`cap_frames`) — the n nodes shared
    in proportion to the pieces' lengths (at least one each, the rest by largest remainder):
    the ring integral's kink there falls on a piece's end, not inside."""
    e_count = len(cut)
    sg, wg = _gauss_legendre(n)
    s = np.broadcast_to(0.5 * (sg + 1.0), (e_count, n)).copy()
    ws = np.broadcast_to(0.5 * wg, (e_count, n)).copy()
    has_cut = np.isfinite(cut)
    edges = _pieces(cut)
    dark = ~np.any(keep, axis=1)
    s[dark], ws[dark] = 0.5, 0.0
    lo, hi = edges[:, :2], edges[:, 1:]

    def fill(rows, piece_lo, piece_hi, first, count):  # GL(count) on each row's piece
        sm, wm = _gauss_legendre(int(count))
        span = (piece_hi - piece_lo)[:, None]
        s[rows, first:first + count] = piece_lo[:, None] + span * 0.5 * (sm + 1.0)
        ws[rows, first:first + count] = span * 0.5 * wm

    # one sunlit piece of the two: all n nodes on it
    one = has_cut & (np.count_nonzero(keep, axis=1) == 1)
    if np.any(one):
        k = np.argmax(keep[one], axis=1)
        rows = np.flatnonzero(one)
        fill(rows, lo[rows, k], hi[rows, k], 0, n)
    # both: n shared in proportion to the lengths, at least one each, the one node left
    # over (floor(a) + floor(n − a) >= n − 1) to the larger remainder (the first on a tie)
    both = np.flatnonzero(has_cut & keep.all(axis=1))
    if len(both):
        length = hi[both] - lo[both]
        share = length / length.sum(axis=1, keepdims=True) * n
        count = np.maximum(1, np.floor(share)).astype(int)
        short = count.sum(axis=1) < n
        rem = share - np.floor(share)
        count[short, np.where(rem[short, 0] >= rem[short, 1], 0, 1)] += 1
        for m in np.unique(count[:, 0]):
            rows = both[count[:, 0] == m]
            fill(rows, lo[rows, 0], hi[rows, 0], 0, int(m))
            fill(rows, lo[rows, 1], hi[rows, 1], int(m), n - int(m))
    return s, ws, dark


def _pieces(cut: NDArray) -> NDArray:
    """(E, 3) the ends of the radial rules' two pieces: 0, the terminator ring (1 without)
    and 1."""
    e_count = len(cut)
    return np.stack([np.zeros(e_count), np.where(np.isfinite(cut), cut, 1.0),
                     np.ones(e_count)], 1)


@dataclass(frozen=True)
class CapFrames:
    """What the caps of E epochs share whatever their nodes (:func:`cap_frames`): body-frame
    unit ``z`` (toward the Earth's centre), ``x``, ``y`` (E, 3); ``r`` geocentric distance
    (km), ``rho`` the disc's angular radius, ``c`` = cos ρ (E,); ``s_hat`` (E, 3) toward the
    Sun or None (a uniformly lit Earth), its frame components ``sz``, ``s_xy`` and azimuth
    ``phi0`` (E,); the terminator ring ``cut`` (E,) (NaN: none) and which radial pieces have a
    sunlit arc ``keep`` (E, 2); ``radius_km``."""

    z: NDArray
    x: NDArray
    y: NDArray
    r: NDArray
    rho: NDArray
    c: NDArray
    s_hat: NDArray | None
    sz: NDArray
    s_xy: NDArray
    phi0: NDArray
    cut: NDArray
    keep: NDArray
    radius_km: float

    def take(self, rows: ArrayLike) -> CapFrames:
        """The frames of the epochs ``rows``."""
        rows = np.asarray(rows, dtype=np.int64)
        return CapFrames(*(None if v is None else v[rows] for v in (
            self.z, self.x, self.y, self.r, self.rho, self.c, self.s_hat, self.sz, self.s_xy,
            self.phi0, self.cut, self.keep)), self.radius_km)


def cap_frames(nadir: ArrayLike, distance_km: ArrayLike, k_sun: ArrayLike | None,
               radius_km: float = R_EARTH_KM) -> CapFrames:
    """The :class:`CapFrames` of E epochs: ``nadir`` (E, 3), ``distance_km`` (E,), ``k_sun``
    (E, 3) or None (LeopolError for bad input)."""
    z = _rows_unit("nadir", nadir)
    e_count = len(z)
    s_hat = None if k_sun is None else _rows_unit("k_sun", k_sun)
    if s_hat is not None and len(s_hat) != e_count:
        raise LeopolError(f"k_sun needs one direction per nadir ({e_count})")
    r = np.asarray(distance_km, dtype=float).reshape(-1)
    if r.shape != (e_count,):
        raise LeopolError(f"distance_km needs one value per nadir ({e_count})")
    if not np.all(np.isfinite(r) & (r > radius_km)):
        raise LeopolError(f"the satellite's geocentric distance must be > the Earth's radius "
                          f"{radius_km:g} km (got {distance_km} km)")
    rho = np.arcsin(radius_km / r)
    c = np.cos(rho)
    # a frame per epoch: x ⟂ nadir (from the x or y axis), y = z × x
    ref = np.where((np.abs(z[:, 0]) < 0.9)[:, None], [1.0, 0.0, 0.0], [0.0, 1.0, 0.0])
    x = _cross_rows(ref, z)
    x /= np.sqrt(np.sum(x * x, axis=1))[:, None]
    y = _cross_rows(z, x)
    if s_hat is None:
        zeros = np.zeros(e_count)
        return CapFrames(z, x, y, r, rho, c, None, zeros, zeros, zeros,
                         np.full(e_count, np.nan), np.zeros((e_count, 2), bool), radius_km)
    sx, sy, sz = (np.sum(s_hat * b, axis=1) for b in (x, y, z))
    phi0 = np.arctan2(sy, sx)
    s_xy = np.hypot(sx, sy)
    cut = np.array([(_terminator_ring(float(sz[e]), float(r[e]), radius_km, float(c[e]))
                     or [np.nan])[0] for e in range(e_count)])
    edges = _pieces(cut)
    mid = 0.5 * (edges[:, :2] + edges[:, 1:])
    cc = c[:, None]
    keep = _ring_ratio(cc + (1.0 - cc) * mid * mid, r, radius_km, sz, s_xy) < 1.0
    keep[~np.isfinite(cut), 1] = False  # one piece: [0, 1]
    return CapFrames(z, x, y, r, rho, c, s_hat, sz, s_xy, phi0, cut, keep, radius_km)


def earth_caps(nadir: ArrayLike, distance_km: ArrayLike, k_sun: ArrayLike | None,
               albedo: float = DEFAULT_ALBEDO, *, n_theta: int = DEFAULT_N_THETA,
               n_phi: int = DEFAULT_N_PHI, radius_km: float = R_EARTH_KM,
               with_error: bool = True, frames: CapFrames | None = None) -> list[EarthCap]:
    """:func:`earth_cap` of E epochs at once (the same nodes): ``nadir`` (E, 3),
    ``distance_km`` (E,), ``k_sun`` (E, 3) or None (a uniformly lit Earth). One evaluation
    over all of them (a light curve's block of epochs); each cap is the one
    :func:`earth_cap` gives for its epoch (which is this with E = 1). ``frames``: their
    :func:`cap_frames`, computed once for the caps of several rules (then ``nadir``,
    ``distance_km``, ``k_sun`` and ``radius_km`` are not read)."""
    a = check_albedo(albedo)
    for name, v in (("n_theta", n_theta), ("n_phi", n_phi)):
        if int(v) != v or v < 2:
            raise LeopolError(f"earthshine {name} must be a whole number >= 2 (got {v})")
    f = cap_frames(nadir, distance_km, k_sun, radius_km) if frames is None else frames
    z, x, y, r, rho, c, s_hat = f.z, f.x, f.y, f.r, f.rho, f.c, f.s_hat
    sz, s_xy, phi0, radius_km = f.sz, f.s_xy, f.phi0, f.radius_km
    e_count = len(z)
    n_t, n_p = int(n_theta), int(n_phi)
    cc = c[:, None]
    if s_hat is None:
        sg, wg = _gauss_legendre(n_t)
        s = np.broadcast_to(0.5 * (sg + 1.0), (e_count, n_t))
        ws = np.broadcast_to(0.5 * wg, (e_count, n_t))
        dark = np.zeros(e_count, bool)
    else:
        s, ws, dark = _radial_rules(n_t, f.cut, f.keep)
    u = cc + (1.0 - cc) * s * s  # (E, n_t)
    du = 2.0 * (1.0 - cc) * s * ws
    sin_t = np.sqrt(np.maximum(1.0 - u * u, 0.0))
    # azimuths (φ, relative to φ0) and their weights dφ per ring: the whole ring by the
    # midpoint rule, or only its sunlit arc by Gauss–Legendre
    phi = np.broadcast_to((np.arange(n_p) + 0.5) * (2.0 * math.pi / n_p),
                          (e_count, n_t, n_p)).copy()
    dphi = np.full((e_count, n_t, n_p), 2.0 * math.pi / n_p)
    t = _ray_length(u, r[:, None], radius_km)
    if s_hat is not None:
        ratio = _ring_ratio(u, r, radius_km, sz, s_xy)
        arc = (ratio > -1.0) & (ratio < 1.0)
        alpha = np.arccos(np.clip(ratio[arc], -1.0, 1.0))
        xg, wgp = _gauss_legendre(n_p)
        phi[arc] = alpha[:, None] * xg[None, :]
        dphi[arc] = alpha[:, None] * wgp[None, :]
        dphi[ratio >= 1.0] = 0.0  # a night-side ring
    ang = phi + phi0[:, None, None]
    d = (sin_t[..., None, None] * (np.cos(ang)[..., None] * x[:, None, None, :]
                                   + np.sin(ang)[..., None] * y[:, None, None, :])
         + u[..., None, None] * z[:, None, None, :])  # (E, n_t, n_p, 3)
    w_omega = du[..., None] * dphi
    if s_hat is None:
        radiance = np.full(w_omega.shape, a / math.pi)
    else:
        # the Earth point seen along d, from the Earth's centre (unit)
        n_e = (-r[:, None, None, None] * z[:, None, None, :] + t[..., None, None] * d) / radius_km
        radiance = a / math.pi * np.clip(np.sum(n_e * s_hat[:, None, None, :], axis=-1), 0.0,
                                         None)
    weights = radiance * w_omega
    coarse: list[EarthCap | None] = [None] * e_count
    if with_error:
        coarse = list(earth_caps(z, r, s_hat, a, n_theta=max(2, n_theta // 2),
                                 n_phi=max(2, n_phi // 2), with_error=False, frames=f))
    caps = []
    for e in range(e_count):
        rings = 1 if dark[e] else n_t  # a disc all on the night side: one ring stands for it
        caps.append(EarthCap(d[e, :rings].reshape(-1, 3), weights[e, :rings].reshape(-1), a,
                             float(rho[e]), float(r[e]), coarse[e], z[e],
                             None if s_hat is None else s_hat[e], float(radius_km),
                             int(n_theta), int(n_phi)))
    return caps


def earth_cap(nadir: ArrayLike, distance_km: float, k_sun: ArrayLike | None,
              albedo: float = DEFAULT_ALBEDO, *, n_theta: int = DEFAULT_N_THETA,
              n_phi: int = DEFAULT_N_PHI, radius_km: float = R_EARTH_KM,
              with_error: bool = True) -> EarthCap:
    """The quadrature of the Earth's disc seen from a satellite (module docstring).

    ``nadir`` (3,): from the satellite toward the Earth's centre; ``distance_km``: the
    satellite's geocentric distance (> ``radius_km``); ``k_sun`` (3,): toward the Sun, or None
    for a **uniformly lit** Earth (every point of radiance a/π per unit irradiance: the
    closed-form view-factor case); ``albedo`` in [0, 1]. (:func:`earth_caps` with one epoch.)
    """
    for name, v in (("nadir", nadir), ("k_sun", k_sun)):
        if v is not None and np.shape(v) != (3,):
            raise LeopolError(f"{name} must be a finite non-zero 3-vector (got {v!r})")
    try:
        r = float(distance_km)
    except (TypeError, ValueError):
        raise LeopolError(f"the satellite's geocentric distance must be a number (got "
                          f"{distance_km!r})") from None
    return earth_caps(nadir, [r], k_sun, albedo, n_theta=n_theta, n_phi=n_phi,
                      radius_km=radius_km, with_error=with_error)[0]


def view_factor_sphere(distance_ratio: float, tilt_rad: ArrayLike) -> NDArray[np.float64]:
    """Closed-form view factor from a differential plate to a sphere: ``H = r/R`` (plate
    distance from the centre over the radius, > 1), ``tilt_rad`` φ between the plate normal
    and the direction to the centre. Fully visible (φ <= acos(1/H)): cos φ / H²; partly
    (J. R. Howell, *A Catalog of Radiation Heat Transfer Configuration Factors*, factor B-?,
    "plane element to sphere"): 1/2 − asin(√(H²−1)/(H sin φ))/π + [cos φ acos(−√(H²−1) cot φ)
    − √(H²−1) √(1 − H² cos² φ)]/(π H²); 0 when the sphere is wholly behind the plate."""
    h = float(distance_ratio)
    phi = np.asarray(tilt_rad, dtype=float)
    if not h > 1:
        raise LeopolError(f"distance ratio r/R must be > 1 (got {distance_ratio})")
    g = math.sqrt(h * h - 1.0)
    full = phi <= math.acos(1.0 / h)
    none = phi >= math.pi - math.acos(1.0 / h)
    with np.errstate(invalid="ignore", divide="ignore"):
        sp = np.sin(phi)
        part = (0.5 - np.arcsin(np.clip(g / (h * sp), -1, 1)) / math.pi
                + (np.cos(phi) * np.arccos(np.clip(-g * np.cos(phi) / sp, -1, 1))
                   - g * np.sqrt(np.clip(1.0 - h * h * np.cos(phi) ** 2, 0, None)))
                / (math.pi * h * h))
    return np.where(full, np.cos(phi) / h ** 2, np.where(none, 0.0, part))


def share_upper_bound(earth_s0: float, sun_s0: float) -> float:
    """Earthshine's share of the total S0, ``E/(E + S)`` (0 when both are 0)."""
    tot = earth_s0 + sun_s0
    return 0.0 if tot <= 0 else earth_s0 / tot


def _one_view(kv: NDArray, basis: tuple[NDArray, NDArray] | None):
    """(k_v (3,), basis or None) when every row has the same view direction and out basis
    (the case :func:`~..optics.models.surface_stokes_over_directions` evaluates per node),
    else None."""
    if not len(kv) or np.any(kv != kv[0]):
        return None
    if basis is None:
        return kv[0], None
    if np.any(basis[0] != basis[0][0]) or np.any(basis[1] != basis[1][0]):
        return None
    return kv[0], (basis[0][0], basis[1][0])


def earthshine_stokes(cap: EarthCap | Sequence[EarthCap], normals: ArrayLike, k_v: ArrayLike,
                      n: ArrayLike = 0.0,
                      k: ArrayLike = 0.0, sigma: ArrayLike = 0.2,
                      diffuse_albedo: ArrayLike = 0.0, *, options=None, out_basis=None,
                      materials=None, material_index: ArrayLike | None = None,
                      spectral=None, max_pairs: int | None = None) -> NDArray[np.float64]:
    """(F, 4) Stokes reflected toward ``k_v`` by F faces lit by the whole cap, no obstruction:
    ``Σ_j f(ω_j, k_v) max(0, n_f · ω_j) W_j`` through the full pBRDF
    (:func:`~..optics.pbrdf.pbrdf_stokes_unpolarized`), per unit solar irradiance (the same
    units as the Sun's ``f cos θi``). ``normals`` (F, 3); ``k_v`` (3,) or (F, 3); ``n``, ``k``,
    ``sigma``, ``diffuse_albedo`` (F,) per face; ``out_basis``: (x, y) of the camera, (3,) each
    or (F, 3). ``materials`` (a sequence of SurfaceOptics) with ``material_index`` (F,):
    each face with its material's own model (:func:`~..optics.models.surface_stokes_unpolarized`,
    the renderer's one optics call; ``n`` … ``diffuse_albedo`` are then ignored), and with
    ``spectral`` (a :class:`~..optics.spectral.SpectralSampling`, materials only)
    band-integrated in that call (the geometry of each pair once, Fresnel per wavelength).
    Evaluated over (face, lit node) pairs in chunks of ``max_pairs`` (None:
    :data:`~..optics.models.CHUNK_PAIRS`; divided by the
    wavelength count); with ``materials`` and one view direction and basis for all faces
    (a light curve's distant observer, an orthographic camera) by
    :func:`~..optics.models.surface_stokes_over_directions` (the terms of each node once).
    ``cap`` a sequence of C caps: (C, F, 4), the faces under each cap,
    evaluated together (one optics call over all their pairs)."""
    from ..optics.models import (
        CHUNK_PAIRS,
        surface_stokes_over_directions,
        surface_stokes_unpolarized,
    )
    from ..optics.pbrdf import PAPER_MODE, pbrdf_stokes_unpolarized

    max_pairs = CHUNK_PAIRS if max_pairs is None else max_pairs
    nrm = np.asarray(normals, dtype=float).reshape(-1, 3)
    f_count = len(nrm)
    kv = np.broadcast_to(np.asarray(k_v, dtype=float), (f_count, 3))
    arrs = [np.broadcast_to(np.asarray(a, dtype=float), (f_count,))
            for a in (n, k, sigma, diffuse_albedo)]
    bx = by = None
    if out_basis is not None:
        bx = np.broadcast_to(np.asarray(out_basis[0], dtype=float), (f_count, 3))
        by = np.broadcast_to(np.asarray(out_basis[1], dtype=float), (f_count, 3))
    if materials is not None:
        if material_index is None:
            raise ValueError("materials need a material_index per face")
        mi = np.broadcast_to(np.asarray(material_index), (f_count,))
    elif spectral is not None:
        raise LeopolError("earthshine_stokes: spectral needs materials and material_index")
    caps = [cap] if isinstance(cap, EarthCap) else list(cap)
    lit = [np.flatnonzero(c.weights > 0) for c in caps]
    dirs = np.concatenate([c.directions[i] for c, i in zip(caps, lit, strict=True)])
    wts = np.concatenate([c.weights[i] for c, i in zip(caps, lit, strict=True)])
    which = np.repeat(np.arange(len(caps)), [len(i) for i in lit])  # each node's cap
    out = np.zeros((len(caps) * f_count, 4))
    if not len(wts) or not f_count:
        return out if isinstance(cap, EarthCap) else out.reshape(len(caps), f_count, 4)
    opts = PAPER_MODE if options is None else options
    view = _one_view(kv, None if out_basis is None else (bx, by))
    if materials is not None and view is not None:
        # one observer direction and basis for all faces (a light curve, an orthographic
        # camera): the terms of each cap node computed once per node, not per (face, node)
        kv0, basis0 = view
        per_cap = surface_stokes_over_directions(
            dirs, wts, kv0, nrm, materials, mi, options=opts, out_basis=basis0,
            spectral=spectral, segments=[len(i) for i in lit], max_pairs=max_pairs)
        return per_cap[0] if isinstance(cap, EarthCap) else per_cap
    cos = dot_pairs(nrm, dirs)  # (F, J)
    fi, ji = np.nonzero(cos > 0)
    chunk = max(1, int(max_pairs) // (1 if spectral is None else len(spectral.weights)))
    for a in range(0, len(fi), chunk):
        f, j = fi[a:a + chunk], ji[a:a + chunk]
        basis = None if bx is None else (bx[f], by[f])
        if materials is not None:
            s = surface_stokes_unpolarized(dirs[j], kv[f], nrm[f], materials, mi[f],
                                           options=opts, out_basis=basis, spectral=spectral)
        else:
            s = pbrdf_stokes_unpolarized(dirs[j], kv[f], nrm[f], arrs[0][f], arrs[1][f],
                                         arrs[2][f], diffuse_albedo=arrs[3][f], options=opts,
                                         out_basis=basis)
        s *= (cos[f, j] * wts[j])[:, None]
        slot = which[j] * f_count + f
        for c in range(4):  # the sum over each face's nodes (of each cap)
            out[:, c] += np.bincount(slot, weights=s[:, c], minlength=len(out))
    return out if isinstance(cap, EarthCap) else out.reshape(len(caps), f_count, 4)


def earthshine_stokes_views(caps: Sequence[Sequence[EarthCap]], normals: ArrayLike,
                            views: ArrayLike, k_v: ArrayLike, materials,
                            material_index: ArrayLike, *, options=None, out_basis=None,
                            spectral=None, max_pairs: int | None = None,
                            s0_only: bool = False) -> NDArray[np.float64]:
    """:func:`earthshine_stokes` for V distant observers at once (the epochs of a light curve,
    each with its own Earth caps and faces): ``caps[v]`` the caps of observer v (a list,
    possibly empty), ``k_v`` (V, 3), ``out_basis`` (x, y) of (V, 3) each (or None),
    ``normals`` (F, 3) and ``material_index`` (F,) with ``views`` (F,) the observer of each
    face. Returns (S, F, 4), S the most caps of one observer: entry s of face f is its
    Stokes vector under the s-th cap of its observer (0 where that observer has fewer) —
    one optics call (:func:`~..optics.models.surface_stokes_over_directions`; ``s0_only``:
    S0 alone)."""
    from ..optics.models import CHUNK_PAIRS, surface_stokes_over_directions
    from ..optics.pbrdf import PAPER_MODE

    max_pairs = CHUNK_PAIRS if max_pairs is None else max_pairs
    lit = [[np.flatnonzero(c.weights > 0) for c in cs] for cs in caps]
    dirs = [c.directions[i] for cs, ii in zip(caps, lit, strict=True)
            for c, i in zip(cs, ii, strict=True)]
    wts = [c.weights[i] for cs, ii in zip(caps, lit, strict=True)
           for c, i in zip(cs, ii, strict=True)]
    return surface_stokes_over_directions(
        np.concatenate(dirs) if dirs else np.zeros((0, 3)),
        np.concatenate(wts) if wts else np.zeros(0), k_v, normals, materials, material_index,
        options=PAPER_MODE if options is None else options, out_basis=out_basis,
        spectral=spectral, segments=[len(i) for ii in lit for i in ii],
        segment_views=[v for v, ii in enumerate(lit) for _ in ii], views=views,
        max_pairs=max_pairs, s0_only=s0_only)
