"""Start the processes of a swarm, watch them, and stop them all: no orphan left behind.

Each child gets ``PR_SET_PDEATHSIG`` (SIGTERM when the launcher dies, even by SIGKILL) and its
own log file; stopping goes SIGTERM, then SIGKILL after a grace period. With a template
(:meth:`Supervisor.use_template`) netem, the agents and the world are forked from it, warm
(launch/zygote.py), and so is the router from a template that is ready at once (a warm
launcher's own); any other child, or any child once the template fails, is a new process.
"""

from __future__ import annotations

import os
import signal
import subprocess
import sys
import time
from collections import deque
from dataclasses import dataclass
from pathlib import Path
from typing import Protocol

from launch.zygote import Template, TemplateError, die_with_parent, proc_cpu, take_held

FORKED_ROLES = ("netem", "agent", "world")
"""The children the template forks: those that import the algorithm core, the world or numba."""
WARM_ROLES = (*FORKED_ROLES, "router")
"""The children a template that is ready at once forks: the router need not wait for it."""

def swarm_command(*args: str) -> list[str]:
    """argv running a ``swarm`` subcommand with this very interpreter (no PATH needed); the
    launcher's children (router, netem, agent, world, view) through launch/child.py, which
    starts them without building the whole ``swarm`` app."""
    from launch.child import ROLES

    entry = "launch.child" if args and args[0] in ROLES else "launch.cli"
    return [sys.executable, "-m", entry, *args]


class Process(Protocol):
    """What the launcher uses of a child process: ``subprocess.Popen`` or a ForkedChild."""

    pid: int
    returncode: int | None

    def poll(self) -> int | None: ...

    def wait(self, timeout: float | None = None) -> int: ...

    def send_signal(self, sig: int) -> None: ...

    def kill(self) -> None: ...


@dataclass
class Child:
    name: str
    proc: Process
    log: Path
    cpu: float = 0.0
    """CPU seconds (user + system) seen so far: sampled from /proc while it runs, exact once a
    forked child has exited."""

    def sample_cpu(self) -> None:
        """While it runs, from /proc; once a forked child has exited, its exact total."""
        exact = getattr(self.proc, "cpu_at_exit", None)
        self.cpu = max(self.cpu, exact if exact is not None else proc_cpu(self.proc.pid))

    def tail(self, lines: int = 15) -> str:
        try:
            with open(self.log, errors="replace") as f:
                return "".join(deque(f, maxlen=lines))
        except OSError:
            return ""


class Supervisor:
    def __init__(self, log_dir: Path) -> None:
        self.log_dir = log_dir
        self.children: list[Child] = []
        self.template: Template | None = None
        self.template_error = ""
        """Why children are not forked from the template, if one was wanted."""
        self.template_cpu = 0.0
        """CPU seconds the template used (all of it start-up: it ends once they are forked)."""
        log_dir.mkdir(parents=True, exist_ok=True)

    def use_template(self, env: dict[str, str]) -> None:
        """This launcher's own template if it is warm, else start one now (it preloads while
        other children start); a failure only means children start as new processes."""
        self.template = take_held()
        if self.template is not None:
            return
        try:
            self.template = Template.spawn(self.log_dir / "zygote.log", env)
        except (TemplateError, OSError) as exc:
            self.template_error = str(exc)

    def start(self, name: str, argv: list[str], env: dict[str, str] | None = None) -> Child:
        log = self.log_dir / f"{name}.log"
        proc = self._fork(argv, env or {}, log) or self._spawn(argv, env or {}, log)
        child = Child(name, proc, log)
        self.children.append(child)
        return child

    def _fork(self, argv: list[str], env: dict[str, str], log: Path) -> Process | None:
        """The child forked from the template, if there is one and ``argv`` is one of its
        roles (``python -m launch.child ROLE ...``)."""
        if self.template is None or argv[1:3] != ["-m", "launch.child"] or len(argv) < 4 or \
                argv[3] not in (WARM_ROLES if self.template.warm else FORKED_ROLES):
            return None
        try:
            return self.template.fork(argv[3:], env, log, " ".join(argv))
        except TemplateError as exc:
            self.template_error = str(exc)
            self.close_template(kill=True)
            return None

    @staticmethod
    def _spawn(argv: list[str], env: dict[str, str], log: Path) -> Process:
        out = open(log, "wb")  # noqa: SIM115 - the child owns it from here
        proc = subprocess.Popen(
            argv, stdout=out, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
            preexec_fn=die_with_parent, env={**os.environ, **env},
        )
        out.close()
        return proc

    def sample_cpu(self) -> None:
        for c in self.children:
            if c.proc.poll() is None or getattr(c.proc, "cpu_at_exit", None) is not None:
                c.sample_cpu()

    def dead(self) -> list[Child]:
        """Children that have exited (for any reason)."""
        return [c for c in self.children if c.proc.poll() is not None]

    def failed(self) -> list[Child]:
        return [c for c in self.dead() if c.proc.returncode != 0]

    def close_template(self, kill: bool = False) -> None:
        """End the template (the children it forked go on)."""
        if self.template is not None:
            self.template_cpu = self.template.cpu()
            self.template.close(kill)
            self.template = None

    def stop_all(self, grace: float = 5.0, names: list[str] | None = None) -> None:
        self.close_template()
        targets = [c for c in self.children if names is None or c.name in names]
        for c in targets:
            if c.proc.poll() is None:
                c.proc.send_signal(signal.SIGTERM)
        end = time.monotonic() + grace
        for c in targets:
            try:
                c.proc.wait(max(0.0, end - time.monotonic()))
            except subprocess.TimeoutExpired:
                c.proc.kill()
                c.proc.wait()
