"""The exact medoid update of K-medoids, computing few distance rows.

The medoid of a cluster is the member v minimising S(v) = sum_u d(v, u) over its members (ties
keep the current medoid, then go by position). `brute_medoid` sums every member's row;
`pruned_medoid` finds the same member, to the last bit, from few rows: pendant-tree domination
(`Pendants.dominated`), triangle-inequality bounds from landmark rows (agent/landmark_bounds.py),
bounds carried between iterations, a search on the 2-core for shortest-path metrics
(`core_medoid`, compiled in agent/medoid_kernels.py) and tangent planes of the convex distance
sum for the Euclidean one (`euclidean_medoid`, agent/graph_kernels.py); their contenders are
summed again exactly as `brute_medoid` sums them.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field

import numpy as np

from agent.distances import Distances, Pendants, Space
from agent.graph_kernels import euclidean_search
from agent.landmark_bounds import tighten_with_rows
from agent.medoid_kernels import core_pass

_BATCH = 8
_MAX_ANCHORS = 16
_LANDMARKS = 8  # landmark rows per cluster for the core medoid bounds
_MAX_DELTA = 4  # changed members worth one Dijkstra each to carry bounds over
_TIE_RTOL = 1e-9  # bounds come from other float sums: never prune a candidate that may tie
_TIE_ATOL = 1e-9


@dataclass
class Context:
    """What a partition method gets: the space, its row cache and the UAVs' M-node rows."""

    space: Space
    dist: Distances
    uav_cols: dict[int, int]  # UAV id -> row, sorted by UAV id
    mobile: np.ndarray  # bool per row: is an M node
    rank: np.ndarray  # per row: rank in lexicographic (x, y, z) order, the id-free tie-break
    medoid_update: Callable[[Context, np.ndarray, int], int]
    memo: dict[tuple[int, bytes], int] = field(default_factory=dict)
    carry: dict[int, tuple[np.ndarray, np.ndarray]] = field(default_factory=dict)
    landmarks: list[int] = field(default_factory=list)  # landmark rows so far, oldest first

    @property
    def pendants(self) -> Pendants | None:
        """Pendant trees of the graph, when the metric is its shortest-path metric."""
        if not getattr(self.dist.metric, "graph_metric", False):
            return None
        return self.space.pendants

    def member_mask(self, members: np.ndarray) -> np.ndarray:
        mask = np.zeros(len(self.space), dtype=bool)
        mask[members] = True
        return mask


def brute_medoid(ctx: Context, members: np.ndarray, current: int) -> int:
    """Every member's exact distance sum, same tie rule (small clusters; the tests' reference)."""
    sums = ctx.dist.rows(members)[:, members].sum(axis=1)
    return _best(members, sums, current, ctx.rank)[0]


def _best(cols: np.ndarray, sums: np.ndarray, current: int, rank: np.ndarray) -> tuple[int, float]:
    """(col, sum) of the smallest sum; ties keep `current`, then the smallest position rank."""
    target = sums.min()
    ties = cols[sums == target]
    if current in ties:
        return current, float(target)
    return int(ties[np.argmin(rank[ties])]), float(target)


def pruned_medoid(ctx: Context, members: np.ndarray, current: int) -> int:
    """Exact argmin over members v of S(v) = sum_u d(v, u), computing few rows.

    Members whose row is cached (earlier iterations, seeds) are summed exactly for free;
    pendant-tree members proven worse than their parent (`Pendants`) are dropped. The others
    get lower bounds: from any cached row a, S(v) >= sum_u |d(a, u) - d(a, v)| (triangle
    inequality), and the bounds of the previous iteration carried over exactly
    (`_carried_bound`). They are then evaluated exactly (batched Dijkstra) in increasing bound
    order, each new row tightening the others' bounds, until no bound is at or below the best
    exact sum. The result is the brute-force argmin, tie rule included (bounds get a small
    slack so a tie is never pruned).
    """
    key = (current, members.tobytes())
    if key in ctx.memo:
        return ctx.memo[key]
    if len(members) <= _BATCH:
        best = brute_medoid(ctx, members, current)
        ctx.memo[key] = best
        return best
    own = getattr(ctx.dist.metric, "medoid", None)
    if own is None and getattr(ctx.dist.metric, "straight_line", False):
        own = euclidean_medoid
    if own is None and ctx.pendants is not None:
        own = core_medoid
    if own is not None:
        best = ctx.memo[key] = own(ctx, members, current)
        return best
    ctx.dist.row(current)
    mask = ctx.member_mask(members)
    cached = np.fromiter(ctx.dist.cached_cols(), dtype=np.int64)
    known = cached[mask[cached]]
    others = cached[~mask[cached]]
    local = np.full(len(ctx.space), -1, dtype=np.int64)
    local[members] = np.arange(len(members))
    lower = np.zeros(len(members))  # what we learn, carried to the next iteration
    block = ctx.dist.rows(known)[:, members]
    sums = block.sum(axis=1)
    lower[local[known]] = sums
    cols_seen, sums_seen = [known], [sums]
    best, best_sum = _best(known, sums, current, ctx.rank)
    todo = np.ones(len(members), dtype=bool)
    todo[local[known]] = False
    pend = ctx.pendants
    if pend is not None:
        todo &= ~pend.dominated(mask, len(members))[members]
    cand = np.flatnonzero(todo)
    if len(cand):
        bound = np.zeros(len(cand))
        extra = ctx.dist.metric.median_lower_bound(ctx.space, members)
        if extra is not None:
            bound = np.maximum(bound, extra[cand])
        carried = _carried_bound(ctx, mask, members, members[cand], current)
        if carried is not None:
            bound = np.maximum(bound, carried)
        anchors = np.concatenate([known[-_MAX_ANCHORS:], others[: _MAX_ANCHORS // 4]])
        bound = tighten_with_rows(bound, ctx.dist.rows(anchors)[:, members], cand)
        while len(cand):
            limit = best_sum * (1.0 + _TIE_RTOL) + _TIE_ATOL
            keep = bound <= limit
            lower[cand[~keep]] = bound[~keep]
            cand, bound = cand[keep], bound[keep]
            if len(cand) == 0:
                break
            order = np.argsort(bound, kind="stable")
            take, rest = order[:_BATCH], order[_BATCH:]
            cols = members[cand[take]]
            block = ctx.dist.rows(cols)[:, members]
            sums = block.sum(axis=1)
            lower[cand[take]] = sums
            cols_seen.append(cols)
            sums_seen.append(sums)
            c, c_sum = _best(cols, sums, current, ctx.rank)
            if c_sum < best_sum:
                best, best_sum = c, c_sum
            cand, bound = cand[rest], bound[rest]
            if len(cand):
                bound = tighten_with_rows(bound, block, cand)
    best, _ = _best(np.concatenate(cols_seen), np.concatenate(sums_seen), current, ctx.rank)
    ctx.memo[key] = best
    lower_all = np.zeros(len(ctx.space))
    lower_all[members] = lower
    ctx.carry[best] = (mask, lower_all)
    return best


def _carried_bound(
    ctx: Context, mask: np.ndarray, members: np.ndarray, cand_cols: np.ndarray, current: int
) -> np.ndarray | None:
    """Bounds for S(v) carried from the update that produced `current`, or None.

    S_new(v) = S_prev(v) + sum_{u added} d(v, u) - sum_{u removed} d(v, u) holds exactly, so a
    lower bound of S_prev plus that difference (one row per changed member) bounds S_new.
    Worth it when few members changed, as in every k-medoids iteration after the first.
    """
    carry = ctx.carry.get(current)
    if carry is None:
        return None
    prev_mask, prev_lb = carry
    added = np.flatnonzero(mask & ~prev_mask)
    removed = np.flatnonzero(prev_mask & ~mask)
    if len(added) + len(removed) > _MAX_DELTA:
        return None
    delta = ctx.dist.rows(added)[:, cand_cols].sum(axis=0)
    delta -= ctx.dist.rows(removed)[:, cand_cols].sum(axis=0)
    out = prev_lb[cand_cols] + delta
    return np.where(np.isfinite(out), out, 0.0)


def euclidean_medoid(ctx: Context, members: np.ndarray, current: int) -> int:
    """Exact medoid by convexity (`graph_kernels.euclidean_search`, compiled): tangent planes
    of the distance sum at members evaluated nearest the geometric median first prune
    everything farther out. The contenders within the tie slack are summed again from the
    metric's rows exactly as `brute_medoid` sums them, and the same tie rule picks."""
    pts = np.ascontiguousarray(ctx.space.coords[members])
    cur = int(np.searchsorted(members, current))  # members are sorted rows
    first = cur if cur < len(members) and members[cur] == current else -1
    idx, sums = euclidean_search(pts, first, _TIE_RTOL, _TIE_ATOL)
    contenders = members[idx[sums <= float(sums.min()) * (1.0 + _TIE_RTOL) + _TIE_ATOL]]
    exact = ctx.dist.rows(contenders)[:, members].sum(axis=1)  # as brute_medoid sums
    return _best(contenders, exact, current, ctx.rank)[0]


def core_medoid(ctx: Context, members: np.ndarray, current: int) -> int:
    """Exact medoid for a shortest-path metric, searched on the 2-core.

    For a 2-core node v, a pendant member u is reached through its root r(u):
    S(v) = sum_u d(v, r(u)) + sum_u depth(u), a weighted sum over core nodes only, so rows
    are core-length. Pendant members are candidates only when `Pendants.dominated` does not
    rule them out (then summed from full rows). Core candidates get the bounds carried from
    the previous iteration; then one compiled pass (`medoid_kernels.core_pass`) sums those
    with a cached row, bounds the others from landmarks (all valid by the triangle
    inequality |L(a, x) - L(a, v)| <= d(x, v); `_LANDMARKS` core members spread over the
    cluster, those of earlier iterations still in it first, their rows cached) and sums them
    exactly, lowest bound first, until every bound exceeds the best sum with the tie slack.
    The contenders within the slack are finally summed from full rows exactly as
    `brute_medoid` sums them, and the same tie rule picks among them, so the answer is the
    reference's to the last bit.
    """
    space = ctx.space
    pend = space.pendants
    cr = space.core_rows
    mask = ctx.member_mask(members)
    peeled = pend.peeled[members]
    extra = members[peeled & ~pend.dominated(mask, len(members))[members]]
    extra_sums = ctx.dist.rows(extra)[:, members].sum(axis=1)
    cand = members[~peeled]
    carried = _carried_bound(ctx, mask, members, cand, current)
    bound = np.zeros(len(cand)) if carried is None else np.maximum(0.0, carried)
    seen = np.asarray(ctx.landmarks, dtype=np.int64)
    arrays = cr.arrays
    lower_cand, summed, picks, mat, used = core_pass(
        arrays.indptr, arrays.indices, arrays.data, arrays.delta, arrays.max_len, cr.mat,
        cr.used, cr.slot, pend.core_local, space.coords, pend.root_local[members],
        float(pend.delta[members].sum()), cand, bound,
        float(extra_sums.min()) if len(extra) else np.inf, seen[mask[seen]], current,
        _LANDMARKS, _TIE_RTOL, _TIE_ATOL,
    )
    cr.adopt(mat, used)
    ctx.landmarks.extend(picks.tolist())
    lower = np.zeros(len(space))
    lower[cand] = lower_cand
    lower[extra] = extra_sums
    allc = np.concatenate([extra, cand[summed]])
    alls = np.concatenate([extra_sums, lower_cand[summed]])
    contenders = allc[alls <= float(alls.min()) * (1.0 + _TIE_RTOL) + _TIE_ATOL]
    exact = ctx.dist.rows(contenders)[:, members].sum(axis=1)  # as brute_medoid sums
    best, _ = _best(contenders, exact, current, ctx.rank)
    ctx.carry[best] = (mask, lower)
    return best
