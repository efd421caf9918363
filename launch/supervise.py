"""Start the processes of a swarm, watch them, and stop them all: no orphan left behind.

Each child gets ``PR_SET_PDEATHSIG`` (SIGTERM when the launcher dies, even by SIGKILL) and its
own log file; stopping goes SIGTERM, then SIGKILL after a grace period.
"""

from __future__ import annotations

import ctypes
import os
import signal
import subprocess
import sys
import time
from collections import deque
from dataclasses import dataclass
from pathlib import Path

_PR_SET_PDEATHSIG = 1
_CLOCK_TICKS = os.sysconf("SC_CLK_TCK")


def _die_with_parent() -> None:  # runs in the child between fork and exec
    try:
        ctypes.CDLL("libc.so.6", use_errno=True).prctl(_PR_SET_PDEATHSIG, signal.SIGTERM)
    except OSError:
        pass


def swarm_command(*args: str) -> list[str]:
    """argv running a ``swarm`` subcommand with this very interpreter (no PATH needed); the
    launcher's children (router, netem, agent, world, view) through launch/child.py, which
    starts them without building the whole ``swarm`` app."""
    from launch.child import ROLES

    entry = "launch.child" if args and args[0] in ROLES else "launch.cli"
    return [sys.executable, "-m", entry, *args]


@dataclass
class Child:
    name: str
    proc: subprocess.Popen
    log: Path
    cpu: float = 0.0
    """CPU seconds (user + system) seen so far, sampled from /proc while it runs."""

    def sample_cpu(self) -> None:
        try:
            fields = Path(f"/proc/{self.proc.pid}/stat").read_text().rsplit(")", 1)[1].split()
        except (OSError, IndexError):
            return
        self.cpu = max(self.cpu, (int(fields[11]) + int(fields[12])) / _CLOCK_TICKS)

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
        log_dir.mkdir(parents=True, exist_ok=True)

    def start(self, name: str, argv: list[str], env: dict[str, str] | None = None) -> Child:
        log = self.log_dir / f"{name}.log"
        out = open(log, "wb")  # noqa: SIM115 - the child owns it from here
        proc = subprocess.Popen(
            argv, stdout=out, stderr=subprocess.STDOUT, stdin=subprocess.DEVNULL,
            preexec_fn=_die_with_parent, env={**os.environ, **(env or {})},
        )
        out.close()
        child = Child(name, proc, log)
        self.children.append(child)
        return child

    def sample_cpu(self) -> None:
        for c in self.children:
            if c.proc.poll() is None:
                c.sample_cpu()

    def dead(self) -> list[Child]:
        """Children that have exited (for any reason)."""
        return [c for c in self.children if c.proc.poll() is not None]

    def failed(self) -> list[Child]:
        return [c for c in self.dead() if c.proc.returncode != 0]

    def stop_all(self, grace: float = 5.0, names: list[str] | None = None) -> None:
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
