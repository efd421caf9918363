"""A UAV alone (the last one left of a swarm) explores by itself: Algorithm 1 in-process.

(The explorer's rules, the final leg's included, are tested in test_explorer_rules.py.)"""

import numpy as np

from agent.explorer import Explorer
from agent.params import ExplorerParams
from swarm import config, wire
from swarm.cliutil import shipped_scenario
from worldsim.sim import Simulation
from worldsim.worlds import load_world


def _lone_uav(seed: int) -> tuple[Simulation, Explorer]:
    """The small world with one UAV, and its explorer."""
    scenario = config.load(shipped_scenario("small"))
    world = load_world("small", scenario.world)
    sim = Simulation(world, scenario.world, 1, seed=seed)
    params = ExplorerParams.build(scenario.agent, scenario.world, world.box_min, world.box_max)
    ex = Explorer(0, params, seed=seed)
    return sim, ex


def _fly(sim: Simulation, ex: Explorer, seconds: float) -> None:
    """Tick the explorer and fly its path in the simulator for ``seconds``."""
    for k in range(int(seconds / ex.dt)):
        scans = {s.uav: s for s in sim.sense([0])} if sim.senses_now() else {}
        pose = sim.poses().uavs[0]
        scan = scans.get(0)
        d = ex.tick(k, sim.t, np.array(pose.position),
                    None if scan is None else (np.array(scan.origin), scan.ends, scan.hits),
                    [], velocity=np.array(pose.velocity))
        sim.command(0, d.path)
        sim.step()


def test_a_lone_uav_leaves_its_start_and_covers_the_small_world():
    sim, ex = _lone_uav(seed=3)
    try:
        _fly(sim, ex, 60.0)
        assert sim.states()[0].distance > 5.0
        assert sim.coverage.fraction > 0.6  # one room is ~45%: it went through the door
        assert sim.states()[0].collisions == 0
    finally:
        sim.close()


def test_the_beacon_announces_the_goal_chosen_at_its_own_tick():
    # peers read a UAV's goal from its beacon (the explorer's final-leg rule compares it): the
    # beacon cut at tick k must carry the target chosen at k, not the one before allocation
    sim, ex = _lone_uav(seed=3)
    announced = []
    try:
        for k in range(int(20.0 / ex.dt)):
            scans = {s.uav: s for s in sim.sense([0])} if sim.senses_now() else {}
            pose, scan = sim.poses().uavs[0], scans.get(0)
            d = ex.tick(k, sim.t, np.array(pose.position),
                        None if scan is None else (np.array(scan.origin), scan.ends, scan.hits),
                        [], velocity=np.array(pose.velocity))
            for packet in d.packets:
                mine = [r for r in wire.decode(packet.payload, wire.Share).uavs if r.uav == 0]
                announced += [(k, mine[0].goal, None if d.goal is None else tuple(d.goal))]
            sim.command(0, d.path)
            sim.step()
    finally:
        sim.close()
    assert len(announced) >= 10 and any(goal is not None for _, goal, _ in announced)
    for k, goal, decided in announced:
        says = f"tick {k}: announced {goal}, flies to {decided}"
        assert (goal is None) == (decided is None), says
        assert goal is None or np.allclose(goal, decided), says


def _heading_of(path: np.ndarray, position: np.ndarray, reach: float = 1.0) -> np.ndarray:
    """Direction from ``position`` to the path's first point at least ``reach`` away."""
    far = np.flatnonzero(np.linalg.norm(path - position, axis=1) >= reach)
    to = (path[far[0]] if far.size else path[-1]) - position
    return to / max(float(np.linalg.norm(to)), 1e-9)


def test_flight_does_not_stop_at_a_target_seen_with_the_next_one_ahead():
    # a target explored (seen, or visited) while the UAV flies, with the next path going on
    # ahead (within 30 degrees of its velocity): it starts from the UAV's state, so the speed
    # stays up. Seed 1's flight has four such moments under the world follower's passing rule
    # before and after it asked the UAV to move toward a waypoint (worldsim/physics.passes);
    # seed 3's, used before, has none since.
    sim, ex = _lone_uav(seed=1)
    switches, speeds = [], []
    try:
        for k in range(int(40.0 / ex.dt)):
            scans = {s.uav: s for s in sim.sense([0])} if sim.senses_now() else {}
            pose, scan = sim.poses().uavs[0], scans.get(0)
            seen = ex.target_ends["explored"] + ex.target_ends["visited"]
            d = ex.tick(k, sim.t, np.array(pose.position),
                        None if scan is None else (np.array(scan.origin), scan.ends, scan.hits),
                        [], velocity=np.array(pose.velocity))
            v = np.array(pose.velocity)
            speeds.append(float(np.linalg.norm(v)))
            done = ex.target_ends["explored"] + ex.target_ends["visited"]
            if done > seen and len(d.path) and speeds[-1] > 0.8:
                ahead = float(_heading_of(d.path, np.array(pose.position)) @ v) / speeds[-1]
                if ahead > np.cos(np.radians(30)):
                    switches.append(k)
            sim.command(0, d.path)
            sim.step()
    finally:
        sim.close()
    assert len(switches) >= 2, switches
    for k in switches:
        assert min(speeds[k:k + 5]) > 0.5, (k, speeds[k:k + 5])
