"""Seeded start jitter: runs differ by seed, repeat by seed, and never start inside a wall."""

import numpy as np

from swarm.config import WorldSettings
from worldsim.geometry import START_CLEARANCE
from worldsim.sim import _clearance, jittered_starts
from worldsim.worlds import load_world


def _starts(world, seed, jitter=0.3):
    return jittered_starts(world, 3, jitter, np.random.default_rng([seed, 1]))


def test_same_seed_same_starts_other_seed_other_starts():
    world = load_world("maze", WorldSettings())
    a, b, c = _starts(world, 1), _starts(world, 1), _starts(world, 2)
    assert all(np.array_equal(p, q) and y == z for (p, y), (q, z) in zip(a, b, strict=True))
    assert not np.allclose(np.array([p for p, _ in a]), np.array([p for p, _ in c]))


def test_no_jitter_is_the_worlds_starts():
    world = load_world("small", WorldSettings())
    for i, (p, yaw) in enumerate(_starts(world, 5, jitter=0.0)):
        assert np.array_equal(p, world.starts[i]) and yaw == 0.0


def test_jittered_starts_stay_near_and_clear_of_walls():
    world = load_world("small", WorldSettings())
    clear = _clearance(world, 1.25)
    for seed in range(20):
        for i, (p, _) in enumerate(_starts(world, seed, jitter=0.3)):
            assert np.linalg.norm(p[:2] - world.starts[i][:2]) <= 0.3 + 1e-9
            assert p[2] == world.starts[i][2]
            assert clear(p) >= START_CLEARANCE or np.array_equal(p, world.starts[i])


def test_moving_and_sensing_ahead_per_uav_changes_nothing():
    """The world moves a UAV (and casts its next rays) as soon as its command is in: in any
    order, with some UAVs left to ``step``, the tick ends exactly as if all moved at once."""
    from worldsim.sim import Simulation

    world, s = load_world("maze", WorldSettings()), WorldSettings()
    together, ahead = Simulation(world, s, 3, seed=4), Simulation(world, s, 3, seed=4)
    rng = np.random.default_rng(0)
    goals = {u: np.array([[m.position[0] + 3.0, m.position[1] + 1.0, 1.25]])
             for u, m in enumerate(together.uavs)}
    try:
        for k in range(60):
            scans = [sim.scan([0, 1, 2] if sim.senses_now() else []) for sim in (together, ahead)]
            for a, b in zip(*scans, strict=True):
                assert a == b
            for sim in (together, ahead):
                sim.cover()
            assert together.coverage.seen_count == ahead.coverage.seen_count
            assert together.coverage.multi_count == ahead.coverage.multi_count
            for u in range(3):
                together.command(u, goals[u])
            early = [int(u) for u in rng.permutation(3)[: int(rng.integers(0, 4))]]
            for u in early:
                ahead.command(u, goals[u])
                ahead.advance(u, sense=u != 2 or k % 3 != 0)  # a scan not cast ahead, too
            for u in range(3):
                ahead.command(u, goals[u])
            assert together.step() == ahead.step()
            for m, n in zip(together.uavs, ahead.uavs, strict=True):
                assert np.array_equal(m.position, n.position) and m.yaw == n.yaw
        assert ahead.rays_cast > together.rays_cast > 0  # + the rays of tick 60, cast ahead
    finally:
        together.close()
        ahead.close()
