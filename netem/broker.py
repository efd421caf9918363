"""The netem process: a :class:`~netem.relay.Relay` on a Zenoh Bus, logging to netem.mcap.

Zenoh callbacks only put events (:class:`swarm.lockstep.Arrived`, :class:`~swarm.lockstep.Token`)
on one queue; the main loop hands them to the Relay in arrival order (its decisions do not
depend on that order). netem.mcap's layout is :mod:`netem.relay`'s.
"""

from __future__ import annotations

import queue
import threading
import time
from pathlib import Path

from netem import link as lm
from netem.relay import Relay
from netem.view import LinksLog
from swarm import wire
from swarm.config import Scenario
from swarm.keys import Keys
from swarm.lockstep import Arrived, Event, Token, WorldWatch
from swarm.transport import Bus
from swarm.viewfeed import ViewFeed


class Broker:
    """``swarm netem``: a Relay on a Zenoh Bus, logging to ``out/netem.mcap``."""

    def __init__(self, scenario: Scenario, out: Path, los: lm.LineOfSight | None = None, *,
                 rejoin: bool = False) -> None:
        from swarm.logs import instance_path

        self.scenario = scenario
        self.keys = Keys(scenario.run.id)
        self.path = instance_path(out, "netem", rejoin)  # a restarted netem keeps the old log
        self.model = lm.LinkModel(scenario.netem, scenario.run.seed, scenario.world.dt, los)
        self._inbox: queue.Queue[Event] = queue.Queue()
        self.stopped_by = ""
        self.world = WorldWatch()
        self.world_lost = False
        """Latched once the world is lost (its token went and no Stop came within the grace)."""
        self.links: LinksLog | None = None

    def run(self, stop: threading.Event) -> Relay:
        """Serve until ``stop`` is set or a Stop arrives; the log is finished either way."""
        from swarm.logs import McapLog

        s = self.scenario
        bus = Bus(s.zenoh, self.keys, "netem")  # first: a bad endpoint leaves no empty log
        try:
            log = McapLog(self.path, flush_every=s.run.log_flush, metadata={
                "role": "netem", "run": s.run.id, "seed": str(s.run.seed), "dt": str(s.world.dt),
                "comm": s.netem.comm, "r_c": str(s.netem.r_c), "agents": str(s.run.agents)})
        except OSError:
            bus.close()
            raise
        self.links = LinksLog(log, ViewFeed.on_bus(bus, self.keys.view_netem), s.world.dt)
        relay = Relay(s, self.model, lambda dst, rx: bus.publish(self.keys.rx(dst), rx),
                      lambda done: bus.publish(self.keys.net_done, done), self.links)
        relay.frame_drops = bus.drop_counts
        try:
            self._subscribe(bus)
            bus.announce("netem", 0)
            self._serve(relay, stop)
        finally:
            relay.close()
            log.close()
            relay.ignored.update({f"bus_{k}": v for k, v in bus.drops.items()})
            bus.close()
        return relay

    def _subscribe(self, bus: Bus) -> None:
        put = self._inbox.put
        keys = self.keys
        for key, expect in ((keys.clock, wire.Tick), (keys.poses, wire.Poses),
                            (keys.answer("*"), wire.Answer), (keys.stop, wire.Stop)):
            bus.subscribe(key, lambda k, m: put(Arrived(k, m)), expect=expect)
        bus.watch_alive(lambda role, inst, alive: put(Token(role, inst, alive)))

    def _serve(self, relay: Relay, stop: threading.Event) -> None:
        while not stop.is_set() and not self.world_lost:
            try:
                ev = self._inbox.get(timeout=0.05)
            except queue.Empty:
                self.world_lost = self.world.lost(time.monotonic())
                continue
            if isinstance(ev, Arrived) and isinstance(ev.msg, wire.Stop):
                self.stopped_by = ev.msg.reason
                return
            self._dispatch(relay, ev)

    def _dispatch(self, relay: Relay, ev: Event) -> None:
        match ev:
            case Arrived(_, wire.Tick() as tick):
                relay.on_tick(tick)
            case Arrived(_, wire.Poses() as poses):
                if self.links is not None:
                    self.links.on_poses(poses)
                relay.on_poses(poses)
            case Arrived(key, wire.Answer() as tx):  # its packets (the path is the world's)
                try:
                    relay.on_tx(self.keys.uav_of(key), tx)
                except ValueError:
                    relay.ignored["tx_bad_key"] += 1
            case Token("world", _, alive):
                self.world.on_token(alive, time.monotonic())
            case Token("agent", inst, alive) if inst.isdigit():
                relay.on_alive(int(inst), alive)
