"""Lossy and slow links end to end: runs complete, and netem really applied the impairments.

Lockstep must never wait for a delivery that was dropped: netem tells each tick how many Rx
are due per agent (NetDone), so a lost or still-queued message is simply not awaited. One
default-suite run of three UAVs puts a different impairment on each directed link (Bernoulli
50% and 90%, Gilbert-Elliott bursts both ways, 64 kbit/s both ways); the slow variants put one
impairment on every link of a two-UAV run.
"""

from __future__ import annotations

import json
import math
import subprocess
import sys
import time
from collections import defaultdict
from pathlib import Path

import pytest

from swarm.logs import LogReader
from tests.paths import ROOT, SCENARIOS

MAX_TIME = 60.0
WALL_BOUND = 120.0
DT = 0.1
RATE = 64.0  # kbit/s
GE = 'loss = "gemodel"\np = 0.1\nr = 0.1\nloss_bad = 1.0\nloss_good = 0.0\n'
"""Gilbert-Elliott: half the time in the bad state, bad spells of 10 messages on average."""
BERNOULLI = 'loss = "bernoulli"\np = {p}\n'
SLOW = f"rate_kbit = {RATE}\nqueue_bytes = 64000\n"


def link_table(src: int, dst: int, profile: str) -> str:
    return f"\n[[netem.links]]\nsrc = {src}\ndst = {dst}\n[netem.links.profile]\n{profile}"


def scenario(path: Path, agents: int, default: str = "", links: str = "") -> Path:
    text = (SCENARIOS / "small.toml").read_text()
    text = text.replace('comm = "loc"', 'comm = "glob"')  # every link carries traffic
    text = text.replace("max_time = 300.0", f"max_time = {MAX_TIME}")
    # the link statistics need a run of some length: UAVs that no longer hover reach 95% of
    # the small world too soon for 40 messages a link, so the run goes on to 99% or max_time
    text = text.replace("goal = 0.95", "goal = 0.99")
    text = text.replace("agents = 2", f"agents = {agents}")
    if default:
        text += f"\n[netem.profile]\n{default}"
    path.write_text(text + links)
    return path


def run(tmp_path: Path, name: str, sc: Path) -> tuple[Path, dict, float]:
    out = tmp_path / name
    cmd = [sys.executable, "-m", "launch.cli", "launch", "--scenario", str(sc), "--out",
           str(out), "--quiet", "--wall-limit", str(WALL_BOUND)]
    t0 = time.monotonic()
    proc = subprocess.run(cmd, cwd=ROOT, capture_output=True, text=True,
                          timeout=WALL_BOUND + 60)
    wall = time.monotonic() - t0
    m = json.loads((out / "metrics.json").read_text())
    assert m["stop_reason"] in ("goal", "max_time"), proc.stderr[-3000:]
    assert m["failed_processes"] == [] and not m["interrupted"], proc.stderr[-3000:]
    assert proc.returncode == (0 if m["stop_reason"] == "goal" else 1)
    assert wall < WALL_BOUND
    return out, m, wall


def links(out: Path) -> dict[tuple[int, int], list[dict]]:
    """/netem/messages per directed link, in send order."""
    per: dict[tuple[int, int], list[dict]] = defaultdict(list)
    for r in LogReader(out / "netem.mcap").records(["/netem/messages"]):
        per[(r.data["src"], r.data["dst"])].append(r.data)
    for recs in per.values():
        recs.sort(key=lambda d: (d["k"], d["packet"]))
    return per


def offered(recs: list[dict]) -> list[dict]:
    """Copies that reached the link model (not those out of range or to a lost UAV)."""
    return [d for d in recs if d["reason"] in ("", "loss", "queue_full", "in_flight")]


def loss_share(recs: list[dict]) -> float:
    recs = offered(recs)
    assert len(recs) >= 40, f"only {len(recs)} messages on the link"
    return sum(d["reason"] == "loss" for d in recs) / len(recs)


def check_loss(recs: list[dict], p: float) -> None:
    """The link lost about ``p`` of what it was offered: within three binomial standard
    deviations for the messages it carried (a fixed band fails short runs by chance)."""
    n = len(offered(recs))
    share = loss_share(recs)
    assert abs(share - p) <= 3 * math.sqrt(p * (1 - p) / n), (share, p, n)


def mean_loss_run(recs: list[dict]) -> float:
    runs, n = [], 0
    for d in offered(recs):
        if d["reason"] == "loss":
            n += 1
        elif n:
            runs.append(n)
            n = 0
    runs += [n] if n else []
    return sum(runs) / len(runs)


def check_bursts(both: list[list[dict]]) -> None:
    """Gilbert-Elliott on both directions of a pair: losses in long spells (Bernoulli 50%
    would give spells of 2 on average), about half of all copies lost (few spells, so loose)."""
    share = loss_share(both[0] + both[1])
    assert 0.15 <= share <= 0.85
    assert min(mean_loss_run(recs) for recs in both) >= 3.0


def check_rate(recs: list[dict]) -> None:
    """No more than RATE kbit has been delivered by any due time; some copies were held."""
    delivered = sorted((d for d in recs if d["delivered"]), key=lambda d: d["k_due"])
    total = 0
    for d in delivered:
        total += d["bytes"]
        assert total <= RATE * 1000 / 8 * d["k_due"] * DT + 1e-6, d
    assert any(d["k_due"] > d["k"] + 1 for d in delivered), "the limiter never held a copy"


def summary(name: str, m: dict, wall: float) -> str:
    return (f"{name}: {m['stop_reason']} at t={m['sim_time']:.1f} s, wall {wall:.1f} s, "
            f"coverage {m['coverage_final']:.3f}, B_tot {m['B_tot']:.3f} Mbit, "
            f"drops {m['drops_total']}")


def test_each_link_impaired_differently_and_the_run_completes(tmp_path: Path) -> None:
    table = (link_table(0, 1, BERNOULLI.format(p=0.5)) + link_table(1, 0, BERNOULLI.format(p=0.9))
             + link_table(0, 2, GE) + link_table(2, 0, GE)
             + link_table(1, 2, SLOW) + link_table(2, 1, SLOW))
    out, m, wall = run(tmp_path, "mixed", scenario(tmp_path / "mixed.toml", 3, links=table))
    per = links(out)
    shares = {link: loss_share(recs) for link, recs in per.items()}
    print(summary("mixed", m, wall), {f"{a}->{b}": round(s, 3) for (a, b), s in shares.items()})
    check_loss(per[(0, 1)], 0.5)
    check_loss(per[(1, 0)], 0.9)
    check_bursts([per[(0, 2)], per[(2, 0)]])
    for link in ((1, 2), (2, 1)):
        assert shares[link] == 0.0
        check_rate(per[link])
    assert m["drops_total"] == 0  # impairments are netem's business, not bad frames


@pytest.mark.slow
@pytest.mark.parametrize("name, profile", [
    ("bernoulli50", BERNOULLI.format(p=0.5)), ("bernoulli90", BERNOULLI.format(p=0.9)),
    ("gemodel", GE), ("rate64k", SLOW)])
def test_one_impairment_on_every_link(tmp_path: Path, name: str, profile: str) -> None:
    out, m, wall = run(tmp_path, name, scenario(tmp_path / f"{name}.toml", 2, default=profile))
    per = links(out)
    print(summary(name, m, wall))
    if name == "gemodel":
        check_bursts(list(per.values()))
    for recs in per.values():
        if name == "rate64k":
            check_rate(recs)
        elif name != "gemodel":
            check_loss(recs, {"bernoulli50": 0.5, "bernoulli90": 0.9}[name])
