"""`swarm launch` end to end: real processes (router, world, netem, agents) over real Zenoh.

The small test world with two UAVs keeps each run to a few seconds of wall time.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

import pytest

from swarm import topics
from swarm.logs import LogReader
from tests.e2e.procs import pids_of, wait_for
from tests.paths import ROOT, SCENARIOS

VOLATILE = {"tau", "wall_time", "speedup", "log_ends"}
"""Wall-clock figures, and where each log ends: an agent may or may not answer the last tick
before the Stop reaches it."""


def launch(out: Path, *args: str, timeout: float = 240) -> subprocess.CompletedProcess:
    cmd = [sys.executable, "-m", "launch.cli", "launch", "--world", "small", "--agents", "2",
           "--out", str(out), "--quiet", *args]
    return subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True, timeout=timeout)


def metrics(run: Path) -> dict:
    return json.loads((run / "metrics.json").read_text())


@pytest.fixture(scope="module")
def loc_run(tmp_path_factory: pytest.TempPathFactory) -> Path:
    out = tmp_path_factory.mktemp("e2e") / "loc"
    proc = launch(out, "--seed", "3")
    assert proc.returncode == 0, proc.stderr[-3000:]
    return out


def test_small_world_reaches_the_goal_with_real_processes(loc_run: Path) -> None:
    m = metrics(loc_run)
    assert m["T_tot"] is not None and m["coverage_final"] >= 0.95
    assert m["collisions"] == 0
    assert m["D_avg"] > 0 and m["B_tot"] > 0 and m["tau"] is not None
    assert m["failed_processes"] == []
    for name in ("world.mcap", "netem.mcap", "agent-0.mcap", "agent-1.mcap"):
        reader = LogReader(loc_run / name)
        assert sum(1 for _ in reader.records()) > 0
        assert not reader.interrupted, name
    cfg = (loc_run / "config.toml").read_text()
    assert 'connect = ["tcp/127.0.0.1:' in cfg and "small-" in cfg


def test_same_seed_gives_the_same_metrics_forked_or_not(loc_run: Path, tmp_path: Path) -> None:
    """The same seed again, its children new interpreters instead of forked from the template
    (launch/zygote.py): nothing they compute may differ."""
    proc = launch(tmp_path / "again", "--seed", "3", "--no-template")
    assert proc.returncode == 0, proc.stderr[-3000:]
    a, b = metrics(loc_run), metrics(tmp_path / "again")
    assert {k: v for k, v in a.items() if k not in VOLATILE} == \
        {k: v for k, v in b.items() if k not in VOLATILE}


def test_glob_and_loc_give_different_traffic(tmp_path: Path) -> None:
    scenario = tmp_path / "short-range.toml"
    scenario.write_text((SCENARIOS / "small.toml").read_text()
                        .replace("r_c = 6.0", "r_c = 2.0"))
    loc = launch(tmp_path / "loc", "--scenario", str(scenario), "--comm", "loc")
    glob = launch(tmp_path / "glob", "--scenario", str(scenario), "--comm", "glob")
    assert loc.returncode == 0 and glob.returncode == 0, loc.stderr[-2000:] + glob.stderr[-2000:]
    ml, mg = metrics(tmp_path / "loc"), metrics(tmp_path / "glob")
    assert mg["rho_conn"] == pytest.approx(1.0)
    assert ml["rho_conn"] < mg["rho_conn"]
    assert ml["bytes_sent"] != mg["bytes_sent"]


def test_a_killed_agent_is_reported_and_the_run_ends_cleanly(tmp_path: Path) -> None:
    out = tmp_path / "killed"
    cmd = [sys.executable, "-m", "launch.cli", "launch", "--world", "small", "--agents", "2",
           "--out", str(out), "--quiet", "--stop-on-loss"]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    marker = f"agent --id 1 --scenario {out}/config.toml"
    deadline = time.monotonic() + 60
    victim: list[int] = []
    while time.monotonic() < deadline and not victim:
        if (out / "world.mcap").exists():
            victim = pids_of(marker)
        time.sleep(0.2)
    assert victim, "agent 1 never started"
    assert wait_for(lambda: _flushed(out / "agent-1.mcap"), 60), "agent 1 never flushed its log"
    os.kill(victim[0], signal.SIGKILL)
    _, err = proc.communicate(timeout=120)
    assert proc.returncode != 0
    assert "agent-1 died" in err
    assert not pids_of(str(out)), "a process of the run was left behind"
    for name in ("world.mcap", "netem.mcap", "agent-0.mcap"):
        reader = LogReader(out / name)
        assert sum(1 for _ in reader.records()) > 0
        assert not reader.interrupted, name
    killed = LogReader(out / "agent-1.mcap")  # readable up to its last flush, and says so
    assert topics.AGENT_STATUS in {r.topic for r in killed.records()} and killed.interrupted
    assert metrics(out)["failed_processes"] == ["agent-1"]


def _flushed(path: Path) -> bool:
    """Whether an agent's log being written already holds a status record."""
    try:
        return topics.AGENT_STATUS in {r.topic for r in LogReader(path).records()}
    except OSError:  # not created yet
        return False


def test_bad_flags_name_the_field(tmp_path: Path) -> None:
    proc = launch(tmp_path / "bad", "--method", "kmeans", timeout=60)
    assert proc.returncode == 2
    assert "agent.method" in proc.stderr and "voronoi, kmedoids" in proc.stderr
    assert not (tmp_path / "bad").exists()


@pytest.mark.parametrize("watching", [True, False], ids=["watching", "quiet"])
def test_a_quiet_launcher_hears_only_the_stop(tmp_path: Path, watching: bool) -> None:
    from launch.run import Launch
    from swarm import config

    sc = config.load(SCENARIOS / "small.toml", {"run.agents": 2, "run.max_time": 4.0})
    run = Launch(sc, tmp_path / "run", watch_progress=watching)
    reason, failed, _ = run.run_to_end()
    assert not failed and reason == run.progress.stop_reason != ""  # the Stop still comes
    heard = run.snapshot()
    if watching:
        assert heard.k > 0 and set(heard.distance) == {0, 1}
    else:  # no coverage or poses routed to it, tick after tick
        assert (heard.k, heard.coverage, heard.distance) == (0, 0.0, {})


def test_a_run_is_the_same_under_another_blas_kernel(tmp_path: Path) -> None:
    """OpenBLAS picks its kernel by CPU, and a BLAS dot's last bit depends on it: with numpy's
    norms and dots in the run's arithmetic this K-medoid run ended at 18.8 s under one kernel
    and 19.0 s under another. swarm/vecmath.py keeps BLAS out of it, so a seed gives the same
    run on any CPU's kernel."""
    args = ("--agents", "3", "--method", "kmedoids", "--comm", "glob", "--seed", "1")
    out = {}
    procs = {}
    for kernel in ("", "Prescott"):
        env = {**os.environ, "OPENBLAS_CORETYPE": kernel} if kernel else dict(os.environ)
        out[kernel] = tmp_path / (kernel or "default")
        cmd = [sys.executable, "-m", "launch.cli", "launch", "--world", "small", "--out",
               str(out[kernel]), "--quiet", *args]
        procs[kernel] = subprocess.Popen(cmd, cwd=ROOT, env=env, stdout=subprocess.DEVNULL,
                                         stderr=subprocess.PIPE, text=True)
    for proc in procs.values():
        _, err = proc.communicate(timeout=240)
        assert proc.returncode == 0, err[-3000:]
    a, b = metrics(out[""]), metrics(out["Prescott"])
    assert {k: v for k, v in a.items() if k not in VOLATILE} == \
        {k: v for k, v in b.items() if k not in VOLATILE}
