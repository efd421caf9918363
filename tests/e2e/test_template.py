"""The warm template (launch/zygote.py): children forked from it are the launcher's own, show
their own command line, log where they should, obey signals and die with the launcher; a
template that fails only means new interpreters; a grid's template forks whole launches, warm
down to their routers. That a forked run computes what an unforked one does:
tests/e2e/test_launch.py::test_same_seed_gives_the_same_metrics_forked_or_not, and here for
a grid's forked launch."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
from pathlib import Path

from launch import grid
from launch.run import CHILD_ENV, resolve, wait_for_port
from launch.supervise import Supervisor, swarm_command
from launch.zygote import ForkedChild, Template
from swarm import config
from swarm.transport import free_port, loopback
from tests.e2e.procs import pids_of, wait_for
from tests.paths import ROOT, SCENARIOS


def _ppid(pid: int) -> int:
    return int(Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()[1])


def _scenario(tmp_path: Path, port: int) -> Path:
    sc = config.load(SCENARIOS / "small.toml", {"zenoh.access_control": False})
    path = tmp_path / "config.toml"
    path.write_text(config.to_toml(resolve(sc, loopback(port))))
    return path


def test_a_forked_child_is_the_launchers_and_answers_signals(tmp_path: Path) -> None:
    sup = Supervisor(tmp_path / "logs")
    sup.use_template(CHILD_ENV)
    try:
        port = free_port()
        sup.start("router", swarm_command("router", "--listen", loopback(port)))
        assert wait_for_port(port)
        cfg = _scenario(tmp_path, port)
        argv = swarm_command("agent", "--id", "0", "--scenario", str(cfg), "--out",
                             str(tmp_path))
        agent = sup.start("agent-0", argv)
        assert isinstance(agent.proc, ForkedChild), sup.template_error
        assert not isinstance(sup.children[0].proc, ForkedChild)  # the router: not a role
        assert _ppid(agent.proc.pid) == os.getpid()  # re-parented: waited for here
        title = f"launch.child agent --id 0 --scenario {cfg}"  # set just after the fork
        assert wait_for(lambda: pids_of(title) == [agent.proc.pid], 10)
        assert wait_for(lambda: (tmp_path / "agent-0.mcap").exists(), 30)
        assert agent.proc.poll() is None  # waiting for a world that never comes
        agent.proc.send_signal(signal.SIGTERM)
        assert agent.proc.wait(20) == 0  # it finished its log, as a new interpreter would
        agent.sample_cpu()  # its exact total from its exit status, no longer from /proc
        assert agent.proc.cpu_at_exit and agent.cpu == agent.proc.cpu_at_exit
        bad = sup.start("agent-1", swarm_command("agent", "--no-such-flag"))
        assert isinstance(bad.proc, ForkedChild)
        assert bad.proc.wait(20) == 2
        assert "--no-such-flag: no such option" in bad.tail()
        assert not (tmp_path / "logs" / "zygote.log").read_text().count("Traceback")
    finally:
        sup.stop_all(grace=5)
    assert sup.template is None and sup.template_cpu > 0


def test_a_dead_template_means_new_interpreters(tmp_path: Path) -> None:
    sup = Supervisor(tmp_path / "logs")
    sup.use_template(CHILD_ENV)
    assert sup.template is not None
    sup.template._proc.kill()  # noqa: SLF001 - the failure under test
    sup.template._proc.wait()  # noqa: SLF001
    try:
        child = sup.start("agent-0", swarm_command("agent", "--no-such-flag"))
        assert isinstance(child.proc, subprocess.Popen)
        assert "template" in sup.template_error and sup.template is None
        assert child.proc.wait(30) == 2
        assert "no such option" in child.tail()
    finally:
        sup.stop_all(grace=5)


def test_forked_children_die_with_the_launcher(tmp_path: Path) -> None:
    out = tmp_path / "run"
    launcher = subprocess.Popen(
        [sys.executable, "-m", "launch.cli", "launch", "--world", "small", "--agents", "2",
         "--goal", "1.0", "--out", str(out), "--quiet"], cwd=ROOT, stdout=subprocess.DEVNULL,
        stderr=subprocess.DEVNULL)
    try:
        assert wait_for(lambda: (out / "world.mcap").exists(), 60), "the run never started"
        # netem, two agents, the world (a warm small run reaches 95% within seconds: the goal
        # of 100% keeps them all alive until the launcher is killed)
        assert len(pids_of(f"--out {out}")) >= 4
        launcher.send_signal(signal.SIGKILL)
        launcher.wait()
        assert wait_for(lambda: not pids_of(f"--out {out}"), 20), \
            "a forked child outlived the launcher"
    finally:
        if launcher.poll() is None:
            launcher.kill()
        for pid in pids_of(str(out)):
            os.kill(pid, signal.SIGKILL)
        time.sleep(0.1)


def _stat(pid: int) -> tuple[int, int]:
    """(parent, session) of a live process."""
    fields = Path(f"/proc/{pid}/stat").read_text().rsplit(")", 1)[1].split()
    return int(fields[1]), int(fields[3])


def _session(leader: int) -> dict[int, int]:
    """pid -> parent of every live process in ``leader``'s session."""
    out = {}
    for entry in Path("/proc").iterdir():
        if entry.name.isdigit():
            try:
                parent, sid = _stat(int(entry.name))
            except (OSError, IndexError):
                continue
            if sid == leader:
                out[int(entry.name)] = parent
    return out


def test_a_grid_template_forks_warm_launches_that_run_as_spawned_ones(tmp_path: Path) -> None:
    spec = grid.grid(["small"], 1, methods=["voronoi"], comms=["loc"], exts=["ext"],
                     max_time=8.0)[0]
    forked_dir, spawned_dir = tmp_path / "forked", tmp_path / "spawned"
    template = Template.spawn(tmp_path / "template.log", CHILD_ENV, launchers=True)
    try:
        forked_dir.mkdir()
        launch = grid._start(spec.argv(forked_dir), forked_dir / "launch.log", tmp_path,
                             template)
        assert isinstance(launch, ForkedChild)
        assert wait_for(lambda: (forked_dir / "world.mcap").exists(), 60), \
            (forked_dir / "launch.log").read_text()
        members = _session(launch.pid)  # its own session, which the grid stops as one
        assert members[launch.pid] == os.getpid()  # the grid's child: waited for here
        children = {p: par for p, par in members.items() if p != launch.pid}
        assert children and set(children.values()) == {launch.pid}
        titles = [(Path(f"/proc/{p}/cmdline").read_bytes().replace(b"\0", b" ")).decode()
                  for p in children]
        assert any("launch.child router" in t for t in titles), titles
        code = launch.wait(120)
    finally:
        template.close()
    # a launcher forked warm forks its router and children from itself: nothing to preload
    assert not (forked_dir / "logs" / "zygote.log").exists()
    spawned = grid.execute(spec, spawned_dir)
    assert spawned.ok and (spawned_dir / "logs" / "zygote.log").exists()
    assert code == spawned.returncode == 1  # as a spawned launch: the goal not reached in 8 s
    wall = {"wall_time", "speedup", "tau", "log_ends"}
    a, b = (json.loads((d / "metrics.json").read_text()) for d in (forked_dir, spawned_dir))
    assert {k: v for k, v in a.items() if k not in wall} == \
        {k: v for k, v in b.items() if k not in wall}
