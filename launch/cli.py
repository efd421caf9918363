"""The ``swarm`` command: one typer app, command groups from each package.

Heavy imports (pybullet, the algorithm core) happen inside commands, so ``swarm --help`` and
the JSON output of benchmarks stay clean and fast.
"""

from __future__ import annotations

import threading

import typer

import agent.cli
import netem.cli
import worldsim.cli
from launch import evaluate, secure
from swarm import config
from swarm.cliutil import fail, load_scenario, shipped_names, shipped_scenario

app = typer.Typer(
    name="swarm", no_args_is_help=True, add_completion=False,
    help="Decentralized multi-UAV exploration under intermittent communication, over Zenoh.",
)
bench_app = typer.Typer(no_args_is_help=True, help="Benchmarks that print measured figures.")
scenario_app = typer.Typer(no_args_is_help=True, help="Inspect and check scenario files.")
app.add_typer(bench_app, name="bench")
app.add_typer(scenario_app, name="scenario")

agent.cli.register(app, bench_app)
worldsim.cli.register(app, bench_app)
netem.cli.register(app, bench_app)
evaluate.register(app, bench_app)  # report, plot, bench paper
secure.register(app)  # secure init


@app.command()
def router(
    listen: list[str] = typer.Option(
        None, "--listen", help="Endpoint(s) to listen on, e.g. tcp/0.0.0.0:7447 "
        "(default: the --config file's, else tcp/127.0.0.1:7447)."
    ),
    config_file: str = typer.Option(
        None, "--config", help="Router JSON5 config (access control, auth, TLS), e.g. the "
        "router.json5 of `swarm secure init`."
    ),
) -> None:
    """Run the Zenoh router every other process of a swarm connects to."""
    from pathlib import Path

    from swarm.process import stop_on_signals
    from swarm.transport import run_router

    if config_file is not None and not Path(config_file).is_file():
        fail(f"--config: no such file {config_file!r}")
    if not listen and config_file is None:
        listen = ["tcp/127.0.0.1:7447"]
    import zenoh

    zenoh.init_log_from_env_or("error")  # RUST_LOG=...access_control=debug shows denials
    stop: threading.Event = stop_on_signals()
    where = ", ".join(listen or []) or f"the endpoints of {config_file}"
    typer.echo(f"zenoh router listening on {where}", err=True)
    try:
        run_router(tuple(listen or ()), stop, config_file=config_file)
    except Exception as exc:  # noqa: BLE001 - zenoh raises its own error type for bad endpoints
        flag = "--listen" if listen else "--config"
        fail(f"{flag}: cannot start the router: {exc}")


@scenario_app.command("show")
def scenario_show(
    scenario: str = typer.Argument("maze", help="A shipped scenario name or a TOML path."),
) -> None:
    """Print a scenario fully resolved (every default spelt out), after validation."""
    typer.echo(config.to_toml(load_scenario(scenario)), nl=False)


@app.command()
def launch(
    agents: int = typer.Option(None, "--agents", "-n", help="Number of UAVs (default 3)."),
    world: str = typer.Option(None, "--world", help="maze | subt | small | PATH."),
    method: str = typer.Option(None, "--method", help="voronoi | kmedoids."),
    metric: str = typer.Option(None, "--metric", help="geodesic | euclidean."),
    comm: str = typer.Option(None, "--comm", help="loc | glob."),
    ext: str = typer.Option(None, "--ext", help="std | ext | samp."),
    seed: int = typer.Option(None, "--seed", help="Run seed."),
    out: str = typer.Option(None, "--out", help="Run directory (default runs/<run id>)."),
    scenario: str = typer.Option(None, "--scenario", help="Scenario TOML (default: the world's)."),
    realtime: float = typer.Option(None, "--realtime", help="Pace at RATE x wall clock."),
    max_time: float = typer.Option(None, "--max-time", help="Simulated seconds at most."),
    goal: float = typer.Option(None, "--goal", help="Coverage that ends the run (0.95)."),
    keep_going: bool = typer.Option(False, "--keep-going",
                                    help="Carry on when an agent dies (the world drops it)."),
    wall_limit: float = typer.Option(None, "--wall-limit", help="Wall-clock seconds at most."),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="No progress display."),
) -> None:
    """Run a whole swarm on this machine: router, world, netem and N agents, each a process."""
    from launch.console import run_with_progress

    overrides = {"run.agents": agents, "world.name": world, "agent.method": method,
                 "agent.metric": metric, "netem.comm": comm, "agent.ext": ext, "run.seed": seed,
                 "run.realtime": realtime, "run.max_time": max_time, "run.goal": goal}
    base = scenario or _shipped_or_default(world)
    code = run_with_progress(load_scenario(base, overrides), out=out, keep_going=keep_going,
                             wall_limit=wall_limit, quiet=quiet)
    raise typer.Exit(code)


def _shipped_or_default(world: str | None) -> str:
    """The scenario file shipped for a named world (maze, subt, small), else maze's."""
    return str(shipped_scenario(world or "maze") or shipped_scenario("maze"))


@bench_app.command("tau")
def bench_tau(json_out: bool = typer.Option(False, "--json", help="One JSON object.")) -> None:
    """Time one allocation (extension + distances + partition + assignment), 12 combinations."""
    from agent.bench import tau_bench

    tau_bench(json_out=json_out)


@bench_app.command("speed")
def bench_speed(
    world: str = typer.Option("maze", "--world", help="maze | subt | small."),
    json_out: bool = typer.Option(False, "--json", help="One JSON object."),
    max_time: float = typer.Option(None, "--max-time", help="Stop after this sim time."),
) -> None:
    """Run the whole stack (3 agents, voronoi, loc, ext) and report its speed-up."""
    from launch.speed import speed_bench

    if shipped_scenario(world) is None:
        fail(f"--world: {world!r} is not one of {', '.join(shipped_names())}")
    speed_bench(world, json_out, max_time)


@bench_app.command("map")
def bench_map(json_out: bool = typer.Option(False, "--json", help="One JSON object.")) -> None:
    """Time scan integration, GES update, planning-grid update and one graph update."""
    from agent.mapbench import map_bench

    map_bench(json_out=json_out)


def main() -> None:  # pragma: no cover - console entry point
    app()


if __name__ == "__main__":  # pragma: no cover
    main()
