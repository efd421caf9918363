"""The link model: who hears whom, and what a directed link does to each message. Pure: no Zenoh.

Time is simulated and quantised in ticks of ``dt``: a message sent at tick ``k`` leaves at
``k * dt``; it may wait behind earlier messages in the link's rate limiter, is serialised at the
link rate, then travels ``delay`` (+ jitter), and is delivered at the first tick at or after its
arrival, and never before ``k + 1`` (lockstep: nothing sent at k is seen at k).

Semantics, in the spirit of tc-netem, per directed link (src, dst) that is in range:
1. loss: Bernoulli ``p``, or Gilbert-Elliott (netem's ``gemodel p r 1-h 1-k``: ``p`` good->bad,
   ``r`` bad->good, ``loss_bad`` = 1-h, ``loss_good`` = 1-k). As in netem, the loss of a message
   is drawn in the state the chain is in, then the chain steps.
2. duplication: a message that survived loss is sent twice with probability ``duplicate``; the
   copy goes through the rate limiter and gets its own delay, as a second packet would.
3. rate: ``rate_kbit`` > 0 makes the link a FIFO serialiser at that rate (a token bucket with a
   one-packet bucket, so no window ever carries more than the rate); a message whose bytes would
   push the unsent backlog past ``queue_bytes`` is tail-dropped (``queue_full``).
4. delay: ``delay`` + jitter, uniform on [-jitter, +jitter] or normal (sigma = jitter, cut at 3
   sigma), never below 0. A link keeps FIFO order (a radio link does not reorder), so a message
   never arrives before the one sent ahead of it on the same link.

Randomness: one ``numpy.random.Generator`` per directed link, seeded ``[seed, src, dst]``, so a
link's decisions depend only on the run seed and that link's own traffic.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Mapping
from dataclasses import dataclass

import numpy as np

from swarm import vecmath
from swarm.config import ConfigError, LinkProfile, NetemSettings

Position = tuple[float, float, float] | np.ndarray
LineOfSight = Callable[[Position, Position], bool]
"""``los(p_src, p_dst)``: True when nothing blocks the straight line between two positions."""

OUT_OF_RANGE = "out_of_range"
LOSS = "loss"
QUEUE_FULL = "queue_full"
DST_LOST = "dst_lost"
REASONS = (OUT_OF_RANGE, LOSS, QUEUE_FULL, DST_LOST)

_EPS = 1e-9  # float slack when turning a time into a tick index
_NORMAL_CUT = 3.0


@dataclass(frozen=True)
class Fate:
    """What happened to one copy of a message on one link."""

    delivered: bool
    reason: str = ""
    k_due: int = -1
    """Tick at which the copy is delivered (-1 when dropped)."""
    arrival: float = math.nan
    """Simulated arrival time in seconds (for tests and logs; delivery is at ``k_due``)."""
    start: float = math.nan
    """When the link began serialising the copy (rate-limited links; else the send time)."""
    finish: float = math.nan
    """When the last byte left the sender."""
    dup: bool = False


def due_tick(k_sent: int, arrival: float, dt: float) -> int:
    """First tick at or after ``arrival``, never before ``k_sent + 1``."""
    return max(k_sent + 1, math.ceil(arrival / dt - _EPS))


class LossModel:
    """Bernoulli or Gilbert-Elliott loss, drawn from the link's own generator."""

    def __init__(self, profile: LinkProfile, rng: np.random.Generator) -> None:
        self.kind = profile.loss
        self.p, self.r = profile.p, profile.r
        self.loss_good, self.loss_bad = profile.loss_good, profile.loss_bad
        self.bad = False
        self._rng = rng

    def lost(self) -> bool:
        if self.kind == "none":
            return False
        if self.kind == "bernoulli":
            return bool(self._rng.random() < self.p)
        lost = bool(self._rng.random() < (self.loss_bad if self.bad else self.loss_good))
        self.bad = bool(self._rng.random() < (1.0 - self.r if self.bad else self.p))
        return lost


class RateLimiter:
    """FIFO serialiser at ``rate_kbit`` with a byte-limited backlog and tail drop."""

    def __init__(self, rate_kbit: float, queue_bytes: int) -> None:
        self.bytes_per_s = rate_kbit * 1000.0 / 8.0
        self.queue_bytes = queue_bytes
        self.busy_until = 0.0

    @property
    def unlimited(self) -> bool:
        return self.bytes_per_s <= 0.0

    def backlog(self, t: float) -> float:
        """Bytes admitted but not yet serialised at time ``t``."""
        if self.unlimited:
            return 0.0
        return max(0.0, self.busy_until - t) * self.bytes_per_s

    def admit(self, t: float, nbytes: int) -> tuple[float, float] | None:
        """(start, finish) of serialising ``nbytes`` offered at ``t``, or None if tail-dropped."""
        if self.unlimited:
            return t, t
        if self.backlog(t) + nbytes > self.queue_bytes:
            return None
        start = max(t, self.busy_until)
        self.busy_until = start + nbytes / self.bytes_per_s
        return start, self.busy_until


class Link:
    """One directed link's impairments and state."""

    def __init__(self, profile: LinkProfile, rng: np.random.Generator, dt: float) -> None:
        self.profile = profile
        self.dt = dt
        self.loss = LossModel(profile, rng)
        self.rate = RateLimiter(profile.rate_kbit, profile.queue_bytes)
        self.last_arrival = 0.0
        self._rng = rng

    def send(self, k: int, nbytes: int) -> list[Fate]:
        """Fates of one message of ``nbytes`` sent at tick ``k`` (two when duplicated)."""
        if self.loss.lost():
            return [Fate(False, LOSS)]
        copies = 1
        if self.profile.duplicate > 0.0 and self._rng.random() < self.profile.duplicate:
            copies = 2
        return [self._transmit(k, nbytes, dup=i > 0) for i in range(copies)]

    def _transmit(self, k: int, nbytes: int, *, dup: bool) -> Fate:
        t = k * self.dt
        slot = self.rate.admit(t, nbytes)
        if slot is None:
            return Fate(False, QUEUE_FULL, dup=dup)
        start, finish = slot
        arrival = max(finish + self._delay(), self.last_arrival)
        self.last_arrival = arrival
        return Fate(True, "", due_tick(k, arrival, self.dt), arrival, start, finish, dup)

    def _delay(self) -> float:
        p = self.profile
        if p.jitter <= 0.0:
            return p.delay
        if p.jitter_dist == "normal":
            offset = float(np.clip(self._rng.normal(0.0, p.jitter),
                                   -_NORMAL_CUT * p.jitter, _NORMAL_CUT * p.jitter))
        else:
            offset = float(self._rng.uniform(-p.jitter, p.jitter))
        return max(0.0, p.delay + offset)


class RangeGate:
    """Loc: in range within ``r_c`` (and in line of sight when a callback is given); Glob: always.
    """

    def __init__(self, comm: str, r_c: float, los: LineOfSight | None = None) -> None:
        self.glob = comm == "glob"
        self.r_c = r_c
        self.los = los

    def in_range(self, p_src: Position, p_dst: Position) -> bool:
        if self.glob:
            return True
        d = np.asarray(p_src, dtype=float) - np.asarray(p_dst, dtype=float)
        if vecmath.norm(d) > self.r_c:  # the same on every CPU
            return False
        return self.los is None or bool(self.los(p_src, p_dst))

    def matrix(self, positions: Mapping[int, Position]) -> dict[tuple[int, int], bool]:
        """In-range flag of every ordered pair of distinct UAVs with a known position."""
        ids = sorted(positions)
        return {(i, j): self.in_range(positions[i], positions[j])
                for i in ids for j in ids if i != j}


def contacts(in_range: Mapping[tuple[int, int], bool], uavs: list[int],
             ) -> tuple[list[list[int]], dict[int, int]]:
    """Pairs i < j in range both ways, and each UAV's number of partners (for rho_conn)."""
    pairs = [[i, j] for n, i in enumerate(uavs) for j in uavs[n + 1:]
             if in_range.get((i, j), False) and in_range.get((j, i), False)]
    partners = {u: 0 for u in uavs}
    for i, j in pairs:
        partners[i] += 1
        partners[j] += 1
    return pairs, partners


class LinkModel:
    """Every directed link of a run, created on first use from the profile or its override.

    An override's profile replaces ``netem.profile`` for its directed link (it is not merged:
    fields it leaves out take LinkProfile's defaults), so a per-link table reads on its own.
    """

    def __init__(self, settings: NetemSettings, seed: int, dt: float,
                 los: LineOfSight | None = None) -> None:
        self.settings = settings
        self.seed = seed
        self.dt = dt
        if settings.line_of_sight and los is None:
            raise ConfigError("netem.line_of_sight",
                              "needs the world's walls (a los callback); none is loaded yet")
        self.gate = RangeGate(settings.comm, settings.r_c, los)
        self.overrides = check_overrides(settings)
        self._links: dict[tuple[int, int], Link] = {}

    def profile(self, src: int, dst: int) -> LinkProfile:
        return self.overrides.get((src, dst), self.settings.profile)

    def link(self, src: int, dst: int) -> Link:
        link = self._links.get((src, dst))
        if link is None:
            rng = np.random.default_rng([self.seed, src, dst])
            link = self._links[(src, dst)] = Link(self.profile(src, dst), rng, self.dt)
        return link


def check_overrides(settings: NetemSettings) -> dict[tuple[int, int], LinkProfile]:
    """Per-link profiles by (src, dst); a self link or a link given twice is a config error."""
    out: dict[tuple[int, int], LinkProfile] = {}
    for n, o in enumerate(settings.links):
        if o.src == o.dst:
            raise ConfigError(f"netem.links[{n}].dst", f"a link joins two UAVs, got {o.src} twice")
        if (o.src, o.dst) in out:
            raise ConfigError(f"netem.links[{n}]", f"link {o.src}->{o.dst} is given twice")
        out[(o.src, o.dst)] = o.profile
    return out
