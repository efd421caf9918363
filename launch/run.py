"""``swarm launch``: one whole run on this machine, each part its own OS process.

The launcher starts a Zenoh router on a free loopback port (under the access control of
swarm/security.py unless ``zenoh.access_control = false``), then netem, the agents and the
world as clients of it, each authenticated as its own user, all reading one resolved
``config.toml`` written into the run directory (with the run id and endpoint used, so the run
can be reproduced or joined). It watches coverage and poses over Zenoh for the progress bar,
and ends the run when the world says so, on Ctrl-C, at a wall-clock limit, or when a process
dies: the world or the router always; an agent or netem only with ``keep_going=False`` (by
default the world drops a dead agent's UAV and waits for a dead netem, and the launcher
reports them as lost).
"""

from __future__ import annotations

import json
import os
import secrets
import socket
import sys
import threading
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path

from launch import kernel_cache
from launch.supervise import Child, Supervisor, swarm_command
from swarm import config, plugins, security, wire
from swarm.config import Scenario
from swarm.keys import Keys
from swarm.transport import Bus, free_port, loopback

CHILD_ENV = {name: os.environ.get(name, "1") for name in ("OPENBLAS_NUM_THREADS",)}
"""numpy's BLAS in one thread in every child (unless the user set it): each OpenBLAS thread
costs at import, and the processes of a run already share the machine's cores."""

CPU_EVERY, QUIET_CPU_EVERY = 0.1, 1.0
"""Wall seconds between samples of the children's CPU, with a progress display and without:
reading /proc for every child ten times a second cost a quiet launcher ~30 ms of CPU a second."""

VIEWER = "view"
"""The child serving the run to Foxglove (``--view``): its death is no failure of the run."""


@dataclass(frozen=True)
class ViewOptions:
    """Where ``swarm launch --view`` serves the run (Foxglove WebSocket)."""

    port: int = 8765
    host: str = "127.0.0.1"


@dataclass
class Progress:
    """What the launcher hears of a run, for the progress bar."""

    k: int = 0
    t: float = 0.0
    coverage: float = 0.0
    distance: dict[int, float] = field(default_factory=dict)
    stop_reason: str | None = None


def fresh_run_id(base: str) -> str:
    return f"{base}-{secrets.token_hex(4)}"


def resolve(scenario: Scenario, endpoint: str) -> Scenario:
    """The run's scenario: a fresh run id, every process a client of this router."""
    return config.replace(scenario, {
        "run.id": fresh_run_id(scenario.run.id),
        "zenoh.mode": "client", "zenoh.connect": [endpoint], "zenoh.listen": [],
    })


def wait_for_port(port: int, timeout: float = 10.0) -> bool:
    end = time.monotonic() + timeout
    while time.monotonic() < end:
        with socket.socket() as s:
            if s.connect_ex(("127.0.0.1", port)) == 0:
                return True
        time.sleep(0.05)
    return False


class Launch:
    """One run: processes, monitoring, and the run directory."""

    def __init__(self, scenario: Scenario, run_dir: Path | None = None, *,
                 keep_going: bool = True, wall_limit: float | None = None,
                 view: ViewOptions | None = None, watch_progress: bool = True,
                 template: bool = True) -> None:
        self.port = free_port()
        self.endpoint = loopback(self.port)
        self.scenario = resolve(scenario, self.endpoint)
        self.run_dir = run_dir or Path("runs") / self.scenario.run.id
        self.secure_dir = self.run_dir / "zenoh"
        if self.scenario.zenoh.access_control:  # each process authenticates as its own user
            creds = (self.secure_dir / security.CREDENTIALS_DIR).resolve()
            self.scenario = config.replace(self.scenario, {"zenoh.credentials": str(creds)})
        self.keep_going = keep_going
        self.wall_limit = wall_limit
        self.view = view
        self.watch_progress = watch_progress
        """Follow coverage and poses (for a display); without, the launcher hears only stops
        and Zenoh routes it nothing each tick (a quiet run, a grid's)."""
        self.cpu_every = CPU_EVERY if watch_progress else QUIET_CPU_EVERY
        """Wall seconds between two samples of the children's CPU (a forked child's total
        is exact at its exit anyway)."""
        self.template = template
        """Fork netem, the agents and the world from a warm template (launch/zygote.py);
        without, each is a new interpreter that imports and loads the kernels itself."""
        self.keys = Keys(self.scenario.run.id)
        self.progress = Progress()
        self.sup = Supervisor(self.run_dir / "logs")
        self._lock = threading.Lock()
        self.bus: Bus | None = None
        self.started = 0.0
        self.lost: list[str] = []
        """Agents and netem that died while the run went on (keep_going), in order."""
        self.drops: dict[str, int] = {}
        """Frames the launcher's own session refused, by reason (set by ``finish``)."""
        self.phases: dict[str, float] = {}
        """Wall seconds from the start of ``start`` to each of its steps (bench speed)."""

    # ------------------------------------------------------------------ processes
    def start(self) -> None:
        began = time.monotonic()
        kernel_cache.warm()  # compile once here, not in every process at once
        if self.template:
            self.sup.use_template(CHILD_ENV)  # it preloads while the router starts
        self.run_dir.mkdir(parents=True, exist_ok=True)
        cfg = self.run_dir / "config.toml"
        cfg.write_text(config.to_toml(self.scenario))
        router = ["--listen", self.endpoint]
        if self.scenario.zenoh.access_control:
            sc = self.scenario
            bundle = security.write_bundle(self.secure_dir, sc.run.id, sc.run.agents)
            router += ["--config", str(bundle.router)]
        self.sup.start("router", swarm_command("router", *router), env=CHILD_ENV)
        if not wait_for_port(self.port):
            raise RuntimeError(f"the Zenoh router did not open {self.endpoint}")
        self.phases["router_up"] = time.monotonic() - began
        if self.view is not None:  # before the others: it sees the run from its first tick
            self.sup.start(VIEWER, swarm_command(
                "view", "--scenario", str(cfg), "--view-port", str(self.view.port),
                "--view-host", self.view.host), env=CHILD_ENV)
        # the launcher's own session (it only watches) while the template preloads, and
        # before the world starts: a warm world may end a short run before it could listen
        self.bus = Bus(self.scenario.zenoh, self.keys, "launch")
        if self.watch_progress:
            self.bus.subscribe(self.keys.coverage, self._on_coverage, expect=wire.Coverage)
            self.bus.subscribe(self.keys.poses, self._on_poses, expect=wire.Poses)
        self.bus.subscribe(self.keys.stop, self._on_stop, expect=wire.Stop)
        self.phases["launcher_session"] = time.monotonic() - began
        common = ["--scenario", str(cfg), "--out", str(self.run_dir)]
        self.sup.start("netem", swarm_command("netem", *common), env=CHILD_ENV)
        for i in range(self.scenario.run.agents):
            self.sup.start(f"agent-{i}", swarm_command("agent", "--id", str(i), *common),
                           env=CHILD_ENV)
        self.sup.start("world", swarm_command("world", *common), env=CHILD_ENV)
        self.sup.close_template()
        if self.sup.template_error:  # slower, but the same run
            print(f"warning: children started as new interpreters: {self.sup.template_error}",
                  file=sys.stderr)
        self.started = time.monotonic()
        self.phases["children_started"] = self.started - began

    def _on_coverage(self, _key: str, msg: wire.Coverage) -> None:
        with self._lock:
            self.progress.k, self.progress.t = msg.k, msg.t
            self.progress.coverage = max(self.progress.coverage, msg.fraction)

    def _on_poses(self, _key: str, msg: wire.Poses) -> None:
        with self._lock:
            self.progress.distance = {u.uav: u.distance for u in msg.uavs}

    def _on_stop(self, _key: str, msg: wire.Stop) -> None:
        with self._lock:
            self.progress.stop_reason = msg.reason

    def snapshot(self) -> Progress:
        with self._lock:
            p = self.progress
            return Progress(p.k, p.t, p.coverage, dict(p.distance), p.stop_reason)

    # ------------------------------------------------------------------ the watch loop
    def watch(self, on_progress: Callable[[Progress, float], None] | None = None,
              interrupted: threading.Event | None = None) -> tuple[str, list[Child]]:
        """Until the run ends; returns why, and the processes that failed."""
        world = next(c for c in self.sup.children if c.name == "world")
        sampled = 0.0
        while True:
            time.sleep(0.1)
            wall = time.monotonic() - self.started
            if wall - sampled >= self.cpu_every:
                self.sup.sample_cpu()
                sampled = wall
            if on_progress is not None:
                on_progress(self.snapshot(), wall)
            if interrupted is not None and interrupted.is_set():
                self._broadcast_stop("interrupted")
                return "interrupted", []
            if world.proc.poll() is not None:
                if world.proc.returncode != 0:
                    return f"world died (exit {world.proc.returncode})", [world]
                return self.snapshot().stop_reason or "world exited", []
            failed = [c for c in self.sup.failed() if c.name not in ("world", VIEWER)]
            if self.keep_going:
                for c in failed:
                    if _survivable(c) and c.name not in self.lost:
                        self.lost.append(c.name)
                failed = [c for c in failed if not _survivable(c)]
            if failed:
                self._broadcast_stop(f"{failed[0].name} died")
                return f"{failed[0].name} died", failed
            if self.wall_limit is not None and wall > self.wall_limit:
                self._broadcast_stop("wall-clock limit")
                return "wall-clock limit", []

    def run_to_end(self, on_started: Callable[[], None] = lambda: None,
                   ) -> tuple[str, list[Child], float]:
        """Start, watch until the run ends, finish: why it ended, who failed, wall seconds."""
        self.start()
        on_started()
        try:
            reason, failed = self.watch()
        finally:
            wall = time.monotonic() - self.started
            self.finish()
        return reason, failed, wall

    def viewer(self) -> Child | None:
        return next((c for c in self.sup.children if c.name == VIEWER), None)

    def _broadcast_stop(self, reason: str) -> None:
        if self.bus is not None:
            self.bus.publish(self.keys.stop, wire.Stop(reason=reason))

    def finish(self, grace: float = 15.0) -> None:
        """Let every process finish its logs; then make sure none is left."""
        others = [c.name for c in self.sup.children if c.name != "router"]
        end = time.monotonic() + grace
        while time.monotonic() < end and any(
                c.proc.poll() is None for c in self.sup.children if c.name in others):
            time.sleep(0.05)
        self.sup.stop_all(grace=3.0, names=others)
        if self.bus is not None:
            self.drops = self.bus.drop_counts()
            self.bus.close()
            self.bus = None
        self.sup.stop_all(grace=3.0)
        self.sup.sample_cpu()  # the forked children's totals, now that they have exited


def _survivable(child: Child) -> bool:
    """Processes the run survives: an agent (its UAV is lost) and netem (the world waits); not
    an agent whose registered algorithm raised (plugins.EXIT_ALGORITHM_FAILED)."""
    if child.proc.returncode == plugins.EXIT_ALGORITHM_FAILED:
        return False
    return child.name.startswith("agent-") or child.name == "netem"


def write_metrics(run_dir: Path, wall_time: float, extra: dict,
                  launch_drops: dict[str, int] | None = None) -> dict:
    from swarm.metrics import add_drops, compute

    metrics = compute(run_dir)
    metrics["wall_time"] = wall_time
    metrics["speedup"] = metrics["sim_time"] / wall_time if wall_time > 0 else 0.0
    metrics.update(extra)
    add_drops(metrics, "launch", launch_drops or {})
    (run_dir / "metrics.json").write_text(json.dumps(metrics, indent=2, sort_keys=True) + "\n")
    return metrics
