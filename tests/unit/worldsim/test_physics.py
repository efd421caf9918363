"""UAV motion: walls stop UAVs and count collisions once; limits hold; speeds; determinism."""

from __future__ import annotations

import numpy as np
import pytest

from swarm.config import WorldSettings
from worldsim.sim import Simulation
from worldsim.worlds import load_world

S = WorldSettings()
ZIGZAG = np.array([[1.5, 1.5, 1.25], [4, 1.5, 1.25], [4, 4, 1.25], [1.5, 4, 1.25],
                   [1.5, 8.5, 1.25], [4, 8.5, 1.25], [4.0, 5.0, 1.25], [7, 5, 1.25],
                   [8.5, 8.5, 1.25], [8.5, 1.5, 1.25]])


@pytest.fixture(scope="module")
def small():
    return load_world("small")


def _sim(world, n=1, settings=S) -> Simulation:
    return Simulation(world, settings, n)


def test_uav_commanded_through_a_wall_stops_and_counts_one_collision(small) -> None:
    sim = _sim(small)
    m = sim.uavs[0]
    m.position = np.array([3.0, 2.0, 1.25])
    sim.command(0, np.array([[8.0, 2.0, 1.25]]))  # straight through the divider at x = 5
    for _ in range(100):
        sim.step()
        assert m.position[0] <= 4.9 - S.uav_radius + 1e-6
    assert m.position[0] == pytest.approx(4.9 - S.uav_radius, abs=0.01)
    assert m.collisions == 1
    assert np.linalg.norm(m.velocity) < 0.05
    # backing off and hitting again is a second contact onset
    sim.command(0, np.array([[3.0, 2.0, 1.25]]))
    for _ in range(40):
        sim.step()
    sim.command(0, np.array([[8.0, 2.0, 1.25]]))
    for _ in range(60):
        sim.step()
    assert m.collisions == 2


def test_fast_uav_never_tunnels_through_a_thin_wall() -> None:
    maze = load_world("maze")
    fast = WorldSettings(max_speed=20.0, max_accel=100.0)
    sim = _sim(maze, 1, fast)
    m = sim.uavs[0]
    m.position = np.array([-3.0, 2.0, 1.25])
    sim.command(0, np.array([[-3.0, 8.0, 1.25]]))  # through the wall at y ~ 5.2
    for _ in range(30):
        sim.step()
    assert m.position[1] < 5.2 and m.collisions == 1


def test_limits_and_waypoints_in_order(small) -> None:
    sim = _sim(small)
    m = sim.uavs[0]
    m.position = ZIGZAG[0].copy()
    sim.command(0, ZIGZAG)
    prev_v = np.zeros(3)
    visited = []
    for _ in range(600):
        sim.step()
        assert np.linalg.norm(m.velocity) <= S.max_speed + 1e-9
        assert np.linalg.norm(m.velocity - prev_v) <= S.max_accel * S.dt + 1e-9
        prev_v = m.velocity.copy()
        visited.append(m.target)
    assert visited == sorted(visited) and visited[-1] == len(ZIGZAG) - 1
    assert np.linalg.norm(m.position - ZIGZAG[-1]) < 0.05 and m.collisions == 0


def test_average_travelling_speed_is_about_1_1(small) -> None:
    sim = _sim(small)
    m = sim.uavs[0]
    m.position = ZIGZAG[0].copy()
    sim.command(0, ZIGZAG)
    ticks = 0
    while np.linalg.norm(m.position - ZIGZAG[-1]) > 0.03 or np.linalg.norm(m.velocity) > 0.01:
        sim.step()
        ticks += 1
        assert ticks < 1000
    assert m.distance / (ticks * S.dt) == pytest.approx(1.1, abs=0.1)


def test_empty_path_holds_after_decelerating(small) -> None:
    sim = _sim(small)
    m = sim.uavs[0]
    sim.command(0, np.array([[4.0, 1.5, 1.25]]))
    for _ in range(8):
        sim.step()
    sim.command(0, np.zeros((0, 3)))
    speeds = []
    for _ in range(20):
        sim.step()
        speeds.append(np.linalg.norm(m.velocity))
    assert speeds == sorted(speeds, reverse=True) and speeds[-1] == 0.0
    still = m.position.copy()
    sim.step()
    assert np.array_equal(still, m.position)


def test_same_commands_same_trajectory(small) -> None:
    runs = []
    for _ in range(2):
        sim = _sim(small, 2)
        sim.command(0, ZIGZAG)
        sim.command(1, np.array([[9.0, 9.0, 2.0]]))
        track = []
        for _ in range(150):
            sim.step()
            track.append(np.concatenate([u.position for u in sim.uavs]))
        runs.append(np.array(track))
        sim.close()
    assert np.array_equal(runs[0], runs[1])


def test_a_new_path_behind_a_fast_uav_is_rejoined_before_its_corner_is_cut() -> None:
    """The grid's collisions: a path that starts at the UAV and leads back the way it came.

    From the `cell` study's maze Voronoi-Loc-Std seed 5 (t = 128.9 s): the UAV flies -y at
    1.2 m/s when a path arrives whose first three waypoints all lie within PASS_RADIUS. A
    follower that passes them all at once aims from y = 10.1 straight at (8.1, 10.5) and
    grazes the corner at x = 5.2; passing a waypoint only while moving toward the next one
    makes the UAV come back to the path's line first.
    """
    sim = _sim(load_world("maze"))
    m = sim.uavs[0]
    m.position = np.array([4.5803, 10.2653, 2.2912])
    m.velocity = np.array([-0.310, -1.148, 0.034])
    path = np.array([m.position, [4.5, 10.3, 2.3], [4.7, 10.5, 2.3], [8.1, 10.5, 2.3],
                     [8.3, 10.3, 2.3]])
    sim.command(0, path)
    lowest_at_the_corner = np.inf
    for _ in range(60):
        sim.step()
        if 5.0 < m.position[0] < 5.4:
            lowest_at_the_corner = min(lowest_at_the_corner, m.position[1])
    assert m.collisions == 0 and m.target == len(path) - 1
    assert lowest_at_the_corner > 10.3
