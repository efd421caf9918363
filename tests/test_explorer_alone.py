"""A UAV alone (the last one left of a swarm) explores by itself: Algorithm 1 in-process."""

import numpy as np

from agent.explorer import Explorer
from swarm import config
from swarm.cliutil import shipped_scenario
from worldsim.sim import Simulation
from worldsim.worlds import load_world


def test_a_lone_uav_leaves_its_start_and_covers_the_small_world():
    scenario = config.replace(config.load(shipped_scenario("small")), {"run.agents": 1})
    world = load_world("small", scenario.world)
    sim = Simulation(world, scenario.world, 1, seed=3)
    ex = Explorer(0, world.box_min, world.box_max, scenario.agent, dt=scenario.world.dt, seed=3,
                  brake=0.5 * scenario.world.max_accel)
    try:
        for k in range(int(60 / scenario.world.dt)):
            scans = {s.uav: s for s in sim.sense([0])} if sim.senses_now() else {}
            pose = sim.poses().uavs[0]
            scan = scans.get(0)
            d = ex.tick(k, sim.t, np.array(pose.position),
                        None if scan is None else (np.array(scan.origin), scan.ends, scan.hits),
                        [], velocity=np.array(pose.velocity))
            sim.command(0, d.path)
            sim.step()
        assert sim.states()[0].distance > 5.0
        assert sim.coverage.fraction > 0.6  # one room is ~45%: it went through the door
        assert sim.states()[0].collisions == 0
    finally:
        sim.close()
