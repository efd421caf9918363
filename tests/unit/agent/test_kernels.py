"""The fast mapping kernels against their old implementations (tests/unit/agent/kernel_oracles):
the same map changes must give bit-identical results, step after step."""

from __future__ import annotations

import numpy as np
import pytest

from agent.freespace import FreeSpace
from agent.mapping import FREE, OCCUPIED, UNKNOWN, VoxelMap, _traverse
from agent.params import ExplorerParams
from agent.synthetic_maze import BOX_MAX, BOX_MIN, cast, maze_route, maze_truth, sensor_pattern
from tests.unit.agent.kernel_oracles import (
    ReferenceGrid,
    reference_cell_centers,
    reference_entry,
    reference_frontier_voxels,
    reference_hit_voxels,
    reference_lines_of_sight,
    reference_note_change,
    reference_sealed,
    reference_traverse,
    reference_varint_decode,
    reference_varint_encode,
    window_field,
)
from tests.unit.agent.scenario import explorer_params

MAZE = explorer_params(BOX_MIN, BOX_MAX)


def _route_scans(params: ExplorerParams, ticks: int):
    """(origin, ends, hits) of the synthetic maze flight, one scan per tick."""
    vm = VoxelMap(params.map)
    truth = maze_truth(vm)
    for k, pos in enumerate(maze_route(vm, truth, params.free)[:ticks]):
        ends, hits = cast(vm, truth, pos, sensor_pattern(scan=k))
        yield pos, ends, hits


def _clutter(rng: np.random.Generator, origin: np.ndarray, n: int, hit_share: float = 0.15):
    """Random rays around ``origin``, some ending in hits: cells open and close again."""
    dirs = rng.normal(size=(n, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    reach = rng.uniform(0.3, 3.5, n)
    hits = rng.random(n) < hit_share
    return origin, (origin + dirs * reach[:, None]).astype(np.float32), hits


def _assert_same_grid(fs: FreeSpace, ref: ReferenceGrid) -> None:
    np.testing.assert_array_equal(fs.n_free, ref.n_free)
    np.testing.assert_array_equal(fs.n_occ, ref.n_occ)
    np.testing.assert_array_equal(fs.bad_near, ref.bad_near)
    np.testing.assert_array_equal(fs.trav, ref.trav)


@pytest.mark.parametrize("with_clutter", [False, True])
def test_planning_grid_update_matches_the_old_update_on_a_flight(with_clutter: bool) -> None:
    vm = VoxelMap(MAZE.map)
    fs = FreeSpace(vm, MAZE.free)
    ref = ReferenceGrid(fs)
    rng = np.random.default_rng(7)
    opened = closed = 0
    for k, (pos, ends, hits) in enumerate(_route_scans(MAZE, 120)):
        scans = [(pos, ends, hits)]
        if with_clutter and k % 3 == 0:
            scans.append(_clutter(rng, pos, 1500))
        for o, e, h in scans:
            delta = vm.integrate(o, e, h)
            got, want = fs.update(delta), ref.update(delta)
            np.testing.assert_array_equal(got.opened, want.opened)
            np.testing.assert_array_equal(got.closed, want.closed)
            opened += got.opened.size
            closed += got.closed.size
        _assert_same_grid(fs, ref)
    assert opened > 1000 and (closed > 0 or not with_clutter)


def test_planning_grid_update_matches_where_cells_stick_out_of_the_box() -> None:
    """A box that is not a whole number of cells: the far cells hold fewer voxels."""
    params = explorer_params((0.0, 0.0, 0.0), (4.3, 3.1, 2.5))
    vm = VoxelMap(params.map)
    assert any(n % params.free.cell_voxels for n in vm.shape)
    fs = FreeSpace(vm, params.free)
    ref = ReferenceGrid(fs)
    rng = np.random.default_rng(3)
    opened = closed = 0
    for step in range(12):
        origin = np.array([0.6 + 0.25 * step, 1.5, 1.2])
        delta = vm.integrate(*_clutter(rng, origin, 6000, 0.003 * step))
        got, want = fs.update(delta), ref.update(delta)
        np.testing.assert_array_equal(got.opened, want.opened)
        np.testing.assert_array_equal(got.closed, want.closed)
        _assert_same_grid(fs, ref)
        opened += got.opened.size
        closed += got.closed.size
    assert opened > 100 and closed > 100


def test_rebuild_gives_the_grid_the_updates_built() -> None:
    vm = VoxelMap(MAZE.map)
    fs = FreeSpace(vm, MAZE.free)
    for pos, ends, hits in _route_scans(MAZE, 30):
        fs.update(vm.integrate(pos, ends, hits))
    again = FreeSpace(vm, MAZE.free)
    _assert_same_grid(again, ReferenceGrid(fs))
    np.testing.assert_array_equal(again._bad_p, fs._bad_p)  # the padding counts alike


def test_sealed_matches_the_full_block_scan_while_the_map_grows() -> None:
    """The frontier counts ``_sealed`` reads (kept by every change) give the full scan's
    answer: every GES with free voxels is asked after every scan, including scans that close
    it up with hits."""
    vm = VoxelMap(MAZE.map)
    rng = np.random.default_rng(11)
    answers = []

    def check_all() -> None:
        for g in np.flatnonzero(vm._n_free > 0):
            want = reference_sealed(vm, int(g))
            assert vm._sealed(int(g)) == want, int(g)
            answers.append(want)

    for k, (pos, ends, hits) in enumerate(_route_scans(MAZE, 80)):
        vm.integrate(pos, ends, hits)
        if k % 4 == 0:
            vm.integrate(*_clutter(rng, pos, 3000, 0.5))
        check_all()
    holes = []
    for x0 in (100, 140, 180):  # hollow blocks far from the flight, their cores seen through holes
        grid = np.zeros(vm.shape, np.uint8)
        grid[x0 : x0 + 20, 300:320, 0:20] = FREE
        grid[x0 + 2 : x0 + 18, 302:318, 2:18] = OCCUPIED
        grid[x0 + 3 : x0 + 17, 303:317, 3:17] = UNKNOWN
        for hole in ((x0 + 2, 309, 9), (x0 + 9, 302, 9), (x0 + 9, 309, 17)):
            grid[hole] = FREE
            holes.append(np.ravel_multi_index(hole, vm.shape))
        idx = np.flatnonzero(grid)
        vm.apply(idx, grid.reshape(-1)[idx])
    check_all()
    for hole in holes:  # close the holes one by one: each block is sealed by its last
        vm.apply(np.array([hole]), np.array([OCCUPIED], np.uint8))
        check_all()
    assert sum(answers) >= 3 and not all(answers)


def test_window_dijkstra_matches_scipy_on_the_sparse_graph() -> None:
    """Distances and predecessors bit for bit, ties included (grid paths tie everywhere), in
    limited windows, in the whole grid, and from a cell at the window's edge."""
    vm = VoxelMap(MAZE.map)
    fs = FreeSpace(vm, MAZE.free)
    checked = 0
    for k, (pos, ends, hits) in enumerate(_route_scans(MAZE, 160)):
        fs.update(vm.integrate(pos, ends, hits))
        if k % 20 != 19:
            continue
        source = fs._snap(pos)
        assert source >= 0
        at = np.array(np.unravel_index(source, fs.shape))
        windows = [(*fs._window(pos[None, :], 6.0), 6.0),
                   (np.maximum(at - 1, 0), np.minimum(at + 12, fs.shape_arr), np.inf),  # at an edge
                   (np.zeros(3, np.int64), fs.shape_arr.copy(), np.inf)]  # the whole grid
        for lo, hi, limit in windows:
            got = fs._field_in(pos, lo, hi, limit)
            cells, dist, pred = window_field(fs, source, lo, hi, limit)
            np.testing.assert_array_equal(got.cells, cells)
            np.testing.assert_array_equal(got.dist, dist.astype(np.float32))
            np.testing.assert_array_equal(got.pred, pred)
            checked += int(np.isfinite(dist).sum())
    assert checked > 50000



def test_window_dijkstra_matches_scipy_in_open_space() -> None:
    """A solid block of traversable cells: distances tie in large groups (the kernel takes
    them together, ordered by node index), with and without a limit, pillars included."""
    fs = FreeSpace(VoxelMap(MAZE.map), MAZE.free)
    fs.trav[4:44, 4:44, 2:9] = True
    fs.trav[10:12, 10:30, 2:9] = False  # a wall to go round
    fs.trav[20, 20, :] = False
    start = fs.cell_centers(np.array([int(fs.flat_of(np.array([24, 24, 5])))]))[0]
    source = fs._snap(start)
    assert source >= 0
    for limit in (2.0, 6.0, np.inf):
        lo, hi = (fs._window(start[None, :], limit) if np.isfinite(limit)
                  else (np.zeros(3, np.int64), fs.shape_arr.copy()))
        got = fs._compute_field(start, lo, hi, limit)
        cells, dist, pred = window_field(fs, source, lo, hi, limit)
        np.testing.assert_array_equal(got.cells, cells)
        np.testing.assert_array_equal(got.dist, dist.astype(np.float32))
        np.testing.assert_array_equal(got.pred, pred)
        assert np.isfinite(dist).sum() > 1000

def test_traversal_lists_the_voxels_the_numpy_traversal_listed() -> None:
    """Same voxels in the same order, for rays of every length and direction, rays leaving the
    box, rays along voxel faces and axes, and an origin outside the box."""
    vm = VoxelMap(MAZE.map)
    rng = np.random.default_rng(2)
    shape = vm.shape
    for trial in range(60):
        p0 = rng.uniform(-5, np.array(shape) + 5) if trial % 10 == 9 else \
            rng.uniform(0, np.array(shape))
        if trial % 7 == 3:
            p0 = np.floor(p0)  # on a voxel corner
        dirs = rng.normal(size=(500, 3))
        dirs[: 50, rng.integers(3)] = 0.0  # in a coordinate plane
        dirs[50:60, :2] = 0.0  # along an axis
        p1 = p0 + dirs * rng.uniform(0, 60, (500, 1))
        np.testing.assert_array_equal(_traverse(p0, p1, shape), reference_traverse(p0, p1, shape))
    none = p1[:0]
    np.testing.assert_array_equal(_traverse(p0, none, shape), reference_traverse(p0, none, shape))
    states = rng.integers(0, 3, vm.size).astype(np.uint8)  # only what is below a state is kept
    every = reference_traverse(p0, p1, shape)
    for below in (FREE, OCCUPIED):
        np.testing.assert_array_equal(_traverse(p0, p1, shape, states, below),
                                      every[states[every] < below])


def test_lines_of_sight_match_the_vectorized_samples() -> None:
    vm = VoxelMap(MAZE.map)
    fs = FreeSpace(vm, MAZE.free)
    rng = np.random.default_rng(4)
    seen = []
    for k, (pos, ends, hits) in enumerate(_route_scans(MAZE, 100)):
        fs.update(vm.integrate(pos, ends, hits))
        if k % 10 != 9:
            continue
        bs = pos + rng.normal(size=(300, 3)) * rng.uniform(0.0, 4.0, (300, 1))
        bs[:5] = pos  # zero-length segments
        got = fs.lines_of_sight(pos, bs)
        np.testing.assert_array_equal(got, reference_lines_of_sight(fs, pos, bs))
        seen.extend(got.tolist())
    assert any(seen) and not all(seen)


def test_frontier_voxels_match_the_dilation_while_the_map_grows() -> None:
    """Every GES of the map, the box's edge GES included, after scans and random clutter:
    the same voxel centres in the same order as the scipy dilation gave."""
    vm = VoxelMap(MAZE.map)
    rng = np.random.default_rng(5)
    counts = []
    for k, (pos, ends, hits) in enumerate(_route_scans(MAZE, 40)):
        vm.integrate(pos, ends, hits)
        if k % 3 == 0:
            vm.integrate(*_clutter(rng, pos, 2000, 0.4))
        if k % 10 == 9:
            for g in np.argwhere(np.ones(vm.ges_shape, bool)):
                ges = tuple(int(a) for a in g)
                got, want = vm.frontier_voxels(ges), reference_frontier_voxels(vm, ges)
                assert got.dtype == want.dtype and got.shape == want.shape, ges
                assert got.strides == want.strides, ges  # sums over it go in the same order
                assert got.tobytes() == want.tobytes(), ges
                assert vm.frontier_count(ges) == len(want), ges
                counts.append(len(want))
    assert max(counts) > 0 and min(counts) == 0


def test_radix_sort_sorts_like_numpy() -> None:
    """The commit's and the grid update's sort: every size around the radix threshold, keys of
    one to five 11-bit digits, repeats and a zero-only array."""
    from agent.kernels import _sorted

    rng = np.random.default_rng(5)
    for n in (0, 1, 63, 64, 65, 500, 5000):
        for top in (1, 2047, 2048, 1 << 26, 1 << 50):
            a = rng.integers(0, top, n).astype(np.int64)
            got = _sorted(a)
            np.testing.assert_array_equal(got, np.sort(a))
            assert got is not a and got.dtype == np.int64
    np.testing.assert_array_equal(_sorted(np.zeros(100, np.int64)), np.zeros(100, np.int64))


def _varint_cases(rng: np.random.Generator) -> list[np.ndarray]:
    """Gaps of every byte length, LEB128's boundaries, empty and one-value streams."""
    edges = np.array([0, 1, 127, 128, 16383, 16384, (1 << 56) - 1, 1 << 56, (1 << 63) - 1])
    cases = [np.zeros(0, np.int64), edges, edges[::-1].copy()]
    for n in (1, 7, 1000):
        for top in (2, 128, 1 << 21, 1 << 40, 1 << 62):
            cases.append(rng.integers(0, top, n).astype(np.int64))
    return cases


def test_varint_codec_writes_and_reads_what_the_numpy_codec_did() -> None:
    from agent.mapping import _varint_decode, _varint_encode

    rng = np.random.default_rng(9)
    for values in _varint_cases(rng):
        buf = _varint_encode(values)
        np.testing.assert_array_equal(buf, reference_varint_encode(values))
        assert buf.dtype == np.uint8
        ro = np.frombuffer(buf.tobytes(), np.uint8)  # read-only, as decode_delta passes it
        np.testing.assert_array_equal(_varint_decode(ro, values.size), values)


def test_varint_decoder_refuses_what_the_numpy_decoder_refused() -> None:
    from agent.mapping import _varint_decode

    good = reference_varint_encode(np.array([5, 300, 1 << 40]))
    cases = [(np.zeros(0, np.uint8), 1), (good[:-1], 3), (good, 2), (good, 4),
             (np.array([0x80] * 9 + [1], np.uint8), 1), (np.array([0x80] * 8 + [1], np.uint8), 1),
             (np.array([0x80, 0x80], np.uint8), 0), (np.array([1, 0x80], np.uint8), 1)]
    for buf, count in cases:
        try:
            want = reference_varint_decode(buf, count)
        except ValueError as exc:
            with pytest.raises(ValueError, match=str(exc)):
                _varint_decode(buf, count)
        else:
            np.testing.assert_array_equal(_varint_decode(buf, count), want)


def test_cell_centres_are_the_numpy_centres_bit_for_bit() -> None:
    """Every cell of the maze's grid, a few index shapes, and out-of-range indices refused."""
    fs = FreeSpace(VoxelMap(MAZE.map), MAZE.free)
    every = np.arange(fs.trav.size)
    np.testing.assert_array_equal(fs.cell_centers(every), reference_cell_centers(fs, every))
    rng = np.random.default_rng(4)
    for shape in ((), (0,), (1,), (7, 2), (3, 1, 4)):
        q = rng.integers(0, fs.trav.size, shape)
        got = fs.cell_centers(q)
        assert got.shape == np.shape(q) + (3,)
        np.testing.assert_array_equal(got, reference_cell_centers(fs, q))
    for bad in ([-1], [fs.trav.size], [0, fs.trav.size + 5]):
        with pytest.raises(ValueError, match="out of range"):
            fs.cell_centers(np.array(bad))


def test_grid_changes_bump_the_ges_versions_the_numpy_masks_bumped() -> None:
    """Cells anywhere (corners and faces of the GES grid included), repeats, one side empty."""
    from agent.freespace import FreeChange
    from agent.graph import ExplorationGraph
    from agent.update import GraphUpdater

    vm = VoxelMap(MAZE.map)
    fs = FreeSpace(vm, MAZE.free)
    up = GraphUpdater(ExplorationGraph(), vm, fs, 0, MAZE.update)
    rng = np.random.default_rng(11)
    corners = np.array([0, fs.trav.size - 1], np.int64)
    none = np.zeros(0, np.int64)
    for opened, closed in [(corners, none), (none, corners), (none, none)] + [
            (rng.integers(0, fs.trav.size, n), rng.integers(0, fs.trav.size, m))
            for n, m in ((1, 0), (5, 5), (300, 40), (2000, 2000))]:
        change = FreeChange(opened.astype(np.int64), closed.astype(np.int64))
        want_trav, want_link = reference_note_change(up, change)
        up._note_change(change)
        np.testing.assert_array_equal(up._trav_version, want_trav)
        np.testing.assert_array_equal(up._link_version, want_link)
        assert not up._ges_mark.any()


@pytest.mark.parametrize("radius", [6.0, 2.3, np.inf])  # 2.3: float32(2.3) > 2.3
def test_ges_entries_are_the_numpy_entries_on_a_flight(radius: float) -> None:
    """Every FRONTIER GES from the H nodes of a maze flight (and from off-node points, fields
    that reach nothing included): the same cost bit for bit and the same cell, or none."""
    from agent.graph import ExplorationGraph
    from agent.update import GraphUpdater

    vm = VoxelMap(MAZE.map)
    fs = FreeSpace(vm, MAZE.free)
    up = GraphUpdater(ExplorationGraph(), vm, fs, 0, MAZE.update)
    found = missed = 0
    for k, (pos, ends, hits) in enumerate(_route_scans(MAZE, 120)):
        up.step(pos, vm.integrate(pos, ends, hits))
        if k % 30 != 29:
            continue
        ids, _ = up._history_arrays()
        fields = [up._field(int(h)) for h in ids[-3:]]
        fields += [fs.shortest_paths(pos + [0.0, 0.0, 9.0], 6.0)]  # above the box: no source
        for fld in fields:
            for ges in vm.frontiers():
                want = reference_entry(up, fld, ges, radius)
                cost, cell = up._entry(fld, ges, radius)
                assert (None if cell < 0 else (cost, cell)) == want
                found, missed = found + (want is not None), missed + (want is None)
    assert found > 50 and missed > 50


def test_hit_voxels_are_the_numpy_hit_voxels() -> None:
    """Hits anywhere (outside the box, on voxel faces, at the ray's origin) and rays without."""
    from agent.kernels import hit_voxels
    from agent.mapping import _HIT_NUDGE

    vm = VoxelMap(MAZE.map)
    rng = np.random.default_rng(8)
    lo, hi = vm.origin - 1.0, vm.top + 1.0
    for n in (0, 1, 50, 3000):
        o = rng.uniform(vm.origin, vm.top)
        e = rng.uniform(lo, hi, (n, 3))
        e[: n // 3] = np.round(e[: n // 3] / vm.voxel) * vm.voxel  # on voxel faces
        e[: n // 10, 0] = o[0]  # a zero component
        if n:
            e[-1] = o  # a zero-length ray
        e = e.astype(np.float32).astype(np.float64)  # as the world's float32 ends arrive
        h = rng.random(n) < 0.6
        nudge = _HIT_NUDGE * vm.voxel
        got = hit_voxels(e, h, o, vm.origin, vm.voxel, nudge, vm.shape)
        np.testing.assert_array_equal(got, reference_hit_voxels(vm, o, e, h, nudge))
