"""Algorithm 1 ``UpdateGraph``: keep the exploration graph in step with the map.

How this reads the places the paper leaves open:

* History spacing X = 2 m, Euclidean as in Alg. 1: one H node per GES edge travelled, so F
  nodes always have an H parent within a GES or two, while the graph stays a few hundred nodes
  in the maze (Dong et al.'s 5.5 m of path was tuned for a 5 m sensor and coarser graphs).
* HH edges: a new H node is joined to up to ``max_hh_edges`` H nodes (local or remote) that are
  reachable within ``hh_link_radius`` of free-space path; the weight is that path length.
* HF edges: an F node sits at its GES centre. Its weight from H node h is
  ``min over traversable cells c of the GES of D_h(c) + |c - centre|``: the free-space path into
  the GES plus the straight rest to the centre (the centre itself may be unknown or solid).
* Edge lengths: Euclidean when the straight segment is in line of sight on the planning grid,
  else the 26-neighbour chamfer length of the grid path (at most ~8 % long).
  A frontier GES is reachable when some H node gets into it within ``hf_link_radius``; it is
  then linked to its ``max_parents`` nearest H nodes by that weight, otherwise left out and
  retried whenever free space changes near it or an H node appears near it.
* A new H node also becomes a parent of nearby F nodes when it is nearer than their current
  worst parent, so parents follow the UAV toward the frontier.
* The M node is linked to its nearest H nodes in line of sight with Euclidean weights (exact for
  a straight free segment); with none in sight, to the nearest H node (a lower bound).
* Edges remember their grid path; when cells close (new obstacles), edges whose path crosses
  them are recomputed or dropped, and an F node left without parents leaves the graph until
  it is reachable again.
* H nodes are permanent (the paper never removes them); this class assumes nobody else removes
  them from the graph.
* An own H node with no free-space path to any H node (the grid can lag the flight right next
  to a wall) is joined to the previous own H node with a Euclidean edge: the UAV flew it.
"""

from __future__ import annotations

from collections import OrderedDict
from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np

from agent.field_kernels import bump_versions, ges_entry
from agent.freespace import DistanceField, FreeChange, FreeSpace
from agent.graph import ExplorationGraph
from agent.mapping import EXPLORED, FRONTIER, INFEASIBLE, Ges, ScanDelta, VoxelMap
from swarm import vecmath


@dataclass(frozen=True)
class UpdateParams:
    """Parameters of UpdateGraph; see the module docstring for the choices. The first two are
    the scenario's (built by ``agent.params``)."""

    history_spacing: float
    link_period: int
    """Ticks between linking rounds: the allocation period."""
    hh_link_radius: float = 6.0
    max_hh_edges: int = 6
    hf_link_radius: float = 6.0
    max_parents: int = 2
    parent_candidates: int = 4
    remote_links_per_step: int = 4
    m_links: int = 2
    m_near: float = 1.0
    """An H node this close to the UAV is always linked to its M node, in sight or not: H nodes
    sit where a UAV flew, and one whose cells lost their clearance (a wall mapped later) would
    otherwise drop out of the UAV's routes while it hovers on it, and routes would swing."""
    field_cache_size: int = 64
    duplicate_tolerance: float = 0.05

    def __post_init__(self) -> None:
        if self.history_spacing <= 0 or self.hh_link_radius <= 0 or self.hf_link_radius <= 0:
            raise ValueError("spacing and link radii must be positive")
        if min(self.max_hh_edges, self.max_parents, self.parent_candidates, self.m_links) < 1:
            raise ValueError("edge counts must be >= 1")
        if self.link_period < 1:
            raise ValueError("link_period must be >= 1")


@dataclass
class StepReport:
    """What one step did, for logs and tests."""

    added_history: list[int] = field(default_factory=list)
    added_frontiers: list[Ges] = field(default_factory=list)
    removed_frontiers: list[Ges] = field(default_factory=list)
    rechecked_edges: int = 0
    dropped_edges: int = 0


def _key(a: int, b: int) -> tuple[int, int]:
    return (a, b) if a < b else (b, a)


class GraphUpdater:
    """Maintains H, F and this UAV's M node of ``graph`` from the map and the UAV's pose."""

    def __init__(
        self,
        graph: ExplorationGraph,
        vmap: VoxelMap,
        free: FreeSpace,
        uav: int,
        params: UpdateParams,
    ) -> None:
        self.graph = graph
        self.vmap = vmap
        self.free = free
        self.uav = int(uav)
        self.params = params
        self.tick = 0
        self._h_pos: dict[int, np.ndarray] = {}
        self._h_arrays: tuple[np.ndarray, np.ndarray] | None = None
        self._last_own_h: int | None = None
        self._paths: dict[tuple[int, int], np.ndarray] = {}
        self._path_index: tuple[np.ndarray, list[tuple[int, int]]] | None = None
        self._fields: OrderedDict[int, tuple[DistanceField, int]] = OrderedDict()
        self._trav_version = np.zeros(vmap.ges_shape, np.int64)
        self._link_version = np.zeros(vmap.ges_shape, np.int64)
        self._ges_mark = np.zeros(vmap.n_ges, np.uint8)  # bump_versions' scratch
        self._attempted: dict[Ges, int] = {}
        self._unlinked: dict[int, int] = {}  # H id -> link version at last attempt (-1 never)
        self._last_stages = vmap.stages().copy()
        self._last_stage_version = vmap.stage_version
        self._cell_ges = [  # GES index of each planning cell, per axis (by the cell centre)
            np.minimum((np.arange(n) * free.cv + free.cv / 2) // vmap.vpg, g - 1).astype(np.int64)
            for n, g in zip(free.shape, vmap.ges_shape, strict=True)
        ]
        self._ges_first = [np.searchsorted(c, np.arange(g), side="left")
                           for c, g in zip(self._cell_ges, vmap.ges_shape, strict=True)]
        self._ges_stop = [np.searchsorted(c, np.arange(g), side="right")
                          for c, g in zip(self._cell_ges, vmap.ges_shape, strict=True)]
        """Per axis and GES index: the planning cells whose centre lies in it, [first, stop)."""
        self._half_diag = float(np.sqrt(3.0) * vmap.ges_size / 2)

    # ================================================================= public
    def step(
        self, pos: np.ndarray, deltas: ScanDelta | Iterable[ScanDelta] | None = None
    ) -> StepReport:
        """One tick of UpdateGraph. ``deltas``: every map change since the last step (own scans
        and merged peer updates), so the planning grid follows the map."""
        pos = np.asarray(pos, np.float64).reshape(3)
        self.tick += 1
        report = StepReport()
        closed = self._apply_deltas(deltas)
        self._drop_finished(report)
        if closed.size:
            self._recheck_edges(closed, report)
        if self._needs_history(pos):
            h = self._new_history(pos)
            self._last_own_h = h
            report.added_history.append(h)
        if report.added_history or self.tick % self.params.link_period == 0:
            self._link_pending_history()
            self._link_frontiers(report)
        self._link_uav(pos)
        return report

    def add_remote_history(self, pos: np.ndarray) -> int:
        """Add an H node received from a peer; it is linked by free space during the next
        steps (a few per step, and again whenever free space near it changes)."""
        pos = np.asarray(pos, np.float64).reshape(3)
        ids, pts = self._history_arrays()
        if ids.size:
            d = np.linalg.norm(pts - pos, axis=1)
            if d.min() <= self.params.duplicate_tolerance:
                return int(ids[int(np.argmin(d))])
        h = self.graph.add_history(pos)
        self._register_history(h, pos)
        self._unlinked[h] = -1
        return h

    def path_to_ges(self, start: np.ndarray, ges: Ges, max_dist: float) -> np.ndarray | None:
        """Smoothed path from ``start`` into ``ges``, by the HF-edge rule: to the traversable
        cell of the GES minimising free-space distance plus the straight rest to its centre
        (the centre itself may be solid, unknown or above the flight band). None when no cell
        of the GES is reachable within ``max_dist``."""
        start = np.asarray(start, np.float64).reshape(3)
        if self._ges_cells(ges).size == 0:
            return None
        fld = self.free.shortest_paths(start, max_dist)
        _, cell = self._entry(fld, ges, np.inf)
        if cell < 0:
            return None
        pts = self.free.cell_centers(fld.cell_path(cell))
        return self.free.smooth(np.vstack([start, pts]))

    def edge_path(self, a: int, b: int) -> np.ndarray | None:
        """Grid cells (global flat indices) behind edge a-b, if it was built from free space."""
        return self._paths.get(_key(a, b))

    # ============================================================== bookkeeping
    def _apply_deltas(self, deltas: ScanDelta | Iterable[ScanDelta] | None) -> np.ndarray:
        if deltas is None:
            return np.zeros(0, np.int64)
        if isinstance(deltas, ScanDelta):
            deltas = [deltas]
        closed = []
        for d in deltas:
            change = self.free.update(d)
            if change:
                self._note_change(change)
                closed.append(change.closed)
        return np.concatenate(closed) if closed else np.zeros(0, np.int64)

    def _note_change(self, change: FreeChange) -> None:
        """Bump the versions of GES whose cells changed (and, for linking, their neighbours),
        each once (compiled: ``agent.field_kernels.bump_versions``)."""
        cg = self._cell_ges
        bump_versions(np.ascontiguousarray(change.opened, np.int64),
                      np.ascontiguousarray(change.closed, np.int64), cg[0], cg[1], cg[2],
                      self.free.shape, self.vmap.ges_shape, self._trav_version.reshape(-1),
                      self._link_version.reshape(-1), self._ges_mark)

    def _bump_near(self, point: np.ndarray, radius: float) -> None:
        """Mark GES whose centre lies within ``radius`` of ``point`` for re-linking."""
        gs = self.vmap.ges_size
        lo = np.floor((point - radius - self.vmap.origin) / gs).astype(np.int64)
        hi = np.floor((point + radius - self.vmap.origin) / gs).astype(np.int64) + 1
        lo = np.maximum(lo, 0)
        hi = np.minimum(hi, self.vmap.ges_shape)
        if np.any(hi <= lo):
            return
        self._link_version[lo[0] : hi[0], lo[1] : hi[1], lo[2] : hi[2]] += 1

    def _register_history(self, h: int, pos: np.ndarray) -> None:
        self._h_pos[h] = pos.copy()
        self._h_arrays = None
        self._bump_near(pos, self.params.hf_link_radius + self._half_diag)

    def _history_arrays(self) -> tuple[np.ndarray, np.ndarray]:
        if self._h_arrays is None:
            gone = [h for h in self._h_pos if not self.graph.has_node(h)]
            for h in gone:
                del self._h_pos[h]
            ids = np.array(list(self._h_pos), np.int64)
            pts = np.array(list(self._h_pos.values()), np.float64).reshape(-1, 3)
            self._h_arrays = (ids, pts)
        return self._h_arrays

    def _field(self, h: int) -> DistanceField:
        """Distance field from H node ``h``, cached until free space changes in its window."""
        cached = self._fields.get(h)
        if cached is not None and cached[1] == self._checksum(cached[0]):
            self._fields.move_to_end(h)
            return cached[0]
        reach = max(self.params.hh_link_radius, self.params.hf_link_radius)
        fld = self.free.shortest_paths(self._h_pos[h], reach)
        self._fields[h] = (fld, self._checksum(fld))
        self._fields.move_to_end(h)
        while len(self._fields) > self.params.field_cache_size:
            self._fields.popitem(last=False)
        return fld

    def _checksum(self, fld: DistanceField) -> int:
        """Sum of trav versions over the GES the window covers: versions only grow, so an
        unchanged sum means no cell in the window changed."""
        cg, top = self._cell_ges, np.maximum(fld.hi - 1, fld.lo)
        lo = [int(cg[a][fld.lo[a]]) for a in range(3)]
        hi = [int(cg[a][top[a]]) + 1 for a in range(3)]
        return int(self._trav_version[lo[0] : hi[0], lo[1] : hi[1], lo[2] : hi[2]].sum())

    def _edge_length(self, start: np.ndarray, end: np.ndarray, chamfer: float) -> float:
        """Euclidean length when the straight segment is in line of sight (exact, and the common
        case for HH edges at X = 2 m), else the 26-neighbour chamfer length (at most ~8 % over
        the true length). Full path smoothing per edge cost ten times more for little gain."""
        if self.free.line_of_sight(start, end):
            return vecmath.norm(end - start)
        return float(chamfer)

    def _set_edge(self, a: int, b: int, length: float, path: np.ndarray | None) -> None:
        self.graph.add_edge(a, b, float(length))
        if path is not None:
            self._paths[_key(a, b)] = path
            self._path_index = None

    def _drop_edge(self, a: int, b: int) -> None:
        if self.graph.has_node(a) and b in self.graph.neighbors(a):
            self.graph.remove_edge(a, b)
        if self._paths.pop(_key(a, b), None) is not None:
            self._path_index = None

    def _remove_node(self, node: int) -> None:
        for other in list(self.graph.neighbors(node)):
            if self._paths.pop(_key(node, other), None) is not None:
                self._path_index = None
        self.graph.remove_node(node)

    # ================================================================ history
    def _needs_history(self, pos: np.ndarray) -> bool:
        ids, pts = self._history_arrays()
        if ids.size == 0:
            return True
        return bool(np.linalg.norm(pts - pos, axis=1).min() >= self.params.history_spacing)

    def _new_history(self, pos: np.ndarray) -> int:
        h = self.graph.add_history(pos)
        self._register_history(h, pos)
        if not self._link_history(h) and self._last_own_h is not None:
            prev = self._last_own_h
            if self.graph.has_node(prev):
                self._set_edge(h, prev, vecmath.norm(self._h_pos[prev] - pos), None)
        return h

    def _link_history(self, h: int) -> bool:
        """HH edges from ``h`` by free space, and ``h`` as a parent of nearby F nodes."""
        p = self.params
        fld = self._field(h)
        ids, pts = self._history_arrays()
        pos = self._h_pos[h]
        near = (np.linalg.norm(pts - pos, axis=1) <= p.hh_link_radius) & (ids != h)
        linked = False
        if near.any():
            cost, cells = fld._best_cells(pts[near])
            order = np.argsort(cost)[: p.max_hh_edges]
            for i in order:
                if cost[i] > p.hh_link_radius:
                    break
                other = int(ids[near][i])
                cp = fld.cell_path(int(cells[i]))
                length = self._edge_length(pos, self._h_pos[other], cost[i])
                self._set_edge(h, other, length, cp)
                self._unlinked.pop(other, None)
                linked = True
        self._adopt_frontiers(h)
        return linked

    def _adopt_frontiers(self, h: int) -> None:
        pos = self._h_pos[h]
        for f in self.graph.nodes():
            ges = self.graph.ges_of(f) if self.graph.kind(f) == "F" else None
            if ges is None:
                continue
            centre = self.graph.position(f)
            if vecmath.norm(centre - pos) > self.params.hf_link_radius + self._half_diag:
                continue
            parents = {
                n: w for n, w in self.graph.neighbors(f).items() if self.graph.kind(n) == "H"
            }
            if h in parents:
                continue
            full = len(parents) >= self.params.max_parents
            worst = max(parents, key=parents.__getitem__) if parents else None
            beat = parents[worst] if full and worst is not None else np.inf
            best = self._hf_edge(h, ges, beat)
            if best is None:
                continue
            if full and worst is not None:
                self._drop_edge(f, worst)
            self._set_edge(h, f, best[0], best[1])

    def _link_pending_history(self) -> None:
        """Link remote (or isolated) H nodes, a few per step, when free space changed near them."""
        budget = self.params.remote_links_per_step
        for h in list(self._unlinked):
            if budget == 0:
                break
            if h not in self._unlinked:  # linked meanwhile, as the partner of another
                continue
            if not self.graph.has_node(h):
                del self._unlinked[h]
                continue
            g = self.vmap.ges_of_point(self._h_pos[h])
            version = int(self._link_version[g]) if g is not None else 0
            if self._unlinked[h] == version:
                continue
            budget -= 1
            self._unlinked[h] = version
            if self._link_history(h):
                del self._unlinked[h]

    def relink_islands(self) -> int:
        """Link again, by free space, every H node the UAV's own node cannot reach; returns how
        many nodes it can reach now that it could not.

        A remote H node leaves the pending list at its first HH edge. When that edge is to
        another remote node, because the free space between the peer's chain and this UAV's
        part was not mapped yet, the chain and its frontiers can stay an island after that
        space is mapped: only new and pending H nodes are linked. The explorer calls this
        when it has frontiers but none it can reach.
        """
        me = self.graph.uav_node(self.uav)
        if me is None:
            return 0
        before = self.graph.reachable(me)
        island = sorted(h for h in self._h_pos if h not in before and self.graph.has_node(h))
        for h in island:
            self._link_history(h)
        return len(self.graph.reachable(me)) - len(before)

    # ============================================================== frontiers
    def _ges_cells(self, ges: Ges) -> np.ndarray:
        """Traversable planning cells whose centre lies in ``ges`` (global flat indices)."""
        lo = [int(self._ges_first[a][ges[a]]) for a in range(3)]
        hi = [int(self._ges_stop[a][ges[a]]) for a in range(3)]
        local = np.flatnonzero(self.free.trav[lo[0] : hi[0], lo[1] : hi[1], lo[2] : hi[2]])
        if local.size == 0:
            return np.zeros(0, np.int64)
        sy, sz = hi[1] - lo[1], hi[2] - lo[2]
        st = self.free.strides
        return ((local // (sy * sz) + lo[0]) * st[0] + ((local // sz) % sy + lo[1]) * st[1]
                + local % sz + lo[2])

    def _hf_cost(self, fld: DistanceField, ges: Ges) -> tuple[float, int] | None:
        """(weight, entry cell) of the HF edge from the field's source to ``ges``, if any."""
        cost, cell = self._entry(fld, ges, self.params.hf_link_radius)
        return None if cell < 0 else (cost, cell)

    def _entry(self, fld: DistanceField, ges: Ges, radius: float) -> tuple[float, int]:
        """(free-space distance plus the straight rest to the centre, cell) of the traversable
        cell of ``ges`` minimising it among those within ``radius`` of the field's source;
        (inf, -1) if none (compiled: ``agent.field_kernels.ges_entry``)."""
        lo = np.array([self._ges_first[a][ges[a]] for a in range(3)], np.int64)
        hi = np.array([self._ges_stop[a][ges[a]] for a in range(3)], np.int64)
        cost, cell = ges_entry(self.free.trav, lo, hi, fld.cells,
                               np.asarray(fld.dist, np.float32), np.float32(radius),
                               self.vmap.ges_center(ges), self.free._origin_f8,
                               self.free._cell_f8)
        return float(cost), int(cell)

    def _hf_edge(self, h: int, ges: Ges, beat: float = np.inf) -> tuple[float, np.ndarray] | None:
        """(weight, grid path) of the HF edge h -> ges: smoothed path to the entry cell plus the
        straight rest to the GES centre; None when h cannot get into the GES or when a lower
        bound already shows the weight cannot beat ``beat`` (skips the smoothing)."""
        fld = self._field(h)
        best = self._hf_cost(fld, ges)
        if best is None:
            return None
        entry = self.free.cell_centers(np.array([best[1]]))[0]
        rest = vecmath.norm(entry - self.vmap.ges_center(ges))
        if vecmath.norm(entry - self._h_pos[h]) + rest >= beat:
            return None
        weight = self._edge_length(self._h_pos[h], entry, best[0] - rest) + rest
        return (weight, fld.cell_path(best[1])) if weight < beat else None

    def _drop_finished(self, report: StepReport) -> None:
        """Remove F nodes of GES that became EXPLORED or INFEASIBLE; note new frontiers."""
        if self.vmap.stage_version == self._last_stage_version:
            return  # no stage moved
        self._last_stage_version = self.vmap.stage_version
        cur = self.vmap.stages()
        moved = np.argwhere(cur != self._last_stages)
        self._last_stages = cur.copy()
        for g in moved:
            ges = (int(g[0]), int(g[1]), int(g[2]))
            stage = int(cur[ges])
            f = self.graph.frontier_of(ges)
            if stage in (EXPLORED, INFEASIBLE) and f is not None:
                self._remove_node(f)
                report.removed_frontiers.append(ges)
            elif stage == FRONTIER:
                self._link_version[ges] += 1

    def _link_frontiers(self, report: StepReport) -> None:
        """Try every FRONTIER GES without an F node whose surroundings changed since it was
        last tried (own or peer-reported alike)."""
        ids, pts = self._history_arrays()
        if ids.size == 0:
            return
        p = self.params
        for ges in self.vmap.frontiers():
            version = int(self._link_version[ges])
            if self._attempted.get(ges) == version or self.graph.frontier_of(ges) is not None:
                continue
            self._attempted[ges] = version
            if self._ges_cells(ges).size == 0:
                continue
            centre = self.vmap.ges_center(ges)
            d = np.linalg.norm(pts - centre, axis=1)
            order = np.argsort(d)[: p.parent_candidates]
            order = order[d[order] <= p.hf_link_radius + self._half_diag]
            found = []
            for i in order:  # nearest first; stop once enough parents are found
                h = int(ids[i])
                best = self._hf_edge(h, ges)
                if best is not None:
                    found.append((best[0], h, best[1]))
                    if len(found) == p.max_parents:
                        break
            if not found:
                continue
            f = self.graph.add_frontier(ges, centre)
            for cost, h, path in sorted(found, key=lambda t: t[0])[: p.max_parents]:
                self._set_edge(h, f, cost, path)
            report.added_frontiers.append(ges)

    # ================================================================== edges
    def _recheck_edges(self, closed: np.ndarray, report: StepReport) -> None:
        """Recompute or drop edges whose stored path crosses newly closed cells."""
        if self._path_index is None:
            keys = list(self._paths)
            cat = np.concatenate([self._paths[k] for k in keys]) if keys else np.zeros(0, np.int64)
            owner = np.repeat(np.arange(len(keys)), [self._paths[k].size for k in keys])
            self._path_index = (np.stack([cat, owner]) if keys else np.zeros((2, 0))), keys
        index, keys = self._path_index
        if index.shape[1] == 0:
            return
        hit = np.unique(index[1][np.isin(index[0], closed)]).astype(np.int64)
        for i in hit:
            a, b = keys[int(i)]
            if not (self.graph.has_node(a) and self.graph.has_node(b)):
                self._paths.pop((a, b), None)
                self._path_index = None
                continue
            report.rechecked_edges += 1
            if not self._rebuild_edge(a, b):
                report.dropped_edges += 1

    def _rebuild_edge(self, a: int, b: int) -> bool:
        kinds = {self.graph.kind(a), self.graph.kind(b)}
        self._drop_edge(a, b)
        if kinds == {"H"}:
            fld = self._field(a)
            cost, cells = fld._best_cells(self._h_pos[b][None, :])
            if cost[0] <= 1.5 * self.params.hh_link_radius:
                cp = fld.cell_path(int(cells[0]))
                length = self._edge_length(self._h_pos[a], self._h_pos[b], cost[0])
                self._set_edge(a, b, length, cp)
                return True
            for h in (a, b):
                if not any(self.graph.kind(n) == "H" for n in self.graph.neighbors(h)):
                    self._unlinked[h] = -1
            return False
        h, f = (a, b) if self.graph.kind(a) == "H" else (b, a)
        ges = self.graph.ges_of(f)
        best = self._hf_edge(h, ges) if ges is not None else None
        if best is not None:
            self._set_edge(h, f, best[0], best[1])
            return True
        if not any(self.graph.kind(n) == "H" for n in self.graph.neighbors(f)):
            self._remove_node(f)
            if ges is not None:
                self._link_version[ges] += 1
        return False

    # ==================================================================== uav
    def _link_uav(self, pos: np.ndarray) -> None:
        self._place_uav(self.uav, pos)

    def set_peer_uav(self, uav: int, pos: np.ndarray) -> int:
        """Add or move a peer's M node at its last known position, linked like our own."""
        return self._place_uav(int(uav), np.asarray(pos, np.float64).reshape(3))

    def _place_uav(self, uav: int, pos: np.ndarray) -> int:
        """Move (or add) the M node of ``uav`` and link it to its nearest H nodes in line of
        sight with Euclidean weights; with none in sight, to the nearest one (a lower bound)."""
        m = self.graph.uav_node(uav)
        if m is None:
            m = self.graph.add_uav(uav, pos)
        else:
            self.graph.set_position(m, pos)
        ids, pts = self._history_arrays()
        if ids.size == 0:
            return m
        d = np.linalg.norm(pts - pos, axis=1)
        order = np.argsort(d, kind="stable")[: 2 * self.params.m_links]
        seen = self.free.lines_of_sight(pos, pts[order])  # one batch: this runs every tick
        chosen = [int(i) for i in order[seen][: self.params.m_links]]
        if d[order[0]] <= self.params.m_near and int(order[0]) not in chosen:
            chosen = [int(order[0])] + chosen[: self.params.m_links - 1]  # the UAV is at it
        chosen = chosen or [int(order[0])]
        want = {int(ids[i]): float(d[i]) for i in chosen}
        for n in list(self.graph.neighbors(m)):
            if n not in want:
                self.graph.remove_edge(m, n)
        for n, w in want.items():
            self.graph.add_edge(m, n, w)
        return m
