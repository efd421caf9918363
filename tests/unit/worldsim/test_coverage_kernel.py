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

    def wide(o, unit, stop, t, hi, strides, clip, unseen, seen_by, owners, track):
        return coverage._mark(o, unit, stop, t, hi, strides, clip, unseen, seen_by, owners,
                              track, np.empty(t.size, np.int64))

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
