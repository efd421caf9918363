"""Graph partition and assignment (paper III-C-1): Voronoi / K-medoids x geodesic / Euclidean.

The methods, the Hungarian assignment of clusters to UAVs, the registries and `allocate`, the
entry point. Distances come row by row from a cache (agent/distances.py), so no allocation
computes all pairs; the K-medoids medoid update is exact but evaluates few rows
(agent/medoids.py).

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

import dataclasses
from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Any, Protocol

import numpy as np

from agent.distances import Distances, EuclideanMetric, GeodesicMetric, Metric, Space
from agent.graph import ExplorationGraph
from agent.medoids import Context, pruned_medoid
from agent.registry import Registry, allow_in_scenarios, guarded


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


def _cell_medoid(ctx: Context, owner: np.ndarray, uav: int, own_col: int) -> int:
    """The closeness medoid of ``uav``'s part, M nodes excluded (its M node if none)."""
    members = np.flatnonzero((owner == uav) & ~ctx.mobile)
    if len(members) == 0:
        return own_col
    first = int(members[np.argmin(ctx.rank[members])])
    return ctx.medoid_update(ctx, members, first)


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


def _hungarian(ctx: Context, medoids: list[int]) -> dict[int, int]:
    """Cluster index -> UAV id, minimising the total medoid-to-UAV distance."""
    from scipy.optimize import linear_sum_assignment  # ~70 ms to import; K-medoids only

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


def register_method(name: str, fn: Method, *, replace: bool = False,
                    label: str | None = None) -> Method:
    """Add a partition method (and allow it as ``agent.method``); `label` names it in tables.

    `fn(ctx, *, rng, max_iter) -> MethodResult` gets a `medoids.Context`: `ctx.space` (the
    extended graph frozen as arrays: `ids`, `coords`, `csr`, `graph`), `ctx.dist.row(r)` /
    `ctx.dist.rows([r, ...])` (metric distances from rows to every row, inf: unreachable),
    `ctx.uav_cols` (UAV id -> its M node's row, sorted by id), `ctx.mobile` (bool per row: an
    M node) and `ctx.rank` (per row: its rank by position, the id-free tie-break). It returns
    `MethodResult(owner, medoid, iterations)`: `owner` per row a UAV id or -1 (a new array;
    the M rows owned by their UAVs), `medoid` UAV id -> a row (the planner's second anchor),
    `iterations` for the logs. It must not change `ctx` or the graph, and must be
    deterministic given the graph and `rng` (the agent's seeded generator, shared with the
    extension: draw from it only what you need); `max_iter` is `agent.kmedoids_iters`.
    The same graph seen under other node ids should give the same parts (break ties by
    `ctx.rank`, not by id), or UAVs holding the same map disagree.
    """
    METHODS.register(name, guarded(f"partition method {name!r}", fn), replace=replace,
                     label=label)
    allow_in_scenarios("agent.method", name)
    return fn


def register_metric(name: str, metric: Metric, *, replace: bool = False,
                    label: str | None = None) -> Metric:
    """Add a metric (and allow it as ``agent.metric``): `rows(space, sources)` returning
    (len(sources), n) distances, inf for unreachable, and `median_lower_bound(space, members)`
    (None when it has none). The planner reuses the allocation's rows as path lengths unless
    the name is ``euclidean`` (and scores targets by straight line under
    ``agent.planning_metric = "partition"`` only then), so a metric should agree with graph
    paths where it can.

    Optional: `graph_metric = True` when distances are path lengths in `space.csr` (enables the
    pendant-tree pruning and the 2-core medoid search), `straight_line = True` when they are
    Euclidean between `space.coords` (enables the tangent-plane medoid search), or
    `medoid(ctx, members, current)` for an exact metric-specific medoid update of its own.
    """
    METRICS.register(name, GuardedMetric(name, metric), replace=replace, label=label)
    allow_in_scenarios("agent.metric", name)
    return metric


class GuardedMetric:
    """A registered metric whose `rows` failing is an `AlgorithmError` naming it; every other
    attribute (`graph_metric`, `median_lower_bound`, `medoid`, ...) is the metric's own."""

    def __init__(self, name: str, metric: Metric) -> None:
        self._metric = metric
        self.rows = guarded(f"metric {name!r}", metric.rows)

    def __getattr__(self, attr: str) -> Any:
        return getattr(self._metric, attr)


# --------------------------------------------------------------------------- entry points
MedoidUpdate = Callable[[Context, np.ndarray, int], int]
RowCache = Callable[[Space, Metric], Distances]


def allocate(
    graph: ExplorationGraph,
    method: str,
    metric: str,
    *,
    max_iter: int,
    rng: np.random.Generator | None = None,
    cell_medoids: bool = False,
) -> Allocation:
    """Partition `graph` among its M nodes' UAVs; few-source Dijkstra, exact pruned medoids.

    `max_iter` bounds the K-medoids updates (the scenario's `agent.kmedoids_iters`). `rng` is
    passed to the method; the built-in methods are deterministic and ignore it.
    `cell_medoids` (`agent.planning_medoid = "cell"`): a Voronoi part's medoid is the
    closeness medoid of its non-M nodes instead of the UAV's M node.
    """
    return allocate_with(graph, method, metric, Distances, pruned_medoid,
                         max_iter=max_iter, rng=rng, cell_medoids=cell_medoids)


def allocate_with(
    graph: ExplorationGraph,
    method: str,
    metric: str,
    rows: RowCache,
    medoid_update: MedoidUpdate,
    *,
    max_iter: int,
    rng: np.random.Generator | None,
    cell_medoids: bool = False,
) -> Allocation:
    """`allocate` with another row cache and medoid update (the tests' all-pairs reference)."""
    fn = METHODS[method]
    met = METRICS[metric]
    if max_iter < 0:
        raise ValueError(f"max_iter must be >= 0, got {max_iter}")
    space = Space.of(graph)
    dist = rows(space, met)
    uav_cols = {u: space.index[nid] for u, nid in graph.uavs().items()}
    mobile = np.zeros(len(space), dtype=bool)
    mobile[list(uav_cols.values())] = True
    ctx = Context(
        space=space,
        dist=dist,
        uav_cols=uav_cols,
        mobile=mobile,
        rank=_position_rank(space.coords),
        medoid_update=medoid_update,
    )
    res: MethodResult = fn(ctx, rng=rng, max_iter=max_iter)
    if cell_medoids and method == "voronoi":
        res = dataclasses.replace(res, medoid={u: _cell_medoid(ctx, res.owner, u, c)
                                               for u, c in res.medoid.items()})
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
