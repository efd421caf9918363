"""Planning grid: inflation, doors, thin walls (synthetic and maze4), paths, updates."""

from __future__ import annotations

import json
from dataclasses import replace
from pathlib import Path

import numpy as np
import pytest
from scipy import ndimage

from agent.freespace import FreeSpace, FreeSpaceParams, path_length
from agent.mapping import FREE, OCCUPIED, VoxelMap
from agent.params import ExplorerParams
from swarm import vecmath
from tests.unit.agent.scenario import explorer_params

MAZE = Path("/work/shared/worlds/maze4.json")
ROOM = ((0.0, 0.0, 0.0), (6.0, 4.0, 2.0))
RUN = explorer_params(*ROOM)
RADIUS = RUN.free.robot_radius
"""The runs' planning radius: the UAV's radius plus the safety margin (0.45 m)."""


def planning(params: ExplorerParams) -> tuple[VoxelMap, FreeSpace]:
    vm = VoxelMap(params.map)
    return vm, FreeSpace(vm, params.free)


def voxel_centers_2d(vm: VoxelMap) -> tuple[np.ndarray, np.ndarray]:
    xs = vm.origin[0] + (np.arange(vm.shape[0]) + 0.5) * vm.voxel
    ys = vm.origin[1] + (np.arange(vm.shape[1]) + 0.5) * vm.voxel
    return np.meshgrid(xs, ys, indexing="ij")


def rect_distance(px: np.ndarray, py: np.ndarray, wall: dict) -> np.ndarray:
    """Exact 2D distance from points to a yawed wall footprint (0 inside)."""
    cx, cy = wall["center"][:2]
    sx, sy = wall["size"][:2]
    c, s = np.cos(wall["yaw"]), np.sin(wall["yaw"])
    lx = (px - cx) * c + (py - cy) * s
    ly = -(px - cx) * s + (py - cy) * c
    dx = np.maximum(np.abs(lx) - sx / 2, 0.0)
    dy = np.maximum(np.abs(ly) - sy / 2, 0.0)
    return np.hypot(dx, dy)


def known_world(vm: VoxelMap, occupied_2d: np.ndarray, floor: bool = True) -> None:
    """Fill the map as if fully observed: walls through the full height, floor occupied."""
    grid = np.full(vm.shape, FREE, np.uint8)
    grid[occupied_2d] = OCCUPIED
    if floor:
        grid[:, :, 0] = OCCUPIED
    idx = np.flatnonzero(grid.reshape(-1))
    vm.apply(idx, grid.reshape(-1)[idx])


def door_walls(door_width: float) -> list[dict]:
    """Two 0.2 m wall pieces at x in [2.9, 3.1] leaving a door centred at y = 2."""
    half = door_width / 2
    lower = 2.0 - half
    upper = 4.0 - (2.0 + half)
    return [
        {"center": [3.0, lower / 2, 1.0], "size": [0.2, lower, 2.0], "yaw": 0.0},
        {"center": [3.0, 4.0 - upper / 2, 1.0], "size": [0.2, upper, 2.0], "yaw": 0.0},
    ]


def door_world(door_width: float) -> tuple[VoxelMap, FreeSpace]:
    """6 x 4 x 2 m box cut by a wall with a door; everything known."""
    vm = VoxelMap(RUN.map)
    x, y = voxel_centers_2d(vm)
    wall = (np.abs(x - 3.0) < 0.1) & ~(np.abs(y - 2.0) < door_width / 2)
    known_world(vm, np.repeat(wall[:, :, None], vm.shape[2], axis=2))
    return vm, FreeSpace(vm, RUN.free)


def wall_clearance(points: np.ndarray, walls: list[dict]) -> np.ndarray:
    return np.min([rect_distance(points[:, 0], points[:, 1], w) for w in walls], axis=0)


def test_inflation_kernel_is_the_5x5x5_cube_less_its_corners_at_the_runs_radius() -> None:
    vm, fs = door_world(1.0)
    assert fs.cell == pytest.approx(0.2) and fs.shape == (30, 20, 10)
    assert len(fs.kernel) == 5**3 - 8 and np.abs(fs.kernel).max() == 2
    slim = FreeSpace(vm, FreeSpaceParams(robot_radius=0.25))
    assert len(slim.kernel) == 27 and np.abs(slim.kernel).max() == 1


@pytest.mark.parametrize(("width", "passable"), [(0.0, False), (1.0, False), (1.4, True)])
def test_door_opens_only_when_wide_enough_and_wall_never_leaks(
    width: float, passable: bool
) -> None:
    vm, fs = door_world(width)
    walls = door_walls(width)
    a, b = np.array([1.0, 2.0, 1.0]), np.array([5.0, 2.0, 1.0])
    path = fs.path(a, b)
    assert (path is not None) == passable
    centers = fs.cell_centers(np.flatnonzero(fs.trav))
    assert wall_clearance(centers, walls).min() >= RADIUS
    assert centers[:, 2].min() - 0.1 >= RADIUS  # the floor voxel layer tops at 0.1 m
    if passable:
        samples = dense(path)
        assert wall_clearance(samples, walls).min() >= RADIUS
        assert samples[:, 2].min() - 0.1 >= RADIUS
        assert path_length(path) == pytest.approx(4.0, abs=0.3)


def dense(path: np.ndarray, step: float = 0.02) -> np.ndarray:
    out = [path[:1]]
    for a, b in zip(path[:-1], path[1:], strict=True):
        n = max(int(np.ceil(np.linalg.norm(b - a) / step)), 1)
        out.append(a + (b - a) * (np.arange(1, n + 1) / n)[:, None])
    return np.vstack(out)


@pytest.fixture(scope="module")
def maze() -> tuple[dict, VoxelMap, FreeSpace]:
    world = json.loads(MAZE.read_text())
    box = world["exploration_box"]
    params = explorer_params(box["min"], box["max"])
    vm = VoxelMap(params.map)
    x, y = voxel_centers_2d(vm)
    occ = np.zeros(x.shape, bool)
    for wall in world["walls"]:
        occ |= rect_distance(x, y, wall) <= vm.voxel / 2  # voxel touched by the wall
    known_world(vm, np.repeat(occ[:, :, None], vm.shape[2], axis=2))
    return world, vm, FreeSpace(vm, params.free)


def test_maze_walls_never_leak(maze: tuple[dict, VoxelMap, FreeSpace]) -> None:
    world, _, fs = maze
    centers = fs.cell_centers(np.flatnonzero(fs.trav))
    clearance = np.full(len(centers), np.inf)
    for wall in world["walls"]:
        clearance = np.minimum(clearance, rect_distance(centers[:, 0], centers[:, 1], wall))
    assert clearance.min() >= RADIUS


def test_maze_doorways_stay_open(maze: tuple[dict, VoxelMap, FreeSpace]) -> None:
    world, vm, fs = maze
    labels, _ = ndimage.label(fs.trav, structure=np.ones((3, 3, 3)))
    # every point of flight height with 0.35 m more than the planning radius of true clearance
    # (what 0.2 m cells of 0.1 m voxels may cost) is in one traversable component: with the
    # runs' 0.45 m that is 0.8 m, so the centres of the narrowest (1.7 m) doorways are in it
    res = 0.1
    xs = np.arange(-10 + res / 2, 10, res)
    ys = np.arange(-20 + res / 2, 20, res)
    px, py = np.meshgrid(xs, ys, indexing="ij")
    clear = np.full(px.shape, np.inf)
    for wall in world["walls"]:
        clear = np.minimum(clear, rect_distance(px, py, wall))
    inside = (np.abs(px) < 10 - 0.5) & (np.abs(py) < 20 - 0.5)
    pts = np.stack([px, py, np.full(px.shape, 1.25)], axis=-1)[(clear >= RADIUS + 0.35) & inside]
    flat, ok = fs.cell_of_points(pts)
    assert ok.all()
    assert fs.trav.reshape(-1)[flat].all()
    comps = np.unique(labels.reshape(-1)[flat])
    assert comps.size == 1
    for start in world["starts"]:  # the 10th start is 0.49 m from a wall: it snaps
        assert fs.shortest_paths(np.array(start), 1.0).source >= 0
    far = fs.distances(np.array(world["starts"][0]), np.array([[8.5, 18.5, 1.25]]), None)
    assert np.isfinite(far[0]) and far[0] > 20.0


def test_maze_path_is_collision_free_and_smoothed(maze: tuple[dict, VoxelMap, FreeSpace]) -> None:
    world, _, fs = maze
    a, b = np.array([0.0, 0.0, 1.25]), np.array([8.5, 18.5, 1.25])
    raw = fs.shortest_paths(a).path_to(b, smooth=False)
    path = fs.path(a, b)
    assert raw is not None and path is not None
    assert len(path) < len(raw) / 3
    np.testing.assert_allclose(path[0], a)
    np.testing.assert_allclose(path[-1], b)
    assert path_length(path) <= path_length(raw)
    samples = dense(path[1:])  # from the first grid waypoint on
    for wall in world["walls"]:
        assert rect_distance(samples[:, 0], samples[:, 1], wall).min() >= RADIUS


def test_straight_line_in_open_space_and_unreachable_targets() -> None:
    vm, fs = door_world(0.0)
    a = np.array([0.7, 0.7, 1.0])
    b = np.array([2.3, 3.3, 1.3])
    path = fs.path(a, b)
    assert path is not None and len(path) == 2
    assert path_length(path) == pytest.approx(np.linalg.norm(b - a))
    d = fs.distances(a, np.array([b, [5.0, 2.0, 1.0], [0.7, 0.7, 1.0]]), max_dist=6.0)
    assert np.isfinite(d[0]) and d[0] >= np.linalg.norm(b - a) - 0.35
    assert d[1] == np.inf
    assert d[2] < 0.2
    limited = fs.distances(a, np.array([b]), max_dist=1.0)
    assert limited[0] == np.inf


def test_incremental_update_matches_rebuild() -> None:
    rng = np.random.default_rng(5)
    vm, fs = planning(RUN)
    origin = np.array([1.5, 2.0, 1.0])
    closed = 0
    for step in range(4):
        n = 4000
        dirs = rng.normal(size=(n, 3))
        dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
        rng_ = rng.uniform(0.5, 3.0, n)
        ends = origin + dirs * rng_[:, None]
        hits = (rng_ > 2.0) & (rng.random(n) < 0.1 * (step + 1))  # clutter beyond 2 m
        delta = vm.integrate(origin, ends.astype(np.float32), hits)
        change = fs.update(delta)
        ref = FreeSpace(vm, RUN.free)
        np.testing.assert_array_equal(fs.trav, ref.trav)
        np.testing.assert_array_equal(fs.bad_near, ref.bad_near)
        assert np.all(ref.trav.reshape(-1)[change.opened])
        assert not np.any(ref.trav.reshape(-1)[change.closed])
        closed += change.closed.size
        origin = origin + np.array([0.8, 0.0, 0.0])
    assert fs.trav.any() and closed  # cells opened, and some closed again


def test_path_search_falls_back_to_the_whole_grid() -> None:
    vm, _ = door_world(1.4)
    fs = FreeSpace(vm, replace(RUN.free, path_margin=0.4))
    a, b = np.array([2.0, 0.6, 1.0]), np.array([4.0, 0.6, 1.0])
    lo, hi = fs._window(np.vstack([a, b]), 0.4)
    assert fs._field_in(a, lo, hi, np.inf).path_to(b) is None  # the door is outside that box
    path = fs.path(a, b)
    assert path is not None
    assert path[:, 1].max() > 1.5  # went through the door at y = 2
    assert wall_clearance(dense(path), door_walls(1.4)).min() >= RADIUS


def _bubble_world(wall_x: float | None) -> tuple[VoxelMap, FreeSpace, np.ndarray]:
    """4 x 4 x 2 m, all free except an unknown 0.25 m ball around the hovering UAV (what its
    scanner's vertical fan leaves unseen) and, optionally, a thin occupied wall at x."""
    vm = VoxelMap(explorer_params((0.0, 0.0, 0.0), (4.0, 4.0, 2.0)).map)
    grid = np.full(vm.shape, FREE, np.uint8)
    c = (np.indices(vm.shape).transpose(1, 2, 3, 0) + 0.5) * vm.voxel
    uav = np.array([2.0, 2.0, 1.0])
    grid[np.linalg.norm(c - uav, axis=-1) < 0.25] = 0  # UNKNOWN
    if wall_x is not None:
        grid[int(wall_x / vm.voxel)] = OCCUPIED
    idx = np.flatnonzero(grid.reshape(-1) != 0)
    vm.apply(idx, grid.reshape(-1)[idx])
    return vm, FreeSpace(vm, FreeSpaceParams(robot_radius=0.35)), uav


def test_a_uav_in_its_unknown_bubble_still_snaps_to_free_space():
    _, fs, uav = _bubble_world(None)
    assert not fs.is_traversable(uav[None, :])[0]
    fld = fs.shortest_paths(uav, 3.0)
    assert fld.source >= 0 and np.isfinite(fld.dist).sum() > 100


def test_snapping_never_hops_through_a_thin_wall():
    # a 0.1 m wall at x = 1.7 .. 1.8 with free space known only beyond it: cells there lie
    # within the snap radius of a UAV at x = 2.0, but the hop would cross the wall
    vm = VoxelMap(explorer_params((0.0, 0.0, 0.0), (4.0, 4.0, 2.0)).map)
    grid = np.zeros(vm.shape, np.uint8)
    grid[:17] = FREE
    grid[17] = OCCUPIED
    idx = np.flatnonzero(grid.reshape(-1))
    vm.apply(idx, grid.reshape(-1)[idx])
    fs = FreeSpace(vm, FreeSpaceParams(robot_radius=0.15))  # slim: cells near the wall
    beside_wall = np.array([1.95, 2.0, 1.0])
    trav_x = fs.cell_centers(np.flatnonzero(fs.trav.reshape(-1)))[:, 0]
    assert np.linalg.norm([beside_wall[0] - trav_x.max()]) < fs.params.snap_radius
    assert fs._snap(beside_wall) == -1
    assert fs._snap(np.array([1.2, 2.0, 1.0])) >= 0


def test_a_field_asked_again_is_reused_until_the_map_changes() -> None:
    """The same start, window and limit with no voxel and no cell changed give the very same
    field; after a scan (voxels, and cells, changed) it is computed again, as a fresh planning
    grid computes it."""
    rng = np.random.default_rng(2)
    vm, fs = planning(RUN)
    origin = np.array([1.5, 2.0, 1.0])
    for step in range(3):
        dirs = rng.normal(size=(8000, 3))
        dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
        reach = rng.uniform(0.5, 3.0, 8000)
        ends = origin + dirs * reach[:, None]
        hits = (reach > 2.0) & (rng.random(8000) < 0.1)  # clutter beyond 2 m
        fs.update(vm.integrate(origin, ends.astype(np.float32), hits))
        first = fs.shortest_paths(origin, 3.0)
        assert fs.shortest_paths(origin.copy(), 3.0) is first
        assert fs.shortest_paths(origin, 2.5) is not first  # another window
        fresh = FreeSpace(vm, RUN.free).shortest_paths(origin, 3.0)
        again = fs.shortest_paths(origin, 3.0)
        for got, want in ((again.cells, fresh.cells), (again.dist, fresh.dist),
                          (again.pred, fresh.pred)):
            np.testing.assert_array_equal(got, want)
        if step == 1:  # only voxels change (no cell): the start's snap may see them, so again
            before = fs.shortest_paths(origin, 3.0)
            vm.apply(np.array([vm.size - 1]), np.array([OCCUPIED], np.uint8))
            assert fs.shortest_paths(origin, 3.0) is not before
    assert np.isfinite(first.dist).sum() > 10


def _reference_snap(fs: FreeSpace, point: np.ndarray) -> int:
    """``FreeSpace._snap`` as it was: the offsets built, bounds-tested and looked up per call."""
    reach = int(np.ceil(fs.params.snap_radius / fs.cell)) + 1
    base = np.floor((point - fs.origin) / fs.cell).astype(np.int64)
    r = np.arange(-reach, reach + 1)
    ijk = base + np.stack(np.meshgrid(r, r, r, indexing="ij"), axis=-1).reshape(-1, 3)
    ijk = ijk[np.all((ijk >= 0) & (ijk < fs.shape_arr), axis=1)]
    ijk = ijk[fs.trav[tuple(ijk.T)]]
    if ijk.size == 0:
        return -1
    centres = fs.origin + (ijk + 0.5) * fs.cell
    d = np.linalg.norm(centres - point, axis=1)
    for i in np.argsort(d, kind="stable")[:12]:
        if d[i] > fs.params.snap_radius + 1e-9:
            break
        if d[i] <= fs.cell or not _reference_hop_blocked(fs.vmap, point, centres[i]):
            return int(fs.flat_of(ijk[i]))
    return -1


def _reference_hop_blocked(vm: VoxelMap, a: np.ndarray, b: np.ndarray) -> bool:
    """The numpy hop test the snap kernel replaced: linspace samples at half voxels."""
    n = max(2, int(np.ceil(vecmath.norm(b - a) / (vm.voxel / 2))) + 1)
    flat, ok = vm.voxel_of_points(np.linspace(a, b, n))
    return bool(np.any(vm.grid.reshape(-1)[flat[ok]] == OCCUPIED))


def test_snap_is_the_reference_snap_inside_and_at_the_grid_edges() -> None:
    from agent.synthetic_maze import BOX_MAX, BOX_MIN

    vm, fs = planning(explorer_params(BOX_MIN, BOX_MAX))  # tall enough for a whole snap cube
    rng = np.random.default_rng(3)
    fs.trav[...] = rng.random(fs.shape) < 0.05
    vm.grid[...] = np.where(rng.random(vm.shape) < 0.02, OCCUPIED, FREE)
    lo, hi = fs.origin, fs.origin + fs.shape_arr * fs.cell
    level = rng.uniform(lo, hi, (60, 3))  # at a cell centre's height: hops with a zero step
    level[:, 2] = fs.origin[2] + (rng.integers(0, fs.shape[2], 60) + 0.5) * fs.cell
    points = np.vstack([rng.uniform(lo, hi, (150, 3)),  # anywhere, so some near a face
                        rng.uniform(lo, lo + 0.6, (50, 3)), rng.uniform(hi - 0.6, hi, (50, 3)),
                        level])
    got = [fs._snap(p) for p in points]
    assert got == [_reference_snap(fs, p) for p in points]
    assert sum(g >= 0 for g in got) > 50 and -1 in got
    reach = fs._snap_reach
    base = np.floor((points - fs.origin) / fs.cell)
    inside = np.all((base - reach >= 0) & (base + reach < fs.shape_arr), axis=1)
    assert inside.sum() > 30 and (~inside).sum() > 30  # both ways of listing the cube


def test_snap_takes_equally_near_cells_in_row_major_order() -> None:
    """Exact ties (a 0.25 m grid from the origin: every distance below is exact): the first
    cell in row-major order wins, and a blocked hop passes to the next one of the tie."""
    vm = VoxelMap(replace(RUN.map, box_min=(0.0, 0.0, 0.0), box_max=(4.0, 4.0, 2.0),
                          voxel=0.125, ges_size=1.0))
    fs = FreeSpace(vm, RUN.free)
    point = fs.cell_centers(np.array([int(fs.flat_of(np.array([8, 8, 4])))]))[0]
    for step, blocked in ((1, None), (2, None), (2, (15, 17, 9))):  # a voxel toward -x
        fs.trav[...] = False
        for axis in range(3):
            for sign in (-1, 1):
                ijk = np.array([8, 8, 4])
                ijk[axis] += sign * step
                fs.trav[tuple(ijk)] = True
        vm.grid[...] = FREE
        if blocked is not None:
            vm.grid[blocked] = OCCUPIED
        want = [8 - step, 8, 4] if blocked is None else [8, 8 - step, 4]
        assert fs._snap(point) == _reference_snap(fs, point) == int(fs.flat_of(np.array(want)))
