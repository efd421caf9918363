"""One UAV's decisions each tick (Algorithm 1), with no network in sight.

``Explorer.tick`` takes what arrived for tick k (own pose, own scan, peers' shares) and returns
what to do: the path to fly, the packets to hand to the radio, and a status. ``agent.node``
is the only code that moves these over Zenoh, so this whole loop is testable in-process.

Choices where the paper is open:

* Allocation (extension + distances + partition + assignment) runs every ``alloc_period``;
  tau times each. With ``replan = "paper"`` (the default, III-B) a UAV whose target is done
  between allocations picks the next from the partition in force, read on the graph of now,
  the frontiers it found since given to it by the paper's rule (``agent.planner``); with
  ``"immediate"`` the allocation also runs again at once. An allocation takes effect
  ``alloc_latency`` after it starts (the UAV flies its plan meanwhile).
* Targets are base-graph frontier nodes of the UAV's own part (extension nodes shape the
  partition; they are undiscovered, so no path leads into them). Far ones are approached leg
  by leg along the graph; the final leg goes over known free space to a viewpoint of the
  target's remaining unknown (``agent.viewpoint``; into the GES when no cell sees it), and is
  re-aimed up to MAX_AIMS times as what is left moves. The next-target score adds the
  braking detour of a turn at the current speed (``agent.turn_cost``).
* A GES is done when nothing more of it can be seen (``agent.viewpoint.mark_seen``, on every
  GES a scan or a peer's batch changed), usually before the UAV gets there; the next path
  then starts from the UAV's stopping point, so flight does not stop at a target. At its last
  viewpoint a UAV deems the GES explored when at most ``visit_tolerance`` of it is left
  ("visited"), and gives it up at once when no reachable cell sees any of the rest
  ("unseeable": set aside, or infeasible from inside it or the DWELL_STRIKES-th time). The
  dwell (``dwell_time`` at the path's end learning less than DWELL_MIN_GAIN of what is left)
  is only a safety net.
* A target the UAV finds no path to (or whose legs stall) is set aside for
  ``unreachable_rest`` and deemed infeasible for good, and the peers told, the
  ``no_path_tries``-th time, so no frontier without a path keeps a swarm cycling.
* How each target ended is counted (TARGET_ENDS, ``target_ends``) for the status and summary
  records, and so for ``swarm report``.
* Peers are M nodes at their last known position while their record is younger than
  ``knowledge_timeout``; older ones get no work.
* Own observations (voxel changes, GES stages touched, new History nodes) are cut into one
  numbered batch every share period; peers' batches are relayed as they are.
"""

from __future__ import annotations

import time
from collections import Counter, deque
from dataclasses import dataclass, field

import numpy as np

from agent.extension import extend
from agent.freespace import FreeSpace
from agent.graph import ExplorationGraph, as_ges
from agent.knowledge import Knowledge
from agent.mapping import (
    EXPLORED,
    FRONTIER,
    INFEASIBLE,
    Ges,
    ScanDelta,
    VoxelMap,
    decode_delta,
    encode_delta,
)
from agent.params import ExplorerParams
from agent.partition import Allocation, allocate
from agent.planner import (
    assign_new_frontiers,
    base_frontier,
    carry_over,
    choose_target,
    graph_route,
)
from agent.update import GraphUpdater
from agent.viewpoint import mark_seen, turn_penalty, view_path
from swarm.wire import Packet, Share


@dataclass
class Decision:
    path: np.ndarray
    packets: list[Packet]
    allocated: bool
    tau_ms: float
    goal: np.ndarray | None
    allocation: Allocation | None = None
    extended: ExplorationGraph | None = None


@dataclass
class _Pending:
    """Own observations since the last batch."""

    indices: list[np.ndarray] = field(default_factory=list)
    states: list[np.ndarray] = field(default_factory=list)
    ges: set[tuple[int, int, int]] = field(default_factory=set)
    history: list[np.ndarray] = field(default_factory=list)


class Explorer:
    def __init__(self, uav: int, params: ExplorerParams, *, seed: int) -> None:
        """UAV ``uav``'s explorer; ``params`` from ``ExplorerParams.build`` (the scenario)."""
        self.uav = uav
        self.params = params
        self.s = params.settings
        self.dt = params.dt
        self.velocity = np.zeros(3)
        self.map = VoxelMap(params.map)
        self.free = FreeSpace(self.map, params.free)
        self.graph = ExplorationGraph()
        self.updater = GraphUpdater(self.graph, self.map, self.free, uav, params.update)
        self.knowledge = Knowledge(uav, params.share)
        self.rng = np.random.default_rng([seed, uav])
        self.allocation: Allocation | None = None
        self.extended: ExplorationGraph | None = None
        self.target_ges: tuple[int, int, int] | None = None
        self.path = np.zeros((0, 3), np.float32)
        self._pending = _Pending()
        self._unreachable: dict[tuple[int, int, int], int] = {}
        self._retry_k = 0
        self._dwell_since: int | None = None
        self._dwell_known = 0  # known voxels of the target when the dwell (re)started
        self._dwell_gain = 0.0  # newly known voxels that count as still learning
        self._dwell_strikes: dict[tuple[int, int, int], int] = {}
        self._final_leg = False
        self._reach = np.inf  # graph distance to the target when the current path was planned
        self._stalled_legs = 0
        self._aims = 0  # new paths toward the rest of the target, from its viewpoints
        self._peer_pos: dict[int, np.ndarray] = {}
        self._no_path: Counter[Ges] = Counter()
        self._end_reason: str | None = None
        self.target_ends: Counter[str] = Counter()
        """How targets ended (TARGET_ENDS), for the status and summary records."""
        self.taus: list[float] = []
        self._pending_allocs: deque[tuple[int, ExplorationGraph, Allocation]] = deque()
        """Allocations computed but not yet in force (alloc_latency): (due tick, G_ext, it)."""
        self.merged_batches = 0

    # ------------------------------------------------------------------ one tick
    def tick(
        self,
        k: int,
        t: float,
        position: np.ndarray,
        scan: tuple[np.ndarray, np.ndarray, np.ndarray] | None,
        shares: list[Share],
        velocity: np.ndarray | None = None,
    ) -> Decision:
        position = np.asarray(position, float)
        self.velocity = np.zeros(3) if velocity is None else np.asarray(velocity, float)
        deltas = []
        if scan is not None:
            deltas.append(self._integrate_own(*scan))
        for share in shares:
            deltas.extend(self._merge(share, k))
        self._mark_seen(deltas)
        before, self._end_reason = self.target_ges, None
        if self.target_ges is not None and self._near_viewpoint(position):
            self._visited(self.target_ges)  # before the allocation, which then runs at once
        report = self.updater.step(position, deltas)
        for h in report.added_history:
            self._pending.history.append(self.graph.position(h))
        self._sync_peers(t, relink=k % self.params.alloc_ticks == 0)
        if k % self.knowledge.params.beacon_ticks == 0:
            self._cut_batch(t)

        allocated, tau_ms = False, 0.0
        if self._pending_allocs and k >= self._pending_allocs[0][0]:
            self._install(k, position)
        periodic = k % self.params.alloc_ticks == 0
        retry = not self._target_valid() and k >= self._retry_k
        if periodic or (retry and self.s.replan == "immediate"):
            tau_ms = self._allocate(k, position)
            allocated = True
            if self.target_ges is None:
                self._retry_k = k + self.params.alloc_ticks  # nothing to do: the next period
        elif retry:
            self._choose_between(k, position)
            if self.target_ges is None:
                self._retry_k = k + self.params.alloc_ticks
        elif self._at_path_end(position):
            self._next_leg(k, position)
        elif not self._path_clear(position) and not self._plan(position):
            self.target_ges = None  # new obstacles cut the path and no other way is known
        if before is not None and self.target_ges != before:
            self._count_end(before)
        goal = None if self.target_ges is None else self.map.ges_center(self.target_ges)
        # the beacon carries this tick's decision: recorded before it, a UAV announced each goal
        # one allocation late
        self.knowledge.update_self(t, tuple(position), None if goal is None else tuple(goal))
        packets = self.knowledge.outgoing(k, t)
        return Decision(self.path, packets, allocated, tau_ms, goal, self.allocation, self.extended)

    # ------------------------------------------------------------------ map and knowledge
    def _integrate_own(
        self,
        origin: np.ndarray,
        ends: np.ndarray,
        hits: np.ndarray,
    ) -> ScanDelta:
        delta = self.map.integrate(np.asarray(origin, float), ends, hits)
        if len(delta):
            self._pending.indices.append(delta.indices)
            self._pending.states.append(delta.states)
        self._pending.ges.update(delta.changed_ges)
        return delta

    def _merge(self, share: Share, k: int) -> list[ScanDelta]:
        out = []
        for batch in self.knowledge.receive(share, k):
            self.merged_batches += 1
            if batch.map_delta:
                idx, st = decode_delta(batch.map_delta)
                out.append(self.map.apply(idx, st))
            for g, stage in zip(batch.ges_index, batch.ges_stage, strict=True):
                self.map.set_stage(as_ges(g), int(stage))
            for h in batch.history:
                self.updater.add_remote_history(h)
        return out

    def _cut_batch(self, t: float) -> None:
        p = self._pending
        if p.indices:
            idx = np.concatenate(p.indices)
            st = np.concatenate(p.states)
            order = np.argsort(idx, kind="stable")
            idx, st = idx[order], st[order]
            last = np.r_[idx[1:] != idx[:-1], True]  # the latest state of each voxel
            delta = encode_delta(idx[last], st[last])
        else:
            delta = b""
        ges = sorted(p.ges)
        stages = [self.map.stage(g) for g in ges]
        self.knowledge.record_own(
            t,
            delta,
            np.array(ges, np.int16).reshape(-1, 3),
            np.array(stages, np.uint8),
            np.array(p.history, np.float32).reshape(-1, 3),
        )
        self._pending = _Pending()

    def _sync_peers(self, t: float, relink: bool) -> None:
        """M nodes for the peers worth allocating to, at their last known position."""
        known = self.knowledge.known_uavs(t, self.s.knowledge_timeout)
        for uav, node in list(self.graph.uavs().items()):
            if uav != self.uav and uav not in known:
                self.graph.remove_node(node)
        for uav, rec in known.items():
            pos = np.asarray(rec.position, float)
            last = self._peer_pos.get(uav)
            moved = last is None or float(np.linalg.norm(last - pos)) > PEER_MOVED
            if uav != self.uav and (moved or relink or self.graph.uav_node(uav) is None):
                self.updater.set_peer_uav(uav, pos)
                self._peer_pos[uav] = pos

    def _mark_seen(self, deltas: list[ScanDelta]) -> None:
        """FRONTIER GES that nothing more can be seen of are explored (``agent.viewpoint``);
        peers learn it from the next batch."""
        self._pending.ges.update(mark_seen(self.map, deltas, self.s.seen_tolerance))

    def _count_end(self, ges: Ges) -> None:
        """Why the target of the tick's start is no longer the target (TARGET_ENDS)."""
        stage = self.map.stage(ges)
        if self._end_reason is not None:
            reason = self._end_reason
        elif stage == EXPLORED:
            reason = "explored"
        elif stage == INFEASIBLE:
            reason = "infeasible"
        else:
            reason = "reassigned"
        self.target_ends[reason] += 1

    def _no_path_to(self, ges: Ges, k: int) -> None:
        """No path to ``ges`` (or its legs stalled): set aside for a while, and deemed
        infeasible for good (and the peers told) the no_path_tries-th time, so a frontier that
        cannot be reached cannot keep UAVs cycling."""
        self._no_path[ges] += 1
        if self._no_path[ges] >= self.s.no_path_tries:
            self.map.set_stage(ges, INFEASIBLE)
            self._pending.ges.add(ges)
            self._end_reason = "infeasible"
        else:
            self._unreachable[ges] = k + self.params.unreachable_ticks
            self._end_reason = "no path"

    # ------------------------------------------------------------------ allocation, planning
    def _target_valid(self) -> bool:
        if self.target_ges is None:
            return False
        return self.map.stage(self.target_ges) == FRONTIER and \
            self.graph.frontier_of(self.target_ges) is not None

    def _allocate(self, k: int, position: np.ndarray) -> float:
        if self.graph.uav_node(self.uav) is None:
            return 0.0
        start = time.perf_counter()
        uav_positions = {u: self.graph.position(n) for u, n in self.graph.uavs().items()}
        ext = extend(self.graph, self.s.ext, undiscovered=self.map.undiscovered,
                     penalty=self.s.rho_ff, ges_size=self.s.ges_size,
                     uav_positions=uav_positions, rng=self.rng, origin=self.params.map.box_min,
                     window=self.s.samp_window, samples=self.s.samp_samples)
        alloc = allocate(ext, self.s.method, self.s.metric, rng=self.rng,
                         max_iter=self.s.kmedoids_iters,
                         cell_medoids=self.s.planning_medoid == "cell")
        tau_ms = (time.perf_counter() - start) * 1000
        self.taus.append(tau_ms)
        latency = self.params.alloc_latency_ticks
        if latency == 0:
            self.extended, self.allocation = ext, alloc
            self._choose(k, position, ext, alloc)
        else:
            self._pending_allocs.append((k + latency, ext, alloc))
            if not self._target_valid():
                self._choose_between(k, position)
        return tau_ms

    def _install(self, k: int, position: np.ndarray) -> None:
        """The latest allocation whose latency has run out takes effect, read on the graph of
        now (``planner.carry_over``), and targets are chosen from it."""
        while self._pending_allocs and self._pending_allocs[0][0] <= k:
            _, self.extended, self.allocation = self._pending_allocs.popleft()
        self._choose_between(k, position)

    def _choose_between(self, k: int, position: np.ndarray) -> None:
        """A target from the partition in force, on the graph of now, with the frontiers found
        since given by the paper's rule (``planner.assign_new_frontiers``); none before the
        first allocation."""
        if self.allocation is None or self.extended is None:
            return
        alloc = carry_over(self.allocation, self.extended, self.graph)
        alloc = assign_new_frontiers(self.graph, alloc, self.uav, self.graph.nodes_of_kind("F"))
        self._choose(k, position, self.graph, alloc)

    def _choose(self, k: int, position: np.ndarray, graph: ExplorationGraph,
                alloc: Allocation) -> None:
        """The best target of ``alloc`` on ``graph`` there is a path to; targets without one
        rest for a while."""
        self._unreachable = {g: until for g, until in self._unreachable.items() if until > k}
        if self._finishing(position, k * self.dt):
            return
        excluded = {n for n in graph.nodes_of_kind("F") if graph.ges_of(n) in self._unreachable}
        penalty = turn_penalty(position, self.velocity, self.params.brake) \
            if self.s.turn_cost else None
        for _ in range(MAX_TARGET_TRIES):
            target = choose_target(graph, alloc, self.uav, w_uav=self.s.w_uav,
                                   w_medoid=self.s.w_medoid, exclude=excluded, penalty=penalty,
                                   include_extension=self.s.extension_targets)
            if target is not None:
                target = base_frontier(graph, target)
            ges = None if target is None else graph.ges_of(target)
            if ges is not None and ges == self.target_ges and len(self.path) \
                    and self._path_clear(position):
                return  # same target, path still good: keep flying it
            if ges != self.target_ges:
                self._dwell_since, self._stalled_legs, self._aims = None, 0, 0
            self.target_ges = ges
            if target is None or ges is None:
                self.path = np.zeros((0, 3), np.float32)  # nothing to do: hold
                return
            if self._plan(position):
                return
            self._no_path_to(ges, k)
            excluded.add(target)
        self.target_ges = None
        self.path = np.zeros((0, 3), np.float32)

    def _finishing(self, position: np.ndarray, t: float) -> bool:
        """On the final leg to a target that is still a frontier: keep it whatever the new
        partition says, unless a peer known to be closer flies to the same one. Parts swing as
        UAVs move (K-medoids' assignment flips between near-equal matchings), and UAVs that turn
        away from a target a few metres off never finish it."""
        ges = self.target_ges
        if ges is None or not (self._final_leg and self._target_valid() and len(self.path)
                               and self._path_clear(position)):
            return False
        goal = self.map.ges_center(ges)
        mine = (float(np.linalg.norm(position - goal)), self.uav)
        for uav, rec in self.knowledge.known_uavs(t, self.s.knowledge_timeout).items():
            if uav == self.uav or rec.goal is None:
                continue
            peer = (float(np.linalg.norm(np.asarray(rec.position) - goal)), uav)
            if np.allclose(rec.goal, goal, atol=SAME_GOAL) and peer < mine:
                return False
        return True

    def _at_path_end(self, position: np.ndarray) -> bool:
        return bool(len(self.path)) and \
            float(np.linalg.norm(self.path[-1] - position)) < ARRIVAL_RADIUS

    def _path_clear(self, position: np.ndarray) -> bool:
        """Whether the rest of the path is still traversable (new obstacles may have been
        mapped): its segments sampled every PATH_CHECK_STEP must lie in traversable cells.

        Sampled from the waypoint behind the UAV on, never from the path's first point (where
        the UAV was when it planned, possibly within the clearance of a wall it flies along).
        """
        if len(self.path) < 3:
            return True
        pts = self.path.astype(np.float64)
        ahead = int(np.argmin(np.linalg.norm(pts - position, axis=1)))
        rest = pts[max(ahead - 1, 1):]
        if len(rest) < 2:
            return True
        seg = np.diff(rest, axis=0)
        n = np.maximum(np.ceil(np.linalg.norm(seg, axis=1) / PATH_CHECK_STEP).astype(int), 1)
        samples = np.vstack([a + np.outer(np.arange(m) / m, d)
                             for a, d, m in zip(rest[:-1], seg, n, strict=True)] + [rest[-1:]])
        return bool(self.free.is_traversable(samples).all())

    def _next_leg(self, k: int, position: np.ndarray) -> None:
        """At the end of the path: plan the next leg; if there is none to fly (the UAV is at
        its target GES) and scanning stops adding to what is known of it, what is left cannot
        be seen from there. From inside the GES that means from its free space: it is deemed
        infeasible (paper stage 3) and the peers are told through the next batch. A UAV that
        could only reach the GES's edge sets it aside instead (another approach, or a peer, may
        see the rest), and deems it infeasible the DWELL_STRIKES-th time."""
        if self.target_ges is None:
            return
        if not self._final_leg:
            before = self._reach
            if not self._plan(position):
                self.target_ges = None
            elif self._reach > before - MIN_LEG_PROGRESS:
                self._stalled_legs += 1
                if self._stalled_legs >= MAX_STALLED_LEGS:  # routes swing: leave it for a while
                    self._no_path_to(self.target_ges, k)
                    self.target_ges, self.path = None, np.zeros((0, 3), np.float32)
            else:
                self._stalled_legs = 0
            if self.target_ges is None or not self._at_path_end(position):
                self._dwell_since = None
                return
        elif self._visited(self.target_ges):
            return
        elif self._aims < MAX_AIMS:
            outcome = self._aim_again(position)
            if outcome == _AIMED:
                self._aims += 1
                self._dwell_since = None
                return
            if outcome == _UNSEEABLE:
                self._give_up(k, position, "unseeable")
                return
        free, occupied, _ = self.map.ges_counts(self.target_ges)
        known = free + occupied
        if self._dwell_since is None or known >= self._dwell_known + self._dwell_gain:
            # (re)start: still learning, keep scanning
            left = len(self.map.frontier_voxels(self.target_ges))
            self._dwell_since, self._dwell_known = k, known
            self._dwell_gain = max(DWELL_MIN_VOXELS, DWELL_MIN_GAIN * left)
        elif k - self._dwell_since >= self.params.dwell_ticks:
            self._give_up(k, position, "safety net")

    def _near_viewpoint(self, position: np.ndarray) -> bool:
        """On the final leg to a target still open, within VISIT_RADIUS of the path's end."""
        return self._final_leg and self._target_valid() and bool(len(self.path)) and \
            float(np.linalg.norm(self.path[-1] - position)) < VISIT_RADIUS

    def _visited(self, ges: Ges) -> bool:
        """Near the target's viewpoint: explored if what is left is within visit_tolerance
        (the rest is edges the rays graze; the UAV flies on instead of braking to hover)."""
        _, _, total = self.map.ges_counts(ges)
        if len(self.map.frontier_voxels(ges)) > self.s.visit_tolerance * total:
            return False
        self.map.set_stage(ges, EXPLORED)
        self._pending.ges.add(ges)
        self._end_reason = "visited"
        self._drop_target()
        return True

    def _aim_again(self, position: np.ndarray) -> str:
        """At a viewpoint with the target still open: a path to where the rest is seen from
        (what is left moved as the UAV saw more), else into the GES (_AIMED); _UNSEEABLE when
        no reachable cell sees any of the rest; _HERE when nothing new is to be flown to (the
        dwell, the safety net, runs)."""
        ges = self.target_ges
        assert ges is not None
        radius = _search_radius(self._reach)
        aim = view_path(self.free, self.map, position, ges, radius, self.s.view_distance,
                        self.params.sight)
        if aim.unseeable:
            return _UNSEEABLE
        path = aim.path
        if path is None or float(np.linalg.norm(path[-1] - position)) < ARRIVAL_RADIUS:
            if self.map.ges_of_point(position) == ges:
                return _HERE
            path = self.updater.path_to_ges(position, ges, radius)
        if path is None or float(np.linalg.norm(path[-1] - position)) < ARRIVAL_RADIUS:
            return _HERE
        self.path = np.asarray(path, np.float32)
        return _AIMED

    def _give_up(self, k: int, position: np.ndarray, reason: str) -> None:
        ges = self.target_ges
        assert ges is not None
        inside = self.map.ges_of_point(position) == ges
        strikes = self._dwell_strikes.get(ges, 0) + 1
        self._dwell_strikes[ges] = strikes
        if inside or strikes >= DWELL_STRIKES:
            self._deem_infeasible(ges)
        else:
            self._unreachable[ges] = k + self.params.unreachable_ticks
            self._drop_target()
        self._end_reason = reason

    def _deem_infeasible(self, ges: Ges) -> None:
        """``ges`` cannot be finished (paper stage 3); the peers learn it from the next batch."""
        self.map.set_stage(ges, INFEASIBLE)
        self._pending.ges.add(ges)
        self._end_reason = "infeasible"
        self._drop_target()

    def _drop_target(self) -> None:
        self.target_ges, self._dwell_since = None, None
        self.path = np.zeros((0, 3), np.float32)

    def _plan(self, position: np.ndarray) -> bool:
        """Path toward the target GES; False when there is none.

        Near targets (graph distance up to LOCAL_PLAN) get a direct free-space path into the
        GES; far ones a path to the farthest node of the graph path within that distance, so
        every search stays in a small window and the graph's own structure guides the rest.
        """
        self.path = np.zeros((0, 3), np.float32)
        if self.target_ges is None:
            return False
        me = self.graph.uav_node(self.uav)
        goal = self.graph.frontier_of(self.target_ges)
        if me is None or goal is None:
            return False
        route = graph_route(self.graph, me, goal)
        if route is None:
            return False
        nodes, dist = route
        reach = float(dist[-1])
        self._reach = reach
        self._final_leg = reach <= LOCAL_PLAN
        start = self._stopping_point(position)
        if self._final_leg:
            radius = _search_radius(reach)
            path = view_path(self.free, self.map, start, self.target_ges, radius,
                             self.s.view_distance, self.params.sight).path
            if path is None:  # no viewpoint sees the rest: into the GES, as its HF edge goes
                path = self.updater.path_to_ges(start, self.target_ges, radius)
        else:
            i = int(np.searchsorted(dist, LOCAL_PLAN, side="right")) - 1
            via = nodes[max(i, 1)]
            path = self.free.path(start, self.graph.position(via),
                                  _search_radius(float(dist[max(i, 1)])))
        if path is None:
            return False
        if start is not position:
            path = np.vstack([position, path])
        self.path = np.asarray(path, np.float32)
        return True

    def _stopping_point(self, position: np.ndarray) -> np.ndarray:
        """Where a new path should start so that momentum is planned for: where the UAV would
        stop braking now if that drift is in line of sight (every sample amid traversable
        cells, as the smoothed path itself), else the UAV itself. A sample merely inside a
        traversable cell may lie a half cell nearer the wall than the cell's centre: a UAV
        sinking toward the floor planned from ever lower stopping points until it touched."""
        v = self.velocity
        speed = float(np.linalg.norm(v))
        if speed < DRIFT_MIN_SPEED:
            return position
        stop = position + v * (speed / (2.0 * self.params.brake))
        return stop if self.free.line_of_sight(position, stop) else position


TARGET_ENDS = ("explored", "visited", "infeasible", "unseeable", "safety net", "no path",
               "reassigned")
"""How a target stops being the target: explored (seen, by this UAV or a peer), visited
(within visit_tolerance at its last viewpoint), infeasible (deemed so: the map's seal rule,
no path no_path_tries times, or a peer's word), unseeable (no reachable cell sees the rest),
safety net (the dwell timed out at the target), no path (set aside for unreachable_rest),
reassigned (another target chosen while it was still a frontier)."""
DWELL_MIN_GAIN = 0.1
DWELL_MIN_VOXELS = 8
"""A UAV dwelling at its target counts as still learning while it comes to know voxels of it
worth DWELL_MIN_GAIN of the frontier voxels left when the dwell (re)started (at least
DWELL_MIN_VOXELS): measured against what can still be seen, not the GES's size, since voxels
inside walls never become known."""
DWELL_STRIKES = 2
"""Dwells given up at the edge of a GES before it is deemed infeasible; earlier ones only set
it aside."""
LOCAL_PLAN = 6.0
"""Graph distance (m) within which a target gets a direct free-space path."""
MAX_TARGET_TRIES = 4
MAX_AIMS = 3
"""Viewpoints (or entries into the GES) tried in turn at one target before the dwell runs."""
MIN_LEG_PROGRESS = 1.0
MAX_STALLED_LEGS = 3
"""Legs toward a far target that bring it less than MIN_LEG_PROGRESS (m of graph distance)
closer, in a row, before the target is set aside as unreachable for now."""
VISIT_RADIUS = 1.0
"""Distance (m) to the final leg's end within which a target with little left is deemed
visited: before the UAV brakes for the viewpoint (Dong et al. re-target within 1 m of it)."""
ARRIVAL_RADIUS = 0.4
"""Distance (m) to a path's end within which the leg counts as flown (the next one is planned,
or the dwell at the target runs): two planning cells, so the UAV need not settle exactly on
the last waypoint."""
PATH_CHECK_STEP = 0.1
"""Step (m) at which the rest of the path is sampled for traversability: half a planning cell,
one voxel."""
DRIFT_MIN_SPEED = 0.3
"""Speed (m/s) below which a new path starts at the UAV itself: braking from it drifts 3 cm
at 1.5 m/s^2, well within a planning cell."""
DETOUR_FACTOR = 1.25
DETOUR_SLACK = 1.5
"""A free-space search toward a point at graph distance d is bounded at DETOUR_FACTOR * d +
DETOUR_SLACK (m): the route is measured between graph nodes, while the path starts at the
UAV's stopping point and may end anywhere in the target GES, so it may be somewhat longer;
a search much wider than the route would only cost time."""
PEER_MOVED = 0.05
"""Distance (m) a peer's record must move before its M node is moved (and relinked)."""
SAME_GOAL = 1e-3
"""Tolerance (m) within which a peer's announced goal is the same GES centre as ours."""


_AIMED, _UNSEEABLE, _HERE = "aimed", "unseeable", "here"
"""Outcomes of ``Explorer._aim_again``."""


def _search_radius(graph_distance: float) -> float:
    """How far a free-space search for a leg of this graph distance may reach (DETOUR_*)."""
    return graph_distance * DETOUR_FACTOR + DETOUR_SLACK
