"""World geometry: pure numpy / scipy, no pybullet, so any process can use it.

Every world is a list of solid boxes (centre, size, yaw about z) inside an exploration box,
plus UAV start positions. One representation means one code path builds the pybullet world
and rasterizes the ground-truth free volume, whatever the source; the sources (the paper's
Maze, the procedural SubT, the small world, a user's JSON or PNG) are the loaders of
worlds.py and subt.py, which build on this module.
"""

from __future__ import annotations

import math
from collections.abc import Iterable
from dataclasses import dataclass, field

import numpy as np
from scipy import ndimage

from swarm import vecmath

START_CLEARANCE = 0.5
"""Auto-placed starts keep this distance (m) to any wall: a 0.25 m UAV plus a margin."""
WALL_OVERLAP = 0.1
"""Extruded walls reach this far below the floor and above the ceiling, so no ray slips
through a crack between a wall and the floor or ceiling slab."""


class WorldError(ValueError):
    """A world that cannot be loaded; the message names the file and what is wrong."""


@dataclass(frozen=True)
class Box:
    """A solid box: centre and full size in m, rotation about z in radians."""

    center: tuple[float, float, float]
    size: tuple[float, float, float]
    yaw: float = 0.0

    def corners_xy(self) -> np.ndarray:
        """The four (x, y) corners of the footprint, counter-clockwise."""
        hx, hy = self.size[0] / 2, self.size[1] / 2
        local = np.array([[-hx, -hy], [hx, -hy], [hx, hy], [-hx, hy]])
        c, s = math.cos(self.yaw), math.sin(self.yaw)
        return vecmath.matmul_rows(local, np.array([[c, s], [-s, c]])) + np.array(self.center[:2])


@dataclass(frozen=True, eq=False)
class World:
    """An environment. ``free_grid`` (cached) is the ground-truth free volume at a voxel size."""

    name: str
    box_min: np.ndarray
    box_max: np.ndarray
    walls: tuple[Box, ...]
    starts: np.ndarray
    source: str = ""
    _grids: dict[float, np.ndarray] = field(default_factory=dict, repr=False)

    @property
    def box_volume(self) -> float:
        return float(np.prod(self.box_max - self.box_min))

    def solids(self) -> tuple[Box, ...]:
        """Walls plus a floor slab under and a ceiling slab over the box: rays hit both."""
        lo, hi = self.box_min, self.box_max
        cx, cy = (lo[:2] + hi[:2]) / 2
        sx, sy = hi[:2] - lo[:2] + 2.0
        floor = Box((float(cx), float(cy), float(lo[2]) - 0.1), (float(sx), float(sy), 0.2))
        ceiling = Box((float(cx), float(cy), float(hi[2]) + 0.1), (float(sx), float(sy), 0.2))
        return (*self.walls, floor, ceiling)

    def grid_shape(self, voxel: float) -> tuple[int, int, int]:
        n = np.round((self.box_max - self.box_min) / voxel).astype(int)
        return int(n[0]), int(n[1]), int(n[2])

    def free_grid(self, voxel: float = 0.1) -> np.ndarray:
        """Bool (nx, ny, nz): voxel centre outside every solid and connected to a start.

        Enclosed pockets can never be seen, so counting them would cap coverage below 100%.
        """
        grid = self._grids.get(voxel)
        if grid is None:
            grid = self._grids[voxel] = _reachable(self, ~rasterize(self, voxel), voxel)
        return grid

    def free_volume(self, voxel: float = 0.1) -> float:
        return float(np.count_nonzero(self.free_grid(voxel))) * voxel**3


# --------------------------------------------------------------------------- rasterizing


def rasterize(world: World, voxel: float) -> np.ndarray:
    """Bool (nx, ny, nz): True where a voxel centre lies inside a solid (yaw honoured)."""
    shape = world.grid_shape(voxel)
    occ = np.zeros(shape, dtype=bool)
    lo = world.box_min
    for box in world.solids():
        _fill_box(occ, box, lo, voxel)
    return occ


def _fill_box(occ: np.ndarray, box: Box, lo: np.ndarray, voxel: float) -> None:
    corners = box.corners_xy()
    zlo, zhi = box.center[2] - box.size[2] / 2, box.center[2] + box.size[2] / 2
    rng = [_index_range(float(corners[:, a].min()), float(corners[:, a].max()), lo[a], voxel,
                        occ.shape[a]) for a in (0, 1)]
    rz = (max(0, math.ceil((zlo - lo[2]) / voxel - 0.5)),
          min(occ.shape[2], math.floor((zhi - lo[2]) / voxel - 0.5) + 1))
    if any(r0 >= r1 for r0, r1 in (*rng, rz)):
        return
    xs = lo[0] + (np.arange(*rng[0]) + 0.5) * voxel - box.center[0]
    ys = lo[1] + (np.arange(*rng[1]) + 0.5) * voxel - box.center[1]
    c, s = math.cos(box.yaw), math.sin(box.yaw)
    u = c * xs[:, None] + s * ys[None, :]
    v = -s * xs[:, None] + c * ys[None, :]
    inside = (np.abs(u) <= box.size[0] / 2) & (np.abs(v) <= box.size[1] / 2)
    occ[rng[0][0]:rng[0][1], rng[1][0]:rng[1][1], rz[0]:rz[1]] |= inside[:, :, None]


def _index_range(a: float, b: float, lo: float, voxel: float, n: int) -> tuple[int, int]:
    """Indices of voxels whose centres may lie in [a, b]."""
    i0 = max(0, int(math.floor((a - lo) / voxel - 0.5)))
    i1 = min(n, int(math.ceil((b - lo) / voxel + 0.5)))
    return i0, i1


def _reachable(world: World, free: np.ndarray, voxel: float) -> np.ndarray:
    labels, _ = ndimage.label(free)
    idx = np.floor((world.starts - world.box_min) / voxel).astype(int)
    idx = np.clip(idx, 0, np.array(free.shape) - 1)
    keep = sorted({int(labels[tuple(i)]) for i in idx} - {0})
    if not keep:
        raise WorldError(f"world {world.name}: no start position lies in free space")
    reachable = labels == keep[0]
    for label in keep[1:]:  # a comparison per start's component: np.isin is ~50x slower here
        reachable |= labels == label
    return reachable


def occupancy_2d(world: World, z: float, cell: float) -> np.ndarray:
    """Bool (nx, ny) top-view slice at height ``z``: True where a solid is."""
    lo = world.box_min
    n = np.round((world.box_max[:2] - lo[:2]) / cell).astype(int)
    occ = np.zeros((int(n[0]), int(n[1]), 1), dtype=bool)
    lo3 = np.array([lo[0], lo[1], z - cell / 2])
    for box in world.walls:
        _fill_box(occ, box, lo3, cell)
    return occ[:, :, 0]


# --------------------------------------------------------------------------- boxes and clearance


def boxes_from_mask(occ: np.ndarray, cell: float, height: float,
                    origin: Iterable[float] = (0.0, 0.0)) -> tuple[Box, ...]:
    """Cover the True cells of a (nx, ny) mask with few axis-aligned full-height boxes.

    Runs along x in each row are merged with identical runs of the following rows, which
    keeps long straight walls to one box each.
    """
    ox, oy = origin
    open_runs: dict[tuple[int, int], int] = {}
    rects: list[tuple[int, int, int, int]] = []
    padded = np.zeros((occ.shape[0] + 2, occ.shape[1]), dtype=np.int8)
    padded[1:-1] = occ
    edges = np.diff(padded, axis=0)
    for y in range(occ.shape[1] + 1):
        runs: set[tuple[int, int]] = set()
        if y < occ.shape[1]:
            starts = np.flatnonzero(edges[:, y] == 1)
            ends = np.flatnonzero(edges[:, y] == -1)
            runs = set(zip(starts.tolist(), ends.tolist(), strict=True))
        for run in list(open_runs):
            if run not in runs:
                rects.append((run[0], run[1], open_runs.pop(run), y))
        for run in runs:
            open_runs.setdefault(run, y)
    zc = height / 2
    zs = height + 2 * WALL_OVERLAP
    return tuple(
        Box((ox + (x0 + x1) / 2 * cell, oy + (y0 + y1) / 2 * cell, zc),
            ((x1 - x0) * cell, (y1 - y0) * cell, zs))
        for x0, x1, y0, y1 in sorted(rects)
    )


def clearance_2d(world: World, z: float, cell: float) -> np.ndarray:
    """(nx, ny) top view at height ``z``: distance (m) from each cell to a wall or the box side."""
    occ = occupancy_2d(world, z, cell)
    occ[[0, -1], :] = True
    occ[:, [0, -1]] = True
    return ndimage.distance_transform_edt(~occ) * cell
