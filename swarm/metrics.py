"""The paper's metrics (Section IV-A), from a run directory's logs alone.

T_tot: sim time when ground-truth coverage first reaches the goal (95%). The horizon of the
other metrics is T_tot, or the end of the run when the goal was not reached.
D_avg, D_std: mean and (population) standard deviation over UAVs of the distance flown until
the horizon. tau: mean wall time of one allocation, in seconds. rho_conn: mean over ticks up
to the horizon of the number of partners in range per UAV, divided by N-1. B_tot: megabits an
agent handed to its radio over the run, averaged over UAVs (a broadcast counts once: bytes
sent, not bytes delivered).

V_s,disc and V_c,disc (K-medoids only, None for Voronoi). At each allocation t_k of agent i
up to the horizon, with the window W_k = [t_k - w, t_k] (w = 10 s by default, clipped at 0):
- V_s^i(t_k) = tr Cov{x^i_i(t_j) : t_j in W_k}, x^i_i the medoid agent i computed for itself;
- V_c^i(t_k) = tr Cov{xbar^i(t_j) : t_j in W_k}, xbar^i(t_j) the mean over agents a of the
  medoid a holds for UAV i at t_j (a's latest allocation at or before t_j, if no older than
  w and naming UAV i);
with the sample covariance (ddof 1, so at least two samples; smaller windows are skipped).
c^i(t_k) = 1 when ``/netem/contacts`` gives UAV i at least one partner at some tick in W_k.
V_phi,disc^i = mean of V_phi^i(t_k) over the t_k with c^i(t_k) = 0; the run's V_phi,disc is
the mean over the UAVs that had such ticks (None if none did).

Motion: ``mean_speed`` = D_avg / T_tot (the horizon; paper Table III: 1.05-1.11 m/s),
``slow_share``: share of (UAV, tick) pairs up to the horizon with speed below SLOW_SPEED (how
much of the run the UAVs hovered). ``target_ends``: how the agents' targets ended (explored,
visited, infeasible, unseeable, safety net, no path, reassigned; agent.explorer.TARGET_ENDS),
summed over agents from each one's ``/agent/summary`` (its last ``/agent/status`` when it
was killed), and ``safety_net_share`` their share ended by the dwell safety net.

Overlap: share of the volume seen by the horizon that more than one UAV has seen
(``multi_seen_m3 / seen_m3`` of ``/world/coverage``; None for logs without the field).

Drops: frames each process refused, by reason, ``{process: {reason: count}}`` and their sum
``drops_total``: the world's last ``/world/drops``, netem's last ``/netem/drops``, each agent's
``/agent/summary`` (or its last ``/agent/status`` when it was killed); the launcher adds its own.

Interruption: a log ends normally with its footer and its end marker (world: the ``stop``
event; netem: the ``final`` ``/netem/drops``; agent: ``/agent/summary``). ``log_ends`` says
per file the last simulated time it holds and whether it has both; ``interrupted`` is true when
any log lacks them or is missing, and ``interrupted_t`` is the earliest end among those logs.
"""

from __future__ import annotations

import bisect
import math
import tomllib
from collections import defaultdict
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from swarm import topics
from swarm.logs import LogReader, Record, instance_paths

DEFAULT_WINDOW = 10.0
"""Seconds of the sliding window of V_s and V_c (paper: tau; our choice: 10 s)."""
SLOW_SPEED = 0.1
"""m/s below which a UAV counts as hovering (slow_share)."""
CURVE_STEP = 1.0
"""Seconds between two points of the stored coverage curve."""
_EPS = 1e-9


@dataclass
class LogSet:
    """Records of the run's logs, and which files were cut short or missing."""

    interrupted: list[str] = field(default_factory=list)
    interrupted_at: dict[str, dict[str, Any]] = field(default_factory=dict)
    missing: list[str] = field(default_factory=list)
    ends: dict[str, dict[str, Any]] = field(default_factory=dict)

    def read(self, path: Path, topics: list[str],
             ended: Callable[[list[Record]], bool] = lambda recs: True) -> list[Record]:
        """Every record of ``topics``; notes how the file ends (``ended``: has its marker)."""
        if not path.exists():
            self.missing.append(path.name)
            return []
        reader = LogReader(path)
        recs = list(reader.records(topics))
        self.ends[path.name] = {"last_t": reader.last_t, "footer": not reader.interrupted,
                                "end_marker": ended(recs)}
        if reader.interrupted:
            self.interrupted.append(path.name)
            self.interrupted_at[path.name] = {"last_t": reader.last_t, "error": reader.error}
        return recs

    def read_instances(self, run_dir: Path, stem: str, topics: list[str],
                       ended: Callable[[list[Record]], bool] = lambda recs: True,
                       ) -> list[Record]:
        """Records of every instance's log of ``stem`` (``stem.mcap``, then restarts'
        ``stem.<n>.mcap``), in time order; ``stem.mcap`` is noted missing if none exists."""
        paths = instance_paths(run_dir, stem) or [run_dir / f"{stem}.mcap"]
        recs = [r for p in paths for r in self.read(p, topics, ended)]
        return sorted(recs, key=lambda r: r.t) if len(paths) > 1 else recs

    def summary(self) -> dict[str, Any]:
        cut = {name: e for name, e in self.ends.items() if not (e["footer"] and e["end_marker"])}
        times = [e["last_t"] for e in cut.values() if e["last_t"] is not None]
        return {"interrupted": bool(cut or self.missing),
                "interrupted_t": min(times) if times else None,
                "log_ends": self.ends, "interrupted_logs": self.interrupted,
                "interrupted_at": self.interrupted_at, "missing_logs": self.missing}


def _has_event(event: str) -> Callable[[list[Record]], bool]:
    return lambda recs: any(r.topic == topics.WORLD_EVENTS and r.data.get("event") == event
                            for r in recs)


def _has_final(topic: str) -> Callable[[list[Record]], bool]:
    return lambda recs: any(r.topic == topic and r.data.get("final", True) for r in recs)


def _last_drops(recs: list[Record], *topics: str) -> dict[str, int]:
    """``drops`` of the last record of the first of ``topics`` that has one."""
    for topic in topics:
        found = [r for r in recs if r.topic == topic and "drops" in r.data]
        if found:
            return {str(k): int(v) for k, v in found[-1].data["drops"].items()}
    return {}


def add_drops(metrics: dict[str, Any], process: str, counts: dict[str, int]) -> None:
    """Put one process's drop counts into ``metrics`` and update ``drops_total``."""
    drops = metrics.setdefault("drops", {})
    drops[process] = {str(k): int(v) for k, v in counts.items() if v}
    metrics["drops_total"] = sum(sum(c.values()) for c in drops.values())


def compute(run_dir: str | Path, window: float = DEFAULT_WINDOW) -> dict[str, Any]:
    """All metrics of a run directory (config.toml and the MCAP logs), JSON-ready."""
    run_dir = Path(run_dir)
    cfg = tomllib.loads((run_dir / "config.toml").read_text())
    n = int(cfg["run"]["agents"])
    goal = float(cfg["run"]["goal"])
    method = cfg.get("agent", {}).get("method", "")
    logs = LogSet()

    world = logs.read(run_dir / "world.mcap", [topics.WORLD_COVERAGE, topics.WORLD_POSES,
                                               topics.WORLD_EVENTS, topics.WORLD_DROPS],
                      _has_event("stop"))
    coverage = [r for r in world if r.topic == topics.WORLD_COVERAGE]
    poses = [r for r in world if r.topic == topics.WORLD_POSES]
    events = [r for r in world if r.topic == topics.WORLD_EVENTS]
    t_tot = next((r.t for r in coverage if r.data["fraction"] >= goal), None)
    sim_time = max([r.t for r in coverage] + [r.t for r in poses], default=0.0)
    horizon = t_tot if t_tot is not None else sim_time

    net = logs.read_instances(run_dir, "netem",
                              [topics.NETEM_SENT, topics.NETEM_CONTACTS, topics.NETEM_DROPS],
                              _has_final(topics.NETEM_DROPS))
    contacts = [r for r in net if r.topic == topics.NETEM_CONTACTS]
    sent = [r for r in net if r.topic == topics.NETEM_SENT]
    agent_recs = {i: logs.read_instances(run_dir, f"agent-{i}",
                                         [topics.AGENT_STATUS, topics.AGENT_SUMMARY],
                                         _has_final(topics.AGENT_SUMMARY)) for i in range(n)}
    status = {i: [r for r in recs if r.topic == topics.AGENT_STATUS and r.data.get("allocated")]
              for i, recs in agent_recs.items()}

    out: dict[str, Any] = {"T_tot": t_tot}
    out |= distance_metrics(poses, n, horizon)
    out |= motion_metrics(poses, out["D_avg"], horizon)
    out |= target_end_metrics(agent_recs)
    taus = [r.data["tau_ms"] / 1000 for recs in status.values() for r in recs]
    out["tau"] = sum(taus) / len(taus) if taus else None
    out["rho_conn"] = connectivity_ratio(contacts, n, horizon)
    out |= bandwidth_metrics(sent, n)
    if method == "voronoi":
        out |= {"V_s_disc": None, "V_c_disc": None, "V_s_disc_uav": {}, "V_c_disc_uav": {}}
    else:
        out |= medoid_variance(status, contacts, n, horizon, window)
    out |= coverage_metrics(coverage, horizon)
    out |= {
        "collisions": sum(out["collisions_uav"].values()),
        "lost_uavs": lost_uavs(events),
        "rejoined_uavs": [{"uav": r.data["uav"], "t": r.t} for r in events
                          if r.data.get("event") == "rejoined"],
        "sim_time": sim_time,
        "goal": goal,
        "agents": n,
        "method": method,
        "window": window,
    }
    out |= logs.summary()
    add_drops(out, "world", _last_drops(world, topics.WORLD_DROPS))
    add_drops(out, "netem", _last_drops(net, topics.NETEM_DROPS))
    for i, recs in agent_recs.items():
        add_drops(out, f"agent-{i}", _last_drops(recs, topics.AGENT_SUMMARY, topics.AGENT_STATUS))
    return out


# --------------------------------------------------------------------------- motion


def distance_metrics(poses: list[Record], n: int, horizon: float) -> dict[str, Any]:
    """D_avg, D_std (population) of the odometer at the horizon; collisions per UAV."""
    distance: dict[int, float] = {}
    collisions: dict[int, int] = {}
    for r in poses:
        for u in r.data["uavs"]:
            if r.t <= horizon + _EPS:
                distance[u["uav"]] = u["distance"]
            collisions[u["uav"]] = max(collisions.get(u["uav"], 0), u["collisions"])
    dists = [distance.get(i, 0.0) for i in range(n)]
    d_avg = sum(dists) / n if n else 0.0
    d_std = math.sqrt(sum((d - d_avg) ** 2 for d in dists) / n) if n else 0.0
    return {"D_avg": d_avg, "D_std": d_std,
            "distance": {str(i): d for i, d in enumerate(dists)},
            "collisions_uav": {str(i): collisions.get(i, 0) for i in range(n)}}


def motion_metrics(poses: list[Record], d_avg: float, horizon: float) -> dict[str, Any]:
    """Mean speed D_avg / horizon and the share of slow (UAV, tick) samples up to it."""
    speeds = [math.hypot(*u["velocity"]) for r in poses if r.t <= horizon + _EPS
              for u in r.data["uavs"] if "velocity" in u and not u.get("lost")]
    slow = sum(v < SLOW_SPEED for v in speeds) / len(speeds) if speeds else None
    return {"mean_speed": d_avg / horizon if horizon > 0 else None, "slow_share": slow}


def target_end_metrics(agent_recs: dict[int, list[Record]]) -> dict[str, Any]:
    """How targets ended, summed over agents (each one's last record carrying the counts)."""
    ends: dict[str, int] = defaultdict(int)
    for recs in agent_recs.values():
        last = next((r for r in reversed(recs) if "target_ends" in r.data), None)
        for reason, count in (last.data["target_ends"] if last else {}).items():
            ends[reason] += int(count)
    total = sum(ends.values())
    return {"target_ends": dict(sorted(ends.items())),
            "safety_net_share": ends.get("safety net", 0) / total if total else None}


def lost_uavs(events: list[Record]) -> list[dict[str, Any]]:
    """The world's ``lost`` events: which UAV, when, and why."""
    return [{"uav": r.data["uav"], "t": r.t, "why": r.data.get("detail", "")}
            for r in events if r.data.get("event") == "lost"]


# --------------------------------------------------------------------------- communication


def connectivity_ratio(contacts: list[Record], n: int, horizon: float) -> float:
    """rho_conn: mean over ticks up to the horizon of partners per UAV over N-1."""
    if n < 2:
        return 0.0
    ratios = [sum(r.data["partners"].get(str(i), 0) for i in range(n)) / (n * (n - 1))
              for r in contacts if r.t <= horizon + _EPS]
    return sum(ratios) / len(ratios) if ratios else 0.0


def bandwidth_metrics(sent: list[Record], n: int) -> dict[str, Any]:
    """B_tot: megabits handed to the radio per UAV (a broadcast counts once)."""
    per: dict[int, int] = defaultdict(int)
    for r in sent:
        per[r.data["src"]] += r.data["bytes"]
    b_tot = sum(per.get(i, 0) for i in range(n)) * 8 / 1e6 / n if n else 0.0
    return {"B_tot": b_tot, "bytes_sent": {str(i): per.get(i, 0) for i in range(n)}}


class ContactIndex:
    """Answers "did UAV i have a partner at some tick of [a, b]?" by binary search."""

    def __init__(self, contacts: list[Record], n: int) -> None:
        self.times = [r.t for r in contacts]
        self._connected = {i: np.cumsum([r.data["partners"].get(str(i), 0) > 0
                                         for r in contacts]) for i in range(n)}

    def known(self, a: float, b: float) -> bool:
        lo, hi = self._span(a, b)
        return hi > lo

    def connected(self, uav: int, a: float, b: float) -> bool:
        lo, hi = self._span(a, b)
        if hi <= lo:
            return False
        c = self._connected[uav]
        return int(c[hi - 1] - (c[lo - 1] if lo > 0 else 0)) > 0

    def _span(self, a: float, b: float) -> tuple[int, int]:
        return (bisect.bisect_left(self.times, a - _EPS),
                bisect.bisect_right(self.times, b + _EPS))


# --------------------------------------------------------------------------- medoids


def trace_cov(points: np.ndarray) -> float | None:
    """tr Cov of (m, 3) samples with ddof 1 (the sum of per-axis variances); None if m < 2."""
    if len(points) < 2:
        return None
    return float(np.var(points, axis=0, ddof=1).sum())


def own_medoids(status: dict[int, list[Record]], uav: int, horizon: float,
                ) -> list[tuple[float, np.ndarray]]:
    """(t, x^i_i(t)): the medoid agent ``uav`` computed for itself, up to the horizon."""
    return [(r.t, np.asarray(r.data["medoids"][str(uav)], dtype=float))
            for r in status.get(uav, []) if r.t <= horizon + _EPS
            and str(uav) in r.data.get("medoids", {})]


def mean_estimates(status: dict[int, list[Record]], uav: int, times: list[float],
                   window: float) -> list[tuple[float, np.ndarray]]:
    """(t, xbar^i(t)) at ``times``: the mean over agents of their latest estimate of UAV i's
    medoid (at or before t, no older than the window); times with no estimate are left out."""
    per_agent = []
    for recs in status.values():
        kept = [(r.t, r.data["medoids"][str(uav)]) for r in recs
                if str(uav) in r.data.get("medoids", {})]
        per_agent.append(([t for t, _ in kept], [x for _, x in kept]))
    out = []
    for t in times:
        picks = []
        for ts, xs in per_agent:
            j = bisect.bisect_right(ts, t + _EPS) - 1
            if j >= 0 and ts[j] >= t - window - _EPS:
                picks.append(xs[j])
        if picks:
            out.append((t, np.mean(np.asarray(picks, dtype=float), axis=0)))
    return out


def windowed_disc_mean(series: list[tuple[float, np.ndarray]], uav: int,
                       contacts: ContactIndex, window: float) -> float | None:
    """Mean of tr Cov over each sample's window [t - w, t], over the disconnected samples."""
    times = [t for t, _ in series]
    pts = np.asarray([x for _, x in series], dtype=float).reshape(-1, 3)
    values = []
    for k, t in enumerate(times):
        a = max(0.0, t - window)
        if not contacts.known(a, t) or contacts.connected(uav, a, t):
            continue
        lo = bisect.bisect_left(times, a - _EPS)
        v = trace_cov(pts[lo:k + 1])
        if v is not None:
            values.append(v)
    return sum(values) / len(values) if values else None


def medoid_variance(status: dict[int, list[Record]], contacts: list[Record], n: int,
                    horizon: float, window: float) -> dict[str, Any]:
    """V_s,disc and V_c,disc per UAV and for the run (the mean over UAVs that have one)."""
    index = ContactIndex(contacts, n)
    v_s: dict[str, float | None] = {}
    v_c: dict[str, float | None] = {}
    for i in range(n):
        own = own_medoids(status, i, horizon)
        v_s[str(i)] = windowed_disc_mean(own, i, index, window)
        mean = mean_estimates(status, i, [t for t, _ in own], window)
        v_c[str(i)] = windowed_disc_mean(mean, i, index, window)
    return {"V_s_disc": _mean_defined(v_s.values()), "V_c_disc": _mean_defined(v_c.values()),
            "V_s_disc_uav": v_s, "V_c_disc_uav": v_c}


def _mean_defined(values: Any) -> float | None:
    vals = [v for v in values if v is not None]
    return sum(vals) / len(vals) if vals else None


# --------------------------------------------------------------------------- coverage


def coverage_metrics(coverage: list[Record], horizon: float) -> dict[str, Any]:
    """Final coverage, the curve sampled every CURVE_STEP s, and the overlap at the horizon."""
    curve: list[list[float]] = []
    for r in coverage:
        if not curve or r.t >= curve[-1][0] + CURVE_STEP - _EPS:
            curve.append([r.t, r.data["fraction"]])
    if coverage and curve[-1][0] < coverage[-1].t:
        curve.append([coverage[-1].t, coverage[-1].data["fraction"]])
    at = [r for r in coverage if r.t <= horizon + _EPS]
    overlap = None
    if at and "multi_seen_m3" in at[-1].data:
        seen = at[-1].data["seen_m3"]
        overlap = at[-1].data["multi_seen_m3"] / seen if seen > 0 else 0.0
    return {"coverage_final": max((r.data["fraction"] for r in coverage), default=0.0),
            "coverage_curve": curve, "overlap": overlap}
