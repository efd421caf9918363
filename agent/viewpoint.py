"""When a target GES is done, where to see the rest of it from, and what turning costs.

Readings of what the paper leaves open (its stage 3 "fully explored", and how a UAV visits a
target):

* **Seen.** A FRONTIER GES is explored when what is left of it cannot be seen any more: its
  frontier voxels (unknown, with a known-free face neighbour: ``VoxelMap.frontier_voxels``)
  are at most ``seen_tolerance`` of its voxels and fewer than its free voxels. Unknown voxels
  inside walls have no free neighbour, so they never hold a GES open (the old 97%-known rule
  could not be met by a GES half in rock: the UAV hovered until a 2 s dwell gave up). The
  second condition keeps a GES that a few rays only grazed open: a ray's free voxels leave
  about four frontier voxels each. Why not a viewpoint-gain test like GVP-MREP's (fewer than 6
  of 60 viewpoints with gain): it needs a ray cast per viewpoint and GES, where this is one
  dilation of a 22^3 block, and it asks the same question of the map.
* **Viewpoint.** A UAV flies to a viewpoint, not into the GES: the reachable planning cell
  nearest by path whose centre is within ``view_distance`` of the target's frontier voxel
  nearest to their centroid and sees it through known free space. It may lie outside the
  GES. The GES is often seen before the UAV gets there; then the next path starts at once
  from where the UAV is heading (its stopping point), so flight does not stop at a target.
* **Turn cost.** The next-target score adds the braking detour a turn costs at the current
  speed, ``(1 - cos turn) / 2 * v^2 / brake`` metres (stop, come back), so a UAV flying along
  a tunnel does not turn back for a GES behind it when one ahead is nearly as close.
"""

from __future__ import annotations

from collections.abc import Callable

import numpy as np

from agent.freespace import DistanceField, FreeSpace
from agent.mapping import EXPLORED, FREE, FRONTIER, Ges, ScanDelta, VoxelMap


def is_seen(vmap: VoxelMap, ges: Ges, tolerance: float) -> bool:
    """Whether nothing more of ``ges`` can be seen, within ``tolerance`` (module docstring)."""
    free, _, total = vmap.ges_counts(ges)
    left = vmap.frontier_count(ges)
    return left <= tolerance * total and left < free


def mark_seen(vmap: VoxelMap, deltas: list[ScanDelta], tolerance: float) -> list[Ges]:
    """Mark EXPLORED the FRONTIER GES that nothing more can be seen of; returns them. Only a
    GES whose own voxels changed can have become so."""
    touched: set[Ges] = set().union(*(d.changed_ges for d in deltas)) if deltas else set()
    done = [g for g in sorted(touched) if vmap.stage(g) == FRONTIER and is_seen(vmap, g, tolerance)]
    for g in done:
        vmap.set_stage(g, EXPLORED)
    return done


def focus_of(vmap: VoxelMap, ges: Ges) -> np.ndarray | None:
    """The frontier voxel of ``ges`` nearest to the centroid of them all (a point a UAV can
    look at: the centroid itself may lie in a wall), None when there is none."""
    pts = vmap.frontier_voxels(ges)
    if len(pts) == 0:
        return None
    return pts[int(np.argmin(np.linalg.norm(pts - pts.mean(axis=0), axis=1)))]


def sees(vmap: VoxelMap, eyes: np.ndarray, point: np.ndarray) -> np.ndarray:
    """Per row of ``eyes``: only known-free voxels on the segment to ``point`` (sampled every
    half voxel, the point's own voxel excluded). Unknown voxels would let a ray through too,
    but unknown space beside a frontier voxel is as often the inside of a wall. (Letting the
    last voxel of the segment be unknown as well, so that rays grazing a corner count, gave
    viewpoints that saw less: maze Voronoi-Loc-Ext seed 0, T_tot 262 s against 217 s.)"""
    eyes = np.asarray(eyes, np.float64).reshape(-1, 3)
    if len(eyes) == 0:
        return np.zeros(0, bool)
    span = float(np.max(np.linalg.norm(eyes - point, axis=1)))
    steps = max(2, int(np.ceil(span / (0.5 * vmap.voxel))))
    frac = np.linspace(0.0, 1.0, steps + 1)[:-1]
    samples = eyes[:, None, :] + frac[None, :, None] * (point - eyes)[:, None, :]
    flat, inside = vmap.voxel_of_points(samples)
    own, _ = vmap.voxel_of_points(np.asarray(point, np.float64).reshape(1, 3))
    blocked = ~inside | ((vmap.grid.reshape(-1)[flat] != FREE) & (flat != own[0]))
    return ~blocked.any(axis=1)


def view_cell(fld: DistanceField, free: FreeSpace, vmap: VoxelMap, focus: np.ndarray,
              view_distance: float) -> int | None:
    """The reachable cell nearest by path that sees ``focus`` from within ``view_distance``."""
    reach = np.isfinite(fld.dist) if fld.dist.size else np.zeros(0, bool)
    cells = fld.cells[reach]
    if cells.size == 0:
        return None
    centres = free.cell_centers(cells)
    near = np.linalg.norm(centres - focus, axis=1) <= view_distance
    cells, centres, dist = cells[near], centres[near], fld.dist[reach][near]
    order = np.argsort(dist, kind="stable")
    for chunk in np.array_split(order, max(1, len(order) // 64)):  # nearest first, few casts
        ok = sees(vmap, centres[chunk], focus)
        if ok.any():
            return int(cells[chunk[int(np.argmax(ok))]])
    return None


def view_path(free: FreeSpace, vmap: VoxelMap, start: np.ndarray, ges: Ges, max_dist: float,
              view_distance: float) -> np.ndarray | None:
    """Smoothed path from ``start`` to a viewpoint of ``ges``'s remaining unknown, or None
    (no frontier voxel left, or no reachable cell sees it)."""
    focus = focus_of(vmap, ges)
    if focus is None:
        return None
    start = np.asarray(start, np.float64).reshape(3)
    fld = free.shortest_paths(start, max_dist)
    cell = view_cell(fld, free, vmap, focus, view_distance)
    if cell is None:
        return None
    pts = free.cell_centers(fld.cell_path(cell))
    return free.smooth(np.vstack([start, pts]))


def turn_penalty(position: np.ndarray, velocity: np.ndarray, brake: float,
                 ) -> Callable[[np.ndarray], np.ndarray]:
    """Metres added to the score of targets at ``points``: the braking detour of turning
    toward them from the current velocity (zero at rest)."""
    speed = float(np.linalg.norm(velocity))
    heading = velocity / speed if speed > 1e-6 else np.zeros(3)
    detour = speed * speed / brake

    def penalty(points: np.ndarray) -> np.ndarray:
        to = np.asarray(points, np.float64).reshape(-1, 3) - position
        norm = np.linalg.norm(to, axis=1)
        cos = np.where(norm > 1e-9, to @ heading / np.maximum(norm, 1e-9), 1.0)
        return (1.0 - cos) / 2.0 * detour

    return penalty

