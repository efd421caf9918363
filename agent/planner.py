"""Target selection inside a UAV's part (paper III-C-2).

Readings of steps the paper leaves open:

* Targets are sensed frontiers: F nodes added by an extension are undiscovered GES of unknown
  reachability that shape the partition, so they are skipped unless `include_extension=True`.
* Score of a target v: w_uav * d(M node, v) + w_medoid * d(medoid, v), d a graph path length
  whatever metric partitioned the graph (the paper: the shortest-path matrix of Dijkstra 1 is
  computed "in all cases" and read by planning; ``metric="partition"``: the allocation's
  metric, straight-line for a Euclidean one); the scenario's weights are 1.0 and 0.5 (the
  UAV's own distance dominates, the medoid keeps it from drifting to the rim of its part). A
  target at inf distance is not a target. Ties go to the lexicographically smallest position.
  If the medoid left the graph since the allocation, its term is dropped.
* An optional ``penalty`` (metres per target position, e.g. ``viewpoint.turn_penalty``) is
  added to the score of the UAV's own targets and of the fallback ones alike.
* Empty part fallback: the frontier of other UAVs' parts (then, if none, unassigned ones)
  nearest to the part's centroid (mean position of the part's non-M nodes; the M node position
  when the part holds none): path distance from the part node nearest to the centroid (the M
  node if empty); straight-line distance from the centroid point when targets are scored in a
  Euclidean allocation's metric.
* New frontiers (between allocations) go to the discovering UAV when a graph neighbour is in
  its part, or when they are strictly closer to its medoid than to every other medoid, in the
  partition's metric (this extends the partition); otherwise they stay unowned until the next
  allocation.
* Between allocations a partition is read on the base graph of the current tick
  (``carry_over``): owners of the nodes still there; extension nodes dropped (their ids are
  reused by nodes added since); a medoid no longer there (or an extension node) moved to the
  graph node nearest its position.
* An extension node chosen as a target (``agent.extension_targets``) is flown to through the
  base frontier it extends (``base_frontier``): no path leads into an undiscovered GES.
"""

from __future__ import annotations

import dataclasses
from collections.abc import Callable, Collection, Iterable

import numpy as np
from scipy.sparse.csgraph import dijkstra

from agent.graph import ExplorationGraph
from agent.partition import Allocation

PLANNING_METRICS = ("path", "partition")


class _Dist:
    """Distances on the graph the planner is given: straight-line ones, or path lengths
    reusing the allocation's rows when they are path lengths of this graph."""

    def __init__(self, graph: ExplorationGraph, allocation: Allocation, *,
                 straight: bool) -> None:
        self.graph = graph
        self.alloc = allocation
        self.straight = straight
        self.ids, self.csr, self.index = graph.to_csr()
        self.fresh = allocation.revision == graph.revision() and allocation.metric != "euclidean"
        self._rows: dict[int, np.ndarray] = {}

    @classmethod
    def partition(cls, graph: ExplorationGraph, allocation: Allocation) -> _Dist:
        """In the allocation's metric."""
        return cls(graph, allocation, straight=allocation.metric == "euclidean")

    def from_node(self, node: int) -> np.ndarray:
        """Distance from `node` to every row of `graph` (rows in `graph.to_csr()` order)."""
        if node in self._rows:
            return self._rows[node]
        if self.straight:
            coords = self.graph.coords()
            row = np.linalg.norm(coords - self.graph.position(node), axis=1)
        elif self.fresh and node in self.alloc.rows:
            row = self.alloc.rows[node]
        else:
            row = dijkstra(self.csr, directed=True, indices=self.index[node])
        self._rows[node] = row
        return row

    def from_point(self, point: np.ndarray, anchor_nodes: list[int]) -> np.ndarray:
        """Distance from a point: straight-line, or by path from the anchor node nearest it."""
        if self.straight:
            return np.linalg.norm(self.graph.coords() - point, axis=1)
        pts = np.array([self.graph.position(n) for n in anchor_nodes])
        near = anchor_nodes[int(np.argmin(np.linalg.norm(pts - point, axis=1)))]
        return self.from_node(near)


def _pick(graph: ExplorationGraph, nodes: list[int], scores: np.ndarray) -> int | None:
    ok = np.isfinite(scores)
    if not ok.any():
        return None
    nodes = [n for n, k in zip(nodes, ok, strict=True) if k]
    scores = scores[ok]
    ties = [n for n, s in zip(nodes, scores, strict=True) if s == scores.min()]
    return min(ties, key=lambda n: tuple(graph.position(n)))


def _targets(graph: ExplorationGraph, include_extension: bool,
             exclude: Collection[int] = ()) -> list[int]:
    return [n for n in graph.nodes_of_kind("F")
            if (include_extension or not graph.is_extension(n)) and n not in exclude]


def choose_target(
    graph: ExplorationGraph,
    allocation: Allocation,
    uav: int,
    *,
    w_uav: float,
    w_medoid: float,
    include_extension: bool = False,
    exclude: Collection[int] = (),
    penalty: Callable[[np.ndarray], np.ndarray] | None = None,
    origin: int | None = None,
    metric: str = "path",
) -> int | None:
    """F node `uav` should fly to next, or None when no frontier is reachable or left.

    `exclude`: nodes not to choose (e.g. ones the UAV just failed to find a path to).
    `penalty`: metres added to a target's score, from the (k, 3) positions of targets.
    `origin`: the node the UAV's distance is measured from (default its own): the target
    after the one it flies to now is the best one as seen from there.
    `metric`: what scores are measured in, ``path`` lengths or the ``partition``'s metric
    (``agent.planning_metric``).
    """
    if metric not in PLANNING_METRICS:
        raise ValueError(f"planning metric must be one of {PLANNING_METRICS}, got {metric!r}")

    def extra(nodes: list[int]) -> np.ndarray | float:
        if penalty is None:
            return 0.0
        return penalty(np.array([graph.position(n) for n in nodes]).reshape(-1, 3))

    me = graph.uav_node(uav) if origin is None else origin
    if me is None:
        raise KeyError(f"UAV {uav} has no node in the graph")
    dist = (_Dist.partition(graph, allocation) if metric == "partition"
            else _Dist(graph, allocation, straight=False))
    frontiers = _targets(graph, include_extension, exclude)
    own = [n for n in frontiers if allocation.owner.get(n) == uav]
    if own:
        rows = [dist.index[n] for n in own]
        score = w_uav * dist.from_node(me)[rows] + extra(own)
        medoid = allocation.medoid.get(uav)
        if medoid is not None and graph.has_node(medoid) and w_medoid != 0.0:
            score = score + w_medoid * dist.from_node(medoid)[rows]
        target = _pick(graph, own, score)
        if target is not None:
            return target
    part = [n for n in allocation.part(uav) if graph.has_node(n)]
    centre = np.mean([graph.position(n) for n in part], axis=0) if part else graph.position(me)
    row = dist.from_point(centre, part or [me])
    others = [n for n in frontiers if allocation.owner.get(n, uav) != uav]
    unowned = [n for n in frontiers if n not in allocation.owner]
    for pool in (others, unowned):
        target = _pick(graph, pool, row[[dist.index[n] for n in pool]] + extra(pool)) \
            if pool else None
        if target is not None:
            return target
    return None


def assign_new_frontiers(
    graph: ExplorationGraph, allocation: Allocation, uav: int, new_ids: Iterable[int]
) -> Allocation:
    """Allocation with the frontiers `uav` just discovered given to it where the paper says."""
    new = [n for n in new_ids if graph.has_node(n) and n not in allocation.owner]
    if not new:
        return allocation
    owner = dict(allocation.owner)
    mine = allocation.medoid.get(uav)
    others = [m for u, m in allocation.medoid.items() if u != uav and graph.has_node(m)]
    dist = _Dist.partition(graph, allocation)
    for n in new:
        if any(owner.get(nbr) == uav for nbr, _ in graph.iter_neighbors(n)):
            owner[n] = uav
            continue
        if mine is None or not graph.has_node(mine):
            continue
        col = dist.index[n]
        d_mine = dist.from_node(mine)[col]
        if np.isfinite(d_mine) and all(d_mine < dist.from_node(m)[col] for m in others):
            owner[n] = uav
    return dataclasses.replace(allocation, owner=owner)


def carry_over(allocation: Allocation, extended: ExplorationGraph, graph: ExplorationGraph,
               ) -> Allocation:
    """``allocation``, made on ``extended``, read on ``graph``, a later base graph (module
    docstring); no distance rows are carried."""
    def kept(n: int) -> bool:
        return extended.has_node(n) and not extended.is_extension(n) and graph.has_node(n)

    ids, _, index = graph.to_csr()
    owner = {n: u for n, u in allocation.owner.items() if kept(n)}
    medoid = {}
    for u, m in allocation.medoid.items():
        if kept(m):
            medoid[u] = m
        elif u in allocation.medoid_pos and len(ids):
            near = np.argmin(np.linalg.norm(graph.coords() - allocation.medoid_pos[u], axis=1))
            medoid[u] = int(ids[near])
    return dataclasses.replace(allocation, owner=owner, medoid=medoid, uav_node=graph.uavs(),
                               ids=ids, index=index, uav_rows={}, medoid_rows={}, rows={},
                               revision=(-1, -1))


def base_frontier(graph: ExplorationGraph, node: int) -> int:
    """``node`` if it is a base-graph F node, else the base F node it extends: its nearest
    neighbour by edge length that is one (ties by position); ``node`` when it has none."""
    if not graph.is_extension(node):
        return node
    parents = [(length, tuple(graph.position(n)), n) for n, length in graph.iter_neighbors(node)
               if graph.kind(n) == "F" and not graph.is_extension(n)]
    return min(parents)[2] if parents else node


def graph_route(graph: ExplorationGraph, src: int, dst: int,
                ) -> tuple[list[int], np.ndarray] | None:
    """Shortest path src -> dst through the base graph: nodes and cumulative distances."""
    ids, csr, index = graph.to_csr()
    dist, pred = dijkstra(csr, directed=False, indices=index[src], return_predecessors=True)
    j = index[dst]
    if not np.isfinite(dist[j]):
        return None
    chain = [j]
    while chain[-1] != index[src]:
        chain.append(int(pred[chain[-1]]))
    chain.reverse()
    return [int(ids[c]) for c in chain], dist[np.array(chain)]
