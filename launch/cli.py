"""The ``swarm`` command: one typer app, command groups from each package.

Heavy imports (pybullet, the algorithm core) happen inside commands, so ``swarm --help`` and
the JSON output of benchmarks stay clean and fast.
"""

from __future__ import annotations

import sys
from pathlib import Path
from typing import Any

import typer

try:  # typer 0.2x carries its own click
    from typer._click.exceptions import ClickException, MissingParameter, NoArgsIsHelpError
except ImportError:  # pragma: no cover - older typer on the public click
    from click.exceptions import (  # type: ignore[assignment]  # same names, older types
        ClickException,
        MissingParameter,
        NoArgsIsHelpError,
    )

import agent.cli
import netem.cli
import worldsim.cli
from launch import evaluate, secure, viewer
from launch.benchmarks import cli as benchmarks
from launch.router import router
from swarm import config
from swarm.cliutil import (
    PLUGIN_HELP,
    SET_HELP,
    fail,
    load_scenario,
    parse_settings,
    shipped_names,
    shipped_scenario,
)


class OneLineErrors(typer.Typer):
    """The ``swarm`` app, with a bad flag or value reported as one line naming it (click's
    own report is a usage line and a box), exit 2; help and everything else as usual."""

    def __call__(self, *args: Any, **kwargs: Any) -> Any:
        if "standalone_mode" in kwargs:
            return super().__call__(*args, **kwargs)
        try:
            code = super().__call__(*args, standalone_mode=False, **kwargs)
        except NoArgsIsHelpError as exc:
            exc.show()
            sys.exit(exc.exit_code)
        except ClickException as exc:
            typer.echo(f"error: {_one_line(exc)}", err=True)
            sys.exit(exc.exit_code)
        except typer.Abort:
            typer.echo("aborted", err=True)
            sys.exit(1)
        sys.exit(code if isinstance(code, int) else 0)


def _one_line(exc: ClickException) -> str:
    param = getattr(exc, "param", None)
    opts = "/".join(getattr(param, "opts", None) or ())
    if getattr(param, "param_type_name", "") == "argument":
        opts = opts.upper()
    if isinstance(exc, MissingParameter) and opts:
        return f"{opts}: missing (required)"
    return " ".join(exc.format_message().split())


app = OneLineErrors(
    name="swarm", no_args_is_help=True, add_completion=False,
    help="Decentralized multi-UAV exploration under intermittent communication, over Zenoh.",
)
bench_app = typer.Typer(no_args_is_help=True, help="Benchmarks that print measured figures.")
scenario_app = typer.Typer(no_args_is_help=True, help="Inspect and check scenario files.")
app.add_typer(bench_app, name="bench")
app.add_typer(scenario_app, name="scenario")

agent.cli.register(app)
worldsim.cli.register(app)
netem.cli.register(app)
evaluate.register(app, bench_app)  # report, plot, bench paper (the grid)
benchmarks.register(bench_app)  # bench tau, map, world, netem, speed
secure.register(app)  # secure init
viewer.register(app)  # view
app.command()(router)


@scenario_app.command("show")
def scenario_show(
    scenario: str = typer.Argument("maze", help="A shipped scenario name or a TOML path."),
    plugin: list[str] = typer.Option(None, "--plugin", metavar="MODULE", help=PLUGIN_HELP),
) -> None:
    """Print a scenario fully resolved (every default spelt out), after validation."""
    sc = load_scenario(scenario, process="scenario show", plugin=plugin)
    typer.echo(config.to_toml(sc), nl=False)


@app.command()
def launch(
    agents: int = typer.Option(None, "--agents", "-n", help="Number of UAVs (default 3)."),
    world: str = typer.Option(None, "--world", help="maze | subt | small | PATH."),
    method: str = typer.Option(None, "--method", help="voronoi | kmedoids | a plugin's."),
    metric: str = typer.Option(None, "--metric", help="geodesic | euclidean | a plugin's."),
    comm: str = typer.Option(None, "--comm", help="loc | glob."),
    ext: str = typer.Option(None, "--ext", help="std | ext | samp | a plugin's."),
    seed: int = typer.Option(None, "--seed", help="Run seed."),
    out: str = typer.Option(None, "--out", help="Run directory (default runs/<run id>)."),
    scenario: str = typer.Option(None, "--scenario", help="Scenario TOML (default: the world's)."),
    realtime: float = typer.Option(None, "--realtime", help="Pace at RATE x wall clock."),
    max_time: float = typer.Option(None, "--max-time", help="Simulated seconds at most."),
    goal: float = typer.Option(None, "--goal", help="Coverage that ends the run (0.95)."),
    keep_going: bool = typer.Option(
        True, "--keep-going/--stop-on-loss",
        help="Carry on when an agent or netem dies (the world drops the UAV, or waits for "
             "netem up to run.netem_timeout), reporting it; or end the run at once."),
    wall_limit: float = typer.Option(None, "--wall-limit", help="Wall-clock seconds at most."),
    quiet: bool = typer.Option(False, "--quiet", "-q", help="No progress display."),
    view: bool = typer.Option(False, "--view", help="Serve the run live to Foxglove "
                              "(WebSocket; needs the [view] extra)."),
    view_port: int = typer.Option(viewer.DEFAULT_PORT, "--view-port",
                                  help="Port of the live view."),
    view_host: str = typer.Option(viewer.DEFAULT_HOST, "--view-host",
                                  help="Address the live view listens on."),
    plugin: list[str] = typer.Option(None, "--plugin", metavar="MODULE", help=PLUGIN_HELP),
    settings: list[str] = typer.Option(None, "--set", metavar="KEY=VALUE", help=SET_HELP),
    template: bool = typer.Option(True, "--template/--no-template", help="Fork netem, the "
                                  "agents and the world from one warm process (a faster "
                                  "start), or start each as a new interpreter."),
) -> None:
    """Run a whole swarm on this machine: router, world, netem and N agents, each a process."""
    from launch.console import run_with_progress
    from launch.run import ViewOptions

    overrides = {"run.agents": agents, "world.name": world, "agent.method": method,
                 "agent.metric": metric, "netem.comm": comm, "agent.ext": ext, "run.seed": seed,
                 "run.realtime": realtime, "run.max_time": max_time, "run.goal": goal,
                 **parse_settings(settings)}
    base = scenario or _shipped_or_default(world)
    sc = named_after_world(load_scenario(base, overrides, process="launch", plugin=plugin))
    check_startable(sc)
    if out is not None:
        _check_out(Path(out))
    if wall_limit is not None and wall_limit <= 0:
        fail(f"--wall-limit: must be > 0, got {wall_limit:g}")
    if view and not viewer.available():
        fail(f"--view: needs foxglove-sdk, the [view] extra: {viewer.INSTALL_HINT}")
    if view and not 1 <= view_port <= 65535:
        fail(f"--view-port: {view_port} is not in 1..65535")
    code = run_with_progress(sc, out=out, keep_going=keep_going, wall_limit=wall_limit,
                             quiet=quiet, view=ViewOptions(view_port, view_host) if view else None,
                             template=template)
    raise typer.Exit(code)


def named_after_world(sc: config.Scenario) -> config.Scenario:
    """A user's world (a file) names its run, unless the scenario gave the run a name of its
    own: ``--world caves.png`` runs as ``caves-<id>``, not as the shipped scenario's."""
    import re

    from worldsim.worlds import BUILTIN

    if sc.world.name in BUILTIN or sc.run.id not in {*shipped_names(), "run"}:
        return sc
    stem = re.sub(r"[^A-Za-z0-9_-]", "-", Path(sc.world.name).stem)[:48].strip("-_")
    return config.replace(sc, {"run.id": stem or "world"})


def _check_out(out: Path) -> None:
    if out.exists() and not out.is_dir():
        fail(f"--out: {out} exists and is not a directory")
    above = next(p for p in out.absolute().parents if p.exists())
    if not above.is_dir():
        fail(f"--out: {above} is not a directory")


def check_startable(sc: config.Scenario) -> None:
    """What would only fail once the processes are up: the world file and its start places,
    netem's link table, the Zenoh settings."""
    from netem.link import LinkModel
    from swarm.transport import TransportError, zenoh_config
    from worldsim.worlds import WorldError, load_world

    try:
        LinkModel(sc.netem, sc.run.seed, sc.world.dt)
    except config.ConfigError as exc:
        fail(str(exc))
    try:
        zenoh_config(sc.zenoh, "launch")
    except config.ConfigError as exc:  # credentials, TLS files
        fail(str(exc))
    except TransportError as exc:  # a key or value zenoh refuses
        fail(f"zenoh.extra: {exc}")

    try:
        w = load_world(sc.world.name, sc.world)
    except WorldError as exc:
        fail(f"world.name: {exc}")
    if len(w.starts) < sc.run.agents:
        fail(f"run.agents: {sc.run.agents} UAVs, but world {w.name} has "
             f"{len(w.starts)} start positions")
    try:
        w.free_grid(sc.world.coverage_voxel)  # also checks the starts lie in free space
    except WorldError as exc:
        fail(f"world.name: {exc}")


def _shipped_or_default(world: str | None) -> str:
    """The scenario file shipped for a named world (maze, subt, small), else maze's."""
    return str(shipped_scenario(world or "maze") or shipped_scenario("maze"))


def main() -> None:  # pragma: no cover - console entry point
    app()


if __name__ == "__main__":  # pragma: no cover
    main()
