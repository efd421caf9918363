"""SIGKILL mid-run: every log stays readable up to its last flush, and ``swarm report`` says the
run was interrupted and where (real processes over real Zenoh, the small world, 2 agents)."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
import tomllib
from pathlib import Path

import pytest
import zenoh

from swarm import wire
from swarm.config import ZenohSettings
from swarm.keys import Keys
from swarm.transport import open_session
from tests.paths import ROOT, SCENARIOS

LOG_FLUSH = 2.0  # run.log_flush of small.toml (the default)
SLACK = 2 * LOG_FLUSH + 1.0
"""Sim seconds a killed log may lag the clock: one flush period, the agents' 1 s status
period, and the tick or two in flight."""


def scenario(path: Path) -> Path:
    """The shipped small world. The test listens to the clock with a session of its own, so
    ``swarm launch``'s Zenoh access control is off here."""
    text = (SCENARIOS / "small.toml").read_text()
    path.write_text(text + "\n[zenoh]\naccess_control = false\n")
    return path


def children(pid: int) -> dict[str, int]:
    """The launcher's child processes by role (world, netem, agent-<i>, router)."""
    out = {}
    for entry in Path("/proc").iterdir():
        if not entry.name.isdigit():
            continue
        try:
            ppid = int((entry / "stat").read_text().rsplit(")", 1)[1].split()[1])
            # split on blanks too: a child forked from the template has its command line
            # as one title string (launch/zygote.py)
            argv = (entry / "cmdline").read_bytes().decode().replace("\0", " ").split()
        except (OSError, IndexError, ValueError):
            continue
        module = next((m for m in ("launch.child", "launch.cli") if m in argv), None)
        if ppid == pid and module is not None:
            role = argv[argv.index(module) + 1]
            out[f"agent-{argv[argv.index('--id') + 1]}" if role == "agent" else role] = \
                int(entry.name)
    return out


def start_and_kill(tmp_path: Path, victims: list[str]) -> tuple[Path, float]:
    """Launch, let it run a few sim seconds, SIGKILL ``victims``; returns (run dir, t at kill)."""
    out = tmp_path / "run"
    proc = subprocess.Popen([sys.executable, "-m", "launch.cli", "launch", "--scenario",
                             str(scenario(tmp_path / "small.toml")), "--out", str(out),
                             "--quiet"], cwd=ROOT, stdout=subprocess.PIPE,
                            stderr=subprocess.PIPE, text=True)
    session = None
    try:
        deadline = time.monotonic() + 60
        while not (out / "world.mcap").exists():
            assert proc.poll() is None and time.monotonic() < deadline, "the run never started"
            time.sleep(0.05)
        cfg = tomllib.loads((out / "config.toml").read_text())
        session = open_session(ZenohSettings(mode="client",
                                             connect=tuple(cfg["zenoh"]["connect"])))
        last = [0.0]
        ticking = threading.Event()

        def on_tick(s: zenoh.Sample) -> None:
            last[0] = max(last[0], wire.decode(s.payload.to_bytes(), wire.Tick).t)
            ticking.set()

        sub = session.declare_subscriber(Keys(cfg["run"]["id"]).clock, on_tick)
        assert ticking.wait(60), "no tick"
        while last[0] < 9.0:  # a few flushes into the run, well before the goal (~40 s)
            assert proc.poll() is None and time.monotonic() < deadline
            time.sleep(0.02)
        pids = children(proc.pid)
        for name in victims:
            os.kill(pids[name], signal.SIGKILL)
        t_kill = last[0]
        sub.undeclare()
        proc.communicate(timeout=120)
    finally:
        if proc.poll() is None:
            proc.kill()
        if session is not None:
            session.close()
    return out, t_kill


def report(run: Path, *flags: str) -> subprocess.CompletedProcess:
    proc = subprocess.run([sys.executable, "-m", "launch.cli", "report", str(run), *flags],
                          cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert proc.returncode == 0, proc.stderr
    return proc


def test_a_killed_agent_leaves_its_log_readable_and_the_report_says_where(
        tmp_path: Path) -> None:
    run, t_kill = start_and_kill(tmp_path, ["agent-1"])
    m = json.loads(report(run, "--json").stdout)
    ends = m["log_ends"]
    assert m["interrupted"] is True and m["interrupted_logs"] == ["agent-1.mcap"]
    assert ends["agent-1.mcap"]["footer"] is False
    assert t_kill - SLACK <= ends["agent-1.mcap"]["last_t"] <= t_kill
    assert m["interrupted_t"] == ends["agent-1.mcap"]["last_t"]
    for name in ("world.mcap", "netem.mcap", "agent-0.mcap"):  # stopped cleanly after it
        assert ends[name]["footer"] and ends[name]["end_marker"], name
    text = report(run).stdout
    assert f"interrupted       at t={m['interrupted_t']:.1f} (agent-1.mcap ends at" in text


def test_a_killed_run_is_readable_up_to_the_last_flush_of_every_log(tmp_path: Path) -> None:
    run, t_kill = start_and_kill(tmp_path, ["world", "netem", "agent-0", "agent-1"])
    m = json.loads(report(run, "--json").stdout)
    ends = m["log_ends"]
    names = ["agent-0.mcap", "agent-1.mcap", "netem.mcap", "world.mcap"]
    assert m["interrupted"] is True and sorted(m["interrupted_logs"]) == names
    for name in names:
        assert not ends[name]["footer"] and not ends[name]["end_marker"], name
        assert t_kill - SLACK <= ends[name]["last_t"] <= t_kill, (name, ends[name], t_kill)
    assert m["interrupted_t"] == min(e["last_t"] for e in ends.values())
    assert m["sim_time"] == pytest.approx(ends["world.mcap"]["last_t"])
    assert m["coverage_curve"] and m["D_avg"] > 0  # the metrics up to there
    text = report(run).stdout
    assert "interrupted       at t=" in text
    assert all(f"{n} ends at {ends[n]['last_t']:.1f}, killed (no footer)" in text for n in names)
