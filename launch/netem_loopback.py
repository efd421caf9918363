"""A real ``swarm netem`` on loopback, driven by scripted world and agent sessions.

:class:`NetemLoopback` is a Zenoh router (in this process), a ``swarm netem`` subprocess, one
scripted world session and one session per agent, speaking the lockstep protocol: the world
publishes Poses and Tick k, every agent its Answer k, and the world waits for NetDone k. Agents
count the Rx deliveries they get, undecoded. Two users: ``swarm bench netem``
(launch/benchmarks/netem.py) measures the relay rate with it, and the e2e tests' harness
(tests/e2e/netem_harness.py) extends it to decode and keep the deliveries.
"""

from __future__ import annotations

import subprocess
import sys
import threading
import time
from collections import defaultdict
from collections.abc import Callable, Mapping, Sequence
from pathlib import Path

from swarm import wire
from swarm.config import ZenohSettings
from swarm.keys import Keys
from swarm.transport import Bus, free_port, loopback, run_router

Vec3 = tuple[float, float, float]


class NetemLoopback:
    """Router + ``swarm netem`` + one scripted world and one session per agent, on loopback."""

    def __init__(self, run: str, agents: Sequence[int], out: Path, *,
                 netem_args: Sequence[str] = (), timeout: float = 20.0) -> None:
        self.run, self.agents, self.out = run, list(agents), Path(out)
        self.netem_args, self.timeout = list(netem_args), timeout
        self.keys = Keys(run)
        self.endpoint = loopback(free_port())
        self.expect: dict[int, int] = dict.fromkeys(self.agents, 0)
        self.counts: dict[int, int] = defaultdict(int)
        self.done: dict[int, wire.NetDone] = {}
        self._target: dict[int, int] = {}
        """Rx each agent must have received in all (the sum of its NetDone counts)."""
        self.stderr = ""
        self.alive: set[tuple[str, str]] = set()
        self._cv = threading.Condition()
        self._router_stop = threading.Event()
        self.proc: subprocess.Popen[bytes] | None = None
        self.buses: dict[int, Bus] = {}

    # ------------------------------------------------------------------ lifecycle
    def start(self) -> NetemLoopback:
        threading.Thread(target=run_router, args=((self.endpoint,), self._router_stop),
                         daemon=True).start()
        time.sleep(0.3)
        self.world = self._bus()
        self.world.subscribe(self.keys.net_done, self._on_done, expect=wire.NetDone)
        self.world.watch_alive(self._on_alive)
        for a in self.agents:
            self.add_agent(a)
        cmd = [sys.executable, "-m", "launch.cli", "netem", "--run", self.run,
               "--out", str(self.out), "--connect", self.endpoint, *self.netem_args]
        self.proc = subprocess.Popen(cmd, stdout=subprocess.PIPE, stderr=subprocess.PIPE)
        if not self._wait(lambda: ("netem", "0") in self.alive, self.timeout):
            self.stop()
            raise RuntimeError(f"netem did not come up: {self.stderr}")
        time.sleep(0.2)
        return self

    def add_agent(self, a: int) -> None:
        bus = self.buses[a] = self._bus()
        self._listen(bus, a)
        bus.announce("agent", a)

    def stop(self, reason: str = "done") -> int | None:
        """Stop netem with a Stop message; returns its exit code."""
        rc = None
        if self.proc is not None:
            self.world.publish(self.keys.stop, wire.Stop(reason=reason))
            try:
                rc = self.proc.wait(self.timeout)
            except subprocess.TimeoutExpired:
                self.proc.kill()
                self.proc.wait()
            self.stderr = self.proc.stderr.read().decode() if self.proc.stderr else ""
        for bus in [*self.buses.values(), self.world]:
            bus.close()
        self._router_stop.set()
        return rc

    # ------------------------------------------------------------------ one tick
    def tick(self, k: int, positions: Mapping[int, Vec3],
             packets: Mapping[int, list[wire.Packet]], *, wait_rx: bool = True,
             agents: Sequence[int] | None = None) -> wire.NetDone:
        """World publishes Poses/Tick k, every agent its Answer k; waits for NetDone k (and the Rx).

        ``agents`` overrides Tick.agents (e.g. to keep a dead agent listed, as a world that has
        not noticed yet would).
        """
        t = round(k * 0.1, 9)
        self.world.publish(self.keys.poses, wire.Poses(k=k, t=t, uavs=[
            wire.UavState(uav=u, position=p, velocity=(0.0, 0.0, 0.0), yaw=0.0, distance=0.0,
                          collisions=0) for u, p in sorted(positions.items())]))
        self.world.publish(self.keys.clock, wire.Tick(
            run=self.run, k=k, t=t, agents=list(self.agents if agents is None else agents),
            sensed=[], expect=self.expect))
        for a in self.agents:
            self.buses[a].publish(self.keys.answer(a), wire.Answer(
                k=k, src=a, path=wire.empty("float32", 3), packets=packets.get(a, [])))
        if not self._wait(lambda: k in self.done, self.timeout):
            raise TimeoutError(f"no NetDone for tick {k}")
        done = self.done[k]
        for a, n in done.due.items():
            self.expect[a] = n
            self._target[a] = self._target.get(a, 0) + n
        if wait_rx and not self.wait_received():
            raise TimeoutError(f"tick {k}: got {dict(self.counts)}, due {self._target}")
        return done

    def wait_received(self) -> bool:
        return self._wait(lambda: all(self.counts[a] >= n for a, n in self._target.items()),
                          self.timeout)

    # ------------------------------------------------------------------ plumbing
    def _listen(self, bus: Bus, a: int) -> None:
        """Count agent a's deliveries without decoding them."""
        def count(_key: str, _data: bytes) -> None:
            self._on_raw(a)

        bus.subscribe_raw(self.keys.rx(a), count)

    def _bus(self) -> Bus:
        return Bus(ZenohSettings(mode="client", connect=(self.endpoint,)), self.keys)

    def _notify(self) -> None:
        with self._cv:
            self._cv.notify_all()

    def _wait(self, cond: Callable[[], bool], timeout: float) -> bool:
        end = time.monotonic() + timeout
        with self._cv:
            while not cond():
                left = end - time.monotonic()
                if left <= 0:
                    return False
                self._cv.wait(min(left, 0.05))
        return True

    def _on_done(self, _key: str, msg: wire.NetDone) -> None:
        self.done.setdefault(msg.k, msg)
        self._notify()

    def _on_alive(self, role: str, inst: str, alive: bool) -> None:
        (self.alive.add if alive else self.alive.discard)((role, inst))
        self._notify()

    def _on_raw(self, a: int) -> None:
        self.counts[a] += 1
        if self.counts[a] >= self._target.get(a, 0):
            self._notify()
