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
  partition; with ``extension_targets`` one may be chosen, and is flown to through the base
  frontier it extends). The next-target score adds the braking detour of a turn at the
  current speed (``agent.turn_cost``). A UAV on its final leg keeps its target whatever a
  new partition says, unless a peer known to be nearer flies to it (``_finishing``).
* A GES is done when nothing more of it can be seen (``agent.viewpoint.mark_seen``, on every
  GES a scan or a peer's batch changed), usually before the UAV gets there. How the UAV flies
  to its target and what it decides at the end of the path (visited, unseeable, the dwell
  safety net, no path) is ``agent.flight``.
* How each target ended is counted (TARGET_ENDS, ``target_ends``) for the status and summary
  records, and so for ``swarm report``.
* Peers are M nodes at their last known position while their record is younger than
  ``knowledge_timeout``; older ones get no work.
* A UAV that has frontiers but none it can reach after an allocation links again the parts
  of its graph it cannot reach (``GraphUpdater.relink_islands``: a peer's H nodes can stay an
  island once linked to each other); the next allocation sees what joined. Nothing else
  calls it, so runs that never reach this state are unchanged by it.
* Own observations (voxel changes, GES stages touched, new History nodes) are cut into one
  numbered batch every share period; peers' batches are relayed as they are.
"""

from __future__ import annotations

import time
from collections import Counter, deque
from collections.abc import Callable, Collection
from dataclasses import dataclass, field

import numpy as np

from agent.extension import extend
from agent.flight import TargetFlight
from agent.freespace import FreeSpace
from agent.graph import ExplorationGraph, as_ges
from agent.knowledge import Knowledge
from agent.mapping import (
    EXPLORED,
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
)
from agent.update import GraphUpdater
from agent.viewpoint import mark_seen, turn_penalty
from swarm import vecmath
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


@dataclass(frozen=True)
class _Choice:
    """What the current target was chosen from: for the target after it (``_next_hint``)."""

    graph: ExplorationGraph
    alloc: Allocation
    excluded: frozenset[int]
    target: int


@dataclass
class _Pending:
    """Own observations since the last batch."""

    indices: list[np.ndarray] = field(default_factory=list)
    states: list[np.ndarray] = field(default_factory=list)
    ges: set[tuple[int, int, int]] = field(default_factory=set)
    history: list[np.ndarray] = field(default_factory=list)


class Explorer(TargetFlight):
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
        self._flown, self._flown_of, self._held = self.path, self.path, None
        self._clear_from = None
        self._chosen_from: _Choice | None = None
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
        self.islands_joined = 0
        """Nodes joined to the UAV's part of its graph by ``GraphUpdater.relink_islands``."""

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
        if allocated and self.target_ges is None and self.graph.nodes_of_kind("F"):
            # frontiers, none reachable: maybe islands of peers' nodes (the next allocation
            # sees them joined)
            self.islands_joined += self.updater.relink_islands()
        goal = None if self.target_ges is None else self.map.ges_center(self.target_ges)
        # the beacon carries this tick's decision: recorded before it, a UAV announced each goal
        # one allocation late
        self.knowledge.update_self(t, tuple(position), None if goal is None else tuple(goal))
        packets = self.knowledge.outgoing(k, t)
        return Decision(self._commanded(), packets, allocated, tau_ms, goal, self.allocation,
                        self.extended)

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
            moved = last is None or vecmath.norm(last - pos) > PEER_MOVED
            if uav != self.uav and (moved or relink or self.graph.uav_node(uav) is None):
                self.updater.set_peer_uav(uav, pos)
                self._peer_pos[uav] = pos

    def _mark_seen(self, deltas: list[ScanDelta]) -> None:
        """FRONTIER GES that nothing more can be seen of are explored (``agent.viewpoint``);
        peers learn it from the next batch."""
        self._pending.ges.update(mark_seen(self.map, deltas, self.s.seen_tolerance))

    def _changed_ges(self, ges: Ges) -> None:
        self._pending.ges.add(ges)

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
            target = self._best_target(graph, alloc, excluded, penalty=penalty)
            ges = None if target is None else graph.ges_of(target)
            if ges is not None and ges == self.target_ges and len(self.path) \
                    and self._path_clear(position):
                return  # same target, path still good: keep flying it
            if ges != self.target_ges:
                self._dwell_since, self._stalled_legs, self._aims = None, 0, 0
            self.target_ges = ges
            self._chosen_from = None if target is None else \
                _Choice(graph, alloc, frozenset(excluded | {target}), target)
            if target is None or ges is None:
                self.path = np.zeros((0, 3), np.float32)  # nothing to do: hold
                return
            if self._plan(position):
                return
            self._no_path_to(ges, k)
            excluded.add(target)
        self._drop_target()

    def _next_hint(self) -> np.ndarray | None:
        """The target after the current one: the best of the same partition as seen from the
        current one's frontier node (for the final leg's run-on)."""
        c = self._chosen_from
        if c is None or not c.graph.has_node(c.target):
            return None
        nxt = self._best_target(c.graph, c.alloc, c.excluded, origin=c.target)
        return None if nxt is None else c.graph.position(nxt)

    def _best_target(self, graph: ExplorationGraph, alloc: Allocation, exclude: Collection[int],
                     penalty: Callable[[np.ndarray], np.ndarray] | None = None,
                     origin: int | None = None) -> int | None:
        """``planner.choose_target`` with this UAV's weights, as the base frontier to fly to
        (an extension target is flown to through the frontier it extends)."""
        target = choose_target(graph, alloc, self.uav, w_uav=self.s.w_uav,
                               w_medoid=self.s.w_medoid, exclude=exclude, penalty=penalty,
                               origin=origin, include_extension=self.s.extension_targets,
                               metric=self.s.planning_metric)
        return None if target is None else base_frontier(graph, target)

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
        mine = (vecmath.norm(position - goal), self.uav)
        for uav, rec in self.knowledge.known_uavs(t, self.s.knowledge_timeout).items():
            if uav == self.uav or rec.goal is None:
                continue
            peer = (vecmath.norm(np.asarray(rec.position) - goal), uav)
            if np.allclose(rec.goal, goal, atol=SAME_GOAL) and peer < mine:
                return False
        return True


TARGET_ENDS = ("explored", "visited", "infeasible", "unseeable", "safety net", "no path",
               "reassigned")
"""How a target stops being the target: explored (seen, by this UAV or a peer), visited
(within visit_tolerance at its last viewpoint), infeasible (deemed so: the map's seal rule,
no path no_path_tries times, or a peer's word), unseeable (no reachable cell sees the rest),
safety net (the dwell timed out at the target), no path (set aside for unreachable_rest),
reassigned (another target chosen while it was still a frontier)."""
MAX_TARGET_TRIES = 4
PEER_MOVED = 0.05
"""Distance (m) a peer's record must move before its M node is moved (and relinked)."""
SAME_GOAL = 1e-3
"""Tolerance (m) within which a peer's announced goal is the same GES centre as ours."""
