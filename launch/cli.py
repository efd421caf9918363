"""The ``swarm`` command: one typer app, command groups from each package.

Heavy imports (pybullet, the algorithm core) happen inside commands, so ``swarm --help`` and
the JSON output of benchmarks stay clean and fast.
"""

from __future__ import annotations

import threading

import typer

import netem.cli
import worldsim.cli
from swarm import config
from swarm.cliutil import fail, load_scenario

app = typer.Typer(
    name="swarm", no_args_is_help=True, add_completion=False,
    help="Decentralized multi-UAV exploration under intermittent communication, over Zenoh.",
)
bench_app = typer.Typer(no_args_is_help=True, help="Benchmarks that print measured figures.")
scenario_app = typer.Typer(no_args_is_help=True, help="Inspect and check scenario files.")
app.add_typer(bench_app, name="bench")
app.add_typer(scenario_app, name="scenario")

worldsim.cli.register(app, bench_app)
netem.cli.register(app, bench_app)


@app.command()
def router(
    listen: list[str] = typer.Option(
        ["tcp/127.0.0.1:7447"], "--listen", help="Endpoint(s) to listen on, e.g. tcp/0.0.0.0:7447."
    ),
) -> None:
    """Run the Zenoh router every other process of a swarm connects to."""
    from swarm.process import stop_on_signals
    from swarm.transport import run_router

    stop: threading.Event = stop_on_signals()
    typer.echo(f"zenoh router listening on {', '.join(listen)}", err=True)
    try:
        run_router(tuple(listen), stop)
    except Exception as exc:  # noqa: BLE001 - zenoh raises its own error type for bad endpoints
        fail(f"--listen: cannot start the router: {exc}")


@scenario_app.command("show")
def scenario_show(
    scenario: str = typer.Argument("maze", help="A shipped scenario name or a TOML path."),
) -> None:
    """Print a scenario fully resolved (every default spelt out), after validation."""
    typer.echo(config.to_toml(load_scenario(scenario)), nl=False)


@bench_app.command("tau")
def bench_tau(json_out: bool = typer.Option(False, "--json", help="One JSON object.")) -> None:
    """Time one allocation (extension + distances + partition + assignment), 12 combinations."""
    from agent.bench import tau_bench

    tau_bench(json_out=json_out)


@bench_app.command("map")
def bench_map(json_out: bool = typer.Option(False, "--json", help="One JSON object.")) -> None:
    """Time scan integration, GES update, planning-grid update and one graph update."""
    from agent.mapbench import map_bench

    map_bench(json_out=json_out)


def main() -> None:  # pragma: no cover - console entry point
    app()


if __name__ == "__main__":  # pragma: no cover
    main()
