"""The world process: the lockstep clock of docs/PROTOCOL.md over Zenoh, and world.mcap.

Zenoh callbacks only put events (:class:`swarm.lockstep.Arrived`, :class:`~swarm.lockstep.Token`)
on one queue; the main loop alone touches the simulation, so the order in which messages
happen to arrive never changes what is computed. What a tick waits for, when it is re-sent
and who is lost or rejoins is :class:`swarm.lockstep.WorldGate`'s to decide; this shell
publishes, logs and moves the UAVs accordingly.
"""

from __future__ import annotations

import dataclasses
import queue
import sys
import threading
import time
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

from swarm import lockstep, logs, topics, wire
from swarm.config import Scenario
from swarm.keys import Keys
from swarm.transport import Bus
from swarm.viewfeed import ViewFeed
from worldsim import records
from worldsim.geometry import World
from worldsim.sim import Simulation
from worldsim.view import WorldView

SCENE_EVERY = 1.0
TRAJ_SAMPLE, TRAJ_EVERY = 2.0, 10.0
STATUS_EVERY = 10.0


class StartTimeout(RuntimeError):
    """Not everyone came alive within run.start_timeout; the message names who is missing."""


class WorldServer:
    def __init__(self, scenario: Scenario, world: World, out_dir: Path, *,
                 no_netem: bool = False, stop: threading.Event | None = None,
                 echo: Any = None) -> None:
        self.sc = scenario
        self.run = scenario.run
        self.world = world
        self.stop_event = stop or threading.Event()
        self.echo = echo or (lambda msg: print(msg, file=sys.stderr, flush=True))
        self.keys = Keys(self.run.id)
        self.events: queue.Queue[lockstep.Event] = queue.Queue()
        self.gate = lockstep.WorldGate(self.run, netem=not no_netem)
        self.info = wire.WorldInfo(name=world.name, box_min=_vec3(world.box_min),
                                   box_max=_vec3(world.box_max))
        """What agents need of the world (float64 on the wire: the box reaches them exact)."""
        self.sim = Simulation(world, scenario.world, self.run.agents, seed=self.run.seed)
        self.log = logs.McapLog(Path(out_dir) / "world.mcap", flush_every=self.run.log_flush,
                                metadata={"run": self.run.id, "world": world.name,
                                          "agents": str(self.run.agents)})
        self.drops: Counter[str] = Counter()
        self.outbox: list[tuple[str, Any]] = []
        """The current tick's messages, as published (and re-sent)."""
        self.published: tuple[list[wire.Scan], dict[int, int], list[int], bool,
                              wire.Poses] | None = None
        """What the current tick's messages were built from."""
        self.ahead: tuple[list[wire.Scan], wire.Poses] | None = None
        """The next tick's scans and sent Poses when they were made while netem was at work."""
        self.traj: list[list[tuple[float, float, float]]] = [[] for _ in range(self.run.agents)]
        self.reason = ""
        self.bus: Bus | None = None
        self.view = WorldView(ViewFeed(lambda _msg: None), world, self.sim)
        """The live view's share of the world (a feed on the bus once open)."""

    # ------------------------------------------------------------------ set-up
    def open(self) -> None:
        bus = self.bus = Bus(self.sc.zenoh, self.keys, "world")
        put = self.events.put
        for key, expect in ((self.keys.answer("*"), wire.Answer),
                            (self.keys.net_done, wire.NetDone), (self.keys.stop, wire.Stop)):
            bus.subscribe(key, lambda k, m: put(lockstep.Arrived(k, m)), expect=expect)
        bus.watch_alive(lambda role, inst, up: put(lockstep.Token(role, inst, up)))
        self.view.feed = ViewFeed.on_bus(bus, self.keys.view_world)
        bus.announce("world", 0)

    @property
    def agents(self) -> list[int]:
        """The live UAVs (the gate decides who they are)."""
        return self.gate.agents

    def wait_start(self) -> bool:
        """Until every agent (and netem) is alive; False if told to stop first."""
        deadline = time.monotonic() + self.run.start_timeout
        while self.gate.missing():
            if self.stop_event.is_set():
                return False
            if time.monotonic() > deadline:
                raise StartTimeout(f"not alive after run.start_timeout = "
                                   f"{self.run.start_timeout:g} s: "
                                   f"{', '.join(self.gate.missing())}")
            self._next_event(0.05)
        self.gate.start(time.monotonic())
        return True

    # ------------------------------------------------------------------ main loop
    def serve(self) -> str:
        """Run to the end; returns the reason. Always publishes Stop and finishes the log."""
        try:
            self.open()
            self._event("start", -1, f"world {self.world.name}, {self.run.agents} agents")
            self.log.write(topics.WORLD_SCENE, 0.0, records.walls_scene(self.world),
                           logs.SCENE_UPDATE)
            if not self.wait_start():
                self.reason = "signal"
                return self.reason
            self.reason = self._loop()
            return self.reason
        finally:
            self._finish()

    def _loop(self) -> str:
        expect = {i: 0 for i in self.agents}
        rate = self.run.realtime
        wall0 = time.monotonic()
        while True:
            k, t = self.sim.k, self.sim.t
            tick_start = wall0 + t / rate if rate > 0 else time.monotonic()
            if rate > 0:
                self._sleep_until(tick_start)
            sensed, self.ahead = self.ahead or self._sense(), None
            scans, poses = sensed
            reason = self._end_reason()
            self._publish_tick(scans, expect, list(self.agents), bool(reason), poses)
            self.sim.cover()  # if _sense left it: the agents are at work meanwhile
            self._publish_coverage()
            self._log_tick()
            if reason:
                return reason
            deadline = tick_start + self.sc.world.dt / rate if rate > 0 else None
            wait = self._wait_tick(k, deadline)
            if wait is None:
                return self.reason or "signal"
            if self.sim.k == k:  # not moved ahead while netem was still at work
                self._move(wait)
            due = wait.done.due if wait.done is not None else {}
            expect = {i: int(due.get(i, 0)) for i in self.agents}
            if rate > 0 and time.monotonic() - wall0 > self.sim.t / rate + 1.0:
                wall0 = time.monotonic() - self.sim.t / rate  # behind: do not burst to catch up

    def _sense(self) -> tuple[list[wire.Scan], wire.Poses]:
        """Cast the rays of the live UAVs (on a sensing tick), publish the Poses (netem's),
        and mark coverage if these rays could make it reach the goal (then the Tick must say
        stop); else that waits until the tick is out. Returns the scans and the Poses sent."""
        scans = self.sim.scan(self.agents if self.sim.senses_now() else [])
        poses = self.sim.poses()
        self._send([(self.keys.poses, poses)])
        if self.sim.may_reach(self.run.goal):
            self.sim.cover()
        return scans, poses

    def _move(self, wait: lockstep.TickWait) -> None:
        """Every UAV along its command for dt: the tick's end."""
        for uav, path in sorted(wait.cmds.items()):
            self.sim.command(uav, path)
        for uav in self.sim.step():
            self._event("collision", uav, f"collision {self.sim.uavs[uav].collisions}")

    def _ahead(self, wait: lockstep.TickWait) -> None:
        """Lockstep, every command of tick k in and netem's NetDone not yet: move and sense
        for tick k+1 now, while netem is at work (NetDone only gives tick k+1's ``expect``).
        Nothing here waits on netem, and what the world does after it does not change."""
        self._move(wait)
        self.ahead = self._sense()

    def _end_reason(self) -> str:
        if self.stop_event.is_set():
            return self.reason or "signal"
        if self.sim.coverage.fraction >= self.run.goal:
            return "goal"
        if self.sim.t >= self.run.max_time - 1e-9:
            return "max_time"
        return ""

    def _wait_tick(self, k: int, deadline: float | None) -> lockstep.TickWait | None:
        """Until Cmd{k} from every live agent and NetDone{k}; None when told to stop."""
        gate = self.gate
        wait = gate.begin(k, time.monotonic())
        while True:
            waiting = gate.waiting(time.monotonic())
            self._act()
            if not waiting:
                return wait
            if deadline is None and not wait.pending and self.sim.k == k:
                self._ahead(wait)
                continue
            if self.stop_event.is_set():
                return None
            now = time.monotonic()
            if deadline is not None and now >= deadline:
                gate.past_deadline(now)
                self._act()
                return wait
            timeout = 0.05 if deadline is None else max(0.0, min(0.05, deadline - now))
            if self._next_event(timeout):
                gate.heard(time.monotonic())
            else:
                gate.quiet(time.monotonic())
            if deadline is None:
                gate.lose_hung(time.monotonic())
            self._act()

    def _act(self) -> None:
        """Carry out what the gate has decided, in its order."""
        for d in self.gate.take():
            match d:
                case lockstep.Resend():
                    self._publish_info()
                    self._resend()
                case lockstep.Inform():
                    self._publish_info()
                case lockstep.Republish():
                    self._republish()
                case lockstep.Lose(uav, why):
                    m = self.sim.uavs[uav]
                    m.lost = True
                    m.command(np.zeros((0, 3)))
                    self._event("lost", uav, why)
                case lockstep.Rejoin(uav):
                    self.sim.uavs[uav].lost = False
                    self._event("rejoined", uav, "liveliness token back: takes part from the "
                                "next tick")
                case lockstep.Skip(uav):
                    self._event("skipped", uav, "no command before the deadline")
                case lockstep.NetemEvent(event, detail):
                    self._event(event, -1, detail)
                case lockstep.NetemNotice(left):
                    self.echo(f"world t={self.sim.t:7.1f} s  waiting for netem "
                              f"({left:.0f} s left)")

    # ------------------------------------------------------------------ events
    def _next_event(self, timeout: float) -> bool:
        """Handle one event if one comes within ``timeout``; whether one came."""
        try:
            ev = self.events.get(timeout=timeout)
        except queue.Empty:
            return False
        match ev:
            case lockstep.Token(role, inst, up):
                self.gate.on_token(role, inst, up, time.monotonic())
            case lockstep.Arrived(_, wire.Stop() as stop):
                self.reason = f"stop: {stop.reason}"
                self.stop_event.set()
            case lockstep.Arrived(_, wire.NetDone() as done):
                self.gate.on_done(done)
            case lockstep.Arrived(key, wire.Answer() as answer):
                self._on_answer(key, answer)
        self._act()
        return True

    def _on_answer(self, key: str, answer: wire.Answer) -> None:
        """An agent's command (its packets are netem's)."""
        try:
            uav = self.keys.uav_of(key)
        except ValueError:
            uav = -1
        path = answer.path if answer.path.size else np.zeros((0, 3), dtype=np.float32)  # hold
        if (uav != answer.src or not 0 <= uav < self.run.agents or path.ndim != 2
                or path.shape[1] != 3 or path.dtype.kind != "f" or not np.isfinite(path).all()):
            self.drops["bad_cmd"] += 1
            return
        self.gate.on_cmd(uav, answer.k, path.astype(float), time.monotonic())
        wait = self.gate.wait
        if (self.run.realtime <= 0 and wait is not None and uav in wait.cmds
                and wait.k == self.sim.k):
            # lockstep: this UAV's tick is decided, so it moves (and casts its next rays)
            # while the world waits for the others
            self.sim.command(uav, wait.cmds[uav])
            self.sim.advance(uav, sense=uav in self.agents)

    # ------------------------------------------------------------------ publishing
    def _publish_tick(self, scans: list[wire.Scan], expect: dict[int, int], agents: list[int],
                      stop: bool, poses: wire.Poses, poses_sent: bool = True) -> None:
        """Publish the tick's messages, the UAVs' states taken from ``poses`` (the tick's, as
        sent, unless not ``poses_sent``: UAVs may have moved ahead since)."""
        tick = wire.Tick(run=self.run.id, k=poses.k, t=poses.t, agents=agents,
                         sensed=[s.uav for s in scans], expect=dict(expect), stop=stop)
        head: list[tuple[str, Any]] = [(self.keys.poses, poses)]
        rest = [] if poses_sent else head
        rest = rest + [(self.keys.tick(i), msg) for i, msg in
                       enumerate(self.sim.agent_ticks(tick, scans, poses.uavs))]
        rest += [(self.keys.clock, tick)]
        self.outbox = head + rest if poses_sent else rest
        self.published = (scans, expect, agents, stop, poses)
        self._send(rest)

    def _publish_coverage(self) -> None:
        """The tick's Coverage (the launcher's), once its rays are marked."""
        msg = [(self.keys.coverage, self.sim.coverage_msg())]
        self.outbox += msg
        self._send(msg)

    def _republish(self) -> None:
        """The current tick anew, without the UAVs lost since it was published."""
        assert self.published is not None
        scans, expect, agents, stop, poses = self.published
        marked = wire.Poses(k=poses.k, t=poses.t, uavs=[
            dataclasses.replace(u, lost=self.sim.uavs[u.uav].lost) for u in poses.uavs])
        self._publish_tick(scans, expect, [a for a in agents if a in self.agents], stop,
                           marked, poses_sent=False)
        self._publish_coverage()

    def _publish_info(self) -> None:
        assert self.bus is not None
        self.bus.publish(self.keys.world_info, self.info)

    def _resend(self) -> None:
        self._send(self.outbox)

    def _send(self, messages: list[tuple[str, Any]]) -> None:
        assert self.bus is not None
        for key, msg in messages:
            self.bus.publish(key, msg)

    # ------------------------------------------------------------------ logging
    def _log_tick(self) -> None:
        sim, t = self.sim, self.sim.t
        self.log.write(topics.WORLD_POSES, t, records.poses(sim))
        self.log.write(topics.WORLD_COVERAGE, t, records.coverage(sim))
        if _every(sim.k, sim.s.dt, TRAJ_SAMPLE):
            for m in sim.uavs:
                self.traj[m.uav].append(_vec3(m.position))
        if _every(sim.k, sim.s.dt, TRAJ_EVERY):
            for m in sim.uavs:
                self.log.write(topics.WORLD_TRAJECTORIES, t,
                               logs.poses_in_frame(t, self.traj[m.uav] + [m.position.tolist()]),
                               logs.POSES_IN_FRAME)
            self.log.write(topics.WORLD_COVERAGE_MAP, t, self.view.coverage_map().record(t),
                           logs.GRID)
        if _every(sim.k, sim.s.dt, SCENE_EVERY):
            trails = {m.uav: [list(p) for p in self.traj[m.uav][-1:]] + [m.position.tolist()]
                      for m in sim.uavs}
            self.log.write(topics.WORLD_SCENE, t, records.uavs_scene(sim, trails),
                           logs.SCENE_UPDATE)
        if _every(sim.k, sim.s.dt, self.run.log_flush):
            self._log_drops(final=False)
        if _every(sim.k, sim.s.dt, STATUS_EVERY):
            lost = [m.uav for m in sim.uavs if m.lost]
            self.echo(f"world t={t:7.1f} s  coverage {100 * sim.coverage.fraction:5.1f}%  "
                      f"agents {self.agents}  lost {lost}  "
                      f"collisions {[m.collisions for m in sim.uavs]}")
        self.view.after_tick(self.traj)

    def _event(self, event: str, uav: int, detail: str) -> None:
        t = self.sim.t
        self.log.write(topics.WORLD_EVENTS, t, {"t": t, "k": self.sim.k, "event": event,
                                             "uav": uav, "detail": detail})
        if event not in ("skipped", "collision"):
            self.echo(f"world t={t:7.1f} s  {event}" + (f" uav {uav}" if uav >= 0 else "")
                      + f": {detail}")

    def drop_counts(self) -> dict[str, int]:
        """Frames refused, by reason: on arrival (the Bus) or as a bad command."""
        bus = Counter(self.bus.drop_counts() if self.bus else {})
        return dict(bus + self.drops)

    def _log_drops(self, final: bool) -> None:
        t = self.sim.t
        self.log.write(topics.WORLD_DROPS, t, {"t": t, "k": self.sim.k, "final": final,
                                            "drops": self.drop_counts()})

    def _finish(self) -> None:
        reason = self.reason or "error"
        try:
            if self.bus is not None:
                try:
                    self.bus.publish(self.keys.stop, wire.Stop(reason=reason))
                except Exception as exc:  # noqa: BLE001 - a closed session must not hide the log
                    self.echo(f"world: could not publish Stop: {exc}")
            self._log_drops(final=True)
            self._event("stop", -1, reason)
            self.log.close()
        finally:
            self.sim.close()
            if self.bus is not None:
                self.bus.close()

    # ------------------------------------------------------------------ helpers
    @staticmethod
    def _sleep_until(when: float) -> None:
        delay = when - time.monotonic()
        if delay > 0:
            time.sleep(delay)

    def summary(self) -> dict[str, Any]:
        c = self.sim.coverage
        return {"reason": self.reason, "t": self.sim.t, "k": self.sim.k,
                "coverage": c.fraction, "collisions": [m.collisions for m in self.sim.uavs],
                "lost": [m.uav for m in self.sim.uavs if m.lost],
                "drops": self.drop_counts()}


def _every(k: int, dt: float, period: float) -> bool:
    n = max(1, int(round(period / dt)))
    return k % n == 0


def _vec3(v: np.ndarray) -> tuple[float, float, float]:
    x, y, z = (float(c) for c in v)
    return x, y, z

