"""The world process end to end: `swarm world` as a real process, a scripted agent, real
Zenoh on loopback through a router."""

from __future__ import annotations

import queue
import subprocess
import sys
import threading
import time
from pathlib import Path

import numpy as np
import pytest

from swarm import wire
from swarm.config import ZenohSettings
from swarm.keys import Keys
from swarm.logs import LogReader
from swarm.transport import Bus, free_port, loopback, run_router

SWARM = [sys.executable, "-c", "from launch.cli import app; app()"]


@pytest.fixture()
def router():
    port = free_port()
    stop = threading.Event()
    th = threading.Thread(target=run_router, args=((loopback(port),), stop), daemon=True)
    th.start()
    time.sleep(0.3)
    yield loopback(port)
    stop.set()
    th.join(5)


class Agent:
    """A scripted agent: subscribes, then announces itself, and records what it gets."""

    def __init__(self, endpoint: str, run: str, uav: int) -> None:
        self.keys = Keys(run)
        self.uav = uav
        self.bus = Bus(ZenohSettings(mode="client", connect=(endpoint,)), self.keys)
        self.ticks: queue.Queue[wire.Tick] = queue.Queue()
        self.stops: list[wire.Stop] = []
        self.poses: dict[int, wire.Poses] = {}
        self.mine: list[wire.AgentTick] = []
        self.bus.subscribe(self.keys.tick(uav), self._on_tick, expect=wire.AgentTick)
        self.bus.subscribe(self.keys.poses, lambda k, m: self.poses.setdefault(m.k, m),
                           expect=wire.Poses)
        self.bus.subscribe(self.keys.stop, lambda k, m: self.stops.append(m), expect=wire.Stop)
        self.bus.announce("agent", uav)

    def _on_tick(self, _key: str, msg: wire.AgentTick) -> None:
        self.mine.append(msg)
        self.ticks.put(msg.tick)

    def next_tick(self, timeout: float = 20.0) -> wire.Tick:
        return self.ticks.get(timeout=timeout)

    def tick_after(self, k: int, timeout: float = 20.0) -> wire.Tick:
        """The next tick newer than k (re-sends of older ticks are skipped)."""
        end = time.monotonic() + timeout
        while True:
            t = self.ticks.get(timeout=max(0.01, end - time.monotonic()))
            if t.k > k:
                return t

    def command(self, k: int, path: list[list[float]]) -> None:
        self.bus.publish(self.keys.answer(self.uav),
                         wire.Answer(k=k, src=self.uav, path=np.array(path, dtype=np.float32),
                                     packets=[]))

    def close(self) -> None:
        self.bus.close()


def start_world(endpoint: str, run: str, out: Path, *extra: str) -> subprocess.Popen:
    return subprocess.Popen(
        [*SWARM, "world", "--scenario", "small", "--run", run, "--agents", "1", "--no-netem",
         "--connect", endpoint, "--out", str(out), *extra],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)


def drive(agent: Agent, ticks: int) -> list[list[int]]:
    """Lockstep: answer every tick with the same path until the world says stop; returns the
    agent lists of the ticks seen."""
    k = -1
    seen = []
    while True:
        tick = agent.tick_after(k)
        k = tick.k
        if tick.stop:
            return seen
        assert agent.uav in tick.agents
        seen.append(tick.agents)
        agent.command(k, [[3.0, 8.0, 1.25], [8.0, 8.0, 1.25]] if k < ticks else [])


def poses_from_log(path: Path) -> list[list[list[float]]]:
    return [[u["position"] for u in r.data["uavs"]]
            for r in LogReader(path).records(["/world/poses"])]


def test_lockstep_waits_for_the_command_then_runs_to_max_time(router, tmp_path) -> None:
    agent = Agent(router, "e2e1", 0)
    world = start_world(router, "e2e1", tmp_path, "--max-time", "3")
    try:
        t0 = agent.next_tick()
        assert t0.k == 0 and t0.expect == {0: 0} and t0.sensed == [0]
        first = agent.mine[0]  # its pose and scan came with the tick
        assert first.pose is not None and first.pose.uav == 0
        assert first.scan is not None and first.scan.uav == 0 and len(first.scan.ends) > 0
        time.sleep(1.0)  # no command yet: the world must not advance
        while not agent.ticks.empty():
            assert agent.ticks.get().k == 0
        assert max(agent.poses) == 0
        agent.command(0, [[3.0, 8.0, 1.25]])
        assert agent.tick_after(0).k == 1
        assert all(agents == [0] for agents in drive(agent, 1000))
        assert world.wait(30) == 0, world.stderr.read()
    finally:
        world.kill()
        agent.close()
    assert agent.stops and agent.stops[-1].reason == "max_time"
    reader = LogReader(tmp_path / "world.mcap")
    topics = {r.topic for r in reader.records()}
    assert not reader.interrupted
    assert {"/world/poses", "/world/coverage", "/world/events", "/world/scene",
            "/world/trajectories"} <= topics
    cov = [r.data["fraction"] for r in LogReader(tmp_path / "world.mcap").records(
        ["/world/coverage"])]
    assert len(cov) == 31 and cov == sorted(cov) and cov[-1] > 0.1


def test_same_config_twice_gives_identical_trajectories(router, tmp_path) -> None:
    tracks = []
    for i in range(2):
        agent = Agent(router, f"e2e2{i}", 0)
        world = start_world(router, f"e2e2{i}", tmp_path / str(i), "--max-time", "4")
        try:
            assert all(agents == [0] for agents in drive(agent, 25))
            assert world.wait(30) == 0
        finally:
            world.kill()
            agent.close()
        tracks.append(poses_from_log(tmp_path / str(i) / "world.mcap"))
    assert len(tracks[0]) == 41 and tracks[0] == tracks[1]
    assert tracks[0][-1] != tracks[0][0]


def test_realtime_goes_on_past_the_deadline(router, tmp_path) -> None:
    agent = Agent(router, "e2e3", 0)
    world = start_world(router, "e2e3", tmp_path, "--realtime", "2", "--max-time", "1")
    try:
        start = time.monotonic()
        ks = []
        while True:  # the agent never answers
            tick = agent.next_tick()
            ks.append(tick.k)
            if tick.stop:
                break
        assert world.wait(30) == 0
        elapsed = time.monotonic() - start
    finally:
        world.kill()
        agent.close()
    assert ks[-1] == 10 and sorted(set(ks)) == list(range(11))
    assert 0.3 < elapsed < 15  # paced: 1 simulated s at 2x is 0.5 s of wall clock
    events = [r.data["event"] for r in LogReader(tmp_path / "world.mcap").records(
        ["/world/events"])]
    assert events.count("skipped") >= 9


def test_lost_agent_is_dropped_and_the_run_goes_on(router, tmp_path) -> None:
    a0, a1 = Agent(router, "e2e4", 0), Agent(router, "e2e4", 1)
    world = subprocess.Popen(
        [*SWARM, "world", "--scenario", "small", "--run", "e2e4", "--agents", "2",
         "--no-netem", "--connect", router, "--out", str(tmp_path), "--max-time", "2"],
        stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        tick = a0.next_tick()
        assert tick.agents == [0, 1]
        a0.command(0, [])
        a1.command(0, [])
        a1.close()  # its liveliness token goes
        seen = drive(a0, 1000)
        assert world.wait(30) == 0
        # the world may start a tick or two before the token's deletion reaches it; from
        # then on the lost agent is never waited for again
        first = next(i for i, agents in enumerate(seen) if agents == [0])
        assert first <= 3 and all(agents == [0] for agents in seen[first:])
    finally:
        world.kill()
        a0.close()
    last = poses_from_log(tmp_path / "world.mcap")
    assert len(last) == 21
    lost = [r.data for r in LogReader(tmp_path / "world.mcap").records(["/world/events"])
            if r.data["event"] == "lost"]
    assert [e["uav"] for e in lost] == [1]


def test_bad_flags_fail_with_one_line(tmp_path) -> None:
    r = subprocess.run([*SWARM, "world", "--world", str(tmp_path / "nope.png"), "--no-netem"],
                       capture_output=True, text=True)
    assert r.returncode != 0 and "no such file" in r.stderr
    r = subprocess.run([*SWARM, "world", "--scenario", "small", "--goal", "2"],
                       capture_output=True, text=True)
    assert r.returncode != 0 and "run.goal" in r.stderr
    # no router there: transport's one TransportError, one line
    r = subprocess.run([*SWARM, "world", "--scenario", "small", "--out", str(tmp_path),
                        "--connect", loopback(free_port())], capture_output=True, text=True)
    last = r.stderr.strip().splitlines()[-1]
    assert r.returncode == 1 and last.startswith("error: world server: cannot open a Zenoh")


def test_sigint_finishes_the_log_and_start_timeout_names_who_is_missing(router, tmp_path):
    import signal

    agent = Agent(router, "e2e5", 0)
    world = start_world(router, "e2e5", tmp_path, "--max-time", "100")
    try:
        agent.command(agent.next_tick().k, [[3.0, 8.0, 1.25]])
        agent.tick_after(0)
        world.send_signal(signal.SIGINT)
        assert world.wait(30) == 0
    finally:
        world.kill()
        agent.close()
    reader = LogReader(tmp_path / "world.mcap")
    events = [r.data["event"] for r in reader.records(["/world/events"])]
    assert not reader.interrupted and events[-1] == "stop"
    scenario = tmp_path / "short.toml"
    scenario.write_text('[run]\nid = "e2e6"\nagents = 2\nstart_timeout = 1.0\n'
                        '[world]\nname = "small"\n')
    r = subprocess.run([*SWARM, "world", "--scenario", str(scenario), "--connect", router,
                        "--out", str(tmp_path / "t")], capture_output=True, text=True, timeout=60)
    assert r.returncode != 0
    assert "agent/0, agent/1, netem/0" in r.stderr.strip().splitlines()[-1]
    assert not LogReader(tmp_path / "t" / "world.mcap").interrupted
