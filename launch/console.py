"""The terminal side of ``swarm launch``: a live progress display and the final summary."""

from __future__ import annotations

import signal
import sys
import threading
import time
from collections import deque
from pathlib import Path

from rich.console import Console
from rich.live import Live
from rich.progress_bar import ProgressBar
from rich.table import Table
from rich.text import Text

from launch.run import Launch, Progress, ViewOptions, write_metrics
from swarm.config import Scenario

console = Console(stderr=True)
ETA_WINDOW = 30.0
"""Wall seconds of coverage history the ETA's rate is taken over."""


class Eta:
    """Wall seconds left until the goal, from the coverage rate over the last ETA_WINDOW."""

    def __init__(self, goal: float, window: float = ETA_WINDOW) -> None:
        self.goal = goal
        self.window = window
        self._seen: deque[tuple[float, float]] = deque()

    def update(self, wall: float, coverage: float) -> float | None:
        """None until the coverage has grown within the window."""
        seen = self._seen
        seen.append((wall, coverage))
        while len(seen) > 2 and wall - seen[1][0] >= self.window:
            seen.popleft()
        (w0, c0), (w1, c1) = seen[0], seen[-1]
        if c1 >= self.goal:
            return 0.0
        if w1 <= w0 or c1 <= c0:
            return None
        return (self.goal - c1) * (w1 - w0) / (c1 - c0)


def _clock(seconds: float | None) -> str:
    if seconds is None:
        return "--:--"
    s = int(round(seconds))
    if s >= 3600:
        return f"{s // 3600}:{s // 60 % 60:02d}:{s % 60:02d}"
    return f"{s // 60}:{s % 60:02d}"


def _bar(p: Progress, wall: float, goal: float, eta: float | None) -> Table:
    """The terminal's live display: a bar of coverage toward the goal, then the figures."""
    speed = p.t / wall if wall > 0 else 0.0
    bar = ProgressBar(total=goal, completed=min(p.coverage, goal), width=30)
    dist = " ".join(f"{u}:{d:.1f}m" for u, d in sorted(p.distance.items()))
    text = Text(f"coverage {100 * p.coverage:5.1f}% of {100 * goal:.0f}%  sim {p.t:7.1f} s  "
                f"x{speed:5.1f} real time  ETA {_clock(eta)}  dist {dist}")
    row = Table.grid(padding=(0, 1))
    row.add_row(bar, text)
    return row


def _line(p: Progress, wall: float, goal: float) -> str:
    speed = p.t / wall if wall > 0 else 0.0
    dist = " ".join(f"{u}:{d:5.1f}m" for u, d in sorted(p.distance.items()))
    bar_w = 24
    filled = int(bar_w * min(1.0, p.coverage / goal)) if goal > 0 else 0
    bar = "#" * filled + "-" * (bar_w - filled)
    return (f"[{bar}] coverage {100 * p.coverage:5.1f}%  sim {p.t:6.1f}s  "
            f"x{speed:5.1f} real time  dist {dist}")


def run_with_progress(scenario: Scenario, *, out: str | None, keep_going: bool,
                      wall_limit: float | None, quiet: bool,
                      view: ViewOptions | None = None, template: bool = True) -> int:
    """Run, show progress, write metrics.json; exit code 0 only if the goal was reached."""
    launch = Launch(scenario, Path(out) if out else None, keep_going=keep_going,
                    wall_limit=wall_limit, view=view, watch_progress=not quiet,
                    template=template)
    reported: list[str] = []

    def report_lost() -> None:
        """Say once, as it happens, that a process died and the run goes on without it."""
        viewer = launch.viewer()
        if viewer is not None and viewer.proc.poll() not in (None, 0) and "view" not in reported:
            reported.append("view")
            console.print(f"[yellow]the viewer died[/yellow] (exit {viewer.proc.returncode}); "
                          f"the run goes on. The end of {viewer.log}:", highlight=False,
                          soft_wrap=True)
            console.print(viewer.tail(5), markup=False, highlight=False)
        for name in [n for n in launch.lost if n not in reported]:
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
    if view is not None:
        console.print(f"live view: ws://{view.host}:{view.port} (in Foxglove: Open connection, "
                      f"Foxglove WebSocket; layout docs/foxglove-layout.json; log "
                      f"{launch.run_dir / 'logs' / 'view.log'})", highlight=False, soft_wrap=True)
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
            eta = Eta(goal)
            with Live(console=console, refresh_per_second=4, transient=True) as live:
                def update(p: Progress, w: float) -> None:
                    report_lost()
                    live.update(_bar(p, w, goal, eta.update(w, p.coverage)))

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
