"""``swarm bench view``: what the live view costs, in CPU per simulated second.

The same run (same seed: the same ticks, the same simulated time) three ways: without
``--view``; with ``--view`` but no Foxglove client (the viewer stands but declares no
liveliness token, so nothing should be built or published: this case measures what a viewer's
mere presence costs); with a client connected that subscribes to every channel and reads
everything. CPU is each process's user + system time sampled from /proc (launch/supervise.py),
summed over the run's processes (router, world, netem, agents) and reported apart for the
viewer process. The cases run interleaved, one of each per repeat, and each case's increase is
taken over the run without a view of its own repeat: on a shared machine the load drifts.
"""

from __future__ import annotations

import json
import statistics
import tempfile
import threading
import time
from pathlib import Path
from typing import Any

import typer

from launch.run import VIEWER, Launch, ViewOptions, write_metrics
from swarm import config
from swarm.cliutil import fail, shipped_scenario
from swarm.transport import free_port

CASES = ("no view", "viewer, no client", "viewer + client")


def _read_all(port: int, stop: threading.Event, counted: list[int]) -> None:
    """A Foxglove WebSocket client that subscribes to every channel and reads every frame."""
    from websockets.exceptions import ConnectionClosed
    from websockets.sync.client import connect
    from websockets.typing import Subprotocol

    end = time.monotonic() + 60
    while True:
        try:
            ws = connect(f"ws://127.0.0.1:{port}", subprotocols=[Subprotocol("foxglove.sdk.v1")],
                         proxy=None, compression=None, max_size=None)
            break
        except OSError:
            if time.monotonic() > end or stop.is_set():
                return
            time.sleep(0.2)
    n = 0
    with ws:
        while not stop.is_set():
            try:
                frame = ws.recv(timeout=0.2)
            except TimeoutError:
                continue
            except ConnectionClosed:
                break
            if isinstance(frame, str):
                msg = json.loads(frame)
                if msg["op"] == "advertise":
                    subs = [{"id": n + i, "channelId": c["id"]}
                            for i, c in enumerate(msg["channels"])]
                    n += len(subs)
                    ws.send(json.dumps({"op": "subscribe", "subscriptions": subs}))
            else:
                counted[0] += 1


def one_run(scenario: config.Scenario, case: str) -> dict[str, Any]:
    view = ViewOptions(port=free_port()) if case != CASES[0] else None
    stop, counted = threading.Event(), [0]
    client = threading.Thread(target=_read_all, args=(view.port, stop, counted), daemon=True) \
        if case == CASES[2] and view is not None else None
    with tempfile.TemporaryDirectory(prefix="swarm-view-") as tmp:
        run = Launch(scenario, Path(tmp) / "run", view=view)
        try:
            reason, _, wall = run.run_to_end(client.start if client is not None else lambda: None)
        finally:
            stop.set()
        metrics = write_metrics(run.run_dir, wall, {"stop_reason": reason})
        cpu = {c.name: c.cpu for c in run.sup.children}
    sim = metrics["sim_time"]
    swarm = sum(s for name, s in cpu.items() if name != VIEWER)
    return {"case": case, "sim_time": sim, "wall_time": wall, "stop_reason": reason,
            "cpu_ms_per_sim_s": 1000 * swarm / sim,
            "viewer_cpu_ms_per_sim_s": 1000 * cpu.get(VIEWER, 0.0) / sim,
            "process_ms_per_sim_s": {name: 1000 * s / sim for name, s in cpu.items()},
            "frames_read": counted[0]}


def spread(values: list[float]) -> dict[str, float]:
    """Median, lowest and highest of a case's repeats."""
    return {"median": statistics.median(values), "min": min(values), "max": max(values)}


def summarize(runs: list[dict[str, Any]]) -> dict[str, dict[str, Any]]:
    """Per case: CPU (swarm, viewer) and speed-up over the repeats, and the increase over the
    run without a view of the same repeat (paired: a repeat's cases ran one after another, so
    they shared the machine's load), swarm only and with the viewer."""
    base = [r for r in runs if r["case"] == CASES[0]]
    summary: dict[str, dict[str, Any]] = {}
    for case in CASES:
        mine = [r for r in runs if r["case"] == case]
        pairs = list(zip(base, mine, strict=True))
        summary[case] = {
            "cpu_ms_per_sim_s": spread([r["cpu_ms_per_sim_s"] for r in mine]),
            "viewer_cpu_ms_per_sim_s": spread([r["viewer_cpu_ms_per_sim_s"] for r in mine]),
            "swarm_increase_pct": spread([100 * (r["cpu_ms_per_sim_s"] / b["cpu_ms_per_sim_s"]
                                                 - 1) for b, r in pairs]),
            "total_increase_pct": spread([100 * ((r["cpu_ms_per_sim_s"]
                                                  + r["viewer_cpu_ms_per_sim_s"])
                                                 / b["cpu_ms_per_sim_s"] - 1) for b, r in pairs]),
            "speedup": spread([r["sim_time"] / r["wall_time"] for r in mine]),
            "frames_read": max(r["frames_read"] for r in mine)}
    return summary


def view_bench(world: str, json_out: bool, max_time: float | None, repeats: int) -> None:
    scenario_file = shipped_scenario(world)
    if scenario_file is None:
        fail(f"--world: no shipped scenario {world!r}")
    try:
        import websockets  # noqa: F401 - the client of the third case
    except ImportError:
        fail("swarm bench view needs websockets: pip install -e '.[test]'")
    overrides: dict[str, Any] = {"run.agents": 3}
    if max_time is not None:
        overrides["run.max_time"] = max_time
    scenario = config.load(scenario_file, overrides)
    runs = [one_run(scenario, case) for _ in range(repeats) for case in CASES]  # interleaved
    summary = summarize(runs)
    if json_out:
        typer.echo(json.dumps({"world": world, "repeats": repeats, "cases": summary,
                               "runs": runs}))
        return
    typer.echo(f"{world}, 3 agents, {repeats} repeats, cases interleaved; CPU ms per simulated "
               f"s, median [min, max]; +%: over the repeat's run without a view")
    typer.echo(f"{'case':<18} {'swarm':>19} {'+%':>19} {'viewer':>6} {'all +%':>19} "
               f"{'speed-up':>8} {'frames':>6}")
    for case, s in summary.items():
        typer.echo(f"{case:<18} {_cell(s['cpu_ms_per_sim_s'], '.1f')} "
                   f"{_cell(s['swarm_increase_pct'], '+.1f')} "
                   f"{s['viewer_cpu_ms_per_sim_s']['median']:>6.1f} "
                   f"{_cell(s['total_increase_pct'], '+.1f')} "
                   f"x{s['speedup']['median']:>7.1f} {s['frames_read']:>6}")


def _cell(s: dict[str, float], fmt: str) -> str:
    return f"{s['median']:{fmt}} [{s['min']:{fmt}}, {s['max']:{fmt}}]".rjust(19)
