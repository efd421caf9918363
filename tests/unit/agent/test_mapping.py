"""Voxel map: exact ray marking, stickiness, GES stages, merging, delta wire format."""

from __future__ import annotations

import itertools
import zlib

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from agent.graph import ges_center
from agent.mapping import (
    EXPLORED,
    FREE,
    FRONTIER,
    INFEASIBLE,
    OCCUPIED,
    UNDISCOVERED,
    UNKNOWN,
    VoxelMap,
    decode_delta,
    encode_delta,
)
from tests.unit.agent.scenario import explorer_params

BOX_MIN = (0.0, 0.0, 0.0)
BOX_MAX = (4.0, 4.0, 2.0)


def small_map(**agent: float) -> VoxelMap:
    """The run's map over BOX; ``agent`` overrides agent settings (e.g. explored_fraction)."""
    return VoxelMap(explorer_params(BOX_MIN, BOX_MAX, **agent).map)


def slab_voxels(vmap: VoxelMap, a: np.ndarray, b: np.ndarray) -> set[int]:
    """Reference: voxels whose open box the segment a-b crosses with positive length."""
    vs = vmap.voxel
    lo = np.floor((np.minimum(a, b) - vmap.origin) / vs).astype(int) - 1
    hi = np.floor((np.maximum(a, b) - vmap.origin) / vs).astype(int) + 2
    lo = np.maximum(lo, 0)
    hi = np.minimum(hi, vmap.shape)
    if np.any(hi <= lo):
        return set()
    ijk = np.stack(
        np.meshgrid(*[np.arange(p, q) for p, q in zip(lo, hi, strict=True)], indexing="ij"),
        axis=-1,
    ).reshape(-1, 3)
    bmin = vmap.origin + ijk * vs
    bmax = bmin + vs
    d = b - a
    with np.errstate(divide="ignore", invalid="ignore"):
        t1 = (bmin - a) / d
        t2 = (bmax - a) / d
    tlo = np.where(d == 0, np.where((a > bmin) & (a < bmax), -np.inf, np.inf), np.minimum(t1, t2))
    thi = np.where(d == 0, np.where((a > bmin) & (a < bmax), np.inf, -np.inf), np.maximum(t1, t2))
    enter = np.maximum(tlo.max(axis=1), 0.0)
    leave = np.minimum(thi.min(axis=1), 1.0)
    hit = ijk[leave > enter + 1e-12]
    return set(np.ravel_multi_index(tuple(hit.T), vmap.shape).tolist())


def box_world_scan(rng: np.random.Generator, origin: np.ndarray, n: int, rng_max: float):
    """Rays in a room whose walls are the box faces: hits where a face is within range."""
    dirs = rng.normal(size=(n, 3))
    dirs /= np.linalg.norm(dirs, axis=1, keepdims=True)
    lo, hi = np.asarray(BOX_MIN) + 0.05, np.asarray(BOX_MAX) - 0.05  # inside the face voxels
    with np.errstate(divide="ignore"):
        t = np.where(dirs > 0, (hi - origin) / dirs, (lo - origin) / dirs)
    t_face = t.min(axis=1)
    hits = t_face <= rng_max
    ends = origin + dirs * np.minimum(t_face, rng_max)[:, None]
    return ends.astype(np.float32), hits


def test_geometry_shapes_and_clipped_top_layer() -> None:
    vm = VoxelMap(explorer_params((-10, -20, 0), (10, 20, 3.2)).map)
    assert vm.shape == (200, 400, 32)
    assert vm.grid.dtype == np.uint8 and vm.grid.nbytes == 200 * 400 * 32
    assert vm.ges_shape == (10, 20, 2)
    assert vm.ges_counts((0, 0, 0))[2] == 8000
    assert vm.ges_counts((0, 0, 1))[2] == 20 * 20 * 12
    assert vm.ges_of_point(np.array([-10.0, -20.0, 0.0])) == (0, 0, 0)
    assert vm.ges_of_point(np.array([-7.9, -20.0, 2.0])) == (1, 0, 1)
    assert vm.ges_of_point(np.array([0.0, 0.0, 3.3])) is None
    np.testing.assert_allclose(vm.ges_center((0, 0, 0)), [-9, -19, 1])
    np.testing.assert_allclose(vm.ges_center((0, 0, 1)), [-9, -19, 2.6])


@pytest.mark.parametrize("box", [((-10, -20, 0), (10, 20, 3.2)),
                                 ((-3.3, 1.7, 0.1), (4.1, 9.9, 2.7))])
def test_ges_centres_are_the_graph_rule_bit_for_bit(box: tuple) -> None:
    """The table of centres is ``agent.graph.ges_center`` of each GES alone (clipped layers and
    a box off the metre grid included), and a GES outside the grid still gets its centre."""
    vm = VoxelMap(explorer_params(*box).map)
    for ges in itertools.product(*map(range, vm.ges_shape)):
        want = ges_center(ges, vm.ges_size, vm.origin, top=vm.top)
        assert vm.ges_center(ges).tobytes() == want.tobytes()
    outside = (vm.ges_shape[0], -1, 0)
    assert vm.ges_center(outside).tobytes() == ges_center(outside, vm.ges_size, vm.origin,
                                                          top=vm.top).tobytes()
    vm.ges_center((0, 0, 0))[:] = 0.0  # a caller's copy
    assert vm.ges_center((0, 0, 0)).tobytes() == ges_center((0, 0, 0), vm.ges_size, vm.origin,
                                                            top=vm.top).tobytes()


def test_integrate_marks_exactly_the_traversed_voxels() -> None:
    rng = np.random.default_rng(3)
    vm = small_map()
    origin = np.array([1.23, 2.71, 0.93])
    ends, hits = box_world_scan(rng, origin, 150, 2.5)
    assert hits.any() and (~hits).any()
    vm.integrate(origin, ends, hits)
    occupied = set(vm.voxel_of_points(ends[hits].astype(np.float64))[0].tolist())
    free: set[int] = set()
    for e in ends.astype(np.float64):
        free |= slab_voxels(vm, origin, e)
    free -= occupied
    got_free = set(np.flatnonzero(vm.grid.reshape(-1) == FREE).tolist())
    got_occ = set(np.flatnonzero(vm.grid.reshape(-1) == OCCUPIED).tolist())
    assert got_occ == occupied
    assert got_free == free


def test_delta_reports_changes_only_and_rays_leave_the_box() -> None:
    vm = small_map()
    origin = np.array([0.55, 0.55, 0.55])
    ends = np.array([[-3.0, 0.55, 0.55], [0.55, 0.55, 0.95]], np.float32)
    hits = np.array([True, True])  # the first hit lies outside the box: ignored
    d1 = vm.integrate(origin, ends, hits)
    x_ray = {int(np.ravel_multi_index((i, 5, 5), vm.shape)) for i in range(6)}
    z_end = int(np.ravel_multi_index((5, 5, 9), vm.shape))
    z_free = {int(np.ravel_multi_index((5, 5, k), vm.shape)) for k in range(5, 9)}
    got = dict(zip(d1.indices.tolist(), d1.states.tolist(), strict=True))
    assert got == {**{i: FREE for i in x_ray | z_free}, z_end: OCCUPIED}
    assert np.all(np.diff(d1.indices) > 0)
    assert d1.changed_ges == frozenset({(0, 0, 0)})
    assert d1.stage_changes == {(0, 0, 0): FRONTIER}
    d2 = vm.integrate(origin, ends, hits)
    assert len(d2) == 0 and not d2.changed_ges


def test_occupied_is_sticky_but_free_can_become_occupied() -> None:
    vm = small_map()
    origin = np.array([0.55, 0.55, 0.55])
    wall = np.array([[1.55, 0.55, 0.55]], np.float32)
    vm.integrate(origin, wall, np.array([True]))
    wall_idx = vm.voxel_of_points(wall.astype(float))[0][0]
    beyond = np.array([[3.55, 0.55, 0.55]], np.float32)
    d = vm.integrate(origin, beyond, np.array([False]))  # grazes through the wall voxel
    assert vm.grid.reshape(-1)[wall_idx] == OCCUPIED
    assert wall_idx not in d.indices
    free_idx = vm.voxel_of_points(np.array([[2.55, 0.55, 0.55]]))[0][0]
    assert vm.grid.reshape(-1)[free_idx] == FREE
    d = vm.integrate(origin, np.array([[2.55, 0.55, 0.55]], np.float32), np.array([True]))
    assert d.indices.tolist() == [free_idx] and d.states.tolist() == [OCCUPIED]


def test_stage_undiscovered_frontier_explored() -> None:
    vm = small_map()
    g = (0, 0, 0)
    assert vm.stage(g) == UNDISCOVERED and vm.undiscovered(g)
    assert not vm.undiscovered((9, 9, 9))
    block = np.zeros(vm.shape, bool)
    block[vm.ges_voxel_slices(g)] = True
    idx = np.flatnonzero(block.reshape(-1))
    assert idx.size == 8000
    d = vm.apply(idx[:10], np.full(10, FREE, np.uint8))
    assert d.stage_changes == {g: FRONTIER} and vm.frontiers() == [g]
    need = round(vm.params.explored_fraction * idx.size)  # 7760: the run's 97 %
    # one voxel short: still a frontier (its remaining unknown voxels touch free ones)
    d = vm.apply(idx[: need - 1], np.full(need - 1, FREE, np.uint8))
    assert vm.stage(g) == FRONTIER and d.stage_changes == {}
    d = vm.apply(idx[:need], np.full(need, FREE, np.uint8))
    assert d.stage_changes == {g: EXPLORED}
    assert vm.frontiers() == [] and not vm.undiscovered(g)
    assert vm.known_fraction(g) == pytest.approx(0.97)


def test_infeasible_when_unknown_is_sealed_by_occupied() -> None:
    vm = small_map()
    g = (0, 0, 0)
    grid = np.full(vm.shape, UNKNOWN, np.uint8)
    grid[0:20, 0:20, 0:20] = FREE
    grid[2:18, 2:18, 2:18] = OCCUPIED  # a hollow block: its 14^3 core stays unknown (34 %)
    grid[3:17, 3:17, 3:17] = UNKNOWN
    grid[2, 9, 9] = FREE  # a hole in the shell: the core is still visible from free space
    idx = np.flatnonzero(grid.reshape(-1))
    d = vm.apply(idx, grid.reshape(-1)[idx])
    assert d.stage_changes == {g: FRONTIER}
    hole = np.ravel_multi_index((2, 9, 9), vm.shape)
    d = vm.apply(np.array([hole]), np.array([OCCUPIED]))
    free, occ, total = vm.ges_counts(g)
    assert (free + occ) / total < vm.params.explored_fraction
    assert d.stage_changes == {g: INFEASIBLE} and vm.stage(g) == INFEASIBLE
    assert vm.frontiers() == []


def test_bare_wall_surface_does_not_make_a_ges_infeasible() -> None:
    vm = small_map()
    wall = np.zeros(vm.shape, bool)
    wall[20, 0:20, 0:20] = True  # first layer of GES (1,0,0), seen from GES (0,0,0)
    idx = np.flatnonzero(wall.reshape(-1))
    vm.apply(idx, np.full(idx.size, OCCUPIED, np.uint8))
    assert vm.stage((1, 0, 0)) == FRONTIER


def test_stages_merge_forward_only() -> None:
    vm = small_map()
    g = (1, 1, 0)
    assert vm.set_stage(g, FRONTIER)
    assert not vm.set_stage(g, UNDISCOVERED)
    assert vm.set_stage(g, EXPLORED)
    assert not vm.set_stage(g, FRONTIER) and not vm.set_stage(g, INFEASIBLE)
    assert vm.stage(g) == EXPLORED
    block = np.zeros(vm.shape, bool)
    block[vm.ges_voxel_slices(g)] = True
    idx = np.flatnonzero(block.reshape(-1))[:5]
    d = vm.apply(idx, np.full(5, FREE, np.uint8))  # local evidence never re-opens it
    assert vm.stage(g) == EXPLORED and d.stage_changes == {}
    with pytest.raises(ValueError):
        vm.set_stage((50, 0, 0), FRONTIER)
    stages = vm.stages()
    with pytest.raises(ValueError):
        stages[0, 0, 0] = 1


def test_apply_merges_peer_map_with_same_rule() -> None:
    rng = np.random.default_rng(1)
    a, b = small_map(), small_map()
    origin = np.array([2.0, 2.0, 1.0])
    ends, hits = box_world_scan(rng, origin, 300, 1.5)
    da = a.integrate(origin, ends, hits)
    ends2, hits2 = box_world_scan(rng, origin + 0.3, 300, 3.0)
    b.integrate(origin + 0.3, ends2, hits2)
    before = b.grid.copy()
    db = b.apply(*decode_delta(encode_delta(da.indices, da.states)))
    np.testing.assert_array_equal(b.grid, np.maximum(before, a.grid))
    changed = np.flatnonzero(before.reshape(-1) != b.grid.reshape(-1))
    np.testing.assert_array_equal(db.indices, changed)
    assert len(b.apply(da.indices, da.states)) == 0
    with pytest.raises(ValueError):
        b.apply(np.array([b.size]), np.array([FREE]))
    with pytest.raises(ValueError):
        b.apply(np.array([0]), np.array([7]))


def test_delta_round_trip_and_compactness() -> None:
    rng = np.random.default_rng(0)
    idx = np.unique(rng.integers(0, 14_000_000, 5000))
    states = rng.integers(1, 3, idx.size).astype(np.uint8)
    perm = rng.permutation(idx.size)
    i2, s2 = decode_delta(encode_delta(idx[perm], states[perm]))
    np.testing.assert_array_equal(i2, idx)
    np.testing.assert_array_equal(s2, states)
    run = np.arange(10_000, 30_000)
    blob = encode_delta(run, np.full(run.size, FREE))
    assert len(blob) < 200
    for n in (0, 1):
        i3, s3 = decode_delta(encode_delta(run[:n], np.full(n, OCCUPIED)))
        assert i3.tolist() == run[:n].tolist() and s3.tolist() == [OCCUPIED] * n
    big = np.array([0, 2**40])
    assert decode_delta(encode_delta(big, [1, 2]))[0].tolist() == big.tolist()


@pytest.mark.parametrize(
    "blob",
    [
        b"",
        b"junk",
        b"SXD1",
        b"SXD1" + b"\x00" * 10,
        b"SXD1" + zlib.compress(b"\x01\x02"),
        b"SXD1" + zlib.compress(b"\x05" + b"\x00" * 15),
    ],
)
def test_decode_rejects_malformed(blob: bytes) -> None:
    with pytest.raises(ValueError):
        decode_delta(blob)


def test_decode_rejects_tampered_payloads() -> None:
    good = encode_delta(np.array([3, 9, 12]), np.array([1, 2, 1]))
    with pytest.raises(ValueError):
        decode_delta(good[:-3])
    with pytest.raises(ValueError):
        decode_delta(good + b"x")
    body = bytearray(zlib.decompress(good[4:]))
    body[-1] = 0xFF  # states 3: invalid
    with pytest.raises(ValueError):
        decode_delta(b"SXD1" + zlib.compress(bytes(body)))
    body = bytearray(zlib.decompress(good[4:]))
    body[17] = 0  # second gap 0: indices not increasing
    with pytest.raises(ValueError):
        decode_delta(b"SXD1" + zlib.compress(bytes(body)))
    with pytest.raises(ValueError):
        encode_delta(np.array([1, 1]), np.array([1, 1]))
    with pytest.raises(ValueError):
        encode_delta(np.array([-1]), np.array([1]))


def test_random_rays_match_reference_and_never_free_hits() -> None:
    rng = np.random.default_rng(11)
    for _ in range(3):
        vm = small_map()
        origin = rng.uniform([0.3, 0.3, 0.3], [3.7, 3.7, 1.7])
        ends = (origin + rng.normal(size=(40, 3)) * 1.5).astype(np.float32)
        hits = rng.random(40) < 0.5
        vm.integrate(origin, ends, hits)
        hit_idx, inside = vm.voxel_of_points(ends[hits].astype(np.float64))
        assert np.all(vm.grid.reshape(-1)[hit_idx[inside]] == OCCUPIED)
        expect: set[int] = set()
        for e in ends.astype(np.float64):
            expect |= slab_voxels(vm, origin, e)
        known = set(np.flatnonzero(vm.grid.reshape(-1)).tolist())
        assert known == expect | set(hit_idx[inside].tolist())


def test_hit_on_a_voxel_face_marks_the_voxel_behind_it() -> None:
    vm = small_map()
    origin = np.array([2.05, 2.05, 1.05])
    faces = np.array([[1.0, 2.05, 1.05], [3.0, 2.05, 1.05]], np.float32)  # on x boundaries
    vm.integrate(origin, faces, np.array([True, True]))
    g = vm.grid
    assert g[9, 20, 10] == OCCUPIED and g[10, 20, 10] == FREE  # ray going -x
    assert g[30, 20, 10] == OCCUPIED and g[29, 20, 10] == FREE  # ray going +x


@settings(max_examples=60, deadline=None)
@given(
    st.lists(st.integers(0, 2**40), unique=True, max_size=300),
    st.data(),
)
def test_delta_codec_round_trips_any_delta(indices: list[int], data: st.DataObject) -> None:
    states = data.draw(st.lists(st.integers(0, 2), min_size=len(indices), max_size=len(indices)))
    idx, sts = decode_delta(encode_delta(np.array(indices, np.int64), np.array(states)))
    order = np.argsort(np.array(indices, np.int64))
    assert idx.tolist() == np.array(indices, np.int64)[order].tolist()
    assert sts.tolist() == np.array(states, np.int64)[order].tolist()


@settings(max_examples=100, deadline=None)
@given(st.binary(max_size=64))
def test_decode_never_crashes_on_garbage(blob: bytes) -> None:
    for payload in (blob, b"SXD1" + blob, b"SXD1" + zlib.compress(blob)):
        try:
            decode_delta(payload)
        except ValueError:
            pass
