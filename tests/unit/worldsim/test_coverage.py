"""Ground-truth coverage: exact marking, monotone growth, 100% on a scripted sweep, T_tot."""

from __future__ import annotations

import numpy as np
import pytest

from swarm.config import WorldSettings
from worldsim.coverage import CoverageGrid, first_time
from worldsim.sim import Simulation
from worldsim.worlds import load_world

S = WorldSettings()


def sweep_path(z: float) -> list[list[float]]:
    """A lawnmower over room 1, through the door, and back over room 2."""
    pts: list[list[float]] = []
    for i, x in enumerate((0.8, 2.4, 4.0)):
        ys = (0.8, 9.2) if i % 2 == 0 else (9.2, 0.8)
        pts += [[x, ys[0], z], [x, ys[1], z]]
    pts += [[4.0, 5.0, z], [6.0, 5.0, z]]
    for i, x in enumerate((6.0, 7.6, 9.2)):
        ys = (0.8, 9.2) if i % 2 == 0 else (9.2, 0.8)
        pts += [[x, ys[0], z], [x, ys[1], z]]
    return pts


def test_marking_a_ray_marks_exactly_its_voxels() -> None:
    world = load_world("small")
    grid = CoverageGrid(world, 0.1, 4.0)
    new = grid.mark(np.array([[1.05, 1.05, 1.05]]), np.array([[2.05, 1.05, 1.05]]))
    seen = grid.seen_grid()
    assert new == 11 == int(seen.sum())  # voxel centres x = 1.05 .. 2.05 along one row
    assert seen[10:21, 10, 10].all()
    assert grid.mark(np.array([[1.05, 1.05, 1.05]]), np.array([[2.05, 1.05, 1.05]])) == 0
    assert grid.fraction == pytest.approx(11 / grid.free_count)
    assert grid.free_m3 == pytest.approx(world.free_volume())


def test_rays_leaving_the_box_mark_only_inside() -> None:
    world = load_world("small")
    grid = CoverageGrid(world, 0.1, 4.0)
    grid.mark(np.array([[9.55, 5.05, 1.05]]), np.array([[12.0, 5.05, 1.05]]))
    seen = grid.seen_grid()
    assert seen.sum() == 4 and seen[95:99, 50, 10].all()  # 9.55..9.85; 9.9..10 is wall


def test_most_new_bounds_what_a_marking_newly_sees() -> None:
    """Fresh grids: every sample of a ray is new, so the bound is nearly met; it always holds
    (rays of any length, along axes and diagonals, leaving the box, of length zero)."""
    world = load_world("small")
    rng = np.random.default_rng(3)
    for _ in range(30):
        grid = CoverageGrid(world, 0.1, 4.0)
        n = int(rng.integers(1, 60))
        origins = rng.uniform([0.2, 0.2, 0.2], [9.8, 9.8, 3.0], (n, 3))
        dirs = rng.normal(size=(n, 3))
        dirs[: n // 3] = np.eye(3)[rng.integers(0, 3, n // 3)]  # along the axes
        dirs /= np.linalg.norm(dirs, axis=1)[:, None]
        ends = origins + dirs * rng.uniform(0.0, 5.0, (n, 1))  # past the 4 m range, too
        ends[0] = origins[0]
        bound = grid.most_new(origins, ends)
        assert grid.mark(origins, ends) <= bound
    grid = CoverageGrid(world, 0.1, 4.0)
    one = (np.array([[1.05, 1.05, 1.05]]), np.array([[2.05, 1.05, 1.05]]))
    bound = grid.most_new(*one)
    assert 11 <= bound <= 23  # 21 samples of 11 voxels (+2 of slack)
    grid.mark(*one)
    assert grid.most_new(*one) == bound  # a bound on samples, not on what is still unseen
    assert grid.most_new(one[0][:0], one[1][:0]) == 0


def test_the_coverage_bound_holds_for_a_flying_uav() -> None:
    sim = Simulation(load_world("small"), S, 2)
    sim.command(0, np.array(sweep_path(1.25)))
    for _ in range(200):
        if sim.senses_now():
            sim.scan([0, 1])
            bound = sim.coverage_bound()
            sim.cover()
            assert sim.coverage.fraction <= bound
        sim.step()
    assert sim.coverage.fraction > 0.2


def test_sweep_covers_the_small_world_monotonically_to_100_percent() -> None:
    sim = Simulation(load_world("small"), S, 1)
    m = sim.uavs[0]
    m.position = np.array([0.8, 0.8, 1.25])
    sim.command(0, np.array(sweep_path(1.25) + sweep_path(0.5)[::-1] + sweep_path(2.7)))
    curve = []
    while sim.t < 400 and sim.coverage.fraction < 1.0:
        if sim.senses_now():
            sim.sense([0])
        curve.append((sim.t, sim.coverage.fraction))
        sim.step()
    fractions = [f for _, f in curve]
    assert fractions == sorted(fractions)
    assert sim.coverage.fraction == 1.0, f"only {sim.coverage.fraction:.4f} seen"
    assert m.collisions == 0
    t95 = first_time(curve, 0.95)
    assert t95 is not None and 0 < t95 < curve[-1][0]
    assert first_time(curve, 1.01) is None
    sim.close()


def test_may_reach_decides_as_the_coverage_bound_does() -> None:
    sim = Simulation(load_world("small"), S, 2)
    sim.command(0, np.array(sweep_path(1.25)))
    decided = set()
    for _ in range(300):
        if sim.senses_now():
            sim.scan([0, 1])
            bound = sim.coverage_bound()
            for goal in (0.0, 0.3, 0.6, 0.9, 0.95, bound, np.nextafter(bound, 2.0)):
                assert sim.may_reach(goal) == (bound >= goal)
                decided.add(bound >= goal)
            sim.cover()
        sim.step()
    assert decided == {True, False}
