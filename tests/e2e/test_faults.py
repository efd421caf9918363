"""Process faults with real processes over real Zenoh: a killed agent (lost, then rejoined),
a killed and restarted netem (lockstep and realtime), a killed world. (The pure-core pieces that
make them work are in tests/unit/agent/test_fault_tolerance.py.)

Runs use the small world; each is a few seconds of wall time.
"""

from __future__ import annotations

import os
import signal
import subprocess
import time
from collections.abc import Callable
from pathlib import Path

import numpy as np
import pytest

from launch.run import Launch, write_metrics
from launch.supervise import swarm_command
from swarm import config
from swarm.logs import LogReader
from tests.e2e.procs import pids_of
from tests.paths import ROOT, SCENARIOS

SMALL = SCENARIOS / "small.toml"
NO_GES = np.zeros((0, 3), np.int16)
NO_STAGE = np.zeros(0, np.uint8)
NO_H = np.zeros((0, 3), np.float32)


# --------------------------------------------------------------------------- process runs


def scenario(**overrides: object) -> config.Scenario:
    return config.load(SMALL, dict(overrides))


class Run:
    """A Launch whose children the test kills and restarts by hand (no watch loop)."""

    def __init__(self, tmp: Path, **overrides: object) -> None:
        self.launch = Launch(scenario(**overrides), tmp / "run")
        self.dir = self.launch.run_dir
        self.extra: list[subprocess.Popen] = []
        self.launch.start()
        self.t0 = time.monotonic()

    def __enter__(self) -> Run:
        return self

    def __exit__(self, exc_type: object, *_: object) -> None:
        if exc_type is not None:  # a failed test must not leave the run's processes behind
            self.launch.finish()

    def child(self, name: str):  # noqa: ANN201 - launch.supervise.Child
        return next(c for c in self.launch.sup.children if c.name == name)

    def world_log(self) -> str:
        try:
            return (self.dir / "logs" / "world.log").read_text()
        except OSError:
            return ""

    def wait(self, cond: Callable[[], bool], what: str, timeout: float = 60.0) -> float:
        """Poll until ``cond``; returns the wall seconds it took."""
        start = time.monotonic()
        while not cond():
            if time.monotonic() - start > timeout:
                raise AssertionError(f"timed out waiting for {what}; world log:\n"
                                     + self.world_log()[-3000:])
            if self.child("world").proc.poll() is not None and what != "the end":
                raise AssertionError(f"the world ended before {what}:\n"
                                     + self.world_log()[-3000:])
            time.sleep(0.05)
        return time.monotonic() - start

    def sim_t(self) -> float:
        return self.launch.snapshot().t

    def kill(self, name: str) -> None:
        os.kill(self.child(name).proc.pid, signal.SIGKILL)

    def start(self, name: str, *args: str) -> subprocess.Popen:
        """Start a swarm command by hand against this run (a rejoin), logging to logs/NAME.log."""
        log = open(self.dir / "logs" / f"{name}.log", "wb")  # noqa: SIM115
        cfg = ["--scenario", str(self.dir / "config.toml"), "--out", str(self.dir)]
        proc = subprocess.Popen(swarm_command(*args, *cfg), stdout=log, stderr=subprocess.STDOUT,
                                stdin=subprocess.DEVNULL, cwd=ROOT)
        log.close()
        self.extra.append(proc)
        return proc

    def finish(self, timeout: float = 120.0) -> dict:
        try:
            self.wait(lambda: self.child("world").proc.poll() is not None, "the end", timeout)
        finally:
            self.launch.finish()
            for p in self.extra:
                try:
                    p.wait(10)
                except subprocess.TimeoutExpired:
                    p.kill()
                    p.wait()
        return write_metrics(self.dir, time.monotonic() - self.t0, {})


def events(run_dir: Path) -> list[dict]:
    return [r.data for r in LogReader(run_dir / "world.mcap").records(["/world/events"])]


def distances(run_dir: Path, uav: int) -> list[tuple[float, float]]:
    return [(r.t, r.data["uavs"][uav]["distance"])
            for r in LogReader(run_dir / "world.mcap").records(["/world/poses"])]


def statuses(path: Path) -> list[dict]:
    return [r.data for r in LogReader(path).records(["/agent/status"])]


@pytest.fixture(scope="module")
def agent_faults(tmp_path_factory: pytest.TempPathFactory) -> dict:
    """3 UAVs; agent 2 killed for good, agent 1 killed and restarted with --rejoin."""
    timings: dict[str, float] = {}
    overrides = {"run.agents": 3, "agent.knowledge_timeout": 5.0}
    with Run(tmp_path_factory.mktemp("agents"), **overrides) as run:
        run.wait(lambda: run.sim_t() >= 4.0, "t = 4 s")
        run.kill("agent-2")
        timings["lost2_wall"] = run.wait(lambda: "lost uav 2" in run.world_log(), "UAV 2 lost")
        run.wait(lambda: run.sim_t() >= 8.0, "t = 8 s")
        run.kill("agent-1")
        timings["lost1_wall"] = run.wait(lambda: "lost uav 1" in run.world_log(), "UAV 1 lost")
        start = time.monotonic()
        run.start("agent-1.rejoin", "agent", "--id", "1", "--rejoin")
        run.wait(lambda: "rejoined uav 1" in run.world_log(), "UAV 1 rejoined")
        timings["rejoin_wall"] = time.monotonic() - start
        metrics = run.finish()
    return {"dir": run.dir, "metrics": metrics, "timings": timings,
            "logs": {p.name: p.read_text() for p in (run.dir / "logs").glob("*.log")}}


def test_a_killed_agent_is_lost_and_the_swarm_still_reaches_the_goal(agent_faults: dict) -> None:
    m, t = agent_faults["metrics"], agent_faults["timings"]
    assert t["lost2_wall"] < 3.0 and t["lost1_wall"] < 3.0  # the token goes with the process
    assert m["T_tot"] is not None and m["coverage_final"] >= 0.95
    lost = {e["uav"]: e for e in m["lost_uavs"]}
    assert set(lost) == {1, 2} and lost[2]["why"] == "liveliness token gone"
    assert 4.0 <= lost[2]["t"] < lost[1]["t"]
    assert m["collisions"] == 0
    # UAV 2 holds position from its loss on
    d2 = distances(agent_faults["dir"], 2)
    assert max(d for tt, d in d2 if tt >= lost[2]["t"]) == \
        pytest.approx(min(d for tt, d in d2 if tt >= lost[2]["t"]))


def test_peers_stop_allocating_to_a_lost_uav_after_knowledge_timeout(agent_faults: dict) -> None:
    m = agent_faults["metrics"]
    t_lost = next(e["t"] for e in m["lost_uavs"] if e["uav"] == 2)
    st = statuses(agent_faults["dir"] / "agent-0.mcap")
    before = [s for s in st if s["t"] < t_lost]
    after = [s for s in st if s["t"] > t_lost + 5.0 + 1.5]  # knowledge_timeout + one period
    assert before and after
    assert all("2" in s["medoids"] for s in before[-3:])
    assert all("2" not in s["medoids"] for s in after)


def test_a_rejoined_agent_syncs_is_refilled_and_flies_again(agent_faults: dict) -> None:
    run_dir, m = agent_faults["dir"], agent_faults["metrics"]
    ev = [e for e in events(run_dir) if e["uav"] == 1 and e["event"] in ("lost", "rejoined")]
    assert [e["event"] for e in ev] == ["lost", "rejoined"]
    t_rejoin = ev[1]["t"]
    assert m["rejoined_uavs"] == [{"uav": 1, "t": t_rejoin}]
    # the old log is kept; the new instance writes its own, from the current tick on
    old, new = statuses(run_dir / "agent-1.mcap"), statuses(run_dir / "agent-1.1.mcap")
    assert old and new
    assert max(s["t"] for s in old) <= ev[0]["t"] + 0.1
    assert t_rejoin <= new[0]["t"] <= t_rejoin + 1.5  # it answered the current tick
    assert "joined at tick" in agent_faults["logs"]["agent-1.rejoin.log"]
    # it started from nothing and peers refilled it: far more batches merged than it made
    summary = next(LogReader(run_dir / "agent-1.1.mcap").records(["/agent/summary"])).data
    assert summary["epoch"] == summary["joined_k"] > 0 and summary["merged_batches"] > 5
    assert new[-1]["nodes"] > 3
    # it commands its UAV again
    d1 = distances(run_dir, 1)
    at_rejoin = next(d for tt, d in d1 if tt >= t_rejoin)
    assert d1[-1][1] > at_rejoin + 1.0
    # metrics read both of agent 1's logs
    assert m["tau"] is not None


def _bytes_sent(path: Path) -> int:
    return sum(r.data["bytes"] for r in LogReader(path).records(["/netem/sent"]))


def test_lockstep_world_waits_for_a_killed_netem_and_resumes_when_it_is_back(
        tmp_path: Path) -> None:
    with Run(tmp_path) as run:
        run.wait(lambda: run.sim_t() >= 4.0, "t = 4 s")
        run.kill("netem")
        run.wait(lambda: "waiting up to 30 s" in run.world_log(), "the world to wait for netem")
        paused_at = run.sim_t()
        time.sleep(1.5)
        assert run.sim_t() <= paused_at + 0.2, "the lockstep world went on without netem"
        run.start("netem.rejoin", "netem", "--rejoin")
        run.wait(lambda: "netem_back" in run.world_log(), "netem back")
        m = run.finish()
    assert m["T_tot"] is not None and m["coverage_final"] >= 0.95
    first, second = _bytes_sent(run.dir / "netem.mcap"), _bytes_sent(run.dir / "netem.1.mcap")
    assert first > 0 and second > 0
    assert m["B_tot"] == pytest.approx((first + second) * 8 / 1e6 / 2)
    delivered = [r for r in LogReader(run.dir / "netem.1.mcap").records(["/netem/messages"])
                 if r.data["delivered"]]
    assert delivered, "the restarted netem delivered nothing"
    names = [e["event"] for e in events(run.dir)]
    assert names.index("netem_lost") < names.index("netem_back")


def test_lockstep_world_carries_on_without_deliveries_after_netem_timeout(
        tmp_path: Path) -> None:
    with Run(tmp_path, **{"run.netem_timeout": 1.0, "run.max_time": 12.0}) as run:
        run.wait(lambda: run.sim_t() >= 3.0, "t = 3 s")
        run.kill("netem")
        waited = run.wait(lambda: "netem_timeout" in run.world_log(), "the netem timeout")
        m = run.finish()
    assert 0.8 <= waited < 5.0
    assert m["sim_time"] >= 11.9
    assert not (run.dir / "netem.1.mcap").exists()
    assert "carrying on without deliveries" in run.world_log()


def test_realtime_world_carries_on_without_netem_and_takes_it_back(tmp_path: Path) -> None:
    # 2x for 30 s: slack for a loaded CI to restart netem before max_time (goal 1.0: the run
    # lasts to max_time, the small world may reach 95% before it)
    with Run(tmp_path, **{"run.realtime": 2.0, "run.max_time": 30.0, "run.goal": 1.0}) as run:
        run.wait(lambda: run.sim_t() >= 3.0, "t = 3 s")
        run.kill("netem")
        run.wait(lambda: "without deliveries" in run.world_log(), "netem lost")
        t_lost = run.sim_t()
        time.sleep(1.0)  # 2 s of sim time at 2x; a quarter of that on a loaded machine
        assert run.sim_t() >= t_lost + 0.5, "the realtime world stopped with netem"
        run.start("netem.rejoin", "netem", "--rejoin")
        run.wait(lambda: "netem_back" in run.world_log(), "netem back")
        m = run.finish()
    assert m["sim_time"] >= 29.9
    assert _bytes_sent(run.dir / "netem.1.mcap") > 0


def test_a_killed_world_stops_agents_and_netem_and_launch_names_it(tmp_path: Path) -> None:
    out = tmp_path / "run"
    proc = subprocess.Popen(swarm_command("launch", "--world", "small", "--agents", "2",
                                          "--out", str(out), "--quiet"),
                            cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
    try:
        world_log = out / "logs" / "world.log"
        deadline = time.monotonic() + 60
        while time.monotonic() < deadline and not (
                world_log.exists() and "coverage" in world_log.read_text()):
            time.sleep(0.1)
        time.sleep(1.0)
        pids = pids_of(f"launch.child world --scenario {out}/config.toml")
        assert pids, "no world process"
        os.kill(pids[0], signal.SIGKILL)
        killed = time.monotonic()
        _, err = proc.communicate(timeout=60)
    finally:
        if proc.poll() is None:
            proc.kill()
    took = time.monotonic() - killed
    assert proc.returncode != 0
    assert "world died" in err and "world.log" in err
    assert took < 20.0
    for name in ("agent-0", "agent-1", "netem"):
        text = (out / "logs" / f"{name}.log").read_text()
        assert "the world process is gone" in text and "error:" in text, (name, text[-500:])
    for name in ("agent-0.mcap", "agent-1.mcap", "netem.mcap"):
        reader = LogReader(out / name)
        assert sum(1 for _ in reader.records()) > 0
        assert not reader.interrupted, name


def test_a_hung_agent_is_lost_after_hung_timeout_and_the_run_goes_on(tmp_path: Path) -> None:
    # SIGSTOP keeps the process (and its Zenoh token) alive but silent: the lockstep world
    # must not wait for it for ever, nor must netem, which waits for its Tx. A Zenoh lease
    # longer than the test keeps the token standing while it is stopped (with the default
    # 10 s, the router would drop the session and so unblock netem by itself).
    with Run(tmp_path, **{"run.hung_timeout": 5.0,
                          "zenoh.extra": [["transport/link/tx/lease", "120000"]]}) as run:
        run.wait(lambda: run.sim_t() >= 3.0, "t = 3 s")
        stopped = run.child("agent-1").proc.pid
        os.kill(stopped, signal.SIGSTOP)
        try:
            took = run.wait(lambda: "hung" in run.world_log(), "the hung agent lost")
            t_lost = run.sim_t()
            run.wait(lambda: run.sim_t() >= t_lost + 2.0, "the run going on without it")
        finally:
            os.kill(stopped, signal.SIGCONT)  # back, but its UAV stays lost (no new token)
        m = run.finish()
    # its last command came a little before the SIGSTOP, the tick it left unanswered began then
    assert 3.0 <= took < 20.0
    lost = {e["uav"]: e for e in m["lost_uavs"]}
    assert set(lost) == {1} and "hung" in lost[1]["why"], (lost, run.world_log()[-3000:])
    assert m["T_tot"] is not None and m["coverage_final"] >= 0.95  # UAV 0 finishes alone
