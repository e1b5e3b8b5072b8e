"""Shadow rays toward the Earth cap of one light-curve epoch (:mod:`.sources`' earthshine
stage): which face samples they start from, which cap nodes they go to, and the blocked Stokes
vector and its standard error they give (:class:`ShadowRays`); a round of a block's epochs
cast together, one ray cast per caster (:func:`cast_round`)."""

from __future__ import annotations

import math
from typing import TYPE_CHECKING

import numpy as np
from numpy.typing import NDArray

from ..orbit import earthshine as es

if TYPE_CHECKING:
    from .sources import EarthFaces


#: The fewest shadow rays toward the Earth of an epoch's first round (:class:`ShadowRays`).
MIN_SHADOW_RAYS = 64
#: The blocked share of the earthshine the first round of shadow rays is planned for (its
#: binomial variance q(1 − q) = 1/64): where less is blocked one round meets the target,
#: where more, rounds double the rays (a plan for half blocked would cast 16 times as many
#: in the first round: bench_spectral's generated satellite cast 7623 rays instead of 10215
#: with a first round of a quarter of that).
FIRST_ROUND_BLOCKED = 0.5 - math.sqrt(0.25 - 1.0 / 64.0)


class ShadowRays:
    """Shadow rays toward the Earth cap from one epoch's visible face samples, each ray drawn
    in proportion to what it can take away: a sample with the probability of its share of
    the unshadowed earthshine S0 (its face's projected visible area over the face's samples
    × its group's S0 per unit area, ``g_stokes`` (G, 4) of the groups of unit ``g_normals``
    (G, 3); ``group`` (F,) of the visible faces of ``x``), a direction with that of the cap
    node's irradiance on the group (the cap's weights × the cosine). An estimate of the
    blocked Stokes vector is then ``E / M Σ_rays blocked · s_g`` (E the unshadowed S0 of the
    samples that can cast, M the rays, s_g the group's Stokes over its S0): unbiased, 0 where
    nothing is blocked (no noise on the unshadowed S1..S3), with the standard error of a
    binomial share of E. The samples of a round are a systematic sample of the samples laid
    end to end group by group (one random offset: every group gets its share of the rays to
    within one; the error is that of independent draws, which such a stratified sample does
    not exceed unless the blocking repeats with the sampling period), directions independent
    (tested against the spread over seeds: 1.00× with a fixed count; 0.85–0.87× where the
    rounds stop on it at the first round's error, the runs that stop early reporting a
    little less than they spread); rounds accumulate (:meth:`draw`, then
    :meth:`record` of what the ray cast found). A ray drawn for a group that no node of the
    cap lights is not cast (counted unblocked: that share stays unshadowed)."""

    def __init__(self, cap: es.EarthCap, g_normals: NDArray, g_stokes: NDArray,
                 group: NDArray, x: EarthFaces) -> None:
        lit = cap.weights > 0
        self.dirs, self.w = cap.directions[lit], cap.weights[lit]
        self.g_normals, self.caster = g_normals, x.caster
        self.gen = x.rng if x.rng is not None else np.random.default_rng(0)
        g_count = len(g_stokes)
        self.g_blocked = np.zeros(g_count)  # blocked rays per group
        self.g_stokes = g_stokes
        self.rays = self.rounds = self.units = self.cast_rays = 0
        self.cdf = np.empty((g_count, len(self.w)))  # the groups' direction distributions,
        self.has_cdf = np.zeros(g_count, bool)  # filled as rays need them, and their totals
        self.lights = np.zeros(g_count)
        self.total = 0.0
        if not len(self.w) or not len(x.faces):
            return
        # the seen samples of the visible faces (``faces`` sorted: a search, not a table)
        sel = np.flatnonzero(x.seen)
        rows = np.minimum(np.searchsorted(x.faces, x.face[sel]), len(x.faces) - 1)
        visible = x.faces[rows] == x.face[sel]
        sel, rows = sel[visible], rows[visible]  # each sample's face row
        n_seen = np.bincount(rows, minlength=len(x.faces))
        g = group[rows]
        impact = x.weight[rows] / n_seen[rows] * g_stokes[g, 0]
        keep = np.flatnonzero(impact > 0)
        small = g_count < 1 << 15  # a stable sort of 16-bit keys is a radix sort
        order = keep[np.argsort(g[keep].astype(np.int16) if small else g[keep], kind="stable")]
        self.units = len(order)  # the samples laid end to end, group by group
        if not self.units:
            return
        self.points, self.sample, self.group = x.points, sel[order], g[order]
        self.cum = np.cumsum(impact[order])
        self.total = float(self.cum[-1])  # E

    def first_round(self, budget: float, limit: int) -> int:
        """The rays of the first round: what a standard error of ``budget`` needs if
        :data:`FIRST_ROUND_BLOCKED` of the earthshine is blocked, at least
        :data:`MIN_SHADOW_RAYS` (or one per sample, if fewer), at most ``limit`` (all of
        them when ``budget`` is 0); the rounds after it double the rays until the estimate
        meets the target."""
        if budget <= 0:
            return limit
        q = FIRST_ROUND_BLOCKED
        need = q * (1.0 - q) * (self.total / budget) ** 2
        return int(min(limit, max(min(MIN_SHADOW_RAYS, self.units), math.ceil(need))))

    def draw(self, count: int) -> tuple[NDArray, NDArray, NDArray] | None:
        """Draw a round of ``count`` rays (:func:`cast_round` casts them): the origins and
        directions of those to cast and their groups (a ray drawn for a group that no node
        of the cap lights is not cast); None when no sample can cast (the round still
        counts, so the rounds always end)."""
        self.rounds += 1
        if not self.units or count <= 0:
            return None
        u = (np.arange(count) + self.gen.random()) * (self.total / count)
        k = np.minimum(np.searchsorted(self.cum, u, side="right"), self.units - 1)
        g = self.group[k]
        used, row = np.unique(g, return_inverse=True)
        new = used[~self.has_cdf[used]]  # each group's direction distribution once per epoch
        if len(new):
            self.cdf[new], self.lights[new] = es.direction_cdf(self.g_normals[new], self.dirs,
                                                               self.w)
            self.has_cdf[new] = True
        j = es.draw_nodes(self.cdf[used], row.reshape(-1), self.gen.random(count))
        cast = np.flatnonzero(self.lights[g] > 0)
        self.rays += count
        return self.points[self.sample[k[cast]]], self.dirs[j[cast]], g[cast]

    def record(self, groups: NDArray, blocked: NDArray) -> None:
        """The outcome of the round's rays that were cast: their groups and which were
        blocked (the rays not cast count as unblocked)."""
        self.g_blocked += np.bincount(groups, weights=blocked, minlength=len(self.g_blocked))
        self.cast_rays += len(groups)

    def done(self, budget: float, limit: int) -> bool:
        """Whether the rounds end: the standard error within ``budget`` (> 0) or ``limit``
        rays drawn."""
        return (budget > 0 and self.std_error() <= budget) or self.rays >= limit

    def std_error(self) -> float:
        """The standard error of the blocked S0: ``E √(q(1 − q)/M)`` with the blocked share q
        pulled toward ½ by half a ray each way ((b + ½)/(M + 1), Jeffreys-like: rays that all
        agree still leave an error, ~0.7 E/M); 0 before any ray."""
        if not self.rays:
            return 0.0
        q = (float(self.g_blocked.sum()) + 0.5) / (self.rays + 1.0)
        return self.total * math.sqrt(q * (1.0 - q) / self.rays)

    def estimate(self) -> tuple[NDArray, float]:
        """The blocked Stokes vector (4,) and :meth:`std_error`."""
        if not self.rays:
            return np.zeros(4), 0.0
        hit = np.flatnonzero(self.g_blocked)  # groups with blocked rays (their S0 > 0)
        s_g = self.g_stokes[hit] / self.g_stokes[hit, :1]  # Stokes over S0
        return self.total / self.rays * (self.g_blocked[hit] @ s_g), self.std_error()


def cast_round(shadows: list[ShadowRays], counts: list[int]) -> None:
    """One round of ``counts[i]`` rays for each of ``shadows``, drawn epoch by epoch
    (:meth:`ShadowRays.draw`) and cast together, one ray cast per caster (the epochs of one
    pose share it; :meth:`ShadowRays.record`): the numbers of a round of each epoch alone."""
    draws = [(sh, sh.draw(c)) for sh, c in zip(shadows, counts, strict=True)]
    by_caster: dict[int, list[tuple[ShadowRays, tuple[NDArray, NDArray, NDArray]]]] = {}
    for sh, d in draws:
        if d is not None:
            by_caster.setdefault(id(sh.caster), []).append((sh, d))
    for members in by_caster.values():
        hit = members[0][0].caster.any_hit(np.concatenate([o for _, (o, _, _) in members]),
                                            np.concatenate([d for _, (_, d, _) in members]))
        end = 0
        for sh, (o, _, g) in members:
            sh.record(g, hit[end:end + len(o)])
            end += len(o)
