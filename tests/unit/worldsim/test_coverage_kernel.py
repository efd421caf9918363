"""The compiled coverage marking against the numpy marking it replaced (coverage_oracle): the
same rays must leave the same seen voxels, the same owner bits and the same counts."""

from __future__ import annotations

import numpy as np

from swarm.config import WorldSettings
from tests.unit.worldsim.coverage_oracle import ReferenceCoverage
from worldsim.coverage import CoverageGrid
from worldsim.sensing import RayPattern, cast
from worldsim.sim import Simulation
from worldsim.worlds import load_world

S = WorldSettings()


def _same(grid: CoverageGrid, ref: CoverageGrid) -> None:
    assert (grid.seen_count, grid.multi_count) == (ref.seen_count, ref.multi_count)
    np.testing.assert_array_equal(grid._unseen, ref._unseen)
    if isinstance(grid, CoverageGrid):  # its column counts are its seen voxels, counted
        np.testing.assert_array_equal(grid.seen_columns(), grid.seen_grid().sum(axis=2))
    if grid._seen_by is not None:
        np.testing.assert_array_equal(grid._seen_by, ref._seen_by)


def test_marking_real_scans_of_three_uavs_matches_the_numpy_marking() -> None:
    world = load_world("small")
    sim = Simulation(world, S, 3)
    pattern = RayPattern.from_settings(S)
    grid = CoverageGrid(world, S.coverage_voxel, S.sense_range, uavs=3)
    ref = ReferenceCoverage(world, S.coverage_voxel, S.sense_range, uavs=3)
    rng = np.random.default_rng(9)
    lo, hi = world.box_min + 0.3, world.box_max - 0.3
    for scan in range(40):
        where = rng.uniform(lo, hi, (3, 3))
        dirs = [pattern.directions(scan, float(rng.uniform(-3, 3))) for _ in range(3)]
        origins = np.repeat(where, [len(d) for d in dirs], axis=0)
        ends, _ = cast(sim.bullet, origins, np.concatenate(dirs), S.sense_range)
        owners = np.repeat([0, 1, 2], [len(d) for d in dirs])
        if scan % 5 == 4:  # one UAV alone, and UAVs out of order
            owners = np.where(owners == 1, 2, np.where(owners == 2, 1, owners))
        assert grid.mark(origins, ends, owners) == ref.mark(origins, ends, owners)
        _same(grid, ref)
    assert grid.multi_count > 0 and 0 < grid.fraction < 1
    sim.close()


def test_marking_rays_that_leave_the_box_and_rays_without_owners() -> None:
    world = load_world("small")
    grid = CoverageGrid(world, 0.1, 4.0, uavs=2)
    ref = ReferenceCoverage(world, 0.1, 4.0, uavs=2)
    rng = np.random.default_rng(1)
    for step in range(20):
        origins = rng.uniform(world.box_min - 1, world.box_max + 1, (400, 3))
        ends = origins + rng.normal(size=(400, 3)) * rng.uniform(0, 4, (400, 1))
        ends[:20] = origins[:20]  # zero length
        owners = None if step % 3 == 0 else rng.integers(0, 2, 400)
        assert grid.mark(origins, ends, owners) == ref.mark(origins, ends, owners)
        _same(grid, ref)
    assert grid.seen_count > 0


def test_int64_voxel_indices_of_huge_grids_mark_the_same(monkeypatch) -> None:
    """Grids past int32's range index voxels in int64 (too big to test as they are)."""
    from worldsim import coverage

    def wide(origins, ends, lo, voxel, t, hi, strides, unseen, columns, seen_by, owners, track):
        o, e = coverage._grid_units(origins, lo, voxel), coverage._grid_units(ends, lo, voxel)
        clip = not (coverage._within(e, hi) and coverage._within(o, hi))
        unit, stop = coverage._rays(o, e)
        return coverage._mark(o, unit, stop, t, hi, strides, clip, unseen, columns, seen_by,
                              owners, track, np.empty(t.size, np.int64))

    world = load_world("small")
    narrow = CoverageGrid(world, 0.1, 4.0, uavs=2)
    grid = CoverageGrid(world, 0.1, 4.0, uavs=2)
    rng = np.random.default_rng(4)
    origins = rng.uniform(world.box_min - 1, world.box_max + 1, (2000, 3))
    ends = origins + rng.normal(size=(2000, 3)) * rng.uniform(0, 4, (2000, 1))
    owners = rng.integers(0, 2, 2000)
    expected = narrow.mark(origins, ends, owners)
    monkeypatch.setattr(coverage, "_mark_rays", wide)
    assert grid.mark(origins, ends, owners) == expected > 0
    _same(grid, narrow)


def test_the_kernels_rays_round_as_numpy_did() -> None:
    """Grid units, unit vectors and stops as the numpy code before the kernel worked them
    out, bit for bit (its einsum summed x*x + y*y + z*z left to right in float32; a fused or
    wider sum would differ in about a quarter of these rays)."""
    from worldsim import coverage

    rng = np.random.default_rng(2)
    lo, voxel = np.array([-0.1, -0.1, -0.1], np.float32), np.float32(0.1)
    origins = rng.uniform(0, 60, (200_000, 3))
    ends = (origins + rng.normal(size=origins.shape) * 3).astype(np.float32)
    o = (origins.astype(np.float32) - lo) / voxel
    e = (ends - lo) / voxel
    vec = e - o
    length = np.sqrt(np.einsum("ij,ij->i", vec, vec))
    ko, ke = coverage._grid_units(origins, lo, voxel), coverage._grid_units(ends.astype(float),
                                                                             lo, voxel)
    unit, stop = coverage._rays(ko, ke)
    np.testing.assert_array_equal(ko, o)
    np.testing.assert_array_equal(ke, e)
    np.testing.assert_array_equal(unit, vec / np.maximum(length, np.float32(1e-6))[:, None])
    np.testing.assert_array_equal(stop, np.maximum(length - np.float32(1e-3), 0))
    hi = np.array([605, 605, 605], np.float32)  # origins reach 601: ends leave it
    assert coverage._within(ko, hi) and not coverage._within(ke, hi)
