"""Graph partition and assignment (paper III-C-1): Voronoi / K-medoids x geodesic / Euclidean.

No all-pairs shortest paths: every method asks a `Distances` cache for the rows it needs
(Dijkstra from a few sources), so one allocation costs O(sources * E log V) instead of the
paper's O(V^2). Geodesic rows run on the graph's 2-core, pendant trees added back exactly. The
K-medoids medoid update is exact but evaluates few rows (`pruned_medoid`: pendant-tree
domination, triangle-inequality bounds, bounds carried between iterations; Euclidean: tangent
planes of the convex distance sum). `allocate_reference` is the plain all-pairs version the
fast path is tested against.

Readings of steps the paper leaves open:

* M nodes are the UAVs. Each M node is owned by its own UAV. Voronoi seeds are the M nodes, so a
  UAV's medoid is its own M node. Distance ties between UAVs go to the smaller UAV id.
* K-medoids clusters the non-M nodes only (III-C-1). With the geodesic metric, nodes no UAV can
  reach (other components) are left out of the clustering and stay unowned: no UAV could fly
  there through the graph anyway, and keeping them would waste medoids on fragments. Inside that
  domain distances between components are inf and handled as "farther than anything".
* Farthest-first initialisation, deterministic and id-free: the reference node is the domain
  node nearest to the domain's centroid; seed 1 is the node farthest from it, seed j the node
  farthest from its nearest chosen seed. Every tie (here and in the assignment of nodes to
  medoids) is broken by node position, lexicographic (x, y, z), so two agents holding the same
  nodes under other ids pick the same medoids.
* Medoid update: in each cluster, the member minimising the sum of metric distances (distances in
  the whole extended graph, not the cluster's subgraph) to the cluster's members, i.e. maximum
  closeness centrality; ties keep the current medoid, then go by position. Stop when no medoid
  moves or after `max_iter` updates.
* Hungarian: cost = metric distance medoid -> UAV node; an inf cost becomes a large finite one so
  a UAV in another component is used only when nothing else is left.
"""

from __future__ import annotations

import functools
from collections.abc import Callable, Sequence
from dataclasses import dataclass, field
from typing import Protocol

import numpy as np
from scipy.optimize import linear_sum_assignment
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from agent.graph import ExplorationGraph
from agent.registry import Registry

DEFAULT_MAX_ITER = 30
_BATCH = 8
_MAX_ANCHORS = 16
_LANDMARKS = 12  # landmark rows per cluster for the core medoid bounds
_TIGHT_BATCH = 32  # candidates per pass of the per-target bound
_CORE_BATCH = 4  # exact core sums per round (each round tightens the others)
_DENSE_CORE = 400  # 2-core sizes whose rows are all computed up front
_CHUNK = 32  # candidates per (chunk, targets) work array
_MAX_DELTA = 4  # changed members worth one Dijkstra each to carry bounds over
_TIE_RTOL = 1e-9  # bounds come from other float sums: never prune a candidate that may tie
_TIE_ATOL = 1e-9


# --------------------------------------------------------------------------- metric space
@dataclass(frozen=True)
class Space:
    """A graph frozen as arrays: ids, CSR edge lengths, positions (rows aligned)."""

    graph: ExplorationGraph
    ids: np.ndarray
    index: dict[int, int]
    csr: csr_matrix
    coords: np.ndarray

    @staticmethod
    def of(graph: ExplorationGraph) -> Space:
        ids, csr, index = graph.to_csr()
        return Space(graph, ids, index, csr, graph.coords())

    def __len__(self) -> int:
        return len(self.ids)

    @functools.cached_property
    def pendants(self) -> Pendants:
        """Pendant trees and 2-core of the graph (computed once per allocation, on demand)."""
        return Pendants.of(self.csr)

    @functools.cached_property
    def core_rows(self) -> CoreRows:
        """Cache of Dijkstra rows on the 2-core (shared by full rows and medoid search)."""
        return CoreRows(self.pendants.core_csr)


class Metric(Protocol):
    def rows(self, space: Space, sources: np.ndarray) -> np.ndarray:
        """Distances (len(sources), n) from the source rows to every row; inf = unreachable."""
        ...

    def median_lower_bound(self, space: Space, members: np.ndarray) -> np.ndarray | None:
        """Optional lower bound on sum_u d(v, u) over `members`, per member v; None if none."""
        ...


class GeodesicMetric:
    """Shortest paths through the graph (scipy Dijkstra; the CSR is symmetric)."""

    graph_metric = True  # distances are path lengths in `space.csr` (enables pendant pruning)

    def rows(self, space: Space, sources: np.ndarray) -> np.ndarray:
        """Dijkstra on the 2-core only when the source is in it, pendant trees added back.

        A pendant node x hangs from one core node root(x) by a unique tree path of length
        delta(x), so d(s, x) = d(s, root(x)) + delta(x) for every core source s; pendant
        sources (rare: seeds, the odd candidate) run on the whole graph.
        """
        src = np.asarray(sources, dtype=np.int64).reshape(-1)
        comp = space.pendants
        out = np.empty((len(src), len(space)))
        peeled = comp.peeled[src]
        if (~peeled).any():
            core_rows = space.core_rows.get(comp.core_local[src[~peeled]])
            out[~peeled] = core_rows[:, comp.root_local] + comp.delta
        if peeled.any():
            out[peeled] = dijkstra(space.csr, directed=True, indices=src[peeled])
        return out

    def median_lower_bound(self, space: Space, members: np.ndarray) -> np.ndarray | None:
        return None


class EuclideanMetric:
    """Straight-line distances between node positions."""

    def rows(self, space: Space, sources: np.ndarray) -> np.ndarray:
        src = space.coords[np.asarray(sources, dtype=np.int64)]
        diff = src[:, None, :] - space.coords[None, :, :]
        return np.sqrt(np.einsum("ijk,ijk->ij", diff, diff))

    def median_lower_bound(self, space: Space, members: np.ndarray) -> np.ndarray | None:
        # sum_u |u - v| >= |sum_u (u - v)| = m |centroid - v|
        pts = space.coords[members]
        return len(members) * np.linalg.norm(pts - pts.mean(axis=0), axis=1)

    def medoid(self, ctx: Context, members: np.ndarray, current: int) -> int:
        """Exact medoid by convexity: f(v) = sum_u |v - u| is convex, so the tangent plane at
        any evaluated member a, f(a) + g(a).(v - a) with g(a) = sum_{u != a} (a - u) / |a - u|,
        bounds f everywhere. Members are evaluated nearest the geometric median first, and the
        planes of those around it prune everything farther out. Distances are computed among
        the members only, element by element as `rows` computes them, so the sums are the
        ones the all-pairs reference adds up."""
        pts = ctx.space.coords[members]
        y = _weiszfeld(pts)
        order = np.argsort(np.linalg.norm(pts - y, axis=1), kind="stable")
        bound = np.full(len(members), -np.inf)
        cur = int(np.searchsorted(members, current))  # members are sorted rows
        first = [cur] if cur < len(members) and members[cur] == current else []
        open_mask = np.ones(len(members), dtype=bool)
        best_sum = np.inf
        cols_seen: list[np.ndarray] = []
        sums_seen: list[np.ndarray] = []
        queue = list(dict.fromkeys([*first, *order[:_BATCH].tolist()]))
        while queue:
            take = np.asarray(queue, dtype=np.int64)
            open_mask[take] = False
            diff = pts[take][:, None, :] - pts[None, :, :]
            rows = np.sqrt(np.einsum("ijk,ijk->ij", diff, diff))
            sums = rows.sum(axis=1)
            cols_seen.append(members[take])
            sums_seen.append(sums)
            best_sum = min(best_sum, float(sums.min()))
            rest = np.flatnonzero(open_mask)
            if len(rest) == 0:
                break
            with np.errstate(divide="ignore"):
                inv = np.where(rows > 0.0, 1.0 / rows, 0.0)
            grads = pts[take] * inv.sum(axis=1)[:, None] - inv @ pts  # (k, 3)
            planes = (sums - np.einsum("jk,jk->j", grads, pts[take]))[:, None] + grads @ pts[
                rest
            ].T
            bound[rest] = np.maximum(bound[rest], planes.max(axis=0))
            limit = best_sum * (1.0 + _TIE_RTOL) + _TIE_ATOL
            live = rest[bound[rest] <= limit]
            queue = live[np.argsort(bound[live], kind="stable")[:_BATCH]].tolist()
        return _best(np.concatenate(cols_seen), np.concatenate(sums_seen), current, ctx.rank)[0]


def _weiszfeld(pts: np.ndarray, iterations: int = 3) -> np.ndarray:
    """Approximate geometric median (only orders the search: exactness never depends on it)."""
    y = pts.mean(axis=0)
    for _ in range(iterations):
        d = np.linalg.norm(pts - y, axis=1)
        w = 1.0 / np.maximum(d, 1e-9)
        y = (pts * w[:, None]).sum(axis=0) / w.sum()
    return y


class CoreRows:
    """Dijkstra rows of 2-core nodes over the 2-core only (core-local columns), cached.

    The medoid search works on the 2-core (pendant members folded into their roots as
    weights), so its rows are core-length; full rows are these plus the pendant offsets.
    One growing matrix, gathered by fancy indexing, no per-row Python work.
    """

    def __init__(self, core_csr: csr_matrix) -> None:
        self.csr = core_csr
        n = core_csr.shape[0]
        self.slot = np.full(n, -1, dtype=np.int64)
        self.mat = np.empty((min(n, 32), n))
        self.used = 0

    def get(self, local: np.ndarray) -> np.ndarray:
        """Rows (len(local), n_core) of the core-local nodes `local`."""
        local = np.asarray(local, dtype=np.int64).reshape(-1)
        need = np.unique(local[self.slot[local] < 0])
        if len(need):
            block = np.atleast_2d(dijkstra(self.csr, directed=True, indices=need))
            end = self.used + len(need)
            if end > len(self.mat):
                grown = np.empty((max(end, 2 * len(self.mat)), self.mat.shape[1]))
                grown[: self.used] = self.mat[: self.used]
                self.mat = grown
            self.mat[self.used : end] = block
            self.slot[need] = np.arange(self.used, end)
            self.used = end
        return self.mat[self.slot[local]]

    def has(self, local: np.ndarray) -> np.ndarray:
        return self.slot[local] >= 0


class Distances:
    """Row cache: each source row is computed once per allocation, in batches."""

    def __init__(self, space: Space, metric: Metric) -> None:
        self.space = space
        self.metric = metric
        self._rows: dict[int, np.ndarray] = {}

    def rows(self, cols: Sequence[int] | np.ndarray) -> np.ndarray:
        cols = [int(c) for c in cols]
        missing = list(dict.fromkeys(c for c in cols if c not in self._rows))
        if missing:
            block = self.metric.rows(self.space, np.asarray(missing, dtype=np.int64))
            for c, r in zip(missing, block, strict=True):
                r.setflags(write=False)
                self._rows[c] = r
        if not cols:
            return np.empty((0, len(self.space)))
        return np.stack([self._rows[c] for c in cols])

    def row(self, col: int) -> np.ndarray:
        return self.rows([col])[0]

    def cached_cols(self) -> list[int]:
        """Rows already computed, oldest first."""
        return list(self._rows)


class FullDistances(Distances):
    """All-pairs matrix up front: the reference the pruned path is checked against."""

    def __init__(self, space: Space, metric: Metric) -> None:
        super().__init__(space, metric)
        n = len(space)
        self.matrix = metric.rows(space, np.arange(n)) if n else np.empty((0, 0))
        for c in range(n):
            self._rows[c] = self.matrix[c]


# --------------------------------------------------------------------------- results
@dataclass(frozen=True)
class Allocation:
    """Result of one allocation on one (extended) graph.

    owner: node id -> UAV id (nodes absent are unassigned); medoid: UAV id -> node id;
    uav_node: UAV id -> its M node id.
    ids / index: the graph's row order; uav_rows / medoid_rows: metric distances from each UAV's
    M node / medoid to every row, for the planner to reuse; rows: the same, keyed by source node
    id. revision: the graph state these rows belong to (`ExplorationGraph.revision()`).
    """

    method: str
    metric: str
    owner: dict[int, int]
    medoid: dict[int, int]
    uav_node: dict[int, int]
    ids: np.ndarray
    index: dict[int, int]
    uav_rows: dict[int, np.ndarray] = field(default_factory=dict)
    medoid_rows: dict[int, np.ndarray] = field(default_factory=dict)
    medoid_pos: dict[int, np.ndarray] = field(default_factory=dict)
    rows: dict[int, np.ndarray] = field(default_factory=dict)
    iterations: int = 0
    revision: tuple[int, int] = (-1, -1)

    def part(self, uav: int) -> list[int]:
        """Node ids owned by `uav`, M nodes excluded."""
        mobile = set(self.uav_node.values())
        return [n for n, u in self.owner.items() if u == uav and n not in mobile]


@dataclass(frozen=True)
class Pendants:
    """Trees hanging off the 2-core, peeled leaf by leaf, round by round.

    Used for an exact pruning (shortest-path metrics only): if x was peeled with parent p, the
    subtree T of x is cut from the rest by p, so for every y in T and a member set of size m
    with k members in T: S(y) >= S(p) + (m - 2k) d(y, p). When p is a member, 2k < m and the
    edge x-p is longer than 0, no node of T can be the medoid.
    """

    rounds: list[np.ndarray]  # rows peeled in each round (leaves first)
    parent: np.ndarray  # per row: the neighbour it hung from when peeled, or -1
    length: np.ndarray  # per row: length of the edge to `parent`
    peeled: np.ndarray  # per row: in a pendant tree (not in the 2-core)
    root_local: np.ndarray  # per row: core-local index of the core node its tree hangs from
    delta: np.ndarray  # per row: tree-path length to that core node (0 in the core)
    core_local: np.ndarray  # per row: core-local index, -1 when peeled
    core_csr: csr_matrix  # the graph induced by the core (same distances among core nodes)

    @staticmethod
    def of(csr: csr_matrix) -> Pendants:
        """Peel all current leaves at once, round by round (numpy, no loop over nodes).

        Two adjacent leaves (a one-edge tree left over) would peel each other: the larger
        row stays, as the smaller one is peeled first.
        """
        n = csr.shape[0]
        indptr, indices, data = csr.indptr, csr.indices.astype(np.int64), csr.data
        deg = np.diff(indptr).astype(np.int64)
        alive = np.ones(n, dtype=bool)
        parent = np.full(n, -1, dtype=np.int64)
        length = np.zeros(n)
        rounds: list[np.ndarray] = []
        leaves = np.flatnonzero(deg == 1)
        leaf = np.zeros(n, dtype=bool)
        while len(leaves):
            span = indptr[leaves + 1] - indptr[leaves]
            pos = np.repeat(indptr[leaves] - np.cumsum(span) + span, span) + np.arange(span.sum())
            owner = np.repeat(leaves, span)
            live = alive[indices[pos]]
            pos, owner = pos[live], owner[live]  # one live neighbour per leaf
            nb = indices[pos]
            leaf[leaves] = True
            go = ~(leaf[nb] & (nb < owner))
            leaf[leaves] = False
            x, y = owner[go], nb[go]
            alive[x] = False
            parent[x], length[x] = y, data[pos[go]]
            np.subtract.at(deg, y, 1)
            deg[x] = 0
            rounds.append(x)
            cand = np.unique(y)
            leaves = cand[alive[cand] & (deg[cand] == 1)]
        is_peeled = ~np.asarray(alive, dtype=bool)
        core = np.flatnonzero(~is_peeled)
        core_local = np.full(n, -1, dtype=np.int64)
        core_local[core] = np.arange(len(core))
        root = np.arange(n)
        delta = np.zeros(n)
        for r in reversed(rounds):  # parents were peeled later, or are in the core
            root[r] = root[parent[r]]
            delta[r] = delta[parent[r]] + length[r]
        core_csr = csr[core][:, core] if len(core) < n else csr
        return Pendants(
            rounds, parent, length, is_peeled, core_local[root], delta, core_local, core_csr
        )

    def dominated(self, member_mask: np.ndarray, m: int) -> np.ndarray:
        """Per row: True when the rule above proves it is not the medoid of the members."""
        count = member_mask.astype(np.int64)
        for r in self.rounds:
            np.add.at(count, self.parent[r], count[r])
        peeled = np.zeros(len(count), dtype=bool)
        for r in self.rounds:
            peeled[r] = True
        dom = np.zeros(len(count), dtype=bool)
        for r in reversed(self.rounds):
            p = self.parent[r]
            own = member_mask[p] & (2 * count[r] < m) & (self.length[r] > 0)
            dom[r] = own | (dom[p] & peeled[p])
        return dom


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
    landmark_set: set[int] = field(default_factory=set)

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


@dataclass(frozen=True)
class MethodResult:
    owner: np.ndarray  # per row: UAV id or -1
    medoid: dict[int, int]  # UAV id -> row
    iterations: int = 0


class Method(Protocol):
    def __call__(
        self, ctx: Context, *, rng: np.random.Generator | None, max_iter: int
    ) -> MethodResult: ...


def _position_rank(coords: np.ndarray) -> np.ndarray:
    order = np.lexsort(coords.T[::-1]) if len(coords) else np.empty(0, dtype=np.int64)
    rank = np.empty(len(coords), dtype=np.int64)
    rank[order] = np.arange(len(coords))
    return rank


def _pick(values: np.ndarray, rank: np.ndarray, *, largest: bool) -> int:
    """Index of the min (max) of `values`, ties to the smallest `rank`."""
    target = values.max() if largest else values.min()
    ties = np.flatnonzero(values == target)
    return int(ties[np.argmin(rank[ties])])


# --------------------------------------------------------------------------- voronoi
def _voronoi(ctx: Context, *, rng: np.random.Generator | None, max_iter: int) -> MethodResult:
    """Each row goes to the UAV whose M node is nearest; unreachable from all: unowned."""
    uavs = list(ctx.uav_cols)
    n = len(ctx.space)
    owner = np.full(n, -1, dtype=np.int64)
    if not uavs or n == 0:
        return MethodResult(owner, {})
    rows = ctx.dist.rows([ctx.uav_cols[u] for u in uavs])
    best = np.argmin(rows, axis=0)  # first minimum: smallest UAV id
    reach = np.isfinite(rows[best, np.arange(n)])
    owner[reach] = np.asarray(uavs, dtype=np.int64)[best[reach]]
    for u, c in ctx.uav_cols.items():
        owner[c] = u
    return MethodResult(owner, dict(ctx.uav_cols))


# --------------------------------------------------------------------------- k-medoids
def _domain(ctx: Context) -> np.ndarray:
    """Rows K-medoids clusters: non-M rows reachable from at least one UAV."""
    cand = ~ctx.mobile
    if ctx.uav_cols:
        rows = ctx.dist.rows(list(ctx.uav_cols.values()))
        cand &= np.isfinite(rows.min(axis=0))
    return np.flatnonzero(cand)


def farthest_first(ctx: Context, domain: np.ndarray, k: int) -> list[int]:
    """k seeds: farthest from the centroid-nearest node, then farthest from chosen seeds."""
    coords = ctx.space.coords[domain]
    rank = ctx.rank[domain]
    centre = coords.mean(axis=0)
    ref = int(domain[_pick(np.linalg.norm(coords - centre, axis=1), rank, largest=False)])
    score = ctx.dist.row(ref)[domain].copy()
    seeds: list[int] = []
    for _ in range(k):
        i = _pick(score, rank, largest=True)
        seeds.append(int(domain[i]))
        score = np.minimum(score, ctx.dist.row(seeds[-1])[domain])
        score[[int(np.searchsorted(domain, s)) for s in seeds]] = -np.inf
    return seeds


def _assign_to_medoids(ctx: Context, domain: np.ndarray, medoids: list[int]) -> np.ndarray:
    """Per domain row: index into `medoids` of the nearest one (ties by position), -1 if inf."""
    order = sorted(range(len(medoids)), key=lambda i: ctx.rank[medoids[i]])
    rows = ctx.dist.rows([medoids[i] for i in order])[:, domain]
    best = np.argmin(rows, axis=0)
    labels = np.asarray(order, dtype=np.int64)[best]
    labels[~np.isfinite(rows[best, np.arange(len(domain))])] = -1
    labels[np.searchsorted(domain, medoids)] = np.arange(len(medoids))  # domain is sorted
    return labels


def abs_dev_sums(x: np.ndarray, at: np.ndarray | None = None) -> np.ndarray:
    """out[r, i] = sum_j |x[r, j] - x[r, at[i]]| for a (rows, m) block (`at`: all columns).

    Sort each row once; a query's sum is x_v (2i - m) + total - 2 prefix_i, with i the number
    of entries below x_v, found by one searchsorted on the rows laid end to end.
    """
    x = np.atleast_2d(x)
    rows, m = x.shape
    q = x if at is None else x[:, at]
    xs = np.sort(x, axis=1)
    prefix = np.zeros((rows, m + 1))
    np.cumsum(xs, axis=1, out=prefix[:, 1:])
    lo, hi = float(xs[:, 0].min()), float(xs[:, -1].max())
    step = (hi - lo) + 1.0
    shift = (np.arange(rows) * step)[:, None]
    i = np.searchsorted((xs - lo + shift).ravel(), (q - lo + shift).ravel()).reshape(q.shape)
    i -= (np.arange(rows) * m)[:, None]
    p_i = np.take_along_axis(prefix, i, axis=1)
    return q * (2 * i - m) + prefix[:, -1:] - 2 * p_i


def _tighten(bound: np.ndarray, block: np.ndarray, at: np.ndarray) -> np.ndarray:
    """Raise bound[k] (candidate at[k]) with the abs-deviation bounds of finite rows."""
    block = block[np.all(np.isfinite(block), axis=1)]
    if len(block) == 0 or len(at) == 0:
        return bound
    return np.maximum(bound, abs_dev_sums(block, at).max(axis=0))


def _best(cols: np.ndarray, sums: np.ndarray, current: int, rank: np.ndarray) -> tuple[int, float]:
    """(col, sum) of the smallest sum; ties keep `current`, then the smallest position rank."""
    target = sums.min()
    ties = cols[sums == target]
    if current in ties:
        return current, float(target)
    return int(ties[np.argmin(rank[ties])]), float(target)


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
        bound = _tighten(bound, ctx.dist.rows(anchors)[:, members], cand)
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
                bound = _tighten(bound, block, cand)
    best, _ = _best(np.concatenate(cols_seen), np.concatenate(sums_seen), current, ctx.rank)
    ctx.memo[key] = best
    lower_all = np.zeros(len(ctx.space))
    lower_all[members] = lower
    ctx.carry[best] = (mask, lower_all)
    return best


class SortedLandmarks:
    """Landmark values over weighted targets, sorted once, for many abs-deviation queries.

    query(q)[a, g, k] = sum over targets j in group g of w[j] |vals[a, j] - q[a, k]|: every
    (landmark, group) block is laid end to end and shifted apart, so one searchsorted finds
    how many values lie below each query, and a sum is q (2 W_below - W) + X - 2 X_below
    from prefix sums of w and w * x. O(A m log m) once, O(A G k log m) per query batch.
    """

    def __init__(self, vals: np.ndarray, w: np.ndarray, group: np.ndarray | None = None):
        n_land, m = vals.shape
        group = np.zeros(m, dtype=np.int64) if group is None else group
        self.n_groups = int(group.max()) + 1 if m else 1
        self.lo = float(vals.min()) if vals.size else 0.0
        self.step = float(vals.max()) - self.lo + 1.0 if vals.size else 1.0
        x = vals - self.lo
        order = np.argsort(group * self.step + x, axis=1)
        row_shift = (np.arange(n_land) * self.n_groups * self.step)[:, None]
        self.keys = (np.take_along_axis(group * self.step + x, order, axis=1) + row_shift).ravel()
        ww = w[order]
        self.cw = np.zeros(n_land * m + 1)
        self.cx = np.zeros(n_land * m + 1)
        np.cumsum(ww, out=self.cw[1:])
        np.cumsum(ww * np.take_along_axis(x, order, axis=1), out=self.cx[1:])
        sizes = np.tile(np.bincount(group, minlength=self.n_groups), n_land)
        starts = np.zeros(n_land * self.n_groups + 1, dtype=np.int64)
        np.cumsum(sizes, out=starts[1:])
        self.s0 = starts[:-1].reshape(n_land, self.n_groups, 1)
        self.s1 = starts[1:].reshape(n_land, self.n_groups, 1)
        self.n_land = n_land

    def query(self, q: np.ndarray) -> np.ndarray:
        x = q - self.lo  # (a, k)
        key = np.clip(x, -0.5, self.step - 0.5)  # outside the values: all above or all below
        shift = (np.arange(self.n_land * self.n_groups) * self.step).reshape(
            self.n_land, self.n_groups, 1
        )
        i = np.searchsorted(self.keys, (key[:, None, :] + shift).ravel()).reshape(
            self.n_land, self.n_groups, -1
        )
        cw, cx, s0, s1 = self.cw, self.cx, self.s0, self.s1
        w_below, x_below = cw[i] - cw[s0], cx[i] - cx[s0]
        xq = x[:, None, :]
        return xq * (2 * w_below - (cw[s1] - cw[s0])) + (cx[s1] - cx[s0]) - 2 * x_below


def weighted_abs_sums(
    vals: np.ndarray, w: np.ndarray, q: np.ndarray, group: np.ndarray | None = None
) -> np.ndarray:
    """out[a, g, k] = sum over j in group g of w[j] |vals[a, j] - q[a, k]| (`SortedLandmarks`)."""
    return SortedLandmarks(vals, w, group).query(q)


def pair_bounds(vals: np.ndarray, w: np.ndarray, q: np.ndarray) -> np.ndarray:
    """out[k] <= sum_j w[j] max_a |vals[a, j] - q[a, k]|: the best landmark for each pair.

    The tightest of these bounds and the dearest, O(k m A), so the differences and maxima
    run in float32 (about 5x faster) and the result is lowered by their worst rounding:
    each rounded |x - y| is within 2**-22 * max|value| of the true one, so subtracting
    2**-21 * max|value| * sum(w) keeps it a lower bound (a 1e-6 relative loss). Sums are
    accumulated in float64.
    """
    top = float(max(np.abs(vals).max(), np.abs(q).max())) if vals.size and q.size else 0.0
    margin = 2.0**-21 * top * float(w.sum())
    v32 = vals.astype(np.float32)
    q32 = q.astype(np.float32)
    out = np.empty(q.shape[1])
    for lo in range(0, q.shape[1], _CHUNK):
        part = q32[:, lo : lo + _CHUNK]
        best = np.abs(v32[0][None, :] - part[0][:, None])
        for a in range(1, len(v32)):
            np.maximum(best, np.abs(v32[a][None, :] - part[a][:, None]), out=best)
        out[lo : lo + _CHUNK] = best.astype(np.float64) @ w
    return out - margin


def _core_landmarks(ctx: Context, core_members: np.ndarray, start: int) -> np.ndarray:
    """Up to `_LANDMARKS` core members spread over the cluster (graph rows).

    Peripheral landmarks make |d(a, u) - d(a, v)| tight (v on the way from a to u), so they
    are picked farthest-first in space from the landmarks of earlier iterations still in the
    cluster (their rows are cached) or from `start`. Any choice keeps the result exact.
    """
    mask = ctx.member_mask(core_members)
    chosen = [c for c in ctx.landmarks if mask[c]]
    pts = ctx.space.coords[core_members]
    seeds = ctx.space.coords[chosen or [start]]
    near = np.sqrt(((pts[:, None, :] - seeds[None, :, :]) ** 2).sum(axis=2)).min(axis=1)
    while len(chosen) < min(_LANDMARKS, len(core_members)):
        i = int(np.argmax(near))
        if near[i] <= 0.0:
            break
        chosen.append(int(core_members[i]))
        np.minimum(near, np.sqrt(((pts - pts[i]) ** 2).sum(axis=1)), out=near)
    for c in chosen:
        if c not in ctx.landmark_set:
            ctx.landmark_set.add(c)
            ctx.landmarks.append(c)
    return np.asarray(chosen, dtype=np.int64)


def core_medoid(ctx: Context, members: np.ndarray, current: int) -> int:
    """Exact medoid for a shortest-path metric, searched on the 2-core.

    For a 2-core node v, a pendant member u is reached through its root r(u):
    S(v) = sum_u d(v, r(u)) + sum_u depth(u), a weighted sum over core nodes only, so rows
    are core-length. Pendant members are candidates only when `Pendants.dominated` does not
    rule them out (then summed from full rows). Core candidates are sorted out by lower
    bounds of increasing cost and tightness from landmark rows L (all valid by the triangle
    inequality |L(a, x) - L(a, v)| <= d(x, v)): one landmark for the whole sum, the best
    landmark per group of targets, the best landmark per target; the survivors are summed
    exactly, lowest bound first, until every bound exceeds the best sum (with the tie slack).
    The contenders within the slack are finally summed from full rows exactly as
    `brute_medoid` sums them, and the same tie rule picks among them, so the answer is the
    reference's to the last bit.
    """
    space = ctx.space
    pend = space.pendants
    cr = space.core_rows
    m = len(members)
    mask = ctx.member_mask(members)
    peeled = pend.peeled[members]
    dom = pend.dominated(mask, m)[members]
    w_all = np.bincount(pend.root_local[members], minlength=cr.csr.shape[0]).astype(float)
    targets = np.flatnonzero(w_all)
    w = w_all[targets]
    const = float(pend.delta[members].sum())
    cols: list[np.ndarray] = []
    sums: list[np.ndarray] = []
    extra = members[peeled & ~dom]
    if len(extra):
        cols.append(extra)
        sums.append(ctx.dist.rows(extra)[:, members].sum(axis=1))
    cand = members[~peeled]
    local = pend.core_local[cand]
    have = cr.has(local)
    if have.any():
        cols.append(cand[have])
        sums.append(cr.get(local[have])[:, targets] @ w + const)
    best_sum = min((float(x.min()) for x in sums if len(x)), default=np.inf)
    cand, local = cand[~have], local[~have]
    lower = np.zeros(len(space))
    for c, x in zip(cols, sums, strict=True):
        lower[c] = x
    if len(cand):
        bound = np.zeros(len(cand))
        carried = _carried_bound(ctx, mask, members, cand, current)
        if carried is not None:
            bound = np.maximum(bound, carried)
        land = None
        level = np.zeros(len(cand), dtype=np.int8)  # bounds so far: 0 none, 1 single,
        grouped: SortedLandmarks | None = None  # 2 grouped, 3 per target
        while len(cand):
            limit = best_sum * (1.0 + _TIE_RTOL) + _TIE_ATOL
            keep = bound <= limit
            lower[cand[~keep]] = bound[~keep]
            cand, local, bound, level = cand[keep], local[keep], bound[keep], level[keep]
            if len(cand) == 0:
                break
            order = np.argsort(bound, kind="stable")
            head = int(level[order[:_CORE_BATCH]].min())
            if head == 1 and not np.isfinite(best_sum):
                head = 3  # probe: one exact batch first, so the limit is worth pruning with
            if head < 3:
                if land is None:
                    start = int(cand[order[0]]) if not np.isfinite(best_sum) else current
                    pick = _core_landmarks(ctx, members[~peeled], start)
                    land = cr.get(pend.core_local[pick])
                    land = land[np.all(np.isfinite(land[:, targets]), axis=1)]
                if len(land) == 0:
                    level[:] = 3
                    continue
                vals, q = land[:, targets], land[:, local]
                if head == 0:
                    fresh = np.flatnonzero(level == 0)
                    single = SortedLandmarks(vals, w).query(q[:, fresh])[:, 0, :].max(axis=0)
                    bound[fresh] = np.maximum(bound[fresh], single + const)
                    level[fresh] = 1
                elif head == 1:
                    if grouped is None:
                        ref = int(order[0])
                        gap = np.abs(vals - q[:, [ref]])
                        gap[q[:, ref] <= 0.0] = -1.0
                        grouped = SortedLandmarks(vals, w, np.argmax(gap, axis=0))
                    loose = order[level[order] == 1][: 4 * _TIGHT_BATCH]
                    per = grouped.query(q[:, loose]).max(axis=0).sum(axis=0)
                    bound[loose] = np.maximum(bound[loose], per + const)
                    level[loose] = 2
                else:
                    loose = order[level[order] == 2][:_TIGHT_BATCH]
                    tight = pair_bounds(vals, w, q[:, loose]) + const
                    bound[loose] = np.maximum(bound[loose], tight)
                    level[loose] = 3
                continue
            take, rest = order[:_CORE_BATCH], order[_CORE_BATCH:]
            block = cr.get(local[take])
            got = block[:, targets] @ w + const
            cols.append(cand[take])
            sums.append(got)
            lower[cand[take]] = got
            best_sum = min(best_sum, float(got.min()))
            cand, local, bound, level = cand[rest], local[rest], bound[rest], level[rest]
            if len(cand):  # new rows lie among the candidates: tight for their neighbours
                block = block[np.all(np.isfinite(block[:, targets]), axis=1)]
                if len(block):
                    near = SortedLandmarks(block[:, targets], w).query(block[:, local])
                    bound = np.maximum(bound, near[:, 0, :].max(axis=0) + const)
    allc, alls = np.concatenate(cols), np.concatenate(sums)
    limit = float(alls.min()) * (1.0 + _TIE_RTOL) + _TIE_ATOL
    contenders = allc[alls <= limit]
    exact = ctx.dist.rows(contenders)[:, members].sum(axis=1)  # as brute_medoid sums
    best, _ = _best(contenders, exact, current, ctx.rank)
    ctx.carry[best] = (mask, lower)
    return best


def brute_medoid(ctx: Context, members: np.ndarray, current: int) -> int:
    """Reference medoid update: every member's exact distance sum, same tie rule."""
    sums = ctx.dist.rows(members)[:, members].sum(axis=1)
    return _best(members, sums, current, ctx.rank)[0]


def _hungarian(ctx: Context, medoids: list[int]) -> dict[int, int]:
    """Cluster index -> UAV id, minimising the total medoid-to-UAV distance."""
    uavs = list(ctx.uav_cols)
    if not medoids or not uavs:
        return {}
    order = sorted(range(len(medoids)), key=lambda i: ctx.rank[medoids[i]])
    cost = ctx.dist.rows([medoids[i] for i in order])[:, [ctx.uav_cols[u] for u in uavs]]
    finite = cost[np.isfinite(cost)]
    big = 1e6 * (1.0 + (float(finite.max()) if finite.size else 1.0))
    cost = np.where(np.isfinite(cost), cost, big)
    r, c = linear_sum_assignment(cost)
    return {order[int(i)]: uavs[int(j)] for i, j in zip(r, c, strict=True)}


def _kmedoids(ctx: Context, *, rng: np.random.Generator | None, max_iter: int) -> MethodResult:
    """K-medoids on the non-M nodes, then Hungarian assignment of clusters to UAVs."""
    n = len(ctx.space)
    owner = np.full(n, -1, dtype=np.int64)
    for u, c in ctx.uav_cols.items():
        owner[c] = u
    domain = _domain(ctx)
    k = min(len(ctx.uav_cols), len(domain))
    if k == 0:
        return MethodResult(owner, {})
    pend = ctx.pendants
    if pend is not None and ctx.medoid_update is pruned_medoid:
        core = pend.core_csr.shape[0]
        if core <= _DENSE_CORE:  # one Dijkstra call for every core row beats any pruning
            ctx.space.core_rows.get(np.arange(core))
    medoids = farthest_first(ctx, domain, k)
    labels = _assign_to_medoids(ctx, domain, medoids)
    iterations = 0
    for _ in range(max_iter):
        new = [ctx.medoid_update(ctx, domain[labels == i], m) for i, m in enumerate(medoids)]
        iterations += 1
        if new == medoids:
            break
        medoids = new
        labels = _assign_to_medoids(ctx, domain, medoids)
    to_uav = _hungarian(ctx, medoids)
    lab_uav = np.array([to_uav.get(i, -1) for i in range(k)] + [-1], dtype=np.int64)
    owner[domain] = lab_uav[labels]  # label -1 picks the trailing -1
    medoid = {to_uav[i]: medoids[i] for i in range(k) if i in to_uav}
    return MethodResult(owner, dict(sorted(medoid.items())), iterations)


# --------------------------------------------------------------------------- registries
METHODS: Registry[Method] = Registry("partition method")
METHODS.register("voronoi", _voronoi)
METHODS.register("kmedoids", _kmedoids)

METRICS: Registry[Metric] = Registry("metric")
METRICS.register("geodesic", GeodesicMetric())
METRICS.register("euclidean", EuclideanMetric())


def register_method(name: str, fn: Method, *, replace: bool = False) -> Method:
    """Add a partition method: `fn(ctx, rng=..., max_iter=...) -> MethodResult`."""
    return METHODS.register(name, fn, replace=replace)


def register_metric(name: str, metric: Metric, *, replace: bool = False) -> Metric:
    """Add a metric: an object with `rows(space, sources)` and `median_lower_bound`.

    Optional: `graph_metric = True` when distances are path lengths in `space.csr` (enables the
    pendant-tree pruning), and `medoid(ctx, members, current)` for an exact metric-specific
    medoid update (as the Euclidean one does).
    """
    return METRICS.register(name, metric, replace=replace)


# --------------------------------------------------------------------------- entry points
def _run(
    graph: ExplorationGraph,
    method: str,
    metric: str,
    *,
    rng: np.random.Generator | None,
    max_iter: int,
    full: bool,
) -> Allocation:
    fn = METHODS[method]
    met = METRICS[metric]
    if max_iter < 0:
        raise ValueError(f"max_iter must be >= 0, got {max_iter}")
    space = Space.of(graph)
    dist: Distances = FullDistances(space, met) if full else Distances(space, met)
    uav_cols = {u: space.index[nid] for u, nid in graph.uavs().items()}
    mobile = np.zeros(len(space), dtype=bool)
    mobile[list(uav_cols.values())] = True
    ctx = Context(
        space=space,
        dist=dist,
        uav_cols=uav_cols,
        mobile=mobile,
        rank=_position_rank(space.coords),
        medoid_update=brute_medoid if full else pruned_medoid,
    )
    res: MethodResult = fn(ctx, rng=rng, max_iter=max_iter)
    uav_rows = dict(zip(uav_cols, dist.rows(list(uav_cols.values())), strict=True))
    medoid_rows = {u: dist.row(c) for u, c in res.medoid.items()}
    ids = space.ids
    has_owner = np.flatnonzero(res.owner >= 0)
    owner = dict(zip(ids[has_owner].tolist(), res.owner[has_owner].tolist(), strict=True))
    return Allocation(
        method=method,
        metric=metric,
        owner=owner,
        medoid={u: int(ids[c]) for u, c in res.medoid.items()},
        uav_node=graph.uavs(),
        ids=ids,
        index=space.index,
        uav_rows=uav_rows,
        medoid_rows=medoid_rows,
        medoid_pos={u: space.coords[c].copy() for u, c in res.medoid.items()},
        rows={int(ids[c]): dist.row(c) for c in [*uav_cols.values(), *res.medoid.values()]},
        iterations=res.iterations,
        revision=graph.revision(),
    )


def allocate(
    graph: ExplorationGraph,
    method: str,
    metric: str,
    *,
    rng: np.random.Generator | None = None,
    max_iter: int = DEFAULT_MAX_ITER,
) -> Allocation:
    """Partition `graph` among its M nodes' UAVs; few-source Dijkstra, exact pruned medoids.

    `rng` is passed to the method; the built-in methods are deterministic and ignore it.
    """
    return _run(graph, method, metric, rng=rng, max_iter=max_iter, full=False)


def allocate_reference(
    graph: ExplorationGraph,
    method: str,
    metric: str,
    *,
    rng: np.random.Generator | None = None,
    max_iter: int = DEFAULT_MAX_ITER,
) -> Allocation:
    """Same as `allocate` from an all-pairs matrix and brute-force medoids (tests, O(V^2))."""
    return _run(graph, method, metric, rng=rng, max_iter=max_iter, full=True)
