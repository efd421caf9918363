"""The lockstep rules of docs/PROTOCOL.md as pure state machines, with no Zenoh in them.

The Zenoh shells (agent/node.py, worldsim/server.py, netem/broker.py) only move bytes: they
file what arrives here and act on what is decided here. Wall-clock time comes in as ``now``
(seconds of ``time.monotonic()``), so every rule is testable without sleeping
(tests/unit/swarm/test_lockstep.py). netem's machine is :class:`netem.relay.Relay`.

- :class:`AgentInbox`: what an agent has for each tick, and what it runs next.
- :class:`WorldGate`: what the world's tick waits for, re-sends, and who is lost or rejoins.
- :class:`WorldWatch`: the world's liveliness as agents and netem see it.
- :class:`Arrived` and :class:`Token`: the events the shells put on their queues.
"""

from __future__ import annotations

from collections import Counter, defaultdict
from dataclasses import dataclass, field
from typing import Any, Literal

import numpy as np

from swarm import wire
from swarm.config import RunSettings

WORLD_GONE_GRACE = 2.0
"""Wall seconds a process waits for the world's Stop after the world's liveliness token went
before it calls the world lost: Stop and token travel apart, so a world that ended normally
may vanish first."""
RESEND_AFTER = 2.0
"""Wall seconds without any message after which the world publishes its tick again."""
WAIT_NOTICE_EVERY = 5.0
"""Wall seconds between two "still waiting for netem" notices while the world is paused."""


# ---------------------------------------------------------------------- events


@dataclass(frozen=True)
class Arrived:
    """A wire message that arrived on ``key``."""

    key: str
    msg: Any


@dataclass(frozen=True)
class Token:
    """The liveliness token of ``role``/``instance`` appeared (``alive``) or went."""

    role: str
    instance: str
    alive: bool


Event = Arrived | Token


# ---------------------------------------------------------------------- the world's token


class WorldWatch:
    """The world is lost once its token has been gone for WORLD_GONE_GRACE (a Stop that
    arrives meanwhile means it ended normally; the caller checks that first)."""

    def __init__(self) -> None:
        self.seen = False
        self.gone_at: float | None = None

    def on_token(self, alive: bool, now: float) -> None:
        if alive:
            self.seen, self.gone_at = True, None
        elif self.seen:
            self.gone_at = now

    def lost(self, now: float) -> bool:
        return self.gone_at is not None and now - self.gone_at > WORLD_GONE_GRACE


# ---------------------------------------------------------------------- the agent


WORLD_GONE = "the world process is gone"
"""Stop reason when the world's liveliness token goes before a Stop arrived."""
RESEND: Literal["resend"] = "resend"
"""Answer the last answered tick again: the world re-sent it, so the answer may be lost."""
STOP: Literal["stop"] = "stop"
"""Stop: a Stop arrived, the world is lost, or the process was signalled."""


@dataclass(frozen=True)
class TickInputs:
    """Everything due at one tick, in an order that does not depend on arrival."""

    tick: wire.Tick
    pose: wire.UavState
    scan: wire.Scan | None
    rx: list[wire.Rx]
    """Sorted by (k_sent, src, payload)."""


Next = TickInputs | Literal["resend", "stop"] | None
"""What :meth:`AgentInbox.next` says: run a tick, answer again, stop, or (None) wait."""


class AgentInbox:
    """One agent's messages filed by tick; a tick is ready when its Tick, this UAV's pose,
    its scan (when sensed) and, in lockstep, ``expect[uav]`` deliveries are all here, and the
    world's WorldInfo (needed to build the agent's Explorer) has come.

    A delivery is kept once per ``(k_due, seq)``; copies netem re-sends are counted
    (``rx_copies``) and dropped. In realtime mode a tick does not wait for deliveries and a
    late one joins the next tick; in lockstep one due at a tick already run is a copy.
    """

    def __init__(self, uav: int, run: str, *, realtime: bool = False) -> None:
        self.uav, self.run, self.realtime = uav, run, realtime
        self.ticks: dict[int, wire.Tick] = {}
        self.scans: dict[int, wire.Scan] = {}
        self.poses: dict[int, wire.UavState] = {}
        self.rx: dict[int, dict[tuple[int, int], wire.Rx]] = defaultdict(dict)
        """Deliveries by the tick that takes them, keyed by (k_due, seq)."""
        self.done = -1
        """The last tick run or skipped."""
        self.answer: wire.Answer | None = None
        """What this agent published for the last tick it ran, kept to publish again."""
        self.resend_due = False
        self.resent = 0
        """Answers published again for a re-sent tick."""
        self.rx_copies = 0
        self.drops: Counter[str] = Counter()
        self.stop_reason: str | None = None
        self.world = WorldWatch()
        self.info: wire.WorldInfo | None = None
        """The world's box: no tick is run before it is here."""

    # filing (the shell calls these from Zenoh's threads, under its lock)
    def file_agent_tick(self, msg: wire.AgentTick) -> None:
        """The world's one message of a tick: the tick, this UAV's pose, its scan."""
        self.file_tick(msg.tick)
        if msg.pose is not None:
            self.file_pose(msg.tick.k, msg.pose)
        if msg.scan is not None:
            self.file_scan(msg.scan)

    def file_tick(self, tick: wire.Tick) -> None:
        if tick.run != self.run:
            return
        if tick.stop:  # the run ends at it, a Stop follows: it is nobody's to answer
            return
        if tick.k > self.done:
            self.ticks[tick.k] = tick
        elif self.answer is not None and tick.k == self.answer.k:
            self.resend_due = True  # the world re-sent a tick we answered: ours may be lost

    def file_scan(self, scan: wire.Scan) -> None:
        if scan.uav == self.uav and scan.k > self.done:
            self.scans[scan.k] = scan

    def file_pose(self, k: int, pose: wire.UavState) -> None:
        if pose.uav == self.uav and k > self.done:
            self.poses[k] = pose

    def file_rx(self, rx: wire.Rx) -> None:
        if rx.dst != self.uav:
            self.drops["misaddressed"] += 1
            return
        if not self.realtime and rx.k_due <= self.done:
            self.rx_copies += 1  # netem re-sent what this agent already had
            return
        taken_at = self.rx[max(rx.k_due, self.done + 1)]  # a late one joins the next tick
        if (rx.k_due, rx.seq) in taken_at:
            self.rx_copies += 1
            return
        taken_at[(rx.k_due, rx.seq)] = rx

    def file_info(self, info: wire.WorldInfo) -> None:
        if self.info is None:  # the box of a run never changes: the first copy will do
            self.info = info

    def file_stop(self, reason: str) -> None:
        self.stop_reason = reason

    def file_world_token(self, alive: bool, now: float) -> None:
        self.world.on_token(alive, now)

    # deciding (the main loop)
    def next(self, now: float, *, signalled: bool = False) -> Next:
        """The next tick to run (its inputs taken out), RESEND, STOP, or None to wait."""
        if self.stop_reason is None and self.world.lost(now):
            self.stop_reason = WORLD_GONE
        if self.stop_reason is not None or signalled:
            self.stop_reason = self.stop_reason or "signal"
            return STOP
        if self.info is None:
            return None
        tick = self._ready()
        if tick is not None:
            return self._take(tick)
        if self.resend_due:
            self.resend_due = False
            self.resent += 1
            return RESEND
        return None

    def answered(self, answer: wire.Answer) -> None:
        """Keep tick ``answer.k``'s answer, to publish again if the world re-sends that tick."""
        self.answer = answer

    def _ready(self) -> wire.Tick | None:
        """The oldest tick after ``done`` whose inputs are all here."""
        while True:
            later = [k for k in self.ticks if k > self.done]
            if not later:
                return None
            tick = self.ticks[min(later)]
            if self.uav in tick.agents:
                break
            self.done = tick.k  # not taking part (lost, or not yet joined): nothing to send
        if tick.k not in self.poses:
            return None
        if self.uav in tick.sensed and tick.k not in self.scans:
            return None
        due = tick.expect.get(self.uav, 0)
        if not self.realtime and len(self.rx.get(tick.k, ())) < due:
            return None
        return tick

    def _take(self, tick: wire.Tick) -> TickInputs:
        k = tick.k
        pose = self.poses.pop(k)
        scan = self.scans.pop(k, None)
        rx = list(self.rx.pop(k, {}).values())
        self.done, self.resend_due = k, False
        for store in (self.ticks, self.poses, self.scans, self.rx):
            for old in [kk for kk in store if kk <= k]:
                del store[old]
        rx.sort(key=lambda m: (m.k_sent, m.src, m.payload))  # arrival order must not matter
        return TickInputs(tick, pose, scan, rx)


# ---------------------------------------------------------------------- the world


@dataclass(frozen=True)
class Lose:
    """Take ``uav`` out of the run (its UAV holds position), because ``why``."""

    uav: int
    why: str


@dataclass(frozen=True)
class Rejoin:
    """``uav``'s agent is back (a new token): it takes part from the next tick on."""

    uav: int


@dataclass(frozen=True)
class Skip:
    """Realtime: ``uav``'s command missed the deadline; its UAV keeps its last command."""

    uav: int


@dataclass(frozen=True)
class Resend:
    """Publish the world's WorldInfo and the current tick's messages again."""


@dataclass(frozen=True)
class Inform:
    """Publish the world's WorldInfo: an agent came up (it waits for it before its first
    tick), at the start, late, or rejoining."""


@dataclass(frozen=True)
class Republish:
    """Publish the current tick anew: a UAV was lost in it as hung, and netem, which cannot
    know that, still waits for its Tx; the new Poses mark the UAV lost, so netem goes on."""


@dataclass(frozen=True)
class NetemEvent:
    """netem's state changed: ``event`` is netem_lost, netem_back or netem_timeout."""

    event: str
    detail: str


@dataclass(frozen=True)
class NetemNotice:
    """Still paused for netem, ``left`` wall seconds before run.netem_timeout."""

    left: float


Decision = Lose | Rejoin | Skip | Resend | Inform | Republish | NetemEvent | NetemNotice
NetemState = Literal["live", "waiting", "gone", "off"]


@dataclass
class TickWait:
    """What tick ``k`` still waits for."""

    k: int
    pending: set[int]
    need_done: bool
    """Whether NetDone{k} is awaited: netem was live when the tick began, and has not been
    lost or restarted since (a restarted netem never saw this tick's Tx)."""
    asked_at: float
    """When the tick began: nobody can answer it before."""
    quiet_since: float
    cmds: dict[int, np.ndarray] = field(default_factory=dict)
    done: wire.NetDone | None = None


class WorldGate:
    """The world's side of a tick: every live agent's Cmd and netem's NetDone, re-sends after
    RESEND_AFTER of quiet, and who is lost (token gone; lockstep: hung; realtime: silent past
    the deadline) or rejoins. Decisions are recorded in order; :meth:`take` hands them over.
    """

    def __init__(self, run: RunSettings, *, netem: bool = True) -> None:
        self.run = run
        self.with_netem = netem
        self.alive: set[tuple[str, str]] = set()
        self.started = False
        self.agents: list[int] = []
        """The live UAVs: those the next tick waits for."""
        self.netem: NetemState = "live" if netem else "off"
        """live | waiting (lost; lockstep pauses until it is back or netem_timeout) | gone
        (carrying on without deliveries until its token is back) | off (--no-netem)."""
        self.netem_wait_until = 0.0
        self.next_wait_notice = 0.0
        self.last_heard: dict[int, float] = {}
        self.wait: TickWait | None = None
        self.decisions: list[Decision] = []

    def take(self) -> list[Decision]:
        out, self.decisions = self.decisions, []
        return out

    # start
    def wanted(self) -> set[tuple[str, str]]:
        want = {("agent", str(i)) for i in range(self.run.agents)}
        return want | {("netem", "0")} if self.with_netem else want

    def missing(self) -> list[str]:
        """Who is not alive yet, as role/instance names."""
        return sorted(f"{r}/{i}" for r, i in self.wanted() - self.alive)

    def start(self, now: float) -> None:
        """Everyone is alive: every agent takes part, heard of now."""
        self.agents = list(range(self.run.agents))
        self.last_heard = {i: now for i in self.agents}
        self.started = True

    # one tick
    def begin(self, k: int, now: float) -> TickWait:
        self.wait = TickWait(k, set(self.agents), self.netem == "live", asked_at=now,
                             quiet_since=now)
        return self.wait

    def waiting(self, now: float) -> bool:
        """Whether tick k still waits: for a Cmd, for NetDone, or paused for a lost netem."""
        w = self.wait
        assert w is not None
        return bool(w.pending) or (w.need_done and w.done is None) or self._netem_paused(now)

    def heard(self, now: float) -> None:
        """Something arrived: the re-send timer starts again."""
        assert self.wait is not None
        self.wait.quiet_since = now

    def quiet(self, now: float) -> None:
        """Nothing arrived: re-send once RESEND_AFTER has passed in silence."""
        assert self.wait is not None
        if now - self.wait.quiet_since > RESEND_AFTER:
            self.decisions.append(Resend())
            self.wait.quiet_since = now

    def lose_hung(self, now: float) -> None:
        """Lockstep: an agent alive on Zenoh that has left this tick unanswered for
        run.hung_timeout is lost. The clock starts when the tick began (or at the agent's last
        command, if later), not at its last command: the time a survivor spent waiting for
        the world, which waited for a hung peer, is not the survivor's silence."""
        w = self.wait
        assert w is not None
        lost = False
        for uav in sorted(w.pending):
            silent_since = max(w.asked_at, self.last_heard.get(uav, w.asked_at))
            if now - silent_since > self.run.hung_timeout:
                self._lose(uav, f"no command for more than run.hung_timeout = "
                                f"{self.run.hung_timeout:g} s (hung)")
                w.pending.discard(uav)
                lost = True
        if lost and w.need_done and w.done is None:
            self.decisions.append(Republish())

    def past_deadline(self, now: float) -> None:
        """Realtime: the tick ends without who has not answered (lost if silent too long)."""
        assert self.wait is not None
        for uav in sorted(self.wait.pending):
            if now - self.last_heard.get(uav, now) > self.run.liveness_timeout:
                self._lose(uav, f"silent for more than {self.run.liveness_timeout:g} s")
            else:
                self.decisions.append(Skip(uav))

    # arrivals
    def on_cmd(self, uav: int, k: int, path: np.ndarray, now: float) -> None:
        """A valid command of ``uav`` for tick ``k`` (the shell checked it)."""
        self.last_heard[uav] = now
        w = self.wait
        if w is not None and k == w.k and uav in w.pending:
            w.pending.discard(uav)
            w.cmds[uav] = path

    def on_done(self, done: wire.NetDone) -> None:
        if self.wait is not None and done.k == self.wait.k:
            self.wait.done = done

    def on_token(self, role: str, inst: str, up: bool, now: float) -> None:
        (self.alive.add if up else self.alive.discard)((role, inst))
        agent = role == "agent" and inst.isdigit() and int(inst) < self.run.agents
        if agent and up:
            self.decisions.append(Inform())
        if not self.started:
            return
        if role == "netem" and inst == "0":
            self._on_netem(up, now)
        elif agent:
            uav = int(inst)
            if up:
                self._rejoin(uav, now)
            else:
                self._lose(uav, "liveliness token gone")
                if self.wait is not None:
                    self.wait.pending.discard(uav)

    # rules
    def _netem_paused(self, now: float) -> bool:
        """Lockstep with netem lost: wait for it (saying so now and then) until netem_timeout."""
        if self.netem != "waiting":
            return False
        if now >= self.netem_wait_until:
            self.netem = "gone"
            self.decisions.append(NetemEvent("netem_timeout", f"netem not back within "
                                             f"run.netem_timeout = {self.run.netem_timeout:g} "
                                             f"s: carrying on without deliveries"))
            return False
        if now >= self.next_wait_notice:
            self.next_wait_notice = now + WAIT_NOTICE_EVERY
            self.decisions.append(NetemNotice(self.netem_wait_until - now))
        return True

    def _on_netem(self, up: bool, now: float) -> None:
        """netem lost: lockstep pauses (up to run.netem_timeout), realtime carries on without
        deliveries; netem back: it relays again from the next tick (it never saw this one's Tx).
        """
        if self.netem == "off":
            return
        if self.wait is not None:
            self.wait.need_done = self.wait.need_done and up and self.netem == "live"
        if not up and self.netem == "live":
            timeout = self.run.netem_timeout
            if self.run.realtime > 0 or timeout <= 0:
                self.netem = "gone"
                self.decisions.append(NetemEvent("netem_lost", "netem's liveliness token is "
                                                 "gone: carrying on without deliveries"))
            else:
                self.netem = "waiting"
                self.netem_wait_until = now + timeout
                self.next_wait_notice = now + WAIT_NOTICE_EVERY
                self.decisions.append(NetemEvent("netem_lost", f"netem's liveliness token is "
                                                 f"gone: waiting up to {timeout:g} s for it "
                                                 f"to come back"))
        elif up and self.netem in ("waiting", "gone"):
            self.netem = "live"
            self.decisions.append(NetemEvent("netem_back", "netem is back: relaying from the "
                                             "next tick"))

    def _rejoin(self, uav: int, now: float) -> None:
        if uav in self.agents:
            return
        self.agents = sorted([*self.agents, uav])
        self.last_heard[uav] = now
        self.decisions.append(Rejoin(uav))

    def _lose(self, uav: int, why: str) -> None:
        if uav not in self.agents:
            return
        self.agents.remove(uav)
        self.decisions.append(Lose(uav, why))
