"""Shadow rays toward the Earth cap of a light curve's epochs (:mod:`.sources`' earthshine
stage): which face samples they start from, which cap nodes they go to, and the blocked Stokes
vector and its standard error they give (:class:`ShadowRays`, one per epoch, over the tables
of its block, :class:`_Block`, built by :func:`shadow_rays`); a round of a block's epochs
drawn each from its own random stream and evaluated together, one ray cast per caster
(:func:`cast_round`)."""

from __future__ import annotations

import math
from collections.abc import Sequence
from typing import TYPE_CHECKING, Any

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
#: doubling the rays, bench_spectral's generated satellite (64 px) casts 6288 rays, in two
#: rounds but for 2 of its 20 epochs (three), instead of 7623 in up to 5.
ROUND_MARGIN = 1.25


class ShadowRays:
    """Shadow rays toward the Earth cap from one epoch's visible face samples, each ray drawn
    in proportion to what it can take away: a sample with the probability of its share of
    the unshadowed earthshine S0 (its face's projected visible area over the face's seen
    samples × its group's S0 per unit area, ``g_stokes`` (G, 4): :func:`shadow_rays`), a
    direction with that of the cap node's irradiance on the group (the cap's weights × the
    cosine). An estimate of the
    blocked Stokes vector is then ``E / M Σ_rays blocked · s_g`` (E the unshadowed S0 of the
    samples that can cast, M the rays, s_g the group's Stokes over its S0): unbiased, 0 where
    nothing is blocked (no noise on the unshadowed S1..S3), with the standard error of a
    binomial share of E. The samples of a round are a systematic sample of the samples laid
    end to end group by group (one random offset: every group gets its share of the rays to
    within one; the error is that of independent draws, which such a stratified sample does
    not exceed unless the blocking repeats with the sampling period), directions independent
    (tested against the spread over seeds: 1.00× with a fixed count; 0.85× over 32 seeds,
    0.93× over 160, where the rounds stop on it at the first round's error, the runs that
    stop early reporting a little less than they spread); rounds accumulate
    (:func:`cast_round`). A ray drawn for a group that no node of the cap lights is not
    cast (counted unblocked: that share stays unshadowed). The samples are laid out face
    by face, each visible face standing for its seen samples in equal parts of its S0 (a
    face's samples in order, the faces of a group in the order of their indices)."""

    def __init__(self, block: _Block, index: int, cap: es.EarthCap, g_stokes: NDArray,
                 x: EarthFaces) -> None:
        lit = cap.weights > 0
        self.block, self.index = block, index  # the block's tables, this epoch's rows
        self.dirs = cap.directions[lit]
        self.caster, self.points = x.caster, x.points
        self.gen = x.rng if x.rng is not None else np.random.default_rng(0)
        self.g_stokes = g_stokes
        self.g_blocked = block.g_blocked[block.g_base[index]:block.g_base[index + 1]]  # a view
        self.rays = self.rounds = self.units = self.cast_rays = 0
        self.total = 0.0  # E
        self.cum = np.zeros(0)  # the faces' running S0, laid end to end (a view)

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


class _Block:
    """The tables a block's :class:`ShadowRays` share (rows: the epochs' groups laid end to
    end, ``g_base`` where each epoch's start; its faces likewise, ``f_base``): the groups'
    unit normals, blocked rays, direction distributions over their epoch's cap nodes
    (filled as rays need them, rows as wide as the widest cap, the tail 1) and totals; each
    epoch's cap nodes and weights padded to that width (weight 0); the faces that can cast
    laid out group by group: their running S0 within their epoch, S0, seen samples, the
    rank of the first among ``seen`` (the epochs' seen sample indices laid end to end), their
    group's row."""

    def __init__(self, caps: list[es.EarthCap], g_normals: list[NDArray]) -> None:
        lit = [c.weights > 0 for c in caps]
        self.width = max([int(np.count_nonzero(m)) for m in lit] + [1])
        self.g_base = np.cumsum([0] + [len(n) for n in g_normals])
        self.g_normals = (np.concatenate(g_normals) if g_normals else np.zeros((0, 3)))
        g_count = int(self.g_base[-1])
        self.g_blocked = np.zeros(g_count)
        # the distributions computed so far, one row each (only groups that rays were drawn
        # for: a dense table would be G × width, and rows written across it fault in a
        # (huge) page each), and each group's row (-1: none yet)
        self.cdf = np.zeros((0, self.width))
        self.cdf_row = np.full(g_count, -1, np.int64)
        self.lights = np.zeros(g_count)
        self.dirs = np.zeros((len(caps), self.width, 3))
        self.w = np.zeros((len(caps), self.width))
        for e, (c, m) in enumerate(zip(caps, lit, strict=True)):
            j = int(np.count_nonzero(m))
            self.dirs[e, :j], self.w[e, :j] = c.directions[m], c.weights[m]
        self.f_base = np.zeros(len(caps) + 1, np.int64)
        self.f_cum = self.f_s0 = np.zeros(0)
        self.f_n = self.f_first = self.f_group = np.zeros(0, np.int64)
        self.seen = np.zeros(0, np.int64)


def shadow_rays(caps: list[es.EarthCap], g_normals: list[NDArray], g_stokes: list[NDArray],
                groups: list[NDArray], xs: list[EarthFaces]) -> list[ShadowRays]:
    """The :class:`ShadowRays` of a block's epochs: each epoch's cap, its groups' unit normals
    (G, 3) and unshadowed Stokes vectors (G, 4), each visible face's group (F,), its
    :class:`~.sources.EarthFaces`. The samples that can cast are the seen samples of the
    visible faces, each with the unshadowed S0 of its face's share (projected visible area
    over its seen samples × its group's S0 per unit area): laid out face by face (a face's
    seen samples in order), the faces group by group (in the order of their indices), those
    of S0 > 0 — the faces of all the epochs ordered in one sort."""
    block = _Block(caps, g_normals)
    out = [ShadowRays(block, e, c, st, x)
           for e, (c, st, x) in enumerate(zip(caps, g_stokes, xs, strict=True))]
    live = [i for i, sh in enumerate(out) if len(sh.dirs) and len(xs[i].faces)]
    if not live:
        return out
    seen = [np.flatnonzero(xs[i].seen) for i in live]  # each epoch's seen samples
    s_base = np.cumsum([0] + [len(s) for s in seen])
    # each face's first seen sample: its rank among the block's seen samples
    first = np.concatenate([np.searchsorted(s, xs[i].first) + b
                            for s, i, b in zip(seen, live, s_base, strict=False)])
    n_seen = np.concatenate([xs[i].n_seen for i in live])
    g = np.concatenate([groups[i] + block.g_base[i] for i in live])
    s0 = np.concatenate([st[:, 0] for st in g_stokes])  # every group of the block
    impact = np.concatenate([xs[i].weight for i in live]) * s0[g]
    keep = np.flatnonzero((impact > 0) & (n_seen > 0))
    order = keep[np.argsort(g[keep], kind="stable")]  # by epoch and group (the groups' rows)
    block.f_group, block.f_n, block.f_first = g[order], n_seen[order], first[order]
    block.f_s0 = impact[order]
    block.seen = np.concatenate(seen)
    ends = np.searchsorted(block.f_group, block.g_base)  # each epoch's faces
    block.f_base = ends
    block.f_cum = np.empty(len(order))
    for i in live:
        a, b = ends[i], ends[i + 1]
        sh = out[i]
        sh.units = int(block.f_n[a:b].sum())  # the samples that can cast
        if sh.units:
            sh.cum = block.f_cum[a:b]
            np.cumsum(block.f_s0[a:b], out=sh.cum)
            sh.total = float(sh.cum[-1])
    return out


def cast_round(shadows: list[ShadowRays], counts: list[int]) -> None:
    """One round of ``counts[i]`` rays for each of ``shadows`` (of one block): drawn epoch by
    epoch, each from its own random stream — a systematic sample of its samples laid end to
    end (one offset) and a uniform variate per ray for its direction — then evaluated for
    the whole round: the samples, the directions from the groups' distributions (each
    computed once per epoch) in one search, the rays cast with one ray cast per caster (the
    epochs of one pose share it), the blocked rays counted per group: the numbers of a round
    of each epoch alone. A ray drawn for a group that no node of the cap lights is not
    cast. The round counts for every epoch, even one with nothing to cast (so the rounds
    always end)."""
    live, offsets, variates = [], [], []
    for sh, c in zip(shadows, counts, strict=True):
        sh.rounds += 1
        if sh.units and c > 0:
            live.append((sh, int(c)))
            offsets.append(sh.gen.random())
            variates.append(sh.gen.random(int(c)))
            sh.rays += int(c)
    if not live:
        return
    block = live[0][0].block
    sizes = np.array([c for _, c in live])
    starts = np.cumsum(sizes) - sizes
    ep = np.repeat(np.arange(len(live)), sizes)
    step = np.array([sh.total / c for sh, c in live])
    u = (np.arange(int(sizes.sum())) - starts[ep] + np.repeat(offsets, sizes)) * step[ep]
    f = np.concatenate([np.minimum(np.searchsorted(sh.cum, u[a:a + c], side="right"),
                                   len(sh.cum) - 1) + block.f_base[sh.index]
                        for (sh, c), a in zip(live, starts, strict=True)])
    n = block.f_n[f]
    at = (u - (block.f_cum[f] - block.f_s0[f])) / block.f_s0[f]  # within the face, [0, 1)
    j = np.minimum((np.clip(at, 0.0, 1.0) * n).astype(np.int64), n - 1)
    sample = block.seen[block.f_first[f] + j]
    g = block.f_group[f]
    # the directions: the distributions of the groups drawn (computed once per epoch)
    present = np.bincount(g, minlength=len(block.lights)) > 0
    used = np.flatnonzero(present)
    _fill_cdf(block, used)
    rank = np.cumsum(present) - 1
    node = es.draw_nodes(block.cdf[block.cdf_row[used]], rank[g], np.concatenate(variates))
    cast = np.flatnonzero(block.lights[g] > 0)
    cuts = np.searchsorted(cast, np.append(starts, len(u)))
    for pose in by_caster([sh for sh, _ in live]):
        members = [(live[e][0], cast[cuts[e]:cuts[e + 1]]) for e in pose]
        rays = np.concatenate([r for _, r in members])
        origins = np.concatenate([sh.points[sample[r]] for sh, r in members])
        e_of = np.array([sh.index for sh, _ in members]).repeat([len(r) for _, r in members])
        hit = members[0][0].caster.any_hit(origins, block.dirs[e_of, node[rays]])
        block.g_blocked += np.bincount(g[rays], weights=hit, minlength=len(block.g_blocked))
        for sh, r in members:
            sh.cast_rays += len(r)


def by_caster(items: Sequence[Any]) -> list[list[int]]:
    """The indices of ``items`` (each with a ``caster``: an epoch's pose) grouped by caster,
    in order of first appearance."""
    out: dict[int, list[int]] = {}
    for i, item in enumerate(items):
        out.setdefault(id(item.caster), []).append(i)
    return list(out.values())


#: The rows of direction distributions :func:`_fill_cdf` evaluates at once, times their width.
CDF_CHUNK = 1 << 16


def _fill_cdf(block: _Block, used: NDArray) -> None:
    """The direction distributions of the groups ``used`` (rows of the block's tables) not
    computed yet, in one evaluation (chunks of :data:`CDF_CHUNK` entries), each over its
    epoch's cap, appended to the block's."""
    new = used[block.cdf_row[used] < 0]
    if not len(new):
        return
    epoch = np.searchsorted(block.g_base, new, side="right") - 1
    cum = np.empty((len(new), block.width))
    step = max(1, CDF_CHUNK // block.width)
    for a in range(0, len(new), step):
        rows, e = new[a:a + step], epoch[a:a + step]
        cum[a:a + step], block.lights[rows] = es.direction_cdf(block.g_normals[rows],
                                                               block.dirs[e], block.w[e])
    block.cdf_row[new] = len(block.cdf) + np.arange(len(new))
    block.cdf = np.concatenate([block.cdf, cum]) if len(block.cdf) else cum
