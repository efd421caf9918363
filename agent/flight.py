"""How a UAV flies to its target and decides, there, that it is done (the explorer's final leg).

``TargetFlight`` is the part of ``agent.explorer.Explorer`` that plans legs toward the target
GES and reads what the UAV finds at the end of them; the explorer chooses the targets. Readings
of what the paper leaves open (its stage 3 "fully explored or deemed infeasible"):

* Far targets are approached leg by leg along the graph (LOCAL_PLAN); the final leg goes over
  known free space to a viewpoint of the target's remaining unknown (``agent.viewpoint``; into
  the GES when no cell sees it), re-aimed up to MAX_AIMS times as what is left moves.
* Within VISIT_RADIUS of the final leg's end, a target with at most ``visit_tolerance`` of it
  left as frontier voxels is explored ("visited"), before the UAV brakes for its viewpoint.
  When no reachable cell sees any of the rest, it is given up at once ("unseeable").
* The dwell (``dwell_time`` at the path's end, at most) is a safety net: having come to know
  less than DWELL_MIN_GAIN of what was left, from inside the GES it deems it infeasible, from
  its edge it first sets it aside and deems it infeasible the DWELL_STRIKES-th time; still
  learning, it sets the target aside.
* A target the UAV finds no path to (or whose legs stall) is set aside for ``unreachable_rest``
  and deemed infeasible for good, and the peers told, the ``no_path_tries``-th time.
* New paths start at the UAV's stopping point when that drift is clear, so flight does not stop.
* The final leg runs on past its viewpoint toward the target after it (``agent.fly_through``):
  the world's speed profile brakes at a path's end, so without the run-on a UAV would stop at
  every viewpoint even when the target is done in passing. A UAV that must dwell there holds
  at the viewpoint instead.
"""

from __future__ import annotations

from collections import Counter

import numpy as np

from agent.freespace import FreeSpace
from agent.graph import ExplorationGraph
from agent.mapping import EXPLORED, FRONTIER, INFEASIBLE, Ges, VoxelMap
from agent.params import ExplorerParams
from agent.planner import graph_route
from agent.update import GraphUpdater
from agent.view_kernels import polyline_traversable
from agent.viewpoint import view_path
from swarm import vecmath
from swarm.config import AgentSettings


class TargetFlight:
    """Legs toward ``target_ges`` and the rules at their end; state the explorer sets up."""

    uav: int
    params: ExplorerParams
    s: AgentSettings
    map: VoxelMap
    free: FreeSpace
    graph: ExplorationGraph
    updater: GraphUpdater
    velocity: np.ndarray
    target_ges: Ges | None
    path: np.ndarray
    _final_leg: bool
    _reach: float
    _stalled_legs: int
    _aims: int
    _dwell_since: int | None
    _dwell_known: int
    _dwell_gain: float
    _dwell_strikes: dict[Ges, int]
    _unreachable: dict[Ges, int]
    _no_path: Counter[Ges]
    _end_reason: str | None
    _flown: np.ndarray
    _flown_of: np.ndarray
    _held: np.ndarray | None
    _clear_from: tuple[np.ndarray, int, int] | None
    """(commanded path, grid version, first waypoint): that path's rest from there was clear."""

    def _changed_ges(self, ges: Ges) -> None:
        """Tell the peers of ``ges``'s new stage through the next batch (the explorer's)."""
        raise NotImplementedError

    def _next_hint(self) -> np.ndarray | None:
        """Where the target after the current one lies (the explorer's partition), or None."""
        raise NotImplementedError

    def _commanded(self) -> np.ndarray:
        """The path the world is to fly: ``path``, run on past a final leg's viewpoint toward
        the next target (``_run_on``). Kept as long as ``path`` is, so the world, which restarts
        a path that changes from its first point, keeps its progress along it."""
        if self.path is not self._flown_of:
            self._flown_of = self.path
            tail = self._run_on() if self._runs_on() else None
            self._flown = self.path if tail is None else np.vstack([self.path, tail])
        return self._flown

    def _runs_on(self) -> bool:
        return self.s.fly_through and self._final_leg and self.target_ges is not None and \
            len(self.path) >= 2 and self.path is not self._held

    def _run_on(self) -> np.ndarray | None:
        """A point ``runout`` m past the path's end toward the next target, if in line of
        sight; the turn there then sets how much the UAV slows (to a stop for a reversal)."""
        hint = self._next_hint()
        if hint is None:
            return None
        end = self.path[-1].astype(np.float64)
        away = hint - end
        n = vecmath.norm(away)
        if n < 1e-6:
            return None
        tip = end + away * (min(n, self.params.runout) / n)
        return tip[None].astype(np.float32) if self.free.line_of_sight(end, tip) else None

    def _hold(self, position: np.ndarray) -> None:
        """Stop at the viewpoint (to dwell): a UAV running on past it comes back to it."""
        if self._commanded() is not self.path:
            self.path = np.vstack([position, self.path[-1]]).astype(np.float32)
            self._held = self.path

    def _target_valid(self) -> bool:
        if self.target_ges is None:
            return False
        return self.map.stage(self.target_ges) == FRONTIER and \
            self.graph.frontier_of(self.target_ges) is not None

    def _at_path_end(self, position: np.ndarray) -> bool:
        """Within ARRIVAL_RADIUS of the path's end, or of its run-on's (where a UAV that
        passed the viewpoint unnoticed would stop)."""
        return bool(len(self.path)) and any(
            vecmath.norm(end - position) < ARRIVAL_RADIUS
            for end in (self.path[-1], self._commanded()[-1]))

    def _path_clear(self, position: np.ndarray) -> bool:
        """Whether the rest of the path is still traversable (new obstacles may have been
        mapped): its segments sampled every PATH_CHECK_STEP must lie in traversable cells.

        Sampled from the waypoint behind the UAV on, never from the path's first point (where
        the UAV was when it planned, possibly within the clearance of a wall it flies along).
        """
        flown = self._commanded()
        if len(flown) < 3:
            return True
        pts = flown.astype(np.float64)
        ahead = int(np.argmin(np.linalg.norm(pts - position, axis=1)))
        first = max(ahead - 1, 1)
        rest = pts[first:]
        if len(rest) < 2:
            return True
        known = self._clear_from  # each segment is sampled alone: a clear rest stays clear
        if known is not None and known[0] is flown and known[1] == self.free.version \
                and first >= known[2]:
            return True
        seg = np.diff(rest, axis=0)
        n = np.maximum(np.ceil(np.linalg.norm(seg, axis=1) / PATH_CHECK_STEP).astype(np.int64), 1)
        clear = polyline_traversable(np.ascontiguousarray(rest), n, self.free.origin,
                                     float(self.free.cell), self.free.trav)
        self._clear_from = (flown, self.free.version, first) if clear else None
        return clear

    def _plan(self, position: np.ndarray) -> bool:
        """Path toward the target GES; False when there is none.

        Far targets get a path to the farthest node of the graph route within LOCAL_PLAN (or
        the first one MIN_LEG_PROGRESS along it: a long edge next to the UAV's node must not
        end every leg where the UAV is), so every search stays in a small window and the
        graph's own structure guides the rest; the final leg (the route's end) goes to a
        viewpoint of the target (``agent.viewpoint``).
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
        self._reach = float(dist[-1])
        i = max(int(np.searchsorted(dist, LOCAL_PLAN, side="right")) - 1,
                int(np.searchsorted(dist, MIN_LEG_PROGRESS, side="right")))
        i = min(i, len(nodes) - 1)
        self._final_leg = i == len(nodes) - 1
        start = self._stopping_point(position)
        radius = _search_radius(float(dist[i]))
        if self._final_leg:
            path = view_path(self.free, self.map, start, self.target_ges, radius,
                             self.s.view_distance, self.params.sight).path
            if path is None:  # no viewpoint sees the rest: into the GES, as its HF edge goes
                path = self.updater.path_to_ges(start, self.target_ges, radius)
        else:
            via = self.graph.position(nodes[i])
            # the route's first edge may be the M node's lower-bound link to an H node out
            # of sight (agent.update): the way there may be longer than the search allows
            path = self.free.path(start, via, radius)
            if path is None:
                path = self.free.path(start, via)
        if path is None:
            return False
        self.path = _from(position, start, path)
        return True

    def _stopping_point(self, position: np.ndarray) -> np.ndarray:
        """Where a new path should start so that momentum is planned for: where the UAV would
        stop braking now if that drift is in line of sight (every sample amid traversable
        cells, as the smoothed path itself), else the UAV itself. A sample merely inside a
        traversable cell may lie a half cell nearer the wall than the cell's centre: a UAV
        sinking toward the floor planned from ever lower stopping points until it touched."""
        v = self.velocity
        speed = vecmath.norm(v)
        if speed < DRIFT_MIN_SPEED:
            return position
        stop = position + v * (speed / (2.0 * self.params.brake))
        return stop if self.free.line_of_sight(position, stop) else position

    def _next_leg(self, k: int, position: np.ndarray) -> None:
        """At the end of the path: plan the next leg toward a far target; on the final leg,
        deem the target visited, or aim again (up to MAX_AIMS), or give it up as unseeable;
        else dwell, for ``dwell_time`` at most. A dwell that added little to what is known of
        the target means what is left cannot be seen from there: from inside the GES it is
        deemed infeasible (paper stage 3) and the peers are told through the next batch; a
        UAV that could only reach the GES's edge sets it aside instead (another approach, or a
        peer, may see the rest), and deems it infeasible the DWELL_STRIKES-th time. One that
        was still learning sets it aside: the UAV does not hover on while rays fill in."""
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
                    self._drop_target()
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
        self._hold(position)
        free, occupied, _ = self.map.ges_counts(self.target_ges)
        known = free + occupied
        if self._dwell_since is None:
            left = self.map.frontier_count(self.target_ges)
            self._dwell_since, self._dwell_known = k, known
            self._dwell_gain = max(DWELL_MIN_VOXELS, DWELL_MIN_GAIN * left)
        elif k - self._dwell_since >= self.params.dwell_ticks:
            if known >= self._dwell_known + self._dwell_gain:
                self._set_aside(k, "safety net")  # still learning: later, or by a peer
            else:
                self._give_up(k, position, "safety net")

    def _near_viewpoint(self, position: np.ndarray) -> bool:
        """On the final leg to a target still open, within VISIT_RADIUS of the path's end."""
        return self._final_leg and self._target_valid() and bool(len(self.path)) and \
            vecmath.norm(self.path[-1] - position) < VISIT_RADIUS

    def _visited(self, ges: Ges) -> bool:
        """Near the target's viewpoint: explored if what is left is within visit_tolerance
        (the rest is edges the rays graze; the UAV flies on instead of braking to hover)."""
        _, _, total = self.map.ges_counts(ges)
        if self.map.frontier_count(ges) > self.s.visit_tolerance * total:
            return False
        self.map.set_stage(ges, EXPLORED)
        self._changed_ges(ges)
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
        start = self._stopping_point(position)
        aim = view_path(self.free, self.map, start, ges, radius, self.s.view_distance,
                        self.params.sight)
        if aim.unseeable:
            return _UNSEEABLE
        path = aim.path
        if path is None or vecmath.norm(path[-1] - position) < ARRIVAL_RADIUS:
            if self.map.ges_of_point(position) == ges:
                return _HERE
            path = self.updater.path_to_ges(start, ges, radius)
        if path is None or vecmath.norm(path[-1] - position) < ARRIVAL_RADIUS:
            return _HERE
        self.path = _from(position, start, path)
        return _AIMED

    def _give_up(self, k: int, position: np.ndarray, reason: str) -> None:
        ges = self.target_ges
        assert ges is not None
        inside = self.map.ges_of_point(position) == ges
        strikes = self._dwell_strikes.get(ges, 0) + 1
        self._dwell_strikes[ges] = strikes
        if inside or strikes >= DWELL_STRIKES:
            self._deem_infeasible(ges)
            self._end_reason = reason
        else:
            self._set_aside(k, reason)

    def _set_aside(self, k: int, reason: str) -> None:
        """Leave the target for ``unreachable_rest``; it may be taken again after."""
        assert self.target_ges is not None
        self._unreachable[self.target_ges] = k + self.params.unreachable_ticks
        self._drop_target()
        self._end_reason = reason

    def _no_path_to(self, ges: Ges, k: int) -> None:
        """No path to ``ges`` (or its legs stalled): set aside for a while, and deemed
        infeasible for good (and the peers told) the no_path_tries-th time, so a frontier that
        cannot be reached cannot keep UAVs cycling."""
        self._no_path[ges] += 1
        if self._no_path[ges] >= self.s.no_path_tries:
            self._mark_infeasible(ges)
        else:
            self._unreachable[ges] = k + self.params.unreachable_ticks
            self._end_reason = "no path"

    def _mark_infeasible(self, ges: Ges) -> None:
        """``ges`` cannot be finished (paper stage 3); the peers learn it from the next batch."""
        self.map.set_stage(ges, INFEASIBLE)
        self._changed_ges(ges)
        self._end_reason = "infeasible"

    def _deem_infeasible(self, ges: Ges) -> None:
        """``_mark_infeasible``, and the UAV has no target any more."""
        self._mark_infeasible(ges)
        self._drop_target()

    def _drop_target(self) -> None:
        self.target_ges, self._dwell_since = None, None
        self.path = np.zeros((0, 3), np.float32)


DWELL_MIN_GAIN = 0.1
DWELL_MIN_VOXELS = 8
"""A UAV dwelling at its target counts as still learning if it came to know voxels of it worth
DWELL_MIN_GAIN of the frontier voxels left when the dwell started (at least DWELL_MIN_VOXELS):
measured against what can still be seen, not the GES's size, since voxels inside walls never
become known."""
DWELL_STRIKES = 2
"""Dwells given up at the edge of a GES before it is deemed infeasible; earlier ones only set
it aside."""
LOCAL_PLAN = 6.0
"""Graph distance (m) within which a target gets a direct free-space path."""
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
_AIMED, _UNSEEABLE, _HERE = "aimed", "unseeable", "here"
"""Outcomes of ``TargetFlight._aim_again``."""


def _from(position: np.ndarray, start: np.ndarray, path: np.ndarray) -> np.ndarray:
    """A path planned from ``start`` (the UAV's stopping point, or the UAV) as flown from
    ``position``."""
    if start is not position:
        path = np.vstack([position, path])
    return np.asarray(path, np.float32)


def _search_radius(graph_distance: float) -> float:
    """How far a free-space search for a leg of this graph distance may reach (DETOUR_*)."""
    return graph_distance * DETOUR_FACTOR + DETOUR_SLACK
