"""A UAV alone (the last one left of a swarm) explores by itself: Algorithm 1 in-process."""

from dataclasses import replace

import numpy as np

from agent.explorer import Explorer
from swarm import config
from swarm.cliutil import shipped_scenario
from swarm.wire import UavRecord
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


def test_a_uav_on_its_final_leg_keeps_its_target_when_the_partition_gives_it_away():
    scenario = config.load(shipped_scenario("small"))
    world = load_world("small", scenario.world)
    sim = Simulation(world, scenario.world, 1, seed=1)
    ex = Explorer(0, world.box_min, world.box_max, scenario.agent, dt=scenario.world.dt, seed=1,
                  brake=0.5 * scenario.world.max_accel)
    try:
        for k in range(int(60 / scenario.world.dt)):
            scans = {s.uav: s for s in sim.sense([0])} if sim.senses_now() else {}
            pose = sim.poses().uavs[0]
            scan = scans.get(0)
            ex.tick(k, sim.t, np.array(pose.position),
                    None if scan is None else (np.array(scan.origin), scan.ends, scan.hits),
                    [], velocity=np.array(pose.velocity))
            position = np.array(pose.position)
            others = [f for f in ex.graph.nodes_of_kind("F") if ex.graph.ges_of(f) != ex.target_ges]
            if ex._final_leg and ex._target_valid() and len(ex.path) and others \
                    and ex._path_clear(position):
                break
            sim.command(0, ex.path)
            sim.step()
        else:
            raise AssertionError("no final leg within 60 s")
        target, path = ex.target_ges, ex.path.copy()
        # the new partition gives the target to UAV 1 and every other frontier to UAV 0
        mine = ex.graph.frontier_of(target)
        ex.allocation = replace(ex.allocation, owner={
            n: 1 if n == mine else 0 for n in ex.allocation.owner})
        ex._choose(k, position)
        assert ex.target_ges == target and np.array_equal(ex.path, path)
        # ... but not when a peer known to be closer flies to the same target
        goal = tuple(float(c) for c in ex.map.ges_center(target))
        ex.knowledge.uavs[1] = UavRecord(uav=1, t=k * ex.dt, position=goal, goal=goal)
        ex._choose(k, position)
        assert ex.target_ges != target
        del ex.knowledge.uavs[1]
        ex.target_ges, ex.path = target, path
        ex._final_leg = False  # were it far from it, it would take one of its own
        ex._choose(k, position)
        assert ex.target_ges != target
    finally:
        sim.close()
