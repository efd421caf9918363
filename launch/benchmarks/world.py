"""``swarm bench world``: world-side wall time per simulated second, by part, and ray throughput.

Everything the world process does per tick is timed, part by part, in the server's order:
sensing (ray casting), publishing (Poses, every agent's AgentTick, Tick and Coverage over a
Zenoh session, encoding included), coverage marking, logging to MCAP, decoding the agents'
Answers, and motion. Only the agents are replaced by a deterministic script that sends each
UAV to random free spots nearby (its Answers are encoded outside the timing).
"""

from __future__ import annotations

import json
import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

import numpy as np

from swarm import logs, topics, wire
from swarm.config import RunSettings, WorldSettings, ZenohSettings
from swarm.keys import Keys
from swarm.transport import Bus
from worldsim import records
from worldsim.sim import Simulation
from worldsim.worlds import load_world


@dataclass(frozen=True)
class BenchResult:
    world: str
    uavs: int
    wall_ms_per_sim_s: float
    rays_per_s: float
    parts: dict[str, float]
    """Wall ms per simulated s of each of PARTS."""


class Wanderer:
    """Scripted commands: a straight path to a random free spot within 8 m, renewed on
    arrival or after 15 s."""

    def __init__(self, sim: Simulation, seed: int = 0) -> None:
        self.sim = sim
        self.rng = np.random.default_rng(seed)
        free = sim.world.free_grid(sim.s.coverage_voxel)
        iz = int((1.25 - sim.world.box_min[2]) / sim.s.coverage_voxel)
        cells = np.argwhere(free[:, :, iz])
        self.spots = sim.world.box_min[:2] + (cells + 0.5) * sim.s.coverage_voxel
        self.goal = [np.zeros(3)] * len(sim.uavs)
        self.since = [-1e9] * len(sim.uavs)

    def command(self) -> list[np.ndarray]:
        """Each UAV's path for this tick (float32, as an agent sends it; empty: keep going)."""
        paths = []
        for m in self.sim.uavs:
            near = np.linalg.norm(m.position - self.goal[m.uav]) < 0.3
            path = wire.empty("float32", 3)
            if near or self.sim.t - self.since[m.uav] > 15.0:
                d = np.linalg.norm(self.spots - m.position[:2], axis=1)
                pick = self.spots[self.rng.choice(np.flatnonzero(d < 8.0))]
                self.goal[m.uav] = np.array([pick[0], pick[1], 1.25])
                self.since[m.uav] = self.sim.t
                path = self.goal[m.uav][None, :].astype(np.float32)
            paths.append(path)
        return paths


PARTS = ("sensing", "publishing", "coverage", "logging", "decoding", "motion")


def bench_case(world_name: str, uavs: int, sim_seconds: float = 30.0) -> BenchResult:
    settings = WorldSettings(name=world_name)
    world = load_world(world_name, settings)
    sim = Simulation(world, settings, uavs)
    world.free_grid(settings.coverage_voxel)
    script = Wanderer(sim)
    keys = Keys("bench")
    bus = Bus(ZenohSettings(mode="peer"), keys)
    with tempfile.TemporaryDirectory() as tmp:
        log = logs.McapLog(Path(tmp) / "world.mcap")
        try:
            clock = Parts()
            for _ in range(10):
                _tick(sim, script, bus, keys, log, clock)
            ticks = int(round(sim_seconds / settings.dt))
            rays0, cast0 = sim.rays_cast, sim.cast_seconds
            clock = Parts()
            t0 = time.perf_counter()
            for _ in range(ticks):
                _tick(sim, script, bus, keys, log, clock)
            wall = time.perf_counter() - t0
            rays = sim.rays_cast - rays0
            cast_s = sim.cast_seconds - cast0
        finally:
            log.close()
            bus.close()
            sim.close()
    per_sim_s = 1000 / (ticks * settings.dt)
    return BenchResult(world_name, uavs, wall * per_sim_s,
                       rays / cast_s if cast_s > 0 else 0.0,
                       {p: clock.seconds[p] * per_sim_s for p in PARTS})


class Parts:
    """Wall seconds per part: ``lap(part)`` charges the time since the last lap to it."""

    def __init__(self) -> None:
        self.seconds = dict.fromkeys(PARTS, 0.0)
        self._last = time.perf_counter()

    def start(self) -> None:
        self._last = time.perf_counter()

    def lap(self, part: str) -> None:
        now = time.perf_counter()
        self.seconds[part] += now - self._last
        self._last = now


def _tick(sim: Simulation, script: Wanderer, bus: Bus, keys: Keys, log: logs.McapLog,
          clock: Parts) -> None:
    live = list(range(len(sim.uavs)))
    clock.start()
    scans = sim.scan(live if sim.senses_now() else [])
    clock.lap("sensing")
    poses = sim.poses()
    bus.publish(keys.poses, poses)
    clock.lap("publishing")
    if sim.may_reach(RunSettings().goal):  # as the server does
        sim.cover()
    clock.lap("coverage")
    tick = wire.Tick(run="bench", k=sim.k, t=sim.t, agents=live,
                     sensed=[s.uav for s in scans], expect=dict.fromkeys(live, 0))
    for i, msg in enumerate(sim.agent_ticks(tick, scans, poses.uavs)):
        bus.publish(keys.tick(i), msg)
    bus.publish(keys.clock, tick)
    clock.lap("publishing")
    sim.cover()
    clock.lap("coverage")
    bus.publish(keys.coverage, sim.coverage_msg())
    clock.lap("publishing")
    log.write(topics.WORLD_POSES, sim.t, records.poses(sim))
    log.write(topics.WORLD_COVERAGE, sim.t, records.coverage(sim))
    clock.lap("logging")
    paths = script.command()
    frames = [wire.encode(wire.Answer(k=sim.k, src=u, path=p, packets=[]))
              for u, p in enumerate(paths)]  # the agents' side: not the world's time
    clock.start()
    for frame in frames:
        answer = wire.decode(frame, wire.Answer)
        if answer.path.size:
            sim.command(answer.src, answer.path.astype(float))
    clock.lap("decoding")
    sim.step()
    clock.lap("motion")


def world_bench(json_out: bool = False, world: str = "subt", uavs: int = 3,
                sim_seconds: float = 30.0) -> BenchResult:
    """One case (the issue's goal: <= 30 ms per simulated s, subt, 3 UAVs), printed."""
    r = bench_case(world, uavs, sim_seconds)
    if json_out:
        print(json.dumps(r.__dict__))
        return r
    from rich.console import Console
    from rich.table import Table

    s = WorldSettings()
    console = Console()
    console.print(f"{r.world}, {r.uavs} UAVs ({s.rays_h * s.rays_v} rays each every "
                  f"{s.sense_every} ticks of {s.dt} s): {r.wall_ms_per_sim_s:.1f} ms of wall "
                  f"per simulated s (goal <= 30, subt x3), x{1000 / r.wall_ms_per_sim_s:.0f} "
                  f"real time, {r.rays_per_s:,.0f} rays/s")
    table = Table()
    for col in ("part", "wall ms / sim s"):
        table.add_column(col, justify="right")
    for part, ms in r.parts.items():
        table.add_row(part, f"{ms:.1f}")
    console.print(table)
    return r
