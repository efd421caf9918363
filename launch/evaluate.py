"""``swarm report``, ``swarm plot`` and ``swarm bench paper``: the evaluation commands.

Kept out of launch/cli.py so the heavy imports (matplotlib, dask) happen only when one of
these runs; ``register`` adds them to the app.
"""

from __future__ import annotations

import contextlib
import json
import signal
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import typer

from launch.studies import STUDIES, StudyError, load_study
from swarm.cliutil import (
    PLUGIN_HELP,
    SET_HELP,
    fail,
    load_plugins,
    load_scenario,
    parse_settings,
    shipped_names,
    shipped_scenario,
)

LAUNCH_KEYS = ("wall_time", "speedup", "stop_reason", "lost_processes", "failed_processes")
"""metrics.json keys only the launcher knows; a recompute keeps them."""
SUMMARY_KEYS = ("T_tot", "D_avg", "D_std", "mean_speed", "slow_share", "safety_net_share", "tau",
                "rho_conn", "B_tot", "V_s_disc", "V_c_disc", "overlap", "collisions",
                "coverage_final", "sim_time", "wall_time", "stop_reason")


def register(app: typer.Typer, bench: typer.Typer) -> None:
    app.command("report")(report)
    app.command("plot")(plot)
    bench.command("paper")(bench_paper)


# --------------------------------------------------------------------------- report


def report(
    path: str = typer.Argument(..., help="A run directory, or a grid directory (with runs/)."),
    json_out: bool = typer.Option(False, "--json", help="One JSON object on stdout."),
    window: float = typer.Option(10.0, "--window", help="Seconds of the V_s / V_c window."),
    study: list[str] = typer.Option(None, "--study", metavar="DIR", help="A study's grid "
                                    "directory that findings.md compares with this grid "
                                    "(repeat)."),
) -> None:
    """Recompute a run's metrics (rewrites metrics.json), or rebuild a grid's outputs."""
    target = Path(path)
    if window <= 0:
        fail("--window: must be > 0")
    studies = [Path(s) for s in study or []]
    for s in studies:
        if not (s / "runs").is_dir():
            fail(f"--study: {s} is not a grid directory (no runs/)")
    if (target / "config.toml").is_file():
        if studies:
            fail("--study: only with a grid directory")
        _report_run(target, json_out, window)
    elif (target / "runs").is_dir():
        _report_grid(target, json_out, studies)
    else:
        fail(f"{path}: neither a run directory (config.toml) nor a grid directory (runs/)")


def recompute(run_dir: Path, window: float = 10.0) -> dict[str, Any]:
    """compute() plus what the launcher had recorded, written back to metrics.json."""
    from swarm.metrics import add_drops, compute

    old_path = run_dir / "metrics.json"
    old: dict[str, Any] = {}
    if old_path.exists():
        try:
            old = json.loads(old_path.read_text())
        except json.JSONDecodeError:
            old = {}
    metrics = compute(run_dir, window=window)
    metrics |= {k: old[k] for k in LAUNCH_KEYS if k in old}
    if isinstance(old.get("drops"), dict) and "launch" in old["drops"]:
        add_drops(metrics, "launch", old["drops"]["launch"])  # only the launcher knew them
    old_path.write_text(json.dumps(metrics, indent=2, sort_keys=True) + "\n")
    return metrics


def _report_run(run_dir: Path, json_out: bool, window: float) -> None:
    try:
        metrics = recompute(run_dir, window)
    except (OSError, ValueError, KeyError) as exc:
        fail(f"{run_dir}: cannot compute metrics: {type(exc).__name__}: {exc}")
    if json_out:
        typer.echo(json.dumps(metrics, sort_keys=True))
        return
    for key in SUMMARY_KEYS:
        v = metrics.get(key)
        typer.echo(f"{key:17s} {v:.4g}" if isinstance(v, float) else f"{key:17s} {v}")
    typer.echo(f"{'distance':17s} " + " ".join(f"{u}:{d:.1f}m"
                                              for u, d in metrics["distance"].items()))
    ends = metrics.get("target_ends") or {}
    typer.echo(f"{'targets ended':17s} " + (", ".join(f"{r} {c}" for r, c in ends.items())
                                           or "none recorded"))
    lost = ", ".join(f"UAV {e['uav']} at {e['t']:.1f} s ({e['why']})"
                     for e in metrics["lost_uavs"]) or "none"
    typer.echo(f"{'lost UAVs':17s} {lost}")
    typer.echo(f"{'interrupted':17s} {interruption_text(metrics)}")
    if metrics["missing_logs"]:
        typer.echo(f"{'missing logs':17s} {', '.join(metrics['missing_logs'])}")
    per = "; ".join(f"{p}: " + ", ".join(f"{r} {n}" for r, n in sorted(c.items()))
                    for p, c in sorted(metrics.get("drops", {}).items()) if c)
    typer.echo(f"{'drops':17s} {metrics.get('drops_total', 0)}" + (f" ({per})" if per else ""))


def interruption_text(m: dict[str, Any]) -> str:
    """"none", or where the run was cut: "at t=12.3 (world.mcap ends at 12.3, ...)"."""
    if not m.get("interrupted"):
        return "none"
    ends = []
    for name, e in sorted(m.get("log_ends", {}).items()):
        if e["footer"] and e["end_marker"]:
            continue
        when = "no message" if e["last_t"] is None else f"ends at {e['last_t']:.1f}"
        why = "" if e["footer"] else ", killed (no footer)"
        ends.append(f"{name} {when}{why if why else ', without its end marker'}")
    ends += [f"{name} missing" for name in m.get("missing_logs", [])]
    t = m.get("interrupted_t")
    return (f"at t={t:.1f}" if t is not None else "yes") + f" ({'; '.join(ends)})"


def _report_grid(grid_dir: Path, json_out: bool, studies: list[Path]) -> None:
    from launch.report import build

    try:
        info = build(grid_dir, studies)
    except (OSError, ValueError, KeyError) as exc:
        fail(f"{grid_dir}: cannot build the report: {type(exc).__name__}: {exc}")
    if json_out:
        typer.echo(json.dumps(info, sort_keys=True))
        return
    typer.echo(f"{info['runs']} runs -> {grid_dir / info['csv']}, {grid_dir / info['table']}, "
               + ", ".join(info["figures"]))
    typer.echo((grid_dir / info["table"]).read_text(), nl=False)


# --------------------------------------------------------------------------- plot


def plot(
    run_dir: str = typer.Argument(..., help="A run directory."),
    png: str = typer.Option(..., "--png", help="Output PNG file."),
    time_s: float = typer.Option(None, "--time", help="Sim time to draw (default: the end)."),
    uav: int = typer.Option(0, "--uav", help="Whose graph and partition to draw."),
) -> None:
    """Top view: walls and trajectories, and UAV I's (extended) graph and partition at T."""
    from launch.plot import PlotError, plot_run

    target = Path(run_dir)
    if not (target / "config.toml").is_file():
        fail(f"{run_dir}: not a run directory (no config.toml)")
    try:
        info = plot_run(target, Path(png), time_s, uav)
    except PlotError as exc:
        fail(str(exc))
    except ValueError as exc:  # a world that cannot be rebuilt, a bad config
        fail(f"{run_dir}: {exc}")
    typer.echo(f"{png}: t = {info['t']:.1f} s, UAV {uav}'s graph at "
               f"{info['graph_t']} s ({info['nodes']} nodes, {info['extension_nodes']} "
               f"extension, {info['medoids']} medoids)")


# --------------------------------------------------------------------------- bench paper


def _settings(items: list[str] | None) -> list[str]:
    """``--set`` flags, checked against the scenario now so a typo fails before any run."""
    load_scenario(None, parse_settings(items), process="bench paper")
    return list(items or [])


def bench_paper(
    world: str = typer.Option(None, "--world", help="maze | subt | small | all (maze+subt) | a "
                              ".png/.json world. [default: the study's; the paper's: all]"),
    runs: int = typer.Option(None, "--runs", help="Seeds 0..RUNS-1 per configuration. "
                             "[default: the study's; the paper's: 20]"),
    jobs: int = typer.Option(1, "--jobs", "-j", help="Runs at once."),
    out: str = typer.Option(..., "--out", help="Grid directory (resumed if it exists)."),
    metric: str = typer.Option(None, "--metric", help="geodesic | euclidean | both. "
                               "[default: the study's; the paper's: geodesic]"),
    agents: int = typer.Option(None, "--agents", help="UAVs per run (default: the world's)."),
    max_time: float = typer.Option(None, "--max-time", help="Simulated seconds per run."),
    wall_limit: float = typer.Option(None, "--wall-limit", help="Wall seconds per run."),
    cluster: str = typer.Option(None, "--cluster", help="Dask scheduler, tcp://HOST:8786."),
    method: list[str] = typer.Option(None, "--method", help="Only these methods (repeat)."),
    comm: list[str] = typer.Option(None, "--comm", help="Only these comm scopes (repeat)."),
    ext: list[str] = typer.Option(None, "--ext", help="Only these extensions (repeat)."),
    no_report: bool = typer.Option(False, "--no-report", help="Skip table and figures."),
    plugin: list[str] = typer.Option(None, "--plugin", metavar="MODULE", help=PLUGIN_HELP),
    settings: list[str] = typer.Option(None, "--set", metavar="KEY=VALUE", help=SET_HELP),
    study: str = typer.Option("paper", "--study", metavar="NAME|FILE.toml",
                              help=f"A study: {', '.join(STUDIES)}, or a study file. "
                              "Flags given beside it override its fields."),
) -> None:
    """The paper's grid: {voronoi,kmedoids} x {glob,loc} x {std,ext,samp} x seeds, per world.

    A plugin's method, metric or extension joins it by name (``--plugin MODULE --method
    voronoi --method mine``); every run loads the plugin, and the report tables it. ``--set``
    fields go to every run (a study: e.g. ``--set agent.planning_medoid=cell --out study``);
    ``--study`` runs a named one (``swarm bench paper --study latency --out lat``)."""
    from launch import grid
    from swarm.config import choices

    load_plugins(plugin or [], "bench paper")
    try:
        chosen = load_study(study).overridden(world=world, runs=runs, metric=metric,
                                              methods=method, comms=comm, exts=ext,
                                              settings=settings)
    except StudyError as exc:
        fail(str(exc))
    world, runs, metric, settings = chosen.world, chosen.runs, chosen.metric, list(chosen.settings)
    method, comm, ext = list(chosen.methods), list(chosen.comms), list(chosen.exts)
    if runs < 1:
        fail("--runs: must be at least 1")
    if jobs < 1:
        fail("--jobs: must be at least 1")
    specs = grid.grid(_worlds(world), runs, metrics=_metrics(metric),
                      methods=_subset("--method", method, grid.METHODS,
                                      choices("agent.method")),
                      comms=_subset("--comm", comm, grid.COMMS),
                      exts=_subset("--ext", ext, grid.EXTS, choices("agent.ext")),
                      agents=_positive("--agents", agents),
                      max_time=_positive("--max-time", max_time),
                      wall_limit=_positive("--wall-limit", wall_limit),
                      plugins=plugin or [], settings=_settings(settings))
    if cluster is not None:
        _check_cluster(cluster)
    out_dir = Path(out)
    if out_dir.exists() and not out_dir.is_dir():
        fail(f"--out: {out} exists and is not a directory")
    try:
        with _stopped_by_signals():
            outcomes = grid.run_grid(specs, out_dir, jobs=jobs, cluster=cluster,
                                     study=chosen.name)
    except KeyboardInterrupt:
        typer.echo("grid interrupted: run the same command again to continue", err=True)
        raise typer.Exit(130) from None
    except OSError as exc:
        fail(f"--cluster: cannot reach {cluster}: {exc}")
    if not no_report and any(out_dir.glob("runs/*/*/metrics.json")):
        from launch.report import build

        info = build(out_dir)
        typer.echo(f"report: {info['runs']} runs -> results.csv, table.md, "
                   + ", ".join(info["figures"]), err=True)
    failed = [o for o in outcomes if not o.ok]
    if failed:
        typer.echo(f"{len(failed)} runs failed (see {out_dir / 'failures.jsonl'})", err=True)
        raise typer.Exit(1)


@contextlib.contextmanager
def _stopped_by_signals() -> Iterator[None]:
    """SIGINT and SIGTERM both stop the grid cleanly (its runs are their own sessions, so a
    grid that just died would leave them running), even where SIGINT came in ignored, as it
    does for a job a non-interactive shell starts in the background."""
    def interrupt(*_: Any) -> None:
        raise KeyboardInterrupt

    previous = {sig: signal.signal(sig, interrupt) for sig in (signal.SIGINT, signal.SIGTERM)}
    try:
        yield
    finally:
        for sig, handler in previous.items():
            signal.signal(sig, handler)


def _worlds(world: str) -> list[str]:
    from launch.grid import WORLD_FILES

    if world == "all":
        return ["maze", "subt"]
    if Path(world).suffix in WORLD_FILES:
        if not Path(world).is_file():
            fail(f"--world: no such file {world!r}")
        return [world]
    if shipped_scenario(world) is None:
        fail(f"--world: unknown world {world!r} (one of {', '.join(shipped_names())}, all, "
             "or a .png / .json world file)")
    return [world]


def _metrics(metric: str) -> list[str]:
    from launch.grid import METRICS
    from swarm.config import choices

    if metric == "both":
        return list(METRICS)
    if metric not in choices("agent.metric"):
        fail(f"--metric: {metric!r} is not one of {', '.join(choices('agent.metric'))}, both")
    return [metric]


def _subset(flag: str, chosen: list[str] | None, default: tuple[str, ...],
            allowed: list[str] | None = None) -> list[str]:
    """The values chosen with a repeated flag (default: the paper's), each an allowed one."""
    if not chosen:
        return list(default)
    allowed = allowed or list(default)
    bad = [c for c in chosen if c not in allowed]
    if bad:
        fail(f"{flag}: {bad[0]!r} is not one of {', '.join(allowed)}")
    return list(dict.fromkeys(chosen))


def _positive(flag: str, value: float | None) -> Any:
    if value is not None and value <= 0:
        fail(f"{flag}: must be > 0")
    return value


def _check_cluster(address: str) -> None:
    try:
        import distributed  # noqa: F401
    except ImportError:
        fail("--cluster needs dask.distributed: pip install 'swarm-explore[cluster]'")
    if not address.startswith(("tcp://", "tls://", "inproc://", "ws://", "wss://")):
        fail(f"--cluster: {address!r} is not a scheduler address like tcp://HOST:8786")


def standalone_app() -> typer.Typer:
    """Only the evaluation commands (report, plot, bench paper), for tests and notebooks."""
    app, bench = typer.Typer(), typer.Typer()
    app.add_typer(bench, name="bench")
    app.callback()(lambda: None)
    register(app, bench)
    return app
