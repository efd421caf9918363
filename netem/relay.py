"""netem's lockstep relay: every agent's packets (its Answer's) to the agents in range, tick by
tick, logging all.

:class:`Relay` has no Zenoh in it (it is handed a publisher and a log), so one tick's decisions
depend only on that tick's inputs, whatever order Zenoh delivered them in: Answers are
processed in sorted ``src`` order, packets in order, destinations in sorted order.
:class:`netem.broker.Broker` wires it to a Zenoh :class:`~swarm.transport.Bus` and an MCAP file.

netem.mcap (JSON + JSON-schema channels; log time = simulated time):
- ``/netem/sent``: one record per packet an agent handed to its radio
  ``{t, k, src, dst, packet, bytes, n_dst}`` (dst -1 = broadcast, counted once): B_tot is the
  sum of these ``bytes`` per src.
- ``/netem/messages``: one record per message copy and destination ``{t, k, src, dst, bytes,
  delivered, reason, k_due, packet, dup}``; ``t``/``k`` are the send time and tick. A drop is
  logged at its send tick, a delivery when it is published (log time = due time). ``bytes``
  is the payload length. ``reason`` is "" when delivered, else ``out_of_range``, ``loss``,
  ``queue_full``, ``dst_lost`` (destination unknown, dead, or the sender itself), or
  ``in_flight`` (still queued or delayed when netem stopped).
- ``/netem/contacts``: per tick ``{t, k, pairs, partners, n_pairs}``.
- ``/netem/payloads``: each delivered payload once per (src, k, packet), base64, logged just
  before its first delivery, so ``swarm replay --publish`` can re-send the recorded traffic.
- ``/netem/stats``: running totals every ``run.log_flush`` simulated seconds.
- ``/netem/drops``: with each stats record, the frames refused on arrival by reason
  ``{t, k, final, drops}``; the last one, ``final: true``, is written at a normal end.
"""

from __future__ import annotations

import base64
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, Protocol

from netem import link as lm
from swarm import topics, wire
from swarm.config import Scenario

IN_FLIGHT = "in_flight"
"""Reason logged at shutdown for copies accepted by a link but not yet due."""

Publish = Callable[[int, wire.Rx], object]
"""``publish(dst, rx)``: put one delivery on ``net/rx/<dst>`` (what it returns is ignored)."""


class Log(Protocol):
    def write(self, topic: str, t: float, obj: dict[str, Any], schema_name: str = "",
              schema: dict[str, Any] | None = None) -> None: ...


def _obj(props: dict[str, Any], title: str) -> dict[str, Any]:
    return {"type": "object", "title": title, "properties": props, "required": list(props)}


_INT, _NUM, _STR, _BOOL = ({"type": "integer"}, {"type": "number"}, {"type": "string"},
                           {"type": "boolean"})
SCHEMAS: dict[str, dict[str, Any]] = {
    topics.NETEM_MESSAGES: _obj({"t": _NUM, "k": _INT, "src": _INT, "dst": _INT, "bytes": _INT,
                             "delivered": _BOOL, "reason": _STR, "k_due": _INT,
                             "packet": _INT, "dup": _BOOL}, "netem.Message"),
    topics.NETEM_SENT: _obj({"t": _NUM, "k": _INT, "src": _INT, "dst": _INT, "packet": _INT,
                         "bytes": _INT, "n_dst": _INT}, "netem.Sent"),
    topics.NETEM_CONTACTS: _obj({"t": _NUM, "k": _INT,
                             "pairs": {"type": "array", "items": {"type": "array",
                                                                  "items": _INT}},
                             "partners": {"type": "object", "additionalProperties": _INT},
                             "n_pairs": _INT}, "netem.Contacts"),
    topics.NETEM_PAYLOADS: _obj({"t": _NUM, "k": _INT, "src": _INT, "packet": _INT, "bytes": _INT,
                             "data": {"type": "string", "contentEncoding": "base64"}},
                            "netem.Payload"),
    topics.NETEM_STATS: _obj({"t": _NUM, "k": _INT,
                          "sent": _INT, "sent_bytes": _INT, "delivered": _INT,
                          "delivered_bytes": _INT, "rx_resent": _INT,
                          "dropped": {"type": "object", "additionalProperties": _INT},
                          "ignored": {"type": "object", "additionalProperties": _INT}},
                         "netem.Stats"),
    topics.NETEM_DROPS: _obj({"t": _NUM, "k": _INT, "final": _BOOL,
                          "drops": {"type": "object", "additionalProperties": _INT}},
                         "netem.Drops"),
}


@dataclass(frozen=True)
class Pending:
    """A copy on its way: everything needed to publish and log it when due."""

    k_sent: int
    t_sent: float
    src: int
    packet: int
    dst: int
    dup: bool
    payload: bytes

    def order(self) -> tuple[int, int, int, int, bool]:
        return (self.k_sent, self.src, self.packet, self.dst, self.dup)


class _Held:
    """A log that keeps its writes, to be written later."""

    def __init__(self) -> None:
        self.writes: list[tuple[tuple[Any, ...], dict[str, Any]]] = []

    def write(self, *args: Any, **kwargs: Any) -> None:
        self.writes.append((args, kwargs))


class Relay:
    """Lockstep relay: collects tick k's inputs, then decides, publishes and logs once."""

    def __init__(self, scenario: Scenario, model: lm.LinkModel, publish: Publish,
                 done: Callable[[wire.NetDone], object], log: Log) -> None:
        self.dt = scenario.world.dt
        self.stats_every = scenario.run.log_flush
        self.model = model
        self._publish, self._done, self._log = publish, done, log
        self.tick: wire.Tick | None = None
        self.done_k = -1
        self.last_done: wire.NetDone | None = None
        self.dead: set[int] = set()
        self.poses: dict[int, wire.Poses] = {}
        self.last_poses: wire.Poses | None = None
        self.txs: dict[int, dict[int, wire.Answer]] = {}
        self.pending: dict[int, list[Pending]] = {}
        self.logged_payloads: set[tuple[int, int, int]] = set()
        self.counts: Counter[str] = Counter()
        self.last_rx: list[tuple[int, wire.Rx]] = []
        """The Rx published at the end of tick ``done_k`` (due at ``done_k + 1``)."""
        self.dropped: Counter[str] = Counter()
        self.ignored: Counter[str] = Counter()
        self._next_stats = 0.0
        self.frame_drops: Callable[[], dict[str, int]] = dict
        """Frames refused before they reached the relay (the Bus's counts), for /netem/drops."""

    # ------------------------------------------------------------------ inputs
    def on_tick(self, tick: wire.Tick) -> None:
        if tick.k <= self.done_k:
            if tick.k == self.done_k and self.last_done is not None:
                self._done(self.last_done)  # the world re-sent the tick: it may have lost Done
            return
        if self.tick is not None and tick.k > self.tick.k:
            self.ignored["tick_forced"] += 1  # the world moved on (realtime): close what we have
            self.finish_tick()
        if tick.stop:  # the run ends at it: nobody answers it, and a Stop follows
            return
        if self.tick is None or tick.k > self.tick.k:
            self.tick = tick
        elif tick.k == self.done_k + 1:
            self._resend_rx()  # the world re-sent the tick: an agent may miss an Rx due now
        self.try_finish()

    def _resend_rx(self) -> None:
        for dst, rx in self.last_rx:
            self._publish(dst, rx)
        self.counts["rx_resent"] += len(self.last_rx)

    def on_poses(self, poses: wire.Poses) -> None:
        if poses.k > self.done_k:
            self.poses[poses.k] = poses
            self.try_finish()

    def on_tx(self, key_uav: int, tx: wire.Answer) -> None:
        if tx.src != key_uav:
            self.ignored["tx_wrong_src"] += 1
        elif tx.k <= self.done_k:
            self.ignored["tx_late"] += 1
        elif tx.src in self.txs.setdefault(tx.k, {}):
            self.ignored["tx_duplicate"] += 1
        else:
            self.txs[tx.k][tx.src] = tx
            self.try_finish()

    def on_alive(self, uav: int, alive: bool) -> None:
        (self.dead.discard if alive else self.dead.add)(uav)
        self.try_finish()

    # ------------------------------------------------------------------ one tick
    def live(self) -> list[int]:
        assert self.tick is not None
        poses = self.poses.get(self.tick.k)
        lost = {u.uav for u in poses.uavs if u.lost} if poses is not None else set()
        return sorted(a for a in self.tick.agents if a not in self.dead and a not in lost)

    def ready(self) -> bool:
        if self.tick is None or self.tick.k not in self.poses:
            return False
        have = self.txs.get(self.tick.k, {})
        return all(a in have for a in self.live())

    def try_finish(self) -> None:
        if self.ready():
            self.finish_tick()

    def finish_tick(self) -> None:
        """Apply the link model to tick k's packets, publish every Rx due at k+1, then
        NetDone{k}; only then log the tick (the world and the agents wait for NetDone and the
        Rx, nobody for the log), the same records in the same order."""
        log, held = self._log, _Held()
        self._log = held
        try:
            self._finish_tick()
        finally:
            self._log = log
            for args, kwargs in held.writes:
                log.write(*args, **kwargs)

    def _finish_tick(self) -> None:
        tick = self.tick
        assert tick is not None
        k, t = tick.k, tick.t
        poses = self.poses.get(k) or self.last_poses
        live = self.live()
        positions = {u.uav: u.position for u in (poses.uavs if poses else []) if u.uav in live}
        in_range = self._in_range(live, positions)
        pairs, partners = lm.contacts(in_range, live)
        self._log.write(topics.NETEM_CONTACTS, t, {
            "t": t, "k": k, "pairs": pairs, "partners": {str(u): n for u, n in partners.items()},
            "n_pairs": len(pairs)}, SCHEMAS[topics.NETEM_CONTACTS]["title"],
            SCHEMAS[topics.NETEM_CONTACTS])
        members = set(tick.agents)
        for src, tx in sorted(self.txs.get(k, {}).items()):
            if src not in members:
                self.ignored["tx_not_in_tick"] += 1
                continue
            for n, pkt in enumerate(tx.packets):
                self._route(k, t, src, n, pkt, live, in_range)
        self._stats(k, t)
        due = self._deliver(k, t + self.dt, set(live))
        self.last_done = wire.NetDone(k=k, due=due)
        self.done_k, self.tick = k, None
        if poses is not None:
            self.last_poses = poses
        for store in (self.poses, self.txs):
            for old in [kk for kk in store if kk <= k]:
                del store[old]
        self._done(self.last_done)

    def _in_range(self, live: list[int], positions: dict[int, Any]) -> dict[tuple[int, int], bool]:
        if self.model.gate.glob:
            return {(i, j): True for i in live for j in live if i != j}
        return self.model.gate.matrix(positions)

    def _route(self, k: int, t: float, src: int, n: int, pkt: wire.Packet, live: list[int],
               in_range: dict[tuple[int, int], bool]) -> None:
        nbytes = len(pkt.payload)
        dsts = [d for d in live if d != src] if pkt.dst == wire.BROADCAST else [pkt.dst]
        self._write_sent(t, k, src, pkt.dst, n, nbytes, len(dsts))
        for dst in dsts:
            if dst == src or dst not in live:
                self._write_drop(t, k, src, dst, n, nbytes, lm.DST_LOST, False)
            elif not in_range.get((src, dst), False):
                self._write_drop(t, k, src, dst, n, nbytes, lm.OUT_OF_RANGE, False)
            else:
                for fate in self.model.link(src, dst).send(k, nbytes):
                    if fate.delivered:
                        self.pending.setdefault(fate.k_due, []).append(
                            Pending(k, t, src, n, dst, fate.dup, pkt.payload))
                    else:
                        self._write_drop(t, k, src, dst, n, nbytes, fate.reason, fate.dup)

    def _deliver(self, k: int, t_due: float, live: set[int]) -> dict[int, int]:
        due = dict.fromkeys(sorted(live), 0)
        self.last_rx = []
        ready = [kd for kd in self.pending if kd <= k + 1]
        items = sorted((p for kd in ready for p in self.pending.pop(kd)), key=Pending.order)
        for p in items:
            nbytes = len(p.payload)
            if p.dst not in live:
                self._write_drop(t_due, p.k_sent, p.src, p.dst, p.packet, nbytes, lm.DST_LOST,
                                 p.dup, t_sent=p.t_sent)
                continue
            self._write_payload(t_due, p)
            rx = wire.Rx(k_sent=p.k_sent, k_due=k + 1, src=p.src, dst=p.dst, seq=due[p.dst],
                         payload=p.payload)
            self._publish(p.dst, rx)
            self.last_rx.append((p.dst, rx))
            due[p.dst] += 1
            self.counts["delivered"] += 1
            self.counts["delivered_bytes"] += nbytes
            self._write_message(t_due, p.t_sent, p.k_sent, p.src, p.dst, p.packet, nbytes, True,
                                "", k + 1, p.dup)
        self._prune_payloads()
        return due

    # ------------------------------------------------------------------ logging
    def _write_sent(self, t: float, k: int, src: int, dst: int, n: int, nbytes: int,
                    n_dst: int) -> None:
        self.counts["sent"] += 1
        self.counts["sent_bytes"] += nbytes
        self._log.write(topics.NETEM_SENT, t, {"t": t, "k": k, "src": src, "dst": dst, "packet": n,
                                           "bytes": nbytes, "n_dst": n_dst},
                        "netem.Sent", SCHEMAS[topics.NETEM_SENT])

    def _write_drop(self, t: float, k: int, src: int, dst: int, n: int, nbytes: int,
                    reason: str, dup: bool, t_sent: float | None = None) -> None:
        self.dropped[reason] += 1
        self._write_message(t, t if t_sent is None else t_sent, k, src, dst, n, nbytes, False,
                            reason, -1, dup)

    def _write_message(self, log_t: float, t: float, k: int, src: int, dst: int, n: int,
                       nbytes: int, delivered: bool, reason: str, k_due: int, dup: bool) -> None:
        self._log.write(topics.NETEM_MESSAGES, log_t, {
            "t": t, "k": k, "src": src, "dst": dst, "bytes": nbytes, "delivered": delivered,
            "reason": reason, "k_due": k_due, "packet": n, "dup": dup},
            "netem.Message", SCHEMAS[topics.NETEM_MESSAGES])

    def _write_payload(self, log_t: float, p: Pending) -> None:
        ref = (p.src, p.k_sent, p.packet)
        if ref in self.logged_payloads:
            return
        self.logged_payloads.add(ref)
        self._log.write(topics.NETEM_PAYLOADS, log_t, {
            "t": p.t_sent, "k": p.k_sent, "src": p.src, "packet": p.packet,
            "bytes": len(p.payload), "data": base64.b64encode(p.payload).decode("ascii")},
            "netem.Payload", SCHEMAS[topics.NETEM_PAYLOADS])

    def _prune_payloads(self) -> None:
        """Forget payload refs older than anything still pending (they cannot recur)."""
        if len(self.logged_payloads) < 4096:
            return
        oldest = min((p.k_sent for ps in self.pending.values() for p in ps), default=None)
        if oldest is None:
            self.logged_payloads.clear()
        else:
            self.logged_payloads = {r for r in self.logged_payloads if r[1] >= oldest}

    def _stats(self, k: int, t: float, force: bool = False) -> None:
        if not force and t < self._next_stats:
            return
        self._next_stats = t + self.stats_every
        self._log.write(topics.NETEM_STATS, t, {
            "t": t, "k": k, "sent": self.counts["sent"], "sent_bytes": self.counts["sent_bytes"],
            "delivered": self.counts["delivered"],
            "delivered_bytes": self.counts["delivered_bytes"],
            "rx_resent": self.counts["rx_resent"],
            "dropped": dict(self.dropped), "ignored": dict(self.ignored)},
            "netem.Stats", SCHEMAS[topics.NETEM_STATS])
        self._log.write(topics.NETEM_DROPS, t, {"t": t, "k": k, "final": force,
                                            "drops": self.frame_drops()},
                        "netem.Drops", SCHEMAS[topics.NETEM_DROPS])

    def close(self) -> None:
        """Log copies still on their way as ``in_flight`` (one record per copy, always), and
        the final totals."""
        k = max(self.done_k, 0)
        t = (k + 1) * self.dt
        for p in sorted((p for ps in self.pending.values() for p in ps), key=Pending.order):
            self._write_drop(t, p.k_sent, p.src, p.dst, p.packet, len(p.payload), IN_FLIGHT,
                             p.dup, t_sent=p.t_sent)
        self.pending.clear()
        self._stats(k, t, force=True)
