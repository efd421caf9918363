"""UpdateGraph on a synthetic box world built directly as voxel occupancy."""

from __future__ import annotations

from dataclasses import replace

import numpy as np
import pytest

from agent.freespace import FreeSpace
from agent.graph import ExplorationGraph
from agent.mapping import (
    EXPLORED,
    FREE,
    FRONTIER,
    OCCUPIED,
    UNDISCOVERED,
    UNKNOWN,
    VoxelMap,
)
from agent.update import GraphUpdater
from tests.unit.agent.scenario import explorer_params

Z = 1.0
RUN = explorer_params((0.0, 0.0, 0.0), (12.0, 6.0, 2.0))


def world() -> tuple[VoxelMap, np.ndarray]:
    """12 x 6 x 2 m box, GES 2 m. Known free for x < 7 m (GES (3, j, 0) half known: frontiers
    one can fly into), unknown beyond, a wall at x in [9.0, 9.2) except for y < 1.4 m, and a
    small known free patch behind the wall in GES (5, 1, 0): a frontier nobody can reach yet."""
    vm = VoxelMap(RUN.map)
    g = np.full(vm.shape, UNKNOWN, np.uint8)
    g[:70] = FREE
    g[:, :, 0] = np.where(g[:, :, 0] == FREE, OCCUPIED, UNKNOWN)
    g[90:92, 14:] = OCCUPIED
    g[104:116, 24:36, 4:16] = FREE
    idx = np.flatnonzero(g.reshape(-1))
    vm.apply(idx, g.reshape(-1)[idx])
    return vm, g


def make(**kw: float) -> tuple[VoxelMap, FreeSpace, ExplorationGraph, GraphUpdater]:
    """The world and an updater with the run's parameters, but linking every step."""
    vm, _ = world()
    fs = FreeSpace(vm, RUN.free)
    graph = ExplorationGraph()
    up = GraphUpdater(graph, vm, fs, uav=0, params=replace(RUN.update, link_period=1, **kw))
    return vm, fs, graph, up


def fly(up: GraphUpdater, xs: np.ndarray, y: float = 3.0) -> None:
    for x in xs:
        up.step(np.array([x, y, Z]))


def history(graph: ExplorationGraph) -> list[int]:
    return [n for n in graph.nodes() if graph.kind(n) == "H"]


def test_world_stages() -> None:
    vm, _ = world()
    assert vm.stage((0, 1, 0)) == EXPLORED
    assert vm.stage((3, 1, 0)) == FRONTIER
    assert vm.stage((5, 1, 0)) == FRONTIER  # the patch behind the wall
    assert vm.stage((5, 0, 0)) == UNDISCOVERED


def test_history_spacing_and_hh_edges() -> None:
    _, _, graph, up = make()
    fly(up, np.arange(1.0, 6.01, 0.1))
    hs = history(graph)
    xs = sorted(graph.position(h)[0] for h in hs)
    np.testing.assert_allclose(xs, [1.0, 3.0, 5.0], atol=1e-6)
    pos = np.array([graph.position(h) for h in hs])
    gaps = np.linalg.norm(pos[:, None] - pos[None], axis=2) + np.eye(len(hs)) * 99
    assert gaps.min() >= 2.0 - 1e-9
    h1, h3, h5 = sorted(hs, key=lambda h: graph.position(h)[0])
    assert graph.neighbors(h1)[h3] == pytest.approx(2.0)
    assert graph.neighbors(h3)[h5] == pytest.approx(2.0)
    assert graph.neighbors(h1)[h5] == pytest.approx(4.0)
    assert up.edge_path(h1, h3) is not None


def test_uav_node_moves_and_links_to_nearest_history() -> None:
    _, _, graph, up = make()
    fly(up, np.arange(1.0, 4.01, 0.1))
    m = graph.uav_node(0)
    assert m is not None and graph.kind(m) == "M"
    np.testing.assert_allclose(graph.position(m), [4.0, 3.0, Z])
    nb = graph.neighbors(m)
    nearest = min(history(graph), key=lambda h: np.linalg.norm(graph.position(h) - [4, 3, Z]))
    assert nearest in nb and nb[nearest] == pytest.approx(1.0)
    up.step(np.array([4.5, 3.5, Z]))
    np.testing.assert_allclose(graph.position(m), [4.5, 3.5, Z])
    assert graph.neighbors(m)[nearest] == pytest.approx(np.hypot(1.5, 0.5))


def test_reachable_frontier_linked_and_walled_one_left_out_until_reachable() -> None:
    vm, fs, graph, up = make()
    fly(up, np.arange(1.0, 6.51, 0.1))
    f = graph.frontier_of((3, 1, 0))
    assert f is not None
    np.testing.assert_allclose(graph.position(f), vm.ges_center((3, 1, 0)))
    parents = [n for n in graph.neighbors(f) if graph.kind(n) == "H"]
    assert 1 <= len(parents) <= 2
    h5 = min(history(graph), key=lambda h: abs(graph.position(h)[0] - 5.0))
    assert h5 in parents
    # weight: free-space path into the GES plus the straight rest to its centre, >= Euclid
    euclid = np.linalg.norm(graph.position(f) - graph.position(h5))
    assert euclid - 0.01 <= graph.neighbors(f)[h5] <= euclid + 0.6
    assert graph.frontier_of((5, 1, 0)) is None  # behind the wall
    for _ in range(3):
        up.step(np.array([6.5, 3.0, Z]))
    assert graph.frontier_of((5, 1, 0)) is None
    # the way round the wall end (y < 1.4) and the room behind it are seen free
    seen = np.zeros(vm.shape, bool)
    seen[70:120, 0:14, 1:20] = True
    seen[92:104, 14:60, 1:20] = True  # a corridor behind the wall, up to the patch
    seen &= vm.grid == UNKNOWN
    idx = np.flatnonzero(seen.reshape(-1))
    delta = vm.apply(idx, np.full(idx.size, FREE, np.uint8))
    up.step(np.array([6.5, 1.0, Z]), delta)
    fly(up, np.arange(6.5, 10.01, 0.1), y=0.7)
    assert graph.frontier_of((5, 1, 0)) is not None


def test_frontier_removed_when_explored() -> None:
    vm, _, graph, up = make()
    fly(up, np.arange(1.0, 6.51, 0.1))
    assert graph.frontier_of((3, 1, 0)) is not None
    block = np.zeros(vm.shape, bool)
    block[vm.ges_voxel_slices((3, 1, 0))] = True
    block &= vm.grid == UNKNOWN
    idx = np.flatnonzero(block.reshape(-1))
    delta = vm.apply(idx, np.full(idx.size, FREE, np.uint8))
    assert delta.stage_changes[(3, 1, 0)] == EXPLORED
    report = up.step(np.array([6.5, 3.0, Z]), delta)
    assert (3, 1, 0) in report.removed_frontiers
    assert graph.frontier_of((3, 1, 0)) is None


def test_peer_stage_and_remote_history_are_linked() -> None:
    vm, _, graph, up = make()
    fly(up, np.arange(1.0, 2.01, 0.1), y=1.0)
    far = np.array([5.0, 5.0, Z])
    h = up.add_remote_history(far)
    assert up.add_remote_history(far + 0.01) == h  # a relayed copy is not duplicated
    assert not any(graph.kind(n) == "H" for n in graph.neighbors(h))
    fly(up, np.arange(2.0, 3.01, 0.1), y=1.0)
    assert any(graph.kind(n) == "H" for n in graph.neighbors(h))
    # a peer's map delta and stage for a GES we never sensed: linked like our own frontiers
    peer = np.zeros(vm.shape, bool)
    peer[70:88, 40:60, 1:20] = True
    peer &= vm.grid == UNKNOWN
    idx = np.flatnonzero(peer.reshape(-1))
    delta = vm.apply(idx, np.full(idx.size, FREE, np.uint8))
    vm.set_stage((4, 2, 0), FRONTIER)
    assert graph.frontier_of((4, 2, 0)) is None
    up.step(np.array([3.0, 1.0, Z]), delta)
    f = graph.frontier_of((4, 2, 0))
    assert f is not None
    assert h in graph.neighbors(f)  # the remote H node is the nearest parent


def test_edges_rechecked_when_space_closes() -> None:
    vm, fs, graph, up = make()
    fly(up, np.arange(1.0, 3.01, 0.1))
    h1, h3 = sorted(history(graph), key=lambda h: graph.position(h)[0])
    assert graph.neighbors(h1)[h3] == pytest.approx(2.0)
    # a pillar between them, fully across in z, 1 m wide in y
    pillar = np.zeros(vm.shape, bool)
    pillar[19:21, 25:35, :] = True
    idx = np.flatnonzero(pillar.reshape(-1))
    delta = vm.apply(idx, np.full(idx.size, OCCUPIED, np.uint8))
    report = up.step(np.array([3.0, 3.0, Z]), delta)
    assert report.rechecked_edges >= 1
    w = graph.neighbors(h1)[h3]
    assert w > 2.3  # detour around the pillar
    path = up.edge_path(h1, h3)
    assert path is not None and fs.trav.reshape(-1)[path].all()


def test_new_history_adopts_frontiers_it_is_nearer_to() -> None:
    vm, _, graph, up = make(max_parents=1)
    fly(up, np.arange(1.0, 5.01, 0.1))
    f = graph.frontier_of((3, 1, 0))
    assert f is not None
    (before,) = [n for n in graph.neighbors(f) if graph.kind(n) == "H"]
    w_before = graph.neighbors(f)[before]
    for y in np.arange(3.0, 1.39, -0.1):  # along the frontier's edge: a new H node there
        up.step(np.array([6.5, y, Z]))
    assert len(history(graph)) == 4
    (after,) = [n for n in graph.neighbors(f) if graph.kind(n) == "H"]
    assert after != before and graph.neighbors(f)[after] < w_before


def test_invariants_over_a_scanned_flight() -> None:
    from agent.synthetic_maze import BOX_MAX, BOX_MIN, cast, maze_route, maze_truth, sensor_pattern

    params = explorer_params(BOX_MIN, BOX_MAX)
    vm = VoxelMap(params.map)
    truth = maze_truth(vm)
    fs = FreeSpace(vm, params.free)
    graph = ExplorationGraph()
    up = GraphUpdater(graph, vm, fs, uav=0, params=params.update)
    route = maze_route(vm, truth, params.free)[:120]
    for k, pos in enumerate(route):
        ends, hits = cast(vm, truth, pos, sensor_pattern(scan=k))
        up.step(pos, vm.integrate(pos, ends, hits))
    hs = history(graph)
    assert len(hs) >= 5
    pos = np.array([graph.position(h) for h in hs])
    gaps = np.linalg.norm(pos[:, None] - pos[None], axis=2) + np.eye(len(hs)) * 99
    assert gaps.min() >= up.params.history_spacing - 1e-9
    frontiers = [n for n in graph.nodes() if graph.kind(n) == "F"]
    assert frontiers
    for f in frontiers:
        assert vm.stage(graph.ges_of(f)) == FRONTIER
        assert any(graph.kind(n) == "H" for n in graph.neighbors(f))
    for a, b, length in graph.edges():
        path = up.edge_path(a, b)
        if path is not None:
            assert fs.trav.reshape(-1)[path].all()
            # no shorter than the straight line, but for the hop from a node whose own cell was
            # not traversable yet to the cell its field started from (up to snap_radius; the
            # weight does not count it: 0.44 m short on this flight at the run's radius)
            straight = np.linalg.norm(graph.position(a) - graph.position(b))
            assert length >= straight - fs.params.snap_radius
    for n in graph.nodes():  # H and M nodes are where a UAV flew: never inside an obstacle
        if graph.kind(n) != "F":
            assert not truth.reshape(-1)[vm.voxel_of_points(graph.position(n))[0]]
    np.testing.assert_allclose(graph.position(graph.uav_node(0)), route[-1])


def test_peer_uav_node_is_placed_and_linked() -> None:
    _, _, graph, up = make()
    fly(up, np.arange(1.0, 3.01, 0.1))
    m = up.set_peer_uav(7, np.array([1.5, 3.0, Z]))
    assert graph.kind(m) == "M" and graph.uav_of(m) == 7
    h1 = min(history(graph), key=lambda h: graph.position(h)[0])
    assert graph.neighbors(m)[h1] == pytest.approx(0.5)
    assert up.set_peer_uav(7, np.array([2.5, 3.0, Z])) == m
    np.testing.assert_allclose(graph.position(m), [2.5, 3.0, Z])
    assert graph.uav_node(0) != m


def test_an_h_node_under_the_uav_stays_linked_when_its_cells_lose_clearance() -> None:
    # H nodes at x = 1, 3, 5; then a wall is mapped right next to the one at x = 3, so no
    # line of sight reaches it any more; a UAV 0.8 m from it (within m_near) must still be
    # linked to it
    vm, fs, graph, up = make(m_links=1)
    fly(up, np.arange(1.0, 5.01, 0.1))
    h3 = min(history(graph), key=lambda h: abs(graph.position(h)[0] - 3.0))
    wall = np.zeros(vm.shape, bool)
    wall[31:33, 20:40, 4:16] = True  # x in [3.1, 3.3): 0.1 m from the H node
    idx = np.flatnonzero(wall.reshape(-1))
    delta = vm.apply(idx, np.full(idx.size, OCCUPIED, np.uint8))
    here = np.array([2.2, 3.0, Z])
    up.step(here, delta)
    h1 = min(history(graph), key=lambda h: abs(graph.position(h)[0] - 1.0))
    assert fs.line_of_sight(here, graph.position(h1))  # a farther H node is in sight
    assert not fs.line_of_sight(here, graph.position(h3))
    assert h3 in graph.neighbors(graph.uav_node(0))


def test_a_peers_chain_left_an_island_is_joined_by_relink_islands() -> None:
    """The SubT seed 1 Voronoi-Loc case: a peer's H nodes arrive where only the room behind the
    wall is mapped, so they link to each other, leave the pending list, and stay an island
    after the way round the wall is mapped too; a hovering UAV makes no new H node that would
    link them. `relink_islands` joins them by free space."""
    vm, _, graph, up = make()
    fly(up, np.arange(1.0, 5.01, 0.1), y=1.0)
    me = graph.uav_node(0)
    assert me is not None
    room = np.zeros(vm.shape, bool)
    room[92:120, 0:60, 1:20] = True  # behind the wall only: the gap x in [7, 9.2) stays unknown
    room &= vm.grid == UNKNOWN
    idx = np.flatnonzero(room.reshape(-1))
    delta = vm.apply(idx, np.full(idx.size, FREE, np.uint8))
    a = up.add_remote_history(np.array([10.0, 1.0, Z]))
    b = up.add_remote_history(np.array([11.0, 3.0, Z]))
    up.step(np.array([5.0, 1.0, Z]), delta)
    assert b in graph.neighbors(a)  # linked to each other ...
    assert a not in graph.reachable(me)  # ... and to nothing of ours
    gap = np.zeros(vm.shape, bool)
    gap[70:92, 0:14, 1:20] = True  # the way round the wall end (y < 1.4) is mapped
    gap &= vm.grid == UNKNOWN
    idx = np.flatnonzero(gap.reshape(-1))
    delta = vm.apply(idx, np.full(idx.size, FREE, np.uint8))
    for _ in range(3):
        up.step(np.array([5.0, 1.0, Z]), delta)
        delta = None
    assert a not in graph.reachable(me)  # nothing links them again by itself
    assert up.relink_islands() >= 2
    assert {a, b} <= graph.reachable(me)
    h5 = min(history(graph), key=lambda h: np.linalg.norm(graph.position(h) - [5, 1, Z]))
    assert graph.neighbors(a)[h5] == pytest.approx(5.0, abs=0.3)
    assert up.relink_islands() == 0  # nothing left to join
