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
#: where more, the next round casts what the share found needs (:meth:`ShadowRays.next_round`;
#: a plan for half blocked would cast 16 times as many in every epoch's first round).
FIRST_ROUND_BLOCKED = 0.5 - math.sqrt(0.25 - 1.0 / 64.0)
#: The rounds after the first cast what the blocked share estimated so far needs times this
#: (the share is uncertain: a round short of the target costs another round). Against rounds
#: doubling the rays, bench_spectral's generated satellite casts 6120 rays in at most 2
#: rounds instead of 7623 in up to 5.
ROUND_MARGIN = 1.25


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
    little less than they spread); rounds accumulate (:meth:`pick` and
    :func:`cast_round`, then :meth:`record` of what the ray cast found). A ray drawn for a
    group that no node of the cap lights is not cast (counted unblocked: that share stays
    unshadowed)."""

    def __init__(self, cap: es.EarthCap, g_normals: NDArray, g_stokes: NDArray,
                 x: EarthFaces, width: int | None = None) -> None:
        """Without samples: :func:`shadow_rays` gives a block's epochs theirs."""
        lit = cap.weights > 0
        self.dirs, self.w = cap.directions[lit], cap.weights[lit]
        j_count, width = len(self.w), max(len(self.w), width or 0)
        self.dirs_wide = np.zeros((width, 3))  # the nodes and weights padded to the width
        self.w_wide = np.zeros(width)  # (weight 0: the distributions' rows end in 1s)
        self.dirs_wide[:j_count], self.w_wide[:j_count] = self.dirs, self.w
        self.g_normals, self.caster, self.points = g_normals, x.caster, x.points
        self.gen = x.rng if x.rng is not None else np.random.default_rng(0)
        g_count = len(g_stokes)
        self.g_blocked = np.zeros(g_count)  # blocked rays per group
        self.g_stokes = g_stokes
        self.rays = self.rounds = self.units = self.cast_rays = 0
        # the groups' direction distributions, filled as rays need them (rows as wide as the
        # block's widest cap, the tail 1: the rows of a block's epochs are one table), and
        # their totals
        self.cdf = np.empty((g_count, width))
        self.has_cdf = np.zeros(g_count, bool)
        self.lights = np.zeros(g_count)
        self.total = 0.0

    def _samples(self, seen: NDArray, first: NDArray, n_seen: NDArray, group: NDArray,
                 impact: NDArray) -> None:
        """The faces that can cast, laid end to end group by group, each standing for its
        seen samples (``n_seen`` of them, the ``first`` one's rank among the epoch's ``seen``
        sample indices) in equal parts of its unshadowed S0 ``impact`` (> 0)."""
        self.units = int(n_seen.sum())  # the samples that can cast
        if self.units:
            self.seen, self.first, self.n_seen, self.group = seen, first, n_seen, group
            self.impact = impact
            self.cum = np.cumsum(impact)
            self.total = float(self.cum[-1])  # E

    def next_round(self, budget: float, limit: int) -> int:
        """The rays of the next round. The first: what a standard error of ``budget`` needs if
        :data:`FIRST_ROUND_BLOCKED` of the earthshine is blocked, at least
        :data:`MIN_SHADOW_RAYS` (or one per sample, if fewer); the next: what it needs at the
        blocked share estimated so far (as :meth:`std_error` pulls it), times
        :data:`ROUND_MARGIN`, less the rays cast, at least a quarter of those; at most the
        ``limit`` less the rays cast (all of them at once when ``budget`` is 0)."""
        left = limit - self.rays
        if budget <= 0:
            return left
        if not self.rays:
            q = FIRST_ROUND_BLOCKED
            need = q * (1.0 - q) * (self.total / budget) ** 2
            return int(min(left, max(min(MIN_SHADOW_RAYS, self.units), math.ceil(need))))
        q = self._pulled_share()
        need = ROUND_MARGIN * q * (1.0 - q) * (self.total / budget) ** 2
        return int(min(left, max(math.ceil(need) - self.rays, math.ceil(self.rays / 4))))

    def pick(self, count: int) -> tuple[NDArray, NDArray, NDArray] | None:
        """Draw a round of ``count`` rays (:func:`cast_round` casts them) from this epoch's
        random stream: the sample of each — a systematic sample of the samples laid end to
        end (a face's seen samples in its part of the line, in order) — its group, and the
        uniform variate (R,) that picks its direction; None when no sample can cast (the
        round still counts, so the rounds always end)."""
        self.rounds += 1
        if not self.units or count <= 0:
            return None
        u = (np.arange(count) + self.gen.random()) * (self.total / count)
        f = np.minimum(np.searchsorted(self.cum, u, side="right"), len(self.cum) - 1)
        n = self.n_seen[f]
        at = (u - (self.cum[f] - self.impact[f])) / self.impact[f]  # within the face, [0, 1)
        j = np.minimum((np.clip(at, 0.0, 1.0) * n).astype(np.int64), n - 1)
        self.rays += count
        return self.seen[self.first[f] + j], self.group[f], self.gen.random(count)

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
        q = self._pulled_share()
        return self.total * math.sqrt(q * (1.0 - q) / self.rays)

    def _pulled_share(self) -> float:
        return (float(self.g_blocked.sum()) + 0.5) / (self.rays + 1.0)

    def estimate(self) -> tuple[NDArray, float]:
        """The blocked Stokes vector (4,) and :meth:`std_error`."""
        if not self.rays:
            return np.zeros(4), 0.0
        hit = np.flatnonzero(self.g_blocked)  # groups with blocked rays (their S0 > 0)
        s_g = self.g_stokes[hit] / self.g_stokes[hit, :1]  # Stokes over S0
        return self.total / self.rays * (self.g_blocked[hit] @ s_g), self.std_error()


def cast_round(shadows: list[ShadowRays], counts: list[int]) -> None:
    """One round of ``counts[i]`` rays for each of ``shadows``: drawn epoch by epoch
    (:meth:`ShadowRays.pick`, each from its own random stream), their directions from the
    groups' distributions in one search for the round, cast together, one ray cast per
    caster (the epochs of one pose share it), recorded (:meth:`ShadowRays.record`): the
    numbers of a round of each epoch alone. A ray drawn for a group that no node of the cap
    lights is not cast."""
    picks = [(sh, p) for sh, p in ((sh, sh.pick(c))
                                   for sh, c in zip(shadows, counts, strict=True))
             if p is not None]
    if not picks:
        return
    base = np.cumsum([0] + [len(sh.g_stokes) for sh, _ in picks])
    g_of = [gi for _, (_, gi, _) in picks]
    g = np.concatenate([gi + b for gi, b in zip(g_of, base, strict=False)])
    present = np.bincount(g, minlength=int(base[-1])) > 0
    rank = np.cumsum(present) - 1  # each used group's row of the round's table
    used = [np.flatnonzero(present[b0:b1]) for b0, b1 in zip(base[:-1], base[1:], strict=True)]
    _fill_cdf([sh for sh, _ in picks], used)
    tables = [sh.cdf[u] for (sh, _), u in zip(picks, used, strict=True)]
    width = max(t.shape[1] for t in tables)
    if any(t.shape[1] != width for t in tables):  # epochs of blocks of other widths
        tables = [np.pad(t, ((0, 0), (0, width - t.shape[1])), constant_values=1.0)
                  for t in tables]
    node = es.draw_nodes(np.concatenate(tables), rank[g],
                         np.concatenate([v for _, (_, _, v) in picks]))
    by_caster: dict[int, list[tuple[ShadowRays, NDArray, NDArray, NDArray]]] = {}
    end = 0
    for sh, (k, gi, _) in picks:
        j = node[end:end + len(k)]
        end += len(k)
        cast = np.flatnonzero(sh.lights[gi] > 0)
        by_caster.setdefault(id(sh.caster), []).append((sh, sh.points[k[cast]],
                                                        sh.dirs[j[cast]], gi[cast]))
    for members in by_caster.values():
        hit = members[0][0].caster.any_hit(np.concatenate([o for _, o, _, _ in members]),
                                            np.concatenate([d for _, _, d, _ in members]))
        end = 0
        for sh, o, _, gi in members:
            sh.record(gi, hit[end:end + len(o)])
            end += len(o)


#: The rows of direction distributions :func:`_fill_cdf` evaluates at once, times their width.
CDF_CHUNK = 1 << 16


def _fill_cdf(shadows: list[ShadowRays], used: list[NDArray]) -> None:
    """The direction distributions of the groups ``used[i]`` of ``shadows[i]`` not computed
    yet (each once per epoch), all the epochs' in one evaluation (chunks of
    :data:`CDF_CHUNK` entries), each with its own cap."""
    new = [u[~sh.has_cdf[u]] for sh, u in zip(shadows, used, strict=True)]
    sizes = np.array([len(n) for n in new])
    if not sizes.sum():
        return
    live = np.flatnonzero(sizes)
    width = shadows[live[0]].cdf.shape[1]
    normals = np.concatenate([shadows[i].g_normals[new[i]] for i in live])
    epoch = np.repeat(np.arange(len(live)), sizes[live])
    dirs = np.stack([shadows[i].dirs_wide for i in live])
    w = np.stack([shadows[i].w_wide for i in live])
    cum, total = np.empty((len(normals), width)), np.empty(len(normals))
    step = max(1, CDF_CHUNK // width)
    for a in range(0, len(normals), step):
        b = min(a + step, len(normals))
        cum[a:b], total[a:b] = es.direction_cdf(normals[a:b], dirs[epoch[a:b]], w[epoch[a:b]])
    end = 0
    for i in live:
        sh, rows = shadows[i], new[i]
        sh.cdf[rows], sh.lights[rows] = cum[end:end + len(rows)], total[end:end + len(rows)]
        sh.has_cdf[rows] = True
        end += len(rows)


def shadow_rays(caps: list[es.EarthCap], g_normals: list[NDArray], g_stokes: list[NDArray],
                groups: list[NDArray], xs: list[EarthFaces]) -> list[ShadowRays]:
    """The :class:`ShadowRays` of a block's epochs: each epoch's cap, its groups' unit normals
    (G, 3) and unshadowed Stokes vectors (G, 4), each visible face's group (F,), its
    :class:`~.sources.EarthFaces`. The samples that can cast are the seen samples of the
    visible faces, each with the unshadowed S0 of its face's share (projected visible area
    over its seen samples × its group's S0 per unit area): laid out face by face (a face's
    seen samples in order), the faces group by group (in the order of their samples), those
    of S0 > 0 — the faces of all the epochs ordered in one sort."""
    width = max((int(np.count_nonzero(c.weights > 0)) for c in caps), default=0)
    out = [ShadowRays(c, n, st, x, width)
           for c, n, st, x in zip(caps, g_normals, g_stokes, xs, strict=True)]
    live = [i for i, sh in enumerate(out) if len(sh.w) and len(xs[i].faces)]
    if not live:
        return out
    seen = [np.flatnonzero(xs[i].seen) for i in live]  # each epoch's seen samples
    first = [np.searchsorted(s, xs[i].first) for s, i in zip(seen, live, strict=True)]
    n_seen = np.concatenate([np.searchsorted(s, xs[i].first + xs[i].count) - f
                             for s, f, i in zip(seen, first, live, strict=True)])
    first = np.concatenate(first)
    g_base = np.cumsum([0] + [len(g_stokes[i]) for i in live])
    g = np.concatenate([groups[i] + b for i, b in zip(live, g_base, strict=False)])
    impact = (np.concatenate([xs[i].weight for i in live])
              * np.concatenate([g_stokes[i][:, 0] for i in live])[g])
    keep = np.flatnonzero((impact > 0) & (n_seen > 0))
    # by epoch and group (the epoch's groups offset), then by the faces' first samples
    order = keep[np.lexsort((np.concatenate([xs[i].first for i in live])[keep], g[keep]))]
    g_sorted = g[order]
    ends = np.searchsorted(g_sorted, g_base)
    for e, i in enumerate(live):
        part = order[ends[e]:ends[e + 1]]
        out[i]._samples(seen[e], first[part], n_seen[part], g_sorted[ends[e]:ends[e + 1]]
                        - g_base[e], impact[part])
    return out
