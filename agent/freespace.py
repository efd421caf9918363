"""Planning grid over known free space and shortest paths on it ("Dijkstra 1", paper III-B).

Resolution: a planning cell is ``cell_voxels`` voxels on an edge, 2 by default (0.2 m). That is
the coarsest size that keeps cells aligned with voxels and still leaves the thinnest maze
passages several cells wide (maze4's narrowest doorway is about 1.7 m), while cutting the node
count 8x against voxels so that a 6 m Dijkstra window stays near 60k cells.

Traversable cell: every cell whose box comes closer than ``robot_radius`` to its centre
(itself included) is *clear*: no OCCUPIED voxel, and at least ``min_free_voxels`` FREE voxels
(half by default: a few voxels missed between diverging rays do not punch holes in seen free
space). Unknown space is inflated like obstacles, because an unseen wall may stand in it: a
path along the edge of the known free space would otherwise graze walls not yet mapped. Runs
plan with r = 0.45 m (the UAV's 0.25 m radius plus the 0.2 m safety margin): with 0.2 m cells
that is the 5x5x5 neighbourhood less its 8 corners, so a cell centre keeps at least 0.45 m from
any occupied or unknown cell (r = 0.25 m would give the 3x3x3 neighbourhood and 0.3 m). Cells
within the same margin of the exploration box faces are never traversable (the box bounds the
flight volume).

Connectivity: 26-neighbour, edge length = centre distance (chamfer, within 8 % of Euclidean);
paths are then shortcut by line of sight. A sample point is in line of sight when all 8 cells
around it are traversable: any point inside that cube keeps at least 1.5 cells (0.3 m) from
every occupied cell, so smoothed paths keep the UAV's radius too.

Shortest paths run Dijkstra on a window around the source (a path of length <= L never leaves
the source's L-box), with only traversable cells as nodes, compiled (agent.kernels) on the grid
itself: no sparse graph is built, and the queue pops in scipy.sparse.csgraph.dijkstra's order,
so paths are the ones the sparse graph gave.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import numpy as np

from agent.field_kernels import cell_centres, snap_cell, window_dijkstra, window_nodes
from agent.kernels import grid_rebuild, grid_update, segments_clear
from agent.mapping import OCCUPIED, ScanDelta, VoxelMap

_OFFSETS = np.array(
    [o for o in itertools.product((-1, 0, 1), repeat=3) if o != (0, 0, 0)], np.int64
)
_OFFSET_LEN = np.linalg.norm(_OFFSETS, axis=1)
_AROUND = np.array(list(itertools.product((-1, 0, 1), repeat=3)), np.int64)
SNAP_TRIES = 12
"""Nearest traversable cells tried, in order, for a clear hop when snapping a point."""


@dataclass(frozen=True)
class FreeSpaceParams:
    """Planning-grid parameters; see the module docstring for the reasoning."""

    robot_radius: float
    """Clearance (m) every traversable cell centre keeps: the UAV's radius plus the safety
    margin (built from the scenario by ``agent.params``)."""
    cell_voxels: int = 2
    min_free_voxels: int | None = None  # None: half the voxels of a cell
    snap_radius: float = 0.8  # how far a start point may sit from a traversable cell centre
    los_step: float = 0.25  # line-of-sight sampling step, in cells
    path_margin: float = 4.0  # metres around the start/goal box searched first by path()

    def __post_init__(self) -> None:
        if self.cell_voxels < 1 or self.cell_voxels > 6:
            raise ValueError("cell_voxels must be in 1..6")
        if self.robot_radius < 0:
            raise ValueError("robot_radius must be >= 0")


@dataclass(frozen=True)
class FreeChange:
    """Planning cells whose traversability changed (global flat cell indices)."""

    opened: np.ndarray
    closed: np.ndarray

    def __bool__(self) -> bool:
        return bool(self.opened.size or self.closed.size)


class DistanceField:
    """Single-source free-space distances over a window; nodes are the window's traversable
    cells, sorted by global flat cell index."""

    def __init__(
        self,
        space: FreeSpace,
        cells: np.ndarray,
        dist: np.ndarray,
        pred: np.ndarray,
        source: int,
        lo: np.ndarray,
        hi: np.ndarray,
    ) -> None:
        self.space = space
        self.cells = cells
        self.dist = dist
        self.pred = pred
        self.source = source  # node index, -1 when the start had no traversable cell
        self.lo = lo
        self.hi = hi

    def _nodes(self, flat_cells: np.ndarray) -> np.ndarray:
        """Node index of each global cell, -1 where the cell is not a node."""
        if self.cells.size == 0:
            return np.full(np.shape(flat_cells), -1, np.int64)
        pos = np.searchsorted(self.cells, flat_cells)
        pos = np.minimum(pos, self.cells.size - 1)
        return np.where(self.cells[pos] == flat_cells, pos, -1)

    def cell_distance(self, flat_cells: np.ndarray) -> np.ndarray:
        """Distance to global cells (inf if unreachable or outside the window)."""
        node = self._nodes(np.asarray(flat_cells, np.int64))
        if self.dist.size == 0:  # the source had no traversable cell: nothing is reachable
            return np.full(node.shape, np.inf)
        return np.where(node >= 0, self.dist[np.maximum(node, 0)], np.inf)

    def _best_cells(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """For each point, the cell of its 3x3x3 neighbourhood minimising distance plus the
        straight hop to the point; returns (that cost, global cell or -1)."""
        sp = self.space
        pts = np.asarray(points, np.float64).reshape(-1, 3)
        base = np.floor((pts - sp.origin) / sp.cell).astype(np.int64)
        ijk = base[:, None, :] + _AROUND[None, :, :]
        ok = np.all((ijk >= 0) & (ijk < sp.shape_arr), axis=2)
        flat = np.where(ok, sp.flat_of(np.where(ok[..., None], ijk, 0)), -1)
        d = np.where(ok, self.cell_distance(np.maximum(flat, 0)), np.inf)
        hop = np.linalg.norm(sp.origin + (ijk + 0.5) * sp.cell - pts[:, None, :], axis=2)
        cost = d + hop
        best = np.argmin(cost, axis=1)
        rows = np.arange(pts.shape[0])
        c = cost[rows, best]
        return c, np.where(np.isfinite(c), flat[rows, best], -1)

    def at(self, points: np.ndarray) -> np.ndarray:
        """Free-space distance to each point, allowing a last straight hop of about a cell."""
        return self._best_cells(points)[0]

    def cell_path(self, flat_cell: int) -> np.ndarray:
        """Global cells from the source to ``flat_cell`` (empty if unreachable)."""
        node = int(self._nodes(np.array([flat_cell]))[0])
        if node < 0 or not np.isfinite(self.dist[node]):
            return np.zeros(0, np.int64)
        chain = [node]
        while chain[-1] != self.source:
            chain.append(int(self.pred[chain[-1]]))
        return self.cells[np.array(chain[::-1])]

    def path_to(self, goal: np.ndarray, smooth: bool = True) -> np.ndarray | None:
        """Waypoints from the source cell to ``goal`` (ending at the goal itself when its cell
        is traversable, else at the best reachable cell next to it); None if unreachable."""
        goal = np.asarray(goal, np.float64).reshape(3)
        cost, cell = self._best_cells(goal[None, :])
        if cell[0] < 0:
            return None
        sp = self.space
        pts = sp.cell_centers(self.cell_path(int(cell[0])))
        if sp.is_traversable(goal[None, :])[0]:
            pts = np.vstack([pts, goal])
        return sp.smooth(pts) if smooth else pts


class FreeSpace:
    """Coarse traversability grid derived from a VoxelMap, updated incrementally from deltas."""

    def __init__(self, vmap: VoxelMap, params: FreeSpaceParams) -> None:
        self.vmap = vmap
        self.params = params
        cv = self.params.cell_voxels
        self.cv = cv
        self.cell = vmap.voxel * cv
        self.origin = vmap.origin
        self._origin_f8 = np.ascontiguousarray(self.origin, np.float64)  # cell_centres' types
        self._cell_f8 = float(self.cell)
        sx, sy, sz = (-(-n // cv) for n in vmap.shape)
        self.shape = (sx, sy, sz)
        self.shape_arr = np.asarray(self.shape, np.int64)
        self.strides = np.array([self.shape[1] * self.shape[2], self.shape[2], 1], np.int64)
        self.min_free = (
            self.params.min_free_voxels
            if self.params.min_free_voxels is not None
            else (cv**3 + 1) // 2
        )
        self.kernel = self._inflation_kernel()
        self._reach = int(np.abs(self.kernel).max()) if self.kernel.size else 0
        self._cell_voxels = np.array(list(itertools.product(range(cv), repeat=3)), np.int64)
        self.inner = self._inner_mask()
        self.n_free = np.zeros(self.shape, np.uint8)
        self.n_occ = np.zeros(self.shape, np.uint8)
        self._tables()
        self.trav = np.zeros(self.shape, bool)
        self.version = 0
        """Bumped whenever ``trav`` may have changed."""
        self._last_field: tuple[tuple, DistanceField] | None = None
        """The last field computed, with what it was computed from (a caller often asks for
        the same one again within a tick: a view path, then a path into the GES)."""
        self._edge_len = _OFFSET_LEN * self.cell  # the 26 neighbour edges' lengths
        self._snap_reach = int(np.ceil(self.params.snap_radius / self.cell)) + 1
        """Cells ``_snap`` looks at on each axis around the point's own."""
        self.rebuild()

    # ------------------------------------------------------------------ layout
    def _inflation_kernel(self) -> np.ndarray:
        """Cell offsets whose cell box comes closer than the robot radius to a cell centre."""
        reach = int(np.ceil(self.params.robot_radius / self.cell + 0.5))
        rng = range(-reach, reach + 1)
        offs = np.array(list(itertools.product(rng, rng, rng)), np.int64)
        gap = np.maximum(np.abs(offs) - 0.5, 0.0) * self.cell
        return offs[np.linalg.norm(gap, axis=1) < self.params.robot_radius - 1e-9]

    def _inner_mask(self) -> np.ndarray:
        """Cells fully inside the box whose inflation neighbourhood stays inside too."""
        reach = int(np.abs(self.kernel).max()) if self.kernel.size else 0
        full = np.asarray(self.vmap.shape) // self.cv  # cells made only of in-box voxels
        inner = np.zeros(self.shape, bool)
        sl = tuple(slice(reach, int(f) - reach) for f in full)
        inner[sl] = True
        return inner

    def _tables(self) -> None:
        """Lookup tables of the incremental update. ``bad_near`` (non-clear cells within the
        kernel) lives inside a copy of the grid padded by the kernel's reach, so a cell's
        kernel is one flat offset per entry with no bounds test; the padding is never inner,
        so what it counts never reaches ``trav``."""
        r = self._reach
        self._pshape = tuple(n + 2 * r for n in self.shape)
        self._pstrides = np.array([self._pshape[1] * self._pshape[2], self._pshape[2], 1],
                                  np.int64)
        self._bad_p = np.zeros(self._pshape, np.uint16)
        self._bad_p_flat = self._bad_p.reshape(-1)
        self.bad_near = self._bad_p[tuple(slice(r, r + n) for n in self.shape)]  # a view
        self._inner_p = np.pad(self.inner, r).reshape(-1)
        self._kernel_p = self.kernel @ self._pstrides
        self._mark = np.zeros(self._bad_p_flat.size, np.uint8)  # grid_update's scratch

    def flat_of(self, ijk: np.ndarray) -> np.ndarray:
        return np.asarray(ijk, np.int64) @ self.strides

    def cell_centers(self, flat: np.ndarray) -> np.ndarray:
        """Centres of cells (global flat indices, any shape): (..., 3) (compiled:
        ``agent.field_kernels.cell_centres``)."""
        q = np.asarray(flat, np.int64)
        _, sy, sz = self.shape
        out, ok = cell_centres(np.ascontiguousarray(q.reshape(-1)), sy, sz, self.trav.size,
                               self._origin_f8, self._cell_f8)
        if not ok:
            raise ValueError("cell index out of range")
        return out.reshape(q.shape + (3,))

    def cell_of_points(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Global flat cell of each point and an in-grid mask."""
        ijk = np.floor((np.asarray(points, np.float64) - self.origin) / self.cell).astype(np.int64)
        ok = np.all((ijk >= 0) & (ijk < self.shape_arr), axis=-1)
        return self.flat_of(np.where(ok[..., None], ijk, 0)), ok

    def is_traversable(self, points: np.ndarray) -> np.ndarray:
        flat, ok = self.cell_of_points(np.asarray(points, np.float64).reshape(-1, 3))
        return ok & self.trav.reshape(-1)[flat]

    # ------------------------------------------------------------------ update
    def rebuild(self) -> None:
        """Recompute the whole grid from the voxel map (start-up, or after a bulk merge;
        compiled: ``agent.kernels.grid_rebuild``)."""
        grid_rebuild(self.vmap.grid.reshape(-1), self.vmap.shape, self.cv, self.min_free,
                     self.n_free.reshape(-1), self.n_occ.reshape(-1), self.shape, self._reach,
                     self._bad_p_flat, self._kernel_p, self._inner_p, self.trav.reshape(-1))
        self.version += 1

    def update(self, delta: ScanDelta) -> FreeChange:
        """Refresh the cells holding changed voxels and the neighbourhoods whose count moved.

        Only a cell whose non-clear count crosses zero can change traversability, so only the
        kernel neighbourhoods of cells that became clear or non-clear are looked at (compiled:
        ``agent.kernels.grid_update``)."""
        if len(delta) == 0:
            none = np.zeros(0, np.int64)
            return FreeChange(none, none)
        opened, closed, touched = grid_update(
            np.ascontiguousarray(delta.indices, np.int64), self.vmap.shape, self.cv,
            self.min_free, self.vmap.grid.reshape(-1), self.n_free.reshape(-1),
            self.n_occ.reshape(-1), self.shape, self._reach, self._bad_p_flat, self._kernel_p,
            self._inner_p, self._mark, self.trav.reshape(-1))
        if touched:
            self.version += 1
        return FreeChange(opened, closed)

    # ---------------------------------------------------------------- dijkstra
    def _snap(self, point: np.ndarray) -> int:
        """Nearest traversable cell within the snap radius that the straight hop from ``point``
        reaches without crossing an occupied voxel (so never through a thin wall), or -1
        (compiled: ``agent.field_kernels.snap_cell``; of the nearest SNAP_TRIES cells).

        The radius is generous because a hovering UAV sits in a small unknown bubble: its
        scanner's vertical fan leaves the voxels right above and below it unseen, and the
        inflation of unknown space then keeps its nearest traversable cell about 0.6 m away."""
        return int(snap_cell(np.ascontiguousarray(point, np.float64), self._origin_f8,
                             self._cell_f8, self.trav, self._snap_reach,
                             float(self.params.snap_radius), SNAP_TRIES, self.vmap.grid,
                             float(self.vmap.voxel), OCCUPIED))

    def _window(self, centers: np.ndarray, reach: float) -> tuple[np.ndarray, np.ndarray]:
        r = int(np.ceil(reach / self.cell)) + 1
        ijk = np.floor((centers - self.origin) / self.cell).astype(np.int64)
        lo = np.maximum(ijk.min(axis=0) - r, 0)
        hi = np.minimum(ijk.max(axis=0) + r + 1, self.shape_arr)
        return lo, np.maximum(hi, lo)

    def shortest_paths(self, start: np.ndarray, max_dist: float | None = None) -> DistanceField:
        """Distance field from ``start`` up to ``max_dist`` (None: the whole grid)."""
        start = np.asarray(start, np.float64).reshape(3)
        if max_dist is None:
            return self._field_in(start, np.zeros(3, np.int64), self.shape_arr.copy(), np.inf)
        lo, hi = self._window(start[None, :], float(max_dist))
        return self._field_in(start, lo, hi, float(max_dist))

    def _field_in(
        self, start: np.ndarray, lo: np.ndarray, hi: np.ndarray, limit: float
    ) -> DistanceField:
        """The field, or the last one again when nothing it depends on changed: the start, the
        window, the limit, ``trav`` and (the start's snap) the voxels. Fields are read-only."""
        key = (start.tobytes(), tuple(lo.tolist()), tuple(hi.tolist()), float(limit),
               self.version, self.vmap.version)
        if self._last_field is not None and self._last_field[0] == key:
            return self._last_field[1]
        fld = self._compute_field(start, lo, hi, limit)
        self._last_field = (key, fld)
        return fld

    def _compute_field(
        self, start: np.ndarray, lo: np.ndarray, hi: np.ndarray, limit: float
    ) -> DistanceField:
        src_cell = self._snap(start)
        empty = np.zeros(0, np.int64)
        if src_cell < 0:
            return DistanceField(self, empty, np.zeros(0), empty, -1, lo, hi)
        where, ids, cells = window_nodes(self.trav, lo, hi, self.strides)
        src = int(np.searchsorted(cells, src_cell))
        pstr = np.array([(hi[1] - lo[1] + 2) * (hi[2] - lo[2] + 2), hi[2] - lo[2] + 2, 1])
        dist, pred = window_dijkstra(where, ids, _OFFSETS @ pstr, self._edge_len, src, limit)
        return DistanceField(self, cells, dist.astype(np.float32), pred, src, lo, hi)

    def distances(
        self, start: np.ndarray, targets: np.ndarray, max_dist: float | None = None
    ) -> np.ndarray:
        """Free-space distance from one point to many (inf where unreachable), for edge weights."""
        return self.shortest_paths(start, max_dist).at(np.asarray(targets).reshape(-1, 3))

    def path(
        self, start: np.ndarray, goal: np.ndarray, max_dist: float | None = None
    ) -> np.ndarray | None:
        """Smoothed collision-free waypoints (m, 3) from ``start`` to ``goal``, or None.

        The first waypoint is ``start`` itself (where the UAV is, possibly a little off the
        grid); the path then follows traversable cells only. Without ``max_dist`` the search
        first runs on the start/goal box grown by ``path_margin`` (most paths stay there and
        it is several times cheaper than the whole grid), then on the whole grid if needed.
        """
        start = np.asarray(start, np.float64).reshape(3)
        goal = np.asarray(goal, np.float64).reshape(3)
        if max_dist is not None:
            pts = self.shortest_paths(start, max_dist).path_to(goal, smooth=False)
        else:
            lo, hi = self._window(np.vstack([start, goal]), self.params.path_margin)
            pts = self._field_in(start, lo, hi, np.inf).path_to(goal, smooth=False)
            whole = np.array_equal(lo, np.zeros(3)) and np.array_equal(hi, self.shape_arr)
            if pts is None and not whole:
                pts = self.shortest_paths(start).path_to(goal, smooth=False)
        if pts is None:
            return None
        return self.smooth(np.vstack([start, pts]))

    # --------------------------------------------------------------- geometry
    def line_of_sight(self, a: np.ndarray, b: np.ndarray) -> bool:
        a = np.asarray(a, np.float64).reshape(3)
        return bool(self._los_many(a, np.asarray(b, np.float64).reshape(1, 3))[0])

    def lines_of_sight(self, a: np.ndarray, bs: np.ndarray) -> np.ndarray:
        """Line of sight from ``a`` to each row of ``bs``, in one vectorized pass."""
        bs = np.asarray(bs, np.float64).reshape(-1, 3)
        if bs.shape[0] == 0:
            return np.zeros(0, bool)
        return self._los_many(np.asarray(a, np.float64).reshape(3), bs)

    def _los_many(self, a: np.ndarray, bs: np.ndarray) -> np.ndarray:
        """Line of sight from a to each b: every sample's 8 surrounding cells traversable."""
        return segments_clear(a, np.ascontiguousarray(bs), self.params.los_step * self.cell,
                              self.origin, self.cell, self.trav)

    def smooth(self, pts: np.ndarray) -> np.ndarray:
        """Greedy shortcut: from each kept waypoint jump to the farthest one in line of sight."""
        if len(pts) <= 2:
            return pts
        keep = [0]
        i = 0
        last = len(pts) - 1
        while i < last:
            ok = self._los_many(pts[i], pts[i + 1 :])
            seen = np.flatnonzero(ok)
            i = i + 1 + int(seen[-1]) if seen.size else i + 1
            keep.append(i)
        return pts[np.array(keep)]


def path_length(path: np.ndarray | None) -> float:
    """Length of a polyline; inf for no path."""
    if path is None:
        return float("inf")
    p = np.asarray(path, np.float64)
    return float(np.linalg.norm(np.diff(p, axis=0), axis=1).sum()) if len(p) > 1 else 0.0
