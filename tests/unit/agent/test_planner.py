"""Planner rules: weighted target in the own part, fallbacks, and new-frontier assignment."""

import dataclasses
from typing import Any

import numpy as np
import pytest
from scipy.sparse.csgraph import dijkstra

from agent import partition
from agent.graph import ExplorationGraph
from agent.partition import Allocation
from agent.planner import assign_new_frontiers, base_frontier, carry_over, choose_target
from tests.unit.agent.scenario import SCENARIO


def allocate(g: ExplorationGraph, method: str, metric: str) -> Allocation:
    """With the run's K-medoids iteration bound (the core has no default of its own)."""
    return partition.allocate(g, method, metric, max_iter=SCENARIO.agent.kmedoids_iters)


def target(graph: ExplorationGraph, alloc: Allocation, uav: int, **options: Any) -> int | None:
    """choose_target with the run's planning weights."""
    weights = {"w_uav": SCENARIO.agent.w_uav, "w_medoid": SCENARIO.agent.w_medoid}
    return choose_target(graph, alloc, uav, **weights, **options)


def corridor() -> tuple[ExplorationGraph, dict[str, int]]:
    """H chain along x (0..16 m); UAV 0 at x=0, UAV 1 at x=16; F leaves at chosen x."""
    g = ExplorationGraph()
    hs = [g.add_history((2.0 * i, 0.0, 1.0)) for i in range(9)]
    for a, b in zip(hs, hs[1:], strict=False):
        g.add_edge(a, b, 2.0)
    n = {f"h{i}": h for i, h in enumerate(hs)}
    for name, i in (("near", 1), ("mid", 3), ("far", 7)):
        f = g.add_frontier((i, 1, 0), (2.0 * i, 2.0, 1.0))
        g.add_edge(f, hs[i], 2.0)
        n[name] = f
    n["m0"] = g.add_uav(0, (0.0, 0.0, 1.0))
    n["m1"] = g.add_uav(1, (16.0, 0.0, 1.0))
    g.add_edge(n["m0"], hs[0], 0.0)
    g.add_edge(n["m1"], hs[8], 0.0)
    return g, n


def with_parts(alloc: Allocation, owner: dict[int, int], medoid: dict[int, int]) -> Allocation:
    return dataclasses.replace(alloc, owner=owner, medoid=medoid)


def test_target_minimises_weighted_uav_and_medoid_distance() -> None:
    g, n = corridor()
    base = allocate(g, "voronoi", "geodesic")
    own = {v: 0 for v in g.nodes()} | {n["m1"]: 1}
    # medoid at h4: near = 4 + 0.5 * 8 = 8 (w 0.5), mid = 8 + 0.5 * 4 = 10
    alloc = with_parts(base, own, {0: n["h4"], 1: n["m1"]})
    assert choose_target(g, alloc, 0, w_uav=1.0, w_medoid=0.5) == n["near"]
    # heavier medoid weight pulls the UAV toward the medoid side: near 4+2*8=20, mid 8+2*4=16
    assert choose_target(g, alloc, 0, w_uav=1.0, w_medoid=2.0) == n["mid"]
    assert choose_target(g, alloc, 0, w_uav=1.0, w_medoid=0.0) == n["near"]


def test_target_is_taken_from_the_own_part_only() -> None:
    g, n = corridor()
    alloc = allocate(g, "voronoi", "geodesic")
    assert alloc.owner[n["far"]] == 1 and alloc.owner[n["near"]] == 0
    assert target(g, alloc, 1) == n["far"]
    assert target(g, alloc, 0) == n["near"]


def test_the_target_after_the_current_one_is_the_best_seen_from_it() -> None:
    # UAV 0 flies to "near" (x 2); seen from there "mid" (x 6) is next, "near" excluded
    g, n = corridor()
    own = {v: 0 for v in g.nodes()} | {n["m1"]: 1}
    alloc = with_parts(allocate(g, "voronoi", "geodesic"), own, {0: n["m0"], 1: n["m1"]})
    assert target(g, alloc, 0) == n["near"]
    assert target(g, alloc, 0, origin=n["near"], exclude={n["near"]}) == n["mid"]
    # from "far": far 0 + 0.5 * 16 = 8 beats mid 8 + 0.5 * 8 = 12 (the medoid at x 0)
    assert target(g, alloc, 0, origin=n["far"], exclude={n["near"]}) == n["far"]


def test_targets_are_scored_by_path_length_whatever_metric_partitioned() -> None:
    g, n = corridor()
    # a shortcut edge makes "far" close to UAV 0 by path, not in straight line
    g.add_edge(n["m0"], n["far"], 1.0)
    owner = {v: 0 for v in g.nodes()} | {n["m1"]: 1}
    geo = with_parts(allocate(g, "voronoi", "geodesic"), owner, {0: n["m0"], 1: n["m1"]})
    euc = with_parts(allocate(g, "voronoi", "euclidean"), owner, {0: n["m0"], 1: n["m1"]})
    assert target(g, geo, 0) == n["far"]
    assert target(g, euc, 0) == n["far"]  # the paper: planning reads the shortest paths
    # the other reading: the allocation's metric, straight-line for a Euclidean one
    assert target(g, euc, 0, metric="partition") == n["near"]
    assert target(g, geo, 0, metric="partition") == n["far"]
    with pytest.raises(ValueError, match="planning metric"):
        target(g, euc, 0, metric="euclidean")


def test_a_euclidean_fallback_measures_along_the_graph_unless_asked() -> None:
    # UAV 0 owns no frontier; its part's centroid is at h1 (x 2). "far" (x 14) hangs on a
    # shortcut from h1, so it is nearer by path than "mid" (x 6), not in straight line
    g, n = corridor()
    g.add_edge(n["h1"], n["far"], 1.0)
    owner = {n["m0"]: 0, n["h1"]: 0, n["m1"]: 1, n["mid"]: 1, n["far"]: 1}
    g.remove_node(n["near"])
    alloc = with_parts(allocate(g, "voronoi", "euclidean"), owner, {0: n["h1"], 1: n["m1"]})
    assert target(g, alloc, 0) == n["far"]
    assert target(g, alloc, 0, metric="partition") == n["mid"]


def test_extension_nodes_are_not_targets_by_default() -> None:
    g, n = corridor()
    ext = g.add_frontier((0, 2, 0), (0.0, 4.0, 1.0), extension=True)
    g.add_edge(ext, n["h0"], 0.5)
    owner = {v: 0 for v in g.nodes()} | {n["m1"]: 1}
    alloc = with_parts(allocate(g, "voronoi", "geodesic"), owner, {0: n["m0"], 1: n["m1"]})
    assert target(g, alloc, 0) == n["near"]
    assert target(g, alloc, 0, include_extension=True) == ext


def test_empty_part_goes_to_the_other_frontier_nearest_its_centroid() -> None:
    g, n = corridor()
    base = allocate(g, "voronoi", "euclidean")
    # UAV 0 owns h2..h4 and no frontier: centroid x=6; mid (x=6) beats far (x=14)
    owner = {n["h2"]: 0, n["h3"]: 0, n["h4"]: 0, n["m0"]: 0, n["m1"]: 1}
    owner |= {n["near"]: 1, n["mid"]: 1, n["far"]: 1}
    alloc = with_parts(base, owner, {0: n["h3"], 1: n["m1"]})
    assert target(g, alloc, 0) == n["mid"]
    # empty part: from its own position (x=0): near
    alloc = with_parts(base, {n["m0"]: 0, n["m1"]: 1, n["near"]: 1, n["far"]: 1}, {1: n["m1"]})
    assert target(g, alloc, 0) == n["near"]
    # nothing owned by others: unassigned frontiers are the last resort, none left -> None
    alloc = with_parts(base, {n["m0"]: 0, n["m1"]: 1}, {})
    assert target(g, alloc, 0) == n["near"]
    for f in ("near", "mid", "far"):
        g.remove_node(n[f])
    assert target(g, alloc, 0) is None


def test_geodesic_fallback_measures_along_the_graph() -> None:
    g, n = corridor()
    base = allocate(g, "voronoi", "geodesic")
    owner = {n["m0"]: 0, n["m1"]: 1, n["h1"]: 0, n["near"]: 1, n["far"]: 1}
    alloc = with_parts(base, owner, {0: n["h1"], 1: n["m1"]})
    g.remove_node(n["mid"])
    assert target(g, alloc, 0) == n["near"]


def test_new_frontier_adjacent_to_the_part_goes_to_the_discoverer() -> None:
    g, n = corridor()
    alloc = allocate(g, "voronoi", "geodesic")
    f = g.add_frontier((2, -1, 0), (4.0, -2.0, 1.0))
    g.add_edge(f, n["h2"], 2.0)
    assert alloc.owner[n["h2"]] == 0
    out = assign_new_frontiers(g, alloc, 0, [f])
    assert out.owner[f] == 0 and f not in alloc.owner
    # discovered by UAV 1 but hanging from UAV 0's part and nearer UAV 0's medoid: unassigned
    assert f not in assign_new_frontiers(g, alloc, 1, [f]).owner


def test_new_frontier_nearer_the_own_medoid_goes_to_the_discoverer() -> None:
    g, n = corridor()
    alloc = allocate(g, "voronoi", "geodesic")
    # linked only to a new H node nobody owns yet, 1 m from UAV 1's medoid side
    h = g.add_history((15.0, -2.0, 1.0))
    g.add_edge(h, n["h8"], 2.5)
    f = g.add_frontier((7, -2, 0), (15.0, -4.0, 1.0))
    g.add_edge(f, h, 2.0)
    assert assign_new_frontiers(g, alloc, 1, [f]).owner[f] == 1
    assert f not in assign_new_frontiers(g, alloc, 0, [f]).owner
    assert assign_new_frontiers(g, alloc, 0, []) is alloc


def test_unknown_uav_is_an_error() -> None:
    g, _ = corridor()
    alloc = allocate(g, "voronoi", "geodesic")
    with pytest.raises(KeyError):
        target(g, alloc, 5)
    assert np.isfinite(alloc.uav_rows[0]).all()


def test_a_partition_carried_to_a_later_graph_drops_extension_ids_and_moves_medoids() -> None:
    g, n = corridor()
    ext = g.copy()
    e = ext.add_frontier((9, 1, 0), (18.0, 2.0, 1.0), extension=True)
    ext.add_edge(e, n["far"], 2.0)
    alloc = allocate(ext, "kmedoids", "geodesic")
    alloc = dataclasses.replace(alloc, owner={**alloc.owner, e: 1}, medoid={0: n["h2"], 1: e},
                                medoid_pos={0: g.position(n["h2"]),
                                            1: np.array([13.6, 0.0, 1.0])})
    later = g.copy()
    new = later.add_frontier((8, 1, 0), (16.0, 2.0, 1.0))  # added since: e's id again
    later.add_edge(new, n["h8"], 2.0)
    assert new == e
    carried = carry_over(alloc, ext, later)
    assert new not in carried.owner  # e's owner is not the new node's
    assert carried.medoid == {0: n["h2"], 1: n["h7"]}  # e's, moved to the nearest node
    assert carried.rows == {} and carried.revision == (-1, -1)
    assert {v: u for v, u in alloc.owner.items() if v != e} == carried.owner
    # the new frontier then goes by the paper's rule: adjacent to UAV 1's part (h8)
    assert assign_new_frontiers(later, carried, 1, [new]).owner[new] == 1


def test_an_extension_target_is_flown_to_through_the_frontier_it_extends() -> None:
    g, n = corridor()
    e = g.add_frontier((7, 3, 0), (14.0, 4.0, 1.0), extension=True)
    g.add_edge(e, n["far"], 2.0)
    g.add_edge(e, n["h8"], 4.5)  # not a frontier: never the one flown through
    assert base_frontier(g, e) == n["far"] and base_frontier(g, n["far"]) == n["far"]


def test_a_cell_medoid_is_the_closeness_medoid_of_the_uavs_voronoi_part() -> None:
    g, n = corridor()
    plain = allocate(g, "voronoi", "geodesic")
    assert plain.medoid == {0: n["m0"], 1: n["m1"]}
    cell = partition.allocate(g, "voronoi", "geodesic", max_iter=1, cell_medoids=True)
    assert cell.owner == plain.owner
    ids, csr, index = g.to_csr()
    for uav in (0, 1):  # the part's member with the least distance sum to the others
        part = plain.part(uav)
        d = dijkstra(csr, directed=False, indices=[index[v] for v in part])
        sums = d[:, [index[v] for v in part]].sum(axis=1)
        assert sums[part.index(cell.medoid[uav])] == sums.min()
