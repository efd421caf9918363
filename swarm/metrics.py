"""The paper's metrics (Section IV-A), from a run directory's logs alone.

T_tot: sim time when ground-truth coverage first reaches the goal (95%). D_avg, D_std: mean
and (population) standard deviation over UAVs of the distance flown until T_tot (until the
end when the goal was not reached). tau: mean wall time of one allocation, in seconds.
rho_conn: mean over ticks up to T_tot of the number of partners in range per UAV, divided by
N-1. B_tot: megabits an agent handed to its radio over the run, averaged over UAVs (a
broadcast counts once: bytes sent, not bytes delivered).
"""

from __future__ import annotations

import math
import tomllib
from collections import defaultdict
from pathlib import Path
from typing import Any

from swarm.logs import LogReader


def _records(path: Path, topics: list[str]) -> tuple[list, bool]:
    if not path.exists():
        return [], False
    reader = LogReader(path)
    recs = list(reader.records(topics))
    return recs, reader.interrupted


def compute(run_dir: str | Path) -> dict[str, Any]:
    run_dir = Path(run_dir)
    cfg = tomllib.loads((run_dir / "config.toml").read_text())
    n = int(cfg["run"]["agents"])
    goal = float(cfg["run"]["goal"])
    interrupted: list[str] = []

    world, cut = _records(run_dir / "world.mcap", ["/world/coverage", "/world/poses"])
    if cut:
        interrupted.append("world.mcap")
    coverage = [(r.t, r.data["fraction"]) for r in world if r.topic == "/world/coverage"]
    poses = [r for r in world if r.topic == "/world/poses"]
    t_tot = next((t for t, f in coverage if f >= goal), None)
    sim_time = max([t for t, _ in coverage] + [r.t for r in poses], default=0.0)
    horizon = t_tot if t_tot is not None else sim_time

    distance: dict[int, float] = {}
    collisions: dict[int, int] = {}
    for r in poses:
        for u in r.data["uavs"]:
            if r.t <= horizon + 1e-9:
                distance[u["uav"]] = u["distance"]
            collisions[u["uav"]] = max(collisions.get(u["uav"], 0), u["collisions"])
    dists = [distance.get(i, 0.0) for i in range(n)]
    d_avg = sum(dists) / n if n else 0.0
    d_std = math.sqrt(sum((d - d_avg) ** 2 for d in dists) / n) if n else 0.0

    net, cut = _records(run_dir / "netem.mcap", ["/netem/sent", "/netem/contacts"])
    if cut:
        interrupted.append("netem.mcap")
    sent: dict[int, int] = defaultdict(int)
    partner_ratios: list[float] = []
    for r in net:
        if r.topic == "/netem/sent":
            sent[r.data["src"]] += r.data["bytes"]
        elif r.t <= horizon + 1e-9 and n > 1:
            partners = r.data["partners"]
            partner_ratios.append(
                sum(partners.get(str(i), 0) for i in range(n)) / (n * (n - 1)))
    b_tot = sum(sent.get(i, 0) for i in range(n)) * 8 / 1e6 / n if n else 0.0

    taus: list[float] = []
    for i in range(n):
        recs, cut = _records(run_dir / f"agent-{i}.mcap", ["/agent/status"])
        if cut:
            interrupted.append(f"agent-{i}.mcap")
        taus += [r.data["tau_ms"] / 1000 for r in recs if r.data.get("allocated")]

    return {
        "T_tot": t_tot,
        "D_avg": d_avg,
        "D_std": d_std,
        "distance": {str(i): d for i, d in enumerate(dists)},
        "tau": sum(taus) / len(taus) if taus else None,
        "rho_conn": sum(partner_ratios) / len(partner_ratios) if partner_ratios else 0.0,
        "B_tot": b_tot,
        "bytes_sent": {str(i): sent.get(i, 0) for i in range(n)},
        "collisions": sum(collisions.values()),
        "coverage_final": max((f for _, f in coverage), default=0.0),
        "sim_time": sim_time,
        "goal": goal,
        "agents": n,
        "interrupted_logs": interrupted,
    }
