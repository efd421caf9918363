"""The terminal side of ``swarm launch``: a live progress display and the final summary."""

from __future__ import annotations

import signal
import sys
import threading
import time
from pathlib import Path

from rich.console import Console
from rich.live import Live
from rich.table import Table

from launch.run import Launch, Progress, write_metrics
from swarm.config import Scenario

console = Console(stderr=True)


def _line(p: Progress, wall: float, goal: float) -> str:
    speed = p.t / wall if wall > 0 else 0.0
    dist = " ".join(f"{u}:{d:5.1f}m" for u, d in sorted(p.distance.items()))
    bar_w = 24
    filled = int(bar_w * min(1.0, p.coverage / goal)) if goal > 0 else 0
    bar = "#" * filled + "-" * (bar_w - filled)
    return (f"[{bar}] coverage {100 * p.coverage:5.1f}%  sim {p.t:6.1f}s  "
            f"x{speed:5.1f} real time  dist {dist}")


def run_with_progress(scenario: Scenario, *, out: str | None, keep_going: bool,
                      wall_limit: float | None, quiet: bool) -> int:
    """Run, show progress, write metrics.json; exit code 0 only if the goal was reached."""
    launch = Launch(scenario, Path(out) if out else None, keep_going=keep_going,
                    wall_limit=wall_limit)
    reported: list[str] = []

    def report_lost() -> None:
        """Say once, as it happens, that a process died and the run goes on without it."""
        for name in launch.lost[len(reported):]:
            reported.append(name)
            child = next(c for c in launch.sup.children if c.name == name)
            console.print(f"[yellow]{name} died[/yellow] (exit {child.proc.returncode}); the "
                          f"run goes on without it. The end of {child.log}:", highlight=False,
                          soft_wrap=True)
            console.print(child.tail(5), markup=False, highlight=False)

    interrupted = threading.Event()
    previous = signal.signal(signal.SIGINT, lambda *_: interrupted.set())
    signal.signal(signal.SIGTERM, lambda *_: interrupted.set())
    goal = launch.scenario.run.goal
    console.print(f"run {launch.scenario.run.id} -> {launch.run_dir}  "
                  f"(router {launch.endpoint})")
    try:
        launch.start()
        if quiet or not sys.stderr.isatty():
            last = [0.0]

            def show(p: Progress, wall: float) -> None:
                report_lost()
                if not quiet and wall - last[0] >= 5.0:
                    last[0] = wall
                    console.print(_line(p, wall, goal), highlight=False)

            reason, failed = launch.watch(show, interrupted)
        else:
            with Live(console=console, refresh_per_second=4, transient=True) as live:
                def update(p: Progress, w: float) -> None:
                    report_lost()
                    live.update(_line(p, w, goal))

                reason, failed = launch.watch(update, interrupted)
    finally:
        wall = time.monotonic() - launch.started if launch.started else 0.0
        launch.finish()
        signal.signal(signal.SIGINT, previous)
    for child in failed:
        console.print(f"[red]{child.name} died[/red] (exit {child.proc.returncode}); "
                      f"the end of {child.log}:", highlight=False, soft_wrap=True)  # whole path
        console.print(child.tail(), markup=False, highlight=False)
    extra = {"stop_reason": reason, "lost_processes": launch.lost,
             "failed_processes": [c.name for c in failed]}
    try:
        metrics = write_metrics(launch.run_dir, wall, extra, launch.drops)
    except Exception as exc:  # noqa: BLE001 - a broken run still reports why
        console.print(f"[red]metrics could not be computed:[/red] {exc}")
        return 1
    _summary(metrics)
    if launch.lost:
        console.print(f"lost during the run: {', '.join(launch.lost)}", highlight=False)
    reached = metrics.get("T_tot") is not None and not failed
    return 0 if reached else 1


def _summary(m: dict) -> None:
    table = Table(title="run metrics", show_header=False)
    for key in ("T_tot", "D_avg", "D_std", "tau", "rho_conn", "B_tot", "collisions",
                "coverage_final", "sim_time", "wall_time", "speedup", "stop_reason"):
        v = m.get(key)
        table.add_row(key, f"{v:.4g}" if isinstance(v, float) else str(v))
    console.print(table)
