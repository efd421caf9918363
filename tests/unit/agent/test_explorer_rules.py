"""The explorer's give-up rules, driven through ``Explorer.tick`` alone on hand-built worlds.

Each world is an 8 x 8 x 2 m box (one layer of 2 m GES) whose known part comes in a peer's
batches, so that one GES (or two) is the only frontier: the target. The UAV is flown by hand (set
where its path ends, short of it, or held), and what is asserted is what the explorer shows:
its Decision's goal and path, the map's GES stages and the batches it sends its peer.

- Visited: a UAV at its target's viewpoint with little of it left deems it explored at once.
- Dwell: a UAV at its target GES scans it for dwell_time at most. Having learned little, from
  inside it deems the GES infeasible and tells the peers; from its edge, it first sets it
  aside and deems it infeasible the second time. Still learning, it sets it aside.
- Legs: a long edge next to the UAV does not end its legs where it is; legs toward a far
  target that bring it no closer set it aside.
- Stopping point: a new path starts where the UAV would stop braking, if that drift is clear.
- Final leg: a UAV close to its target keeps it when the partition gives it away, unless a
  peer known to be nearer flies to it.
- Islands: a UAV whose frontiers all hang on a peer's H nodes linked only to each other
  joins them to its part of the graph at its allocation, and flies again.
- Planning metric: the scenario's ``agent.planning_metric`` is what the planner scores in.
"""

from __future__ import annotations

from collections.abc import Callable, Iterator

import numpy as np

from agent.explorer import Decision, Explorer
from agent.flight import DWELL_STRIKES, LOCAL_PLAN, MAX_STALLED_LEGS, MIN_LEG_PROGRESS
from agent.mapping import EXPLORED, FREE, FRONTIER, INFEASIBLE, encode_delta
from agent.planner import choose_target
from swarm import wire
from tests.unit.agent.scenario import explorer_params

BOX = ((0.0, 0.0, 0.0), (8.0, 8.0, 2.0))
TARGET = (1, 1, 0)
"""The target GES: x and y in [2, 4) m."""
PEER = 1
Z = 1.0
Scan = tuple[np.ndarray, np.ndarray, np.ndarray]


def explorer() -> Explorer:
    return Explorer(0, explorer_params(*BOX), seed=0)


def voxel_centres(ex: Explorer) -> np.ndarray:
    """Centre of every voxel of the explorer's map, shape (*map.shape, 3)."""
    return ex.map.origin + (np.indices(ex.map.shape).transpose(1, 2, 3, 0) + 0.5) * ex.map.voxel


def peer_batch(free: np.ndarray, explored: list[tuple[int, int, int]] | None = None, *,
               seq: int = 1, history: np.ndarray | None = None) -> wire.Batch:
    """The peer's batch ``seq`` (sent at tick seq - 1): the voxels where ``free`` holds seen
    free, GES explored, and the H nodes it flew (``history``, (k, 3))."""
    idx = np.flatnonzero(free.reshape(-1))
    ges = explored or []
    delta = encode_delta(idx, np.full(idx.size, FREE))
    return wire.Batch(origin=PEER, seq=seq, t=(seq - 1) * 0.1, map_delta=delta,
                      ges_index=np.array(ges, np.int16).reshape(-1, 3),
                      ges_stage=np.full(len(ges), EXPLORED, np.uint8),
                      history=np.zeros((0, 3), np.float32) if history is None
                      else np.asarray(history, np.float32).reshape(-1, 3))


def known_but(ex: Explorer, lo: tuple[float, ...], hi: tuple[float, ...]) -> wire.Batch:
    """A peer's batch holding the whole box as free, but for the voxels in [lo, hi)."""
    centres = voxel_centres(ex)
    return peer_batch(~np.all((centres >= lo) & (centres < hi), axis=-1))


def peer_share(k: int, batches: list[wire.Batch]) -> wire.Share:
    """The peer's share of tick k: no record of its own (so it gets no part), only batches."""
    return wire.Share(src=PEER, k=k, t=k * 0.1, uavs=[], have={}, batches=batches)


Pilot = Callable[[Decision, np.ndarray], np.ndarray]


def to_path_end(d: Decision, position: np.ndarray) -> np.ndarray:
    """Perfect flight: the UAV is where its path ends."""
    return np.asarray(d.path[-1], float) if len(d.path) else position


def fly(ex: Explorer, world: wire.Batch, position: np.ndarray, ticks: range,
        pilot: Pilot = to_path_end, scans: Callable[[int], Scan | None] = lambda k: None,
        ) -> Iterator[tuple[int, Decision, np.ndarray]]:
    """Tick the explorer (the world's batch arrives at tick 0), moving the UAV by ``pilot``;
    yields (tick, decision, position at that tick)."""
    for k in ticks:
        shares = [peer_share(k, [world] if k == 0 else [])]
        d = ex.tick(k, k * 0.1, position, scans(k), shares)
        yield k, d, position
        position = pilot(d, position)


def goal_is(ex: Explorer, d: Decision, ges: tuple[int, int, int]) -> bool:
    return d.goal is not None and np.allclose(d.goal, ex.map.ges_center(ges))


def dropped_at(ex: Explorer, flight: Iterator[tuple[int, Decision, np.ndarray]]) -> int | None:
    """The first tick after the target was taken whose decision no longer aims at it."""
    taken = False
    for k, d, _ in flight:
        if goal_is(ex, d, TARGET):
            taken = True
        elif taken:
            return k
    return None


def told_peer(packets: list[wire.Packet], ges: tuple[int, int, int], stage: int) -> bool:
    """Whether a batch sent to the peer carries this stage of this GES."""
    for p in packets:
        if p.dst != PEER:
            continue
        for batch in wire.decode(p.payload, wire.Share).batches:
            for g, s in zip(batch.ges_index.tolist(), batch.ges_stage.tolist(), strict=True):
                if tuple(g) == ges and s == stage:
                    return True
    return False


# ------------------------------------------------------------------ dwell


def inside_world(ex: Explorer) -> wire.Batch:
    """The target's far half (x in [3, 4) m) unknown; the UAV can hover inside the rest."""
    return known_but(ex, (3.0, 2.0, 0.0), (4.0, 4.0, 2.0))


def test_a_target_with_little_left_is_explored_at_its_viewpoint_without_a_dwell():
    # a 0.6 x 0.6 x 1 m block of the target unknown (4.5% of it: open by the 97% rule),
    # 216 frontier voxels on its faces (2.7%): more than seen_tolerance, within visit_tolerance
    ex = explorer()
    world = known_but(ex, (3.0, 2.0, 0.0), (3.6, 2.6, 1.0))
    flight = list(fly(ex, world, np.array([2.5, 3.0, Z]), range(20)))
    assert goal_is(ex, flight[0][1], TARGET) and len(flight[0][1].path)
    k = dropped_at(ex, iter(flight))
    assert k is not None and k <= 3  # at the first viewpoint, not dwell_ticks later
    assert ex.map.stage(TARGET) == EXPLORED and ex.target_ends["visited"] == 1
    assert "safety net" not in ex.target_ends
    after = [p for _, d, _ in flight[k:] for p in d.packets]
    assert told_peer(after, TARGET, EXPLORED)


def test_a_dwell_inside_the_target_that_learns_nothing_deems_it_infeasible():
    ex = explorer()
    dwell = ex.params.dwell_ticks
    flight = list(fly(ex, inside_world(ex), np.array([2.5, 3.0, Z]), range(3 * dwell)))
    assert goal_is(ex, flight[0][1], TARGET) and ex.map.ges_of_point(flight[1][2]) == TARGET
    k = dropped_at(ex, iter(flight))
    assert k is not None and dwell <= k <= dwell + 2  # it scanned for dwell_time first
    assert ex.map.stage(TARGET) == INFEASIBLE and len(flight[k][1].path) == 0
    after = [p for _, d, _ in flight[k:] for p in d.packets]
    assert told_peer(after, TARGET, INFEASIBLE)  # the peers hear of it through a batch
    assert not any(told_peer(d.packets, TARGET, INFEASIBLE) for _, d, _ in flight[:k])


def test_a_dwell_that_still_adds_to_the_target_sets_it_aside_after_dwell_time():
    ex = explorer()
    p = ex.params
    dwell = p.dwell_ticks
    grid = np.stack(np.meshgrid(np.arange(2.05, 4.0, 0.1), np.arange(0.05, 2.0, 0.1),
                                indexing="ij"), axis=-1).reshape(-1, 2)
    every = dwell // 4

    def scans(k: int) -> Scan | None:
        """Every dwell_ticks / 4 ticks a scan that sees one more 0.1 m layer of the unknown
        half (400 voxels, 5% of the GES), up to 9 layers."""
        layer = k // every
        if k % every or not 1 <= layer <= 9:
            return None
        x = 3.0 + 0.1 * layer - 0.05
        ends = np.column_stack([np.full(len(grid), x), grid]).astype(np.float32)
        return np.array([2.5, 3.0, Z]), ends, np.zeros(len(ends), bool)

    flight = list(fly(ex, inside_world(ex), np.array([2.5, 3.0, Z]),
                      range(dwell + p.unreachable_ticks + 10), scans=scans))
    k = dropped_at(ex, iter(flight))
    assert k is not None and dwell <= k <= dwell + 2  # it scanned for dwell_time, no longer
    assert ex.map.stage(TARGET) == FRONTIER  # still learning: set aside, not condemned
    assert ex.target_ends["safety net"] == 1 and TARGET in ex._unreachable
    assert not any(goal_is(ex, d, TARGET) for _, d, _ in flight[k:k + p.unreachable_ticks - 1])


def edge_world(ex: Explorer) -> wire.Batch:
    """All of the target but a 0.6 m strip along its x = 2 m face unknown: the only cells of
    the target a UAV can hover at are the strip's, 0.1 m inside the GES."""
    return known_but(ex, (2.6, 2.0, 0.0), (4.0, 4.0, 2.0))


def short_of_the_path_end(d: Decision, position: np.ndarray) -> np.ndarray:
    """The UAV stops 0.25 m short of its path's end in x: outside the target GES."""
    return to_path_end(d, position) - np.array([0.25, 0.0, 0.0]) if len(d.path) else position


def test_a_dwell_at_the_targets_edge_first_sets_it_aside_then_deems_it_infeasible():
    ex = explorer()
    p = ex.params
    aims, stages, told = [], [], []
    for _, d, pos in fly(ex, edge_world(ex), np.array([1.5, 3.0, Z]),
                         range(DWELL_STRIKES * (p.dwell_ticks + p.unreachable_ticks) + 50),
                         pilot=short_of_the_path_end):
        aims.append(goal_is(ex, d, TARGET))
        stages.append(ex.map.stage(TARGET))
        told.append(told_peer(d.packets, TARGET, INFEASIBLE))
        assert ex.map.ges_of_point(pos) != TARGET  # it only ever gets to the edge
    assert aims[0]
    first_drop = aims.index(False)
    assert p.dwell_ticks <= first_drop <= p.dwell_ticks + 2
    again = aims.index(True, first_drop)
    assert again - first_drop >= p.unreachable_ticks - 1  # set aside for the rest...
    assert set(stages[:again]) == {FRONTIER} and not any(told[:again])  # ...not condemned
    # taken again after the rest, the second dwell at the edge condemns it and tells the peer
    second_drop = aims.index(False, again)
    assert p.dwell_ticks <= second_drop - again <= p.dwell_ticks + 2
    assert stages[second_drop] == INFEASIBLE and any(told[second_drop:])
    assert not any(aims[second_drop:])


# ------------------------------------------------------------------ stall guard


def corridor_world(ex: Explorer, gap: float = 0.0) -> wire.Batch:
    """Unknown but for a corridor 1.2 m wide at the UAV's height up to x = 6.1 m along y = 1
    m (its GES explored, the peer says) and the target GES (3, 0, 0) beyond it, half known: it
    hangs from the UAV's H node by an HF edge longer than LOCAL_PLAN. ``gap``: metres of
    unknown between the corridor's end and the target's known half (no path leads there)."""
    x, y, z = np.moveaxis(voxel_centres(ex), -1, 0)
    corridor = (x < 6.1) & (np.abs(y - 1.0) < 0.6) & (np.abs(z - Z) < 0.6)
    target = (x >= 6.0 + gap) & (x < 7.0 + gap) & (y < 2.0)
    return peer_batch(corridor | target, explored=[(0, 0, 0), (1, 0, 0), (2, 0, 0)])


def test_a_long_edge_next_to_the_uav_does_not_end_its_legs_where_it_is():
    # the farthest node within LOCAL_PLAN is the UAV's own H node: the leg goes on along the
    # route (legs ending at the UAV stalled, and a reachable target was set aside for good)
    ex = explorer()
    start = np.array([0.5, 1.0, Z])
    first = ex.tick(0, 0.0, start, None, [peer_share(0, [corridor_world(ex)])])
    assert goal_is(ex, first, (3, 0, 0))
    assert np.linalg.norm(first.path[-1] - start) >= MIN_LEG_PROGRESS
    assert first.path[-1][0] > start[0] + 4.0  # past the edge, at a viewpoint of the target
    assert ex.target_ends["no path"] == 0


def stalled_legs(ex: Explorer) -> tuple[np.ndarray, Callable[[], int]]:
    """Routes that swing: from now on the target counts as far, and every leg the explorer
    plans toward it leaves it as far along the graph as before (its path stays the first
    one). Returns where that path ends (the UAV is held there) and the count of legs planned."""
    first, legs = ex.path, [0]
    assert len(first)
    ex._final_leg, ex._reach = False, 2 * LOCAL_PLAN

    def no_closer(_: np.ndarray) -> bool:
        legs[0] += 1
        ex.path, ex._final_leg, ex._reach = first, False, 2 * LOCAL_PLAN
        return True

    ex._plan = no_closer  # type: ignore[method-assign]
    return np.asarray(ex.path[-1], float), lambda: legs[0]


def test_legs_that_bring_a_far_target_no_closer_set_it_aside():
    ex = explorer()
    p = ex.params
    d = ex.tick(0, 0.0, np.array([0.5, 1.0, Z]), None, [peer_share(0, [corridor_world(ex)])])
    assert goal_is(ex, d, (3, 0, 0))
    position, legs = stalled_legs(ex)
    aims = []
    for k in range(1, p.unreachable_ticks + 30):
        d = ex.tick(k, k * 0.1, position, None, [peer_share(k, [])])
        aims.append(goal_is(ex, d, (3, 0, 0)))
    first_drop = aims.index(False)
    assert first_drop == MAX_STALLED_LEGS - 1 and legs() >= MAX_STALLED_LEGS
    assert ex.target_ends["no path"] >= 1
    assert ex.map.stage((3, 0, 0)) == FRONTIER  # set aside, not condemned
    back = aims.index(True, first_drop)
    assert back - first_drop >= p.unreachable_ticks - 1  # then tried again


# ------------------------------------------------------------------ stopping point


def open_world(ex: Explorer) -> wire.Batch:
    """All known free but the far corner GES (3, 3, 0): a target far away."""
    return known_but(ex, (7.0, 7.0, 0.0), (8.0, 8.0, 2.0))


def first_path(velocity: np.ndarray, position: np.ndarray) -> tuple[Explorer, np.ndarray]:
    ex = explorer()
    world = open_world(ex)
    d = ex.tick(0, 0.0, position, None, [peer_share(0, [world])], velocity=velocity)
    assert goal_is(ex, d, (3, 3, 0)) and len(d.path) >= 2
    return ex, d.path.astype(float)


def test_a_new_path_starts_at_the_stopping_point_only_if_the_drift_keeps_clear():
    low = 0.5  # the lowest traversable cell centres: the box floor is a face of the box
    position = np.array([4.0, 4.0, low])
    level = np.array([1.1, 0.0, 0.0])
    ex, path = first_path(level, position)
    stop = position + level * 1.1 / (2 * ex.params.brake)
    np.testing.assert_allclose(path[0], position)
    np.testing.assert_allclose(path[1], stop, atol=1e-6)  # level drift: momentum planned for
    sinking = np.array([1.1, 0.0, -0.15])  # the stop would be below the lowest centres
    ex, path = first_path(sinking, position)
    drift = position + sinking * np.linalg.norm(sinking) / (2 * ex.params.brake)
    assert drift[2] < low and ex.free.is_traversable(drift[None])[0]  # inside a cell...
    np.testing.assert_allclose(path[0], position)
    assert np.linalg.norm(path[1] - drift) > 0.1  # ...but not clear of it: from the UAV
    slow = np.array([0.2, 0.0, 0.0])  # too slow to drift off a planning cell: from the UAV
    _, path = first_path(slow, position)
    np.testing.assert_allclose(path[0], position)
    assert np.linalg.norm(path[1] - position) > 0.1


# ------------------------------------------------------------------ final leg


A, B = (2, 1, 0), (0, 1, 0)
"""The final leg's target (x 4-6 m, y 2-4 m) and the one the partition gives instead (x 0-2 m)."""
P = np.array([5.3, 3.0, Z])
"""Where the peer is, from tick 5 on: inside A."""


def two_target_world(ex: Explorer) -> tuple[wire.Batch, wire.Batch]:
    """The peer's two batches: at tick 0 all free but B and a strip of A (x 4-4.5 m) facing
    the UAV, which flies around it; at tick 5 most of B, and the H node where the peer is."""
    centres = voxel_centres(ex)
    x, y = centres[..., 0], centres[..., 1]
    in_b = (x < 2.0) & (y >= 2.0) & (y < 4.0)
    strip = (x >= 4.0) & (x < 4.5) & (y >= 2.0) & (y < 4.0)
    first = peer_batch(~in_b & ~strip)
    b_seen = np.flatnonzero((in_b & (x >= 0.5)).reshape(-1))
    second = wire.Batch(origin=PEER, seq=2, t=0.5,
                        map_delta=encode_delta(b_seen, np.full(b_seen.size, FREE)),
                        ges_index=np.zeros((0, 3), np.int16), ges_stage=np.zeros(0, np.uint8),
                        history=P[None].astype(np.float32))
    return first, second


def along(d: Decision, position: np.ndarray, step: float = 0.1) -> np.ndarray:
    """A slow UAV: ``step`` metres along its path, toward the waypoint after the nearest."""
    if len(d.path) < 2:
        return position
    path = d.path.astype(float)
    nxt = path[min(int(np.argmin(np.linalg.norm(path - position, axis=1))) + 1, len(path) - 1)]
    gap = float(np.linalg.norm(nxt - position))
    return nxt if gap <= step else position + (nxt - position) * (step / gap)


def test_a_uav_on_its_final_leg_keeps_its_target_when_the_partition_gives_it_away():
    ex = explorer()
    first, second = two_target_world(ex)
    position = np.array([3.0, 3.0, Z])
    a_goal = tuple(float(c) for c in ex.map.ges_center(A))
    seen = {}
    for k in range(31):
        shares = [peer_share(k, [first] if k == 0 else [second] if k == 5 else [])]
        if k >= 5:  # the peer is at A; from tick 12 on it says it flies there
            goal = a_goal if k >= 12 else None
            shares[0].uavs.append(wire.UavRecord(uav=PEER, t=k * 0.1, position=tuple(P),
                                                 goal=goal))
        d = ex.tick(k, k * 0.1, position, None, shares)
        seen[k] = d
        position = along(d, position)
    assert goal_is(ex, seen[0], A)
    # tick 10: the partition gives A to the peer (it is in A) and B to this UAV, which keeps A
    alloc, ext = seen[10].allocation, seen[10].extended
    assert seen[10].allocated and alloc.owner[ext.frontier_of(A)] == PEER
    assert alloc.owner[ext.frontier_of(B)] == 0
    assert all(goal_is(ex, seen[k], A) for k in range(20))
    # tick 20: the peer, nearer A, says it flies to A: this UAV turns to its own part
    assert seen[20].allocated and goal_is(ex, seen[20], B)


# ------------------------------------------------------------------ run-on past the viewpoint


def two_ahead_world(ex: Explorer) -> wire.Batch:
    """All known free but two blocks ahead of the UAV along x: in the target (x 3.5-4 m) and
    in GES (3, 1, 0) beyond it (x 7.5-8 m)."""
    centres = voxel_centres(ex)
    x, y = centres[..., 0], centres[..., 1]
    row = (y >= 2.5) & (y < 3.5)
    return peer_batch(~(row & (((x >= 3.5) & (x < 4.0)) | (x >= 7.5))))


def test_the_final_leg_runs_on_past_its_viewpoint_toward_the_next_target():
    start = np.array([0.5, 3.0, Z])
    for fly_through in (True, False):
        ex = Explorer(0, explorer_params(*BOX, fly_through=fly_through), seed=0)
        d = ex.tick(0, 0.0, start, None, [peer_share(0, [two_ahead_world(ex)])])
        assert goal_is(ex, d, TARGET) and ex._final_leg
        end = ex.path[-1].astype(float)
        if not fly_through:
            assert np.array_equal(d.path, ex.path)  # it brakes to a stop at the viewpoint
            continue
        assert len(d.path) == len(ex.path) + 1 and np.array_equal(d.path[:-1], ex.path)
        run_on = d.path[-1] - end
        assert np.isclose(np.linalg.norm(run_on), ex.params.runout, atol=1e-4)
        assert run_on[0] > 0.9 * ex.params.runout  # on toward the next target, along +x
        again = ex.tick(1, 0.1, start, None, [peer_share(1, [])])
        assert np.array_equal(again.path, d.path)  # the same array: the world keeps progress


def test_a_uav_that_must_dwell_comes_back_to_its_viewpoint():
    ex = explorer()
    d = ex.tick(0, 0.0, np.array([0.5, 3.0, Z]), None, [peer_share(0, [two_ahead_world(ex)])])
    viewpoint = ex.path[-1].copy()
    assert len(d.path) == len(ex.path) + 1  # running on past the viewpoint
    beyond = np.asarray(d.path[-1], float)  # where the UAV got to, the target still open
    ex._hold(beyond)
    flown = ex._commanded()
    assert len(flown) == 2 and np.allclose(flown[0], beyond) and np.allclose(flown[1], viewpoint)
    ex._hold(beyond)
    assert ex._commanded() is flown  # held once: no run-on again, no new path


def test_the_path_check_sees_cells_closed_after_it_found_the_path_clear():
    """``_path_clear`` keeps that a path's rest was clear while the path and the grid stay the
    same: a rest further on is then clear too; a grid change or a UAV back behind makes it look
    again."""
    ex = explorer()
    fs = ex.free
    fs.trav[2:38, 2:38, 3:7] = True
    fs.version += 1
    ex.path = np.array([[1.0, 1.0, Z], [3.0, 1.0, Z], [5.0, 1.0, Z], [7.0, 1.0, Z]], np.float32)
    assert ex._path_clear(np.array([1.0, 1.0, Z]))
    assert ex._path_clear(np.array([5.0, 1.0, Z]))  # further on: clear again
    fs.trav[30, 5, 5] = False  # the last segment, cell (6.0-6.2, 1.0-1.2)
    fs.version += 1
    assert not ex._path_clear(np.array([5.0, 1.0, Z]))
    fs.trav[30, 5, 5] = True
    fs.version += 1
    assert ex._path_clear(np.array([5.0, 1.0, Z]))
    fs.trav[20, 5, 5] = False  # the 3-5 m segment: behind a UAV at 7 m (checked from 5 m on)
    fs.version += 1
    assert ex._path_clear(np.array([7.0, 1.0, Z]))
    assert not ex._path_clear(np.array([3.0, 1.0, Z]))  # back behind it: looked at again


# ------------------------------------------------------------------ islands


def test_a_uav_whose_frontiers_are_all_on_an_island_joins_it_and_flies_again():
    """A peer's chain of H nodes (and the frontiers beside it) arrives with the room it flew
    through, x >= 5 m, before the way there is mapped: it links to itself only. Once the
    corridor (y < 2 m) is mapped, nothing links it again while the UAV, with no frontier it can
    reach, holds; at its next allocation it joins the island, and at the one after it flies."""
    ex = explorer()
    centres = voxel_centres(ex)
    x, y = centres[..., 0], centres[..., 1]
    room = (x < 2.0) | ((x >= 5.0) & ~((x >= 7.0) & (y >= 6.0)))
    chain = np.array([[1.0, 3.0, Z], [5.5, 1.0, Z], [6.5, 3.0, Z], [6.5, 5.0, Z]], np.float32)
    first = peer_batch(room, history=chain)
    second = peer_batch((x >= 2.0) & (x < 5.0) & (y < 2.0), seq=2)  # the corridor
    position = np.array([1.0, 1.0, Z])
    goals = {}
    for k in range(21):
        batches = [first] if k == 0 else [second] if k == 1 else []
        d = ex.tick(k, k * 0.1, position, None, [peer_share(k, batches)])
        goals[k] = d.goal
    assert goals[10] is None and ex.graph.nodes_of_kind("F")
    assert goals[20] is not None
    assert ex.islands_joined > 0


# ------------------------------------------------------------------ planning metric


def test_the_explorer_scores_targets_in_the_planning_metric_it_is_given(monkeypatch) -> None:
    """``agent.planning_metric`` reaches the planner (its two readings are tested there)."""
    import agent.explorer

    seen: list[str] = []

    def spy(*args, **kwargs):
        seen.append(kwargs["metric"])
        return choose_target(*args, **kwargs)

    monkeypatch.setattr(agent.explorer, "choose_target", spy)
    for metric in ("path", "partition"):
        seen.clear()
        ex = Explorer(0, explorer_params(*BOX, metric="euclidean", planning_metric=metric),
                      seed=0)
        flight = list(fly(ex, inside_world(ex), np.array([2.5, 3.0, Z]), range(2)))
        assert goal_is(ex, flight[0][1], TARGET)
        assert seen and set(seen) == {metric}
