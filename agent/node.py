"""The agent process: one UAV's Explorer, fed and heard over Zenoh (docs/PROTOCOL.md).

The only file of ``agent/`` that talks (with cli.py). Callbacks (on Zenoh's threads) only file
messages into a :class:`swarm.lockstep.AgentInbox` under one condition variable; the main
thread runs what the inbox says: tick k once everything due at k is there (so the result
never depends on arrival order), or the last answer again when the world re-sent that tick
(a lost answer would otherwise stall netem and the world for good; both drop the copy when
the first one did arrive). The Explorer is built at the first tick, from the exploration box
the world sends (wire.WorldInfo).
"""

from __future__ import annotations

import sys
import threading
import time
from collections import Counter
from collections.abc import Callable
from pathlib import Path
from typing import Any, Literal

import numpy as np

from agent.explorer import Decision, Explorer
from agent.params import ExplorerParams
from swarm import lockstep, logs, topics, wire
from swarm.config import Scenario
from swarm.keys import Keys
from swarm.transport import Bus
from swarm.viewfeed import ViewFeed

GRAPH_LOG_PERIOD = 5.0
"""Simulated seconds between two graph snapshots in agent-<i>.mcap (they are large)."""
GRAPH_VIEW_PERIOD = 2.0
"""Wall seconds between two graphs sent to the live view (at most one per allocation)."""

def _vec3(v: Any) -> tuple[float, float, float]:
    x, y, z = (float(c) for c in v)
    return x, y, z


def status_record(status: wire.Status, **extra: Any) -> dict[str, Any]:
    """The ``/agent/status`` log record of a Status: its fields, the graph summary's flattened
    and map keys as strings (JSON), then ``extra`` (what only the log keeps)."""
    out: dict[str, Any] = {}
    for name, value in vars(status).items():  # the fields, in their order
        if isinstance(value, wire.GraphSummary):
            out |= vars(value)
        elif isinstance(value, dict):
            out[name] = {str(k): v for k, v in value.items()}
        else:
            out[name] = value
    return out | extra


class AgentNode:
    def __init__(
        self,
        scenario: Scenario,
        uav: int,
        out_dir: Path,
        stop: threading.Event,
        *,
        rejoin: bool = False,
    ) -> None:
        self.s = scenario
        self.uav = uav
        self.keys = Keys(scenario.run.id)
        self.stop = stop
        self._explorer: Explorer | None = None
        """Built at the first tick, from the box the world sends (wire.WorldInfo)."""
        self.rejoin = rejoin
        self.log = logs.McapLog(
            logs.instance_path(out_dir, f"agent-{uav}", rejoin),  # a restart keeps the old log
            flush_every=scenario.run.log_flush,
            metadata={"run": scenario.run.id, "uav": str(uav), "rejoin": str(rejoin)},
        )
        self.joined_k: int | None = None
        """The first tick this instance took part in (its knowledge epoch when > 0)."""
        self.cv = threading.Condition()
        """Guards the inbox: callbacks file under it, the main loop waits on it."""
        self.inbox = lockstep.AgentInbox(uav, scenario.run.id, realtime=scenario.run.realtime > 0)
        self.drops: Counter[str] = Counter()
        self._last_graph_log = -GRAPH_LOG_PERIOD
        self.bus = Bus(scenario.zenoh, self.keys, f"agent-{uav}")
        self.view = ViewFeed.on_bus(self.bus, self.keys.view_uav(uav))
        """The live view's share of this agent: its graph, while a viewer stands."""

    # ------------------------------------------------------------------ callbacks
    def _filed(self, file: Callable[[], None]) -> None:
        with self.cv:
            file()
            self.cv.notify_all()

    def _on_alive(self, role: str, _instance: str, alive: bool) -> None:
        if role == "world":
            self._filed(lambda: self.inbox.file_world_token(alive, time.monotonic()))

    # ------------------------------------------------------------------ main loop
    def run(self) -> str:
        k, inbox, filed = self.keys, self.inbox, self._filed
        self.bus.subscribe(k.tick(self.uav),
                           lambda _k, m: filed(lambda: inbox.file_agent_tick(m)),
                           expect=wire.AgentTick)
        self.bus.subscribe(k.rx(self.uav), lambda _k, m: filed(lambda: inbox.file_rx(m)),
                           expect=wire.Rx)
        self.bus.subscribe(k.world_info, lambda _k, m: filed(lambda: inbox.file_info(m)),
                           expect=wire.WorldInfo)
        self.bus.subscribe(k.stop, lambda _k, m: filed(lambda: inbox.file_stop(m.reason)),
                           expect=wire.Stop)
        self.bus.watch_alive(self._on_alive)
        self.bus.announce("agent", self.uav)
        try:
            while True:
                step = self._next()
                if step == lockstep.STOP:
                    break
                if step == lockstep.RESEND:
                    self._publish_answer()
                else:
                    self._step(step)
        finally:
            self._close()
        return self.inbox.stop_reason or "stopped"

    def _next(self) -> lockstep.TickInputs | Literal["resend", "stop"]:
        """What the inbox says to do next, once it says anything but "wait"."""
        with self.cv:
            while True:
                step = self.inbox.next(time.monotonic(), signalled=self.stop.is_set())
                if step is not None:
                    return step
                self.cv.wait(0.5)

    @property
    def done(self) -> int:
        """The last tick run or skipped."""
        return self.inbox.done

    @property
    def world_lost(self) -> bool:
        return self.inbox.stop_reason == lockstep.WORLD_GONE

    @property
    def explorer(self) -> Explorer:
        assert self._explorer is not None, "no tick run yet"
        return self._explorer

    def _build_explorer(self, info: wire.WorldInfo) -> Explorer:
        scenario, uav = self.s, self.uav
        box_min, box_max = np.asarray(info.box_min), np.asarray(info.box_max)
        params = ExplorerParams.build(scenario.agent, scenario.world, box_min, box_max)
        return Explorer(uav, params, seed=scenario.run.seed)

    def _join(self, tick: wire.Tick) -> None:
        """First tick taken part in: the Explorer is built (the inbox runs no tick before the
        world's box is here); a late instance (a rejoin) takes the tick as its epoch, so peers
        refill it from scratch instead of assuming it holds what an earlier instance held."""
        assert self.inbox.info is not None
        self._explorer = self._build_explorer(self.inbox.info)
        self.joined_k = tick.k
        if tick.k > 0:
            self.explorer.knowledge.start_epoch(tick.k)
            print(f"agent {self.uav}: joined at tick {tick.k} (t = {tick.t:.1f} s) with an "
                  f"empty map, epoch {tick.k}", file=sys.stderr, flush=True)

    def _step(self, inputs: lockstep.TickInputs) -> None:
        tick, pose, scan = inputs.tick, inputs.pose, inputs.scan
        if self.joined_k is None:
            self._join(tick)
        shares = []
        for msg in inputs.rx:
            try:
                shares.append(wire.decode(msg.payload, wire.Share))
            except wire.WireError:
                self.drops["bad_share"] += 1
        sensed = None if scan is None else (np.asarray(scan.origin), scan.ends, scan.hits)
        decision = self.explorer.tick(tick.k, tick.t, np.asarray(pose.position), sensed, shares,
                                      velocity=np.asarray(pose.velocity))
        with self.cv:
            self.inbox.answered(wire.Answer(k=tick.k, src=self.uav, path=decision.path,
                                            packets=decision.packets))
        self._publish_answer()
        if decision.allocated:
            self._report(tick, decision)

    def _publish_answer(self) -> None:
        """Tick ``done``'s Answer, to the world (its command) and netem (its packets) at once."""
        assert self.inbox.answer is not None
        self.bus.publish(self.keys.answer(self.uav), self.inbox.answer)

    # ------------------------------------------------------------------ status and logs
    def _report(self, tick: wire.Tick, d: Decision) -> None:
        status = self._status(tick, d)
        self.bus.publish(self.keys.status(self.uav), status)
        ex = self.explorer
        self.log.write(topics.AGENT_STATUS, tick.t, status_record(
            status, merged_batches=ex.merged_batches, bytes_sent=ex.knowledge.bytes_sent,
            target_ends=dict(ex.target_ends), path=np.asarray(d.path).round(3).tolist(),
            method=None if d.allocation is None else d.allocation.method))
        scene = None
        if tick.t - self._last_graph_log >= GRAPH_LOG_PERIOD:
            self._last_graph_log = tick.t
            scene = self._scene(tick.t, d)
            self.log.write(topics.agent_graph(self.uav), tick.t, scene,
                           schema_name=logs.SCENE_UPDATE)
        if self.view.due("graph", GRAPH_VIEW_PERIOD):
            self.view.send(topics.agent_graph(self.uav), tick.t,
                           scene or self._scene(tick.t, d), logs.SCENE_UPDATE)

    def _status(self, tick: wire.Tick, d: Decision) -> wire.Status:
        """What this allocation decided, for logs, metrics and viewers."""
        medoids: dict[int, tuple[float, float, float]] = {}
        sizes: dict[int, int] = {}
        if d.allocation is not None and d.extended is not None:
            for u, m in d.allocation.medoid.items():
                medoids[u] = _vec3(d.extended.position(m))
            sizes = dict(Counter(d.allocation.owner.values()))
        g = self.explorer.graph
        summary = wire.GraphSummary(
            nodes=len(g),
            edges=g.edge_count(),
            frontiers=len(g.nodes_of_kind("F")),
            extended=0 if d.extended is None else len(d.extended) - len(g),
        )
        goal = None if d.goal is None else _vec3(d.goal)
        return wire.Status(
            k=tick.k,
            t=tick.t,
            uav=self.uav,
            goal=goal,
            medoids=medoids,
            part_sizes=sizes,
            tau_ms=d.tau_ms,
            graph=summary,
            drops=self._drops(),
            allocated=True,
        )

    def _scene(self, t: float, d: Decision) -> dict:
        """The extended graph coloured by owner, medoids large, the path as a line, the target
        a cube."""
        graph = d.extended if d.extended is not None else self.explorer.graph
        owner = d.allocation.owner if d.allocation is not None else {}
        spheres = []
        for n in graph.nodes():
            rgb = logs.uav_rgb(owner[n]) if n in owner else (0.6, 0.6, 0.6)
            kind = graph.kind(n)
            size = 0.25 if kind == "H" else 0.45 if kind == "F" else 0.6
            alpha = 0.35 if graph.is_extension(n) else 1.0
            spheres.append(logs.sphere(graph.position(n), size, logs.color(*rgb, alpha)))
        if d.allocation is not None:
            for u, m in d.allocation.medoid.items():
                rgb = logs.uav_rgb(u)
                spheres.append(logs.sphere(graph.position(m), 1.0, logs.color(*rgb, 0.5)))
        edge_pts = []
        for a, b, _ in graph.edges():
            edge_pts += [graph.position(a), graph.position(b)]
        lines = [logs.line_list(edge_pts, logs.color(0.3, 0.3, 0.3, 0.6), 0.03)]
        path = np.asarray(d.path)
        if len(path) >= 2:
            seg = np.repeat(path, 2, axis=0)[1:-1]
            lines.append(logs.line_list(seg, logs.color(1, 0, 0), 0.08))
        cubes = [] if d.goal is None else [
            logs.cube(d.goal, (0.5, 0.5, 0.5), logs.color(*logs.uav_rgb(self.uav), 0.8))]
        return logs.scene_update(
            [logs.entity(f"uav{self.uav}/graph", t, spheres=spheres, lines=lines, cubes=cubes)]
        )

    def _drops(self) -> dict[str, int]:
        """Frames and messages refused, by reason: on arrival (the Bus), misaddressed (the
        inbox), or a payload that is not a Share."""
        return dict(self.inbox.drops + self.drops + Counter(self.bus.drop_counts()))

    def _close(self) -> None:
        ex = self._explorer
        taus = ex.taus if ex is not None else []
        self.log.write(
            topics.AGENT_SUMMARY,
            self.done * self.s.world.dt if self.done > 0 else 0.0,
            {
                "uav": self.uav,
                "ticks": self.done + 1,
                "allocations": len(taus),
                "tau_ms_mean": float(np.mean(taus)) if taus else None,
                "bytes_sent": ex.knowledge.bytes_sent if ex is not None else 0,
                "merged_batches": ex.merged_batches if ex is not None else 0,
                "islands_joined": ex.islands_joined if ex is not None else 0,
                "target_ends": dict(ex.target_ends) if ex is not None else {},
                "drops": self._drops(),
                "resent_answers": self.inbox.resent,
                "rx_copies": self.inbox.rx_copies,
                "stop_reason": self.inbox.stop_reason,
                "joined_k": self.joined_k,
                "epoch": ex.knowledge.epoch if ex is not None else 0,
                "wall_time": time.time(),
            },
        )
        self.log.close()
        self.bus.close()
