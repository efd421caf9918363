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
  compiled scan of the GES's block, and it asks the same question of the map.
* **Viewpoint.** A UAV flies to a viewpoint, not into the GES. The target's frontier voxels
  are grouped (26-connected; groups apart are often on two sides of a wall) and each group,
  largest first, gets foci: its voxel nearest to its centroid, then its extreme ones along
  each axis. The viewpoint is the reachable planning cell nearest by path whose centre is
  within ``view_distance`` of the first focus that has one, has it inside the depth sensor's
  cone (``Sight``: within range and the vertical field of view, so floor and ceiling voxels
  are looked at from a distance, not from straight above or below) and sees it through known
  free space (an exact voxel walk). It may lie outside the GES. When no reachable cell sees
  any focus, the rest is unseeable from here (``Aim.unseeable``). The GES is often seen
  before the UAV gets there; then the next path starts at once from where the UAV is heading
  (its stopping point), so flight does not stop.
* **Visited.** Near its viewpoint, a GES with at most ``visit_tolerance`` of it left as
  frontier voxels is explored (``agent.flight``): what a UAV there still counts are mostly wall
  edges its rays graze, which hovering does not reveal (maze seed 0: none of them in line of
  sight of the hovering UAV).
* **Turn cost.** The next-target score adds the braking detour a turn costs at the current
  speed, ``(1 - cos turn) / 2 * v^2 / brake`` metres (stop, come back), so a UAV flying along
  a tunnel does not turn back for a GES behind it when one ahead is nearly as close.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from agent.freespace import DistanceField, FreeSpace
from agent.kernels import lines_free
from agent.mapping import EXPLORED, FREE, FRONTIER, Ges, ScanDelta, VoxelMap
from agent.view_kernels import CONE_MARGIN, EDGE, IN, view_candidates
from swarm import vecmath


@dataclass(frozen=True)
class Sight:
    """What the UAV's own depth sensor covers: points within ``range`` (m) and at most
    ``half_fov`` (rad) above or below the horizon of the eye."""

    range: float
    half_fov: float

    def covers(self, eyes: np.ndarray, point: np.ndarray) -> np.ndarray:
        """Per row of ``eyes``: whether ``point`` lies in the sensor's cone from there."""
        d = np.asarray(point, np.float64) - np.asarray(eyes, np.float64).reshape(-1, 3)
        flat = np.linalg.norm(d[:, :2], axis=1)
        return (np.linalg.norm(d, axis=1) <= self.range) & \
            (np.abs(np.arctan2(d[:, 2], flat)) <= self.half_fov)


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


def foci(vmap: VoxelMap, ges: Ges) -> list[np.ndarray]:
    """Points to look at for each group of ``ges``'s frontier voxels (26-connected), largest
    group first, at most MAX_GROUPS: per group a (k, 3) array, its voxel nearest to its
    centroid (the centroid itself may lie in a wall), then its extreme voxels along each axis
    (a group wraps round unknown space: the side nearest its centre may face a wall). Groups
    apart are often on two sides of a wall: they are seen from different places, and one may
    be out of reach."""
    pts = vmap.frontier_voxels(ges)
    if len(pts) == 0:
        return []
    idx = np.rint((pts - pts.min(axis=0)) / vmap.voxel).astype(np.int64)
    mask = np.zeros(tuple(idx.max(axis=0) + 1), bool)
    mask[tuple(idx.T)] = True
    labels, count = ndimage.label(mask, structure=np.ones((3, 3, 3), bool))
    group = labels[tuple(idx.T)]
    sizes = np.bincount(group, minlength=count + 1)
    order = sorted(range(1, count + 1), key=lambda g: (-int(sizes[g]), g))[:MAX_GROUPS]
    out = []
    for g in order:
        members = pts[group == g]
        picks = [int(np.argmin(np.linalg.norm(members - members.mean(axis=0), axis=1)))]
        for axis in range(3):
            picks += [int(np.argmin(members[:, axis])), int(np.argmax(members[:, axis]))]
        out.append(members[list(dict.fromkeys(picks))])
    return out


def sees(vmap: VoxelMap, eyes: np.ndarray, point: np.ndarray) -> np.ndarray:
    """Per row of ``eyes``: only known-free voxels on the segment to ``point`` (an exact voxel
    walk, the point's own voxel excluded). Unknown voxels would let a ray through too, but
    unknown space beside a frontier voxel is as often the inside of a wall. (Letting the last
    voxel of the segment be unknown as well, so that rays grazing a corner count, gave
    viewpoints that saw less: maze Voronoi-Loc-Ext seed 0, T_tot 262 s against 217 s. Samples
    every half voxel slipped between voxels that touch at an edge: UAVs hovered at viewpoints
    of wall edges they could not see.)"""
    eyes = np.asarray(eyes, np.float64).reshape(-1, 3)
    if len(eyes) == 0:
        return np.zeros(0, bool)
    scale = 1.0 / vmap.voxel
    return lines_free((eyes - vmap.origin) * scale,
                      (np.asarray(point, np.float64).reshape(3) - vmap.origin) * scale,
                      vmap.grid, FREE)


@dataclass(frozen=True)
class _Reachable:
    """The cells a distance field reaches: ids, centres and path distances (one field serves
    every focus a viewpoint is sought for)."""

    cells: np.ndarray
    centres: np.ndarray
    dist: np.ndarray

    @classmethod
    def of(cls, fld: DistanceField, free: FreeSpace) -> _Reachable:
        reach = np.isfinite(fld.dist) if fld.dist.size else np.zeros(0, bool)
        cells = fld.cells[reach]
        return cls(cells, free.cell_centers(cells), fld.dist[reach])


def in_view(eyes: np.ndarray, focus: np.ndarray, view_distance: float, sight: Sight,
            ) -> np.ndarray:
    """Per row of ``eyes`` (C-contiguous float64): ``focus`` within ``view_distance`` and in
    ``sight``; compiled (``agent.view_kernels``), the same booleans as
    ``(norm(eyes - focus) <= view_distance) & sight.covers(eyes, focus)``."""
    status = view_candidates(eyes, focus, float(view_distance), float(sight.range),
                             float(sight.half_fov), CONE_MARGIN)
    edge = np.flatnonzero(status == EDGE)
    if edge.size:  # numpy's arctan2 decides what libm's might not
        status[edge] = sight.covers(eyes[edge], focus)
    return status == IN


def view_cell(reach: _Reachable, vmap: VoxelMap, focus: np.ndarray, view_distance: float,
              sight: Sight) -> int | None:
    """The reachable cell nearest by path that sees ``focus`` from within ``view_distance``
    and has it in ``sight``."""
    if reach.cells.size == 0:
        return None
    focus = np.ascontiguousarray(focus, np.float64)
    near = in_view(reach.centres, focus, view_distance, sight)
    cells, centres, dist = reach.cells[near], reach.centres[near], reach.dist[near]
    order = np.argsort(dist, kind="stable")
    for chunk in np.array_split(order, max(1, len(order) // 64)):  # nearest first, few casts
        ok = sees(vmap, centres[chunk], focus)
        if ok.any():
            return int(cells[chunk[int(np.argmax(ok))]])
    return None


@dataclass(frozen=True)
class Aim:
    """Where to see the rest of a target from."""

    path: np.ndarray | None
    """Smoothed path from the start to the viewpoint of the first focus that has one."""
    unseeable: bool
    """Frontier voxels are left and no reachable cell within reach sees any group of them:
    what remains cannot be seen from the free space known around the UAV."""


def view_path(free: FreeSpace, vmap: VoxelMap, start: np.ndarray, ges: Ges, max_dist: float,
              view_distance: float, sight: Sight) -> Aim:
    """Path from ``start`` to a viewpoint of ``ges``'s remaining unknown (``foci``), searched
    within ``max_dist`` of path; no path when no frontier voxel is left or none is seen."""
    points = foci(vmap, ges)
    if not points:
        return Aim(None, unseeable=False)
    start = np.asarray(start, np.float64).reshape(3)
    fld = free.shortest_paths(start, max_dist)
    reach = _Reachable.of(fld, free)
    for candidates in points:
        for focus in candidates:
            cell = view_cell(reach, vmap, focus, view_distance, sight)
            if cell is not None:
                pts = free.cell_centers(fld.cell_path(cell))
                return Aim(free.smooth(np.vstack([start, pts])), unseeable=False)
    return Aim(None, unseeable=True)


def turn_penalty(position: np.ndarray, velocity: np.ndarray, brake: float,
                 ) -> Callable[[np.ndarray], np.ndarray]:
    """Metres added to the score of targets at ``points``: the braking detour of turning
    toward them from the current velocity (zero at rest)."""
    speed = vecmath.norm(velocity)
    heading = velocity / speed if speed > 1e-6 else np.zeros(3)
    detour = speed * speed / brake

    def penalty(points: np.ndarray) -> np.ndarray:
        to = np.asarray(points, np.float64).reshape(-1, 3) - position
        norm = np.linalg.norm(to, axis=1)
        cos = np.where(norm > 1e-9, vecmath.dot_rows(to, heading) / np.maximum(norm, 1e-9), 1.0)
        return (1.0 - cos) / 2.0 * detour

    return penalty


MAX_GROUPS = 4
"""Groups of a target's frontier voxels, largest first, a viewpoint is sought for."""
