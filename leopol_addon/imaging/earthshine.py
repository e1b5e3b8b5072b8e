"""The earthshine layer of a render: the sunlit Earth (:class:`~..orbit.earthshine.EarthCap`) as a
second, extended light, per face, beside the Sun.

Per-face fidelity only (a distant observer: the per-face rows of :class:`.shade_face.FaceShader`).
Each table row's earthshine Stokes vector is ``Σ_j f(ω_j, k_v) max(0, n · ω_j) W_j`` through
the full pBRDF (:func:`~..orbit.earthshine.earthshine_stokes`, band-integrated with the
render's band), evaluated once per row turned toward the camera, when the cap's nodes are
chosen (below). A sample sees it where its face
turns toward the camera (the Sun's shadow and the Sun's side do not matter); with shadows it
casts ``earthshine_rays`` rays toward cap directions drawn from its row's irradiance weights,
and carries the unblocked fraction (an unbiased estimate of the irradiance-weighted unblocked
fraction of the cap, applied to the row's Stokes vector). The pixel's value is the mean over
its samples; the render's ``S`` is Sun + earthshine and ``image.S_earth`` the earthshine part.

The cap's nodes (:meth:`EarthLayer.decide`, before any ray is cast), as in light curves
(:mod:`.sources`): from the geometry of the cap passed to the render, the automatic choice
starts at :data:`~.sources.EARTH_START_NODES` and doubles n_theta and n_phi (all rows, up to
:data:`~.sources.MAX_EARTH_N_THETA`) while the estimate — the sum over the rows seen of
projected area × |S0(rule) − S0(half rule)| (:func:`~.sources.cap_error`) — exceeds
``earthshine_error`` × the target's unshadowed S0 (Sun + earthshine); the rows are filled from
the chosen rule. ``RenderOptions.earthshine_nodes`` sets the nodes instead (a cap made
otherwise than by :func:`~..orbit.earthshine.earth_cap` is used as given). Automatic skip
(``RenderOptions.earthshine == "auto"``): the share of earthshine in that S0 from the half
rule of the start below ``earthshine_tolerance`` skips the layer (zero). The choices are
reported in ``image.metadata["earthshine"]`` and the render record.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from ..errors import LeopolError
from ..optics.models import surface_stokes_unpolarized
from ..optics.spectral import SpectralSampling
from ..orbit.earthshine import (
    EarthCap,
    direction_cdf,
    draw_nodes,
    earthshine_stokes,
    share_upper_bound,
)
from .shade_face import FaceShader
from .sources import EARTH_START_NODES, MAX_EARTH_N_THETA, cap_error


@dataclass
class EarthSamples:
    """One batch's earthshine: ``codes`` (R,) table rows (``dark``: not seen), ``vis`` (R,)
    float32 unblocked fraction per sample (None: no shadows)."""

    codes: NDArray
    vis: NDArray | None


class EarthLayer:
    """The earthshine table and image plane of one render (module docstring)."""

    def __init__(self, cap: EarthCap, face: FaceShader, opt: Any, height: int, width: int,
                 spectral: SpectralSampling | None) -> None:
        if not isinstance(cap, EarthCap):
            raise LeopolError("earthshine must be an EarthCap (orbit.earthshine.earth_cap)")
        self.cap, self.face, self.opt, self.spectral = cap, face, opt, spectral
        cos_v = np.einsum("ij,ij->i", face.normals, face.k_v)
        rows = len(face.normals)
        seen = np.append(cos_v > 0, False)
        self._code = np.where(seen[face.code_of], face.code_of, rows).astype(np.int32)
        self.table = np.zeros((rows + 1, 4), np.float32)
        self._done = np.zeros(rows + 1, bool)
        self._done[rows] = True
        self.S = np.zeros((height, width, 4), np.float32)
        lit = cap.weights > 0
        self.dirs, self.w = cap.directions[lit], cap.weights[lit]
        self.rays = 0
        self.skipped = False
        self.share_estimate = 0.0
        self.error_estimate = 0.0  # the cap quadrature's, m² sr⁻¹ per unit irradiance
        self.total_s0 = 0.0  # the target's unshadowed S0 (Sun + earthshine), same units
        self.nodes_choice = "as given"
        self._rng = np.random.default_rng(0)
        self._cum: dict[int, NDArray] = {}
        self._cum_total: dict[int, float] = {}

    # ------------------------------------------------------------------ rows
    def _row_stokes(self, rows: NDArray, cap: EarthCap, band: bool) -> NDArray:
        f, t = self.face, self.face.tables
        mi = f.material[rows]
        basis = f.camera.stokes_basis(f.k_v[rows])

        # each material with its own model, band-integrated in one call with ``band``
        return earthshine_stokes(cap, f.normals[rows], f.k_v[rows], options=f.pbrdf,
                                 out_basis=basis, material_index=mi, materials=t.scene.materials,
                                 spectral=self.spectral if band else None)

    def decide(self) -> None:
        """The cap's nodes and the automatic skip (module docstring)."""
        f = self.face
        tab = f.tables
        scene = tab.scene
        rows = len(f.normals)
        cos_v = np.einsum("ij,ij->i", f.normals, f.k_v)
        area = np.bincount(f.code_of[:-1], weights=scene.face_areas, minlength=rows)
        proj = area * np.clip(cos_v, 0.0, None)
        idx = np.flatnonzero(proj > 0)
        if not len(idx):
            self.skipped = self.opt.earthshine == "auto"
            return
        sun_rows = idx[f.candidate[idx]]
        sun = 0.0
        if len(sun_rows):
            mi = f.material[sun_rows]
            s = surface_stokes_unpolarized(
                f.k_s[sun_rows], f.k_v[sun_rows], f.normals[sun_rows], scene.materials, mi,
                options=f.pbrdf, spectral=self.spectral)[:, 0]
            sun = float(proj[sun_rows] @ (s * f.cos_i[sun_rows] * f.irradiance[sun_rows]))
        e_scale = float(f.irradiance.max())  # the layer is scaled by the Sun's irradiance
        a = proj[idx] * e_scale
        nodes = self.opt.earthshine_nodes
        fixed = nodes is not None or self.cap.nadir is None
        if fixed:
            if nodes is not None and self.cap.nadir is not None:
                self._use(self.cap.with_nodes(*nodes, with_error=True))
            nt, nph = (self.cap.n_theta, self.cap.n_phi)
            self.nodes_choice = ("set by the user" if nodes is not None else
                                 "as given (the cap has no geometry to choose from)")
            half = self.cap.coarse
        else:
            nt, nph = EARTH_START_NODES
            half = self.cap.with_nodes(max(2, nt // 2), max(2, nph // 2))
        h_rows = None if half is None else self._row_stokes(idx, half, band=True)
        if h_rows is not None:
            self.share_estimate = share_upper_bound(float(a @ h_rows[:, 0]), sun)
            if self.opt.earthshine == "auto" and \
                    self.share_estimate < self.opt.earthshine_tolerance:
                self.skipped = True
                self.total_s0 = sun + float(a @ h_rows[:, 0])
                if not fixed:
                    self._use(half)
                    self.nodes_choice = (f"auto: skipped by the half rule of the start "
                                         f"({half.n_theta} x {half.n_phi})")
                return
        if not fixed:
            self._use(self.cap.with_nodes(nt, nph))
        q_rows = self._row_stokes(idx, self.cap, band=True)
        est = 0.0 if h_rows is None else float(cap_error(a, q_rows, h_rows).sum())
        target = self.opt.earthshine_error
        while not fixed and 2 * nt <= MAX_EARTH_N_THETA and \
                est > target * (sun + float(a @ q_rows[:, 0])):
            nt, nph = 2 * nt, 2 * nph
            self._use(self.cap.with_nodes(nt, nph))
            h_rows, q_rows = q_rows, self._row_stokes(idx, self.cap, band=True)
            est = float(cap_error(a, q_rows, h_rows).sum())
        self.total_s0 = sun + float(a @ q_rows[:, 0])
        self.error_estimate = est
        if h_rows is None:
            self.share_estimate = share_upper_bound(float(a @ q_rows[:, 0]), sun)
        if not fixed:
            ok = est <= target * self.total_s0
            self.nodes_choice = (
                f"auto: {nt} x {nph}, the fewest from {EARTH_START_NODES[0]} x "
                f"{EARTH_START_NODES[1]} (doubling) whose estimated error (sum over faces of "
                f"area x |rule - half rule|) is within {target:g} of the target's S0"
                + ("" if ok else f" (not reached at the largest, {nt} x {nph})"))
        self.table[idx] = q_rows
        self._done[idx] = True

    def _use(self, cap: EarthCap) -> None:
        """Make ``cap`` the layer's (its nodes for the shadow rays too)."""
        self.cap = cap
        lit = cap.weights > 0
        self.dirs, self.w = cap.directions[lit], cap.weights[lit]
        self._cum.clear()
        self._cum_total.clear()

    def evaluate(self, codes: NDArray) -> None:
        """Fill the table rows of ``codes`` not yet evaluated."""
        want = np.zeros(len(self.table), bool)
        want[codes] = True
        rows = np.flatnonzero(want & ~self._done)
        if len(rows):
            self.table[rows] = self._row_stokes(rows, self.cap, band=True)
            self._done[rows] = True

    # ------------------------------------------------------------------ samples
    def samples(self, tri: NDArray, surface_points: Any, occluded: Any) -> EarthSamples:
        """Codes and (with shadows) unblocked fractions of one batch's samples: ``tri`` the
        hit triangles; ``surface_points(idx)`` points just off the surfaces of rays idx;
        ``occluded(points, dirs, t_max)`` the shadow-ray test."""
        codes = np.take(self._code, tri)
        if not self.opt.shadows:
            return EarthSamples(codes, None)
        dark = len(self.table) - 1
        idx = np.flatnonzero(codes != dark)
        vis = np.zeros(len(codes), np.float32)
        if not len(idx) or not len(self.dirs):  # nothing lit, or no sunlit Earth to see
            return EarthSamples(codes, vis)
        q = int(self.opt.earthshine_rays)
        rows = codes[idx]
        uniq, inv = np.unique(rows, return_inverse=True)
        cum = np.stack([self._cumulative(int(r)) for r in uniq])  # (U, J)
        rr = np.repeat(inv, q)
        j = draw_nodes(cum, rr, self._rng.random(len(rr)))
        pts = np.repeat(surface_points(idx), q, axis=0)
        blocked = occluded(pts, self.dirs[j], np.inf)
        self.rays += len(pts)
        ok = (~blocked).reshape(-1, q).mean(axis=1, dtype=np.float64)
        no_light = np.array([self._cum_total[int(r)] <= 0 for r in uniq])[inv]
        vis[idx] = np.where(no_light, 0.0, ok)
        return EarthSamples(codes, vis)

    def _cumulative(self, row: int) -> NDArray:
        if row not in self._cum:
            cum, tot = direction_cdf(self.face.normals[row][None], self.dirs, self.w)
            self._cum_total[row] = float(tot[0])
            self._cum[row] = cum[0]
        return self._cum[row]

    def pixel_values(self, es: EarthSamples, p: int) -> NDArray[np.float32]:
        """(P, 4) pixel means of P pixels' samples."""
        v = self.table[es.codes].astype(np.float64)
        if es.vis is not None:
            v *= es.vis[:, None]
        v = v.reshape(p, -1, 4)
        return v.mean(axis=1).astype(np.float32)

    def write(self, rows: NDArray, cols: NDArray, values: NDArray) -> None:
        self.S.reshape(-1, 4)[rows * self.S.shape[1] + cols] = values

    def describe(self) -> dict:
        return {**self.cap.describe(), "mode": self.opt.earthshine,
                "tolerance": self.opt.earthshine_tolerance,
                "error_target": self.opt.earthshine_error,
                "nodes_choice": self.nodes_choice,
                "quadrature_error_estimate": self.error_estimate,
                "quadrature_error_of_total_s0": (self.error_estimate / self.total_s0
                                                 if self.total_s0 > 0 else 0.0),
                "share_estimate": self.share_estimate, "skipped": self.skipped,
                "shadow_rays_per_sample": self.opt.earthshine_rays if self.opt.shadows else 0,
                "rays": self.rays,
                "choice": ("computed" if not self.skipped else
                           f"auto: skipped, estimated share of S0 {self.share_estimate:.3g} "
                           f"< tolerance {self.opt.earthshine_tolerance:g}")}
