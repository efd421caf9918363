"""What the world shows: world.mcap's records and scenes, built once for the log and the live
view (worldsim/view.py), so the two always agree (docs/PROTOCOL.md, Logs).
"""

from __future__ import annotations

import base64
from typing import Any

import numpy as np

from swarm import logs
from worldsim.coverage import CoverageGrid
from worldsim.geometry import World
from worldsim.sim import Simulation

LOST_GREY = (0.5, 0.5, 0.5)
COVERAGE_CELL = 0.5
"""Metres per side of one cell of the coverage map (a column of the free volume)."""
_UINT8 = 1
"""foxglove.PackedElementField numeric type UINT8."""


def poses(sim: Simulation) -> dict[str, Any]:
    """``/world/poses``: every UAV's state at this tick."""
    return {"k": sim.k, "t": sim.t, "uavs": [
        {"uav": s.uav, "position": list(s.position), "velocity": list(s.velocity),
         "distance": s.distance, "collisions": s.collisions, "lost": s.lost}
        for s in sim.states()]}


def coverage(sim: Simulation) -> dict[str, Any]:
    """``/world/coverage``: the covered share of the free volume at this tick."""
    c = sim.coverage_msg()
    return {"k": c.k, "t": sim.t, "fraction": c.fraction, "seen_m3": c.seen_m3,
            "free_m3": c.free_m3, "multi_seen_m3": sim.coverage.multi_seen_m3}


def walls_scene(world: World) -> dict[str, Any]:
    """``/world/scene`` at t = 0: the walls and the exploration box (entity ``walls``)."""
    grey = logs.color(0.5, 0.5, 0.55, 0.9)
    cubes = [logs.cube(b.center, b.size, grey, b.yaw) for b in world.walls]
    lo, hi = world.box_min, world.box_max
    corners = [[x, y, z] for x in (lo[0], hi[0]) for y in (lo[1], hi[1]) for z in (lo[2], hi[2])]
    pairs = [(a, b) for a in range(8) for b in range(a + 1, 8) if bin(a ^ b).count("1") == 1]
    edges = [corners[i] for pair in pairs for i in pair]
    box = logs.line_list(edges, logs.color(0.2, 0.4, 1.0), 0.05)
    return logs.scene_update([logs.entity("walls", 0.0, cubes=cubes, lines=[box])])


def uav_rgba(sim: Simulation, uav: int) -> dict[str, float]:
    return logs.color(*(LOST_GREY if sim.uavs[uav].lost else logs.uav_rgb(uav)))


def uavs_scene(sim: Simulation, trails: dict[int, list[list[float]]]) -> dict[str, Any]:
    """``/world/scene`` now: a sphere per UAV (entity ``uav<i>``), grey once lost, and for each
    UAV with two points or more in ``trails`` that piece of its trail (``trail<i>-<k>``, kept
    by Foxglove, so the pieces add up to the whole trail)."""
    d = 2 * sim.s.uav_radius
    ents = []
    for m in sim.uavs:
        rgba = uav_rgba(sim, m.uav)
        ents.append(logs.entity(f"uav{m.uav}", sim.t,
                                spheres=[logs.sphere(m.position, d, rgba)]))
        trail = trails.get(m.uav, [])
        if len(trail) >= 2:
            pairs = [p for a, b in zip(trail, trail[1:], strict=False) for p in (a, b)]
            ents.append(logs.entity(f"trail{m.uav}-{sim.k}", sim.t,
                                    lines=[logs.line_list(pairs, rgba, 0.04)]))
    return logs.scene_update(ents)


class CoverageMap:
    """``/world/coverage_map`` (foxglove.Grid): per 0.5 m column of the box, the percentage of
    its free voxels seen so far (field ``seen``, uint8 0..100), laid on the floor."""

    def __init__(self, world: World, grid: CoverageGrid) -> None:
        self.world = world
        self.grid = grid
        self.block = max(1, int(round(COVERAGE_CELL / grid.voxel)))
        free = world.free_grid(grid.voxel)
        self._free = self._blocks(np.add.reduce(free.view(np.uint8), axis=2, dtype=np.uint16))

    def _blocks(self, column: np.ndarray) -> np.ndarray:
        """Sum per column block (nx', ny') of per-column counts (nx, ny)."""
        b = self.block
        nx, ny = column.shape
        px, py = -nx % b, -ny % b
        v = np.pad(column.astype(np.int64), ((0, px), (0, py)))
        return v.reshape(v.shape[0] // b, b, v.shape[1] // b, b).sum(axis=(1, 3))

    def record(self, t: float) -> dict[str, Any]:
        seen = self._blocks(self.grid.seen_columns())
        pct = np.where(self._free > 0, 100 * seen / np.maximum(self._free, 1), 0)
        cols, rows = pct.shape  # x, y: a Grid's rows run along y, its columns along x
        data = np.ascontiguousarray(pct.T.round().astype(np.uint8)).tobytes()
        cell = self.block * self.grid.voxel
        lo = self.world.box_min
        return {"timestamp": logs.foxglove_time(t), "frame_id": "world",
                "pose": logs.pose((float(lo[0]), float(lo[1]), float(lo[2]))),
                "column_count": cols, "cell_size": {"x": cell, "y": cell},
                "row_stride": cols, "cell_stride": 1,
                "fields": [{"name": "seen", "offset": 0, "type": _UINT8}],
                "data": base64.b64encode(data).decode()}
