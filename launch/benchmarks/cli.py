"""The ``swarm bench`` commands of the micro-benchmarks, registered in one place.

Each benchmark module is imported inside its command, so ``swarm --help`` stays fast.
"""

from __future__ import annotations

import typer

from swarm.cliutil import fail, shipped_names, shipped_scenario

_JSON = typer.Option(False, "--json", help="One JSON object.")


def register(bench: typer.Typer) -> None:
    """Add tau, map, world, netem, speed and view to the ``bench`` group."""
    bench.command("tau")(bench_tau)
    bench.command("map")(bench_map)
    bench.command("world")(bench_world)
    bench.command("netem")(bench_netem)
    bench.command("speed")(bench_speed)
    bench.command("view")(bench_view)


def bench_tau(
    json_out: bool = _JSON,
    sizes: list[int] = typer.Option(None, "--sizes", help="Graph sizes (repeat; default "
                                    "300, 1000, 3000, 10000 nodes)."),
    uavs: list[int] = typer.Option(None, "--uavs", help="UAV counts (repeat; default 3, 10)."),
    repeats: int = typer.Option(None, "--repeats", help="Allocations timed per case "
                                "(default 25, 9 or 3 by size)."),
) -> None:
    """Time one allocation (extension + distances + partition + assignment), 12 combinations."""
    from launch.benchmarks import tau

    for flag, values in (("--sizes", sizes), ("--uavs", uavs)):
        if values and min(values) < 1:
            fail(f"{flag}: must be >= 1")
    if repeats is not None and repeats < 1:
        fail("--repeats: must be >= 1")
    tau.tau_bench(json_out, tuple(sizes or tau.SIZES), tuple(uavs or tau.UAVS), repeats)


def bench_map(json_out: bool = _JSON) -> None:
    """Time scan integration, GES update, planning-grid update and one graph update."""
    from launch.benchmarks.mapping import map_bench

    map_bench(json_out=json_out)


def bench_world(json_out: bool = _JSON,
                world: str = typer.Option("subt", "--world", help="maze | subt | small."),
                agents: int = typer.Option(3, "--agents", help="UAVs (scripted, no agents)."),
                sim_seconds: float = typer.Option(30.0, "--sim-seconds",
                                                  help="Simulated seconds timed."),
                ) -> None:
    """World-side wall ms per simulated s, by part (sensing, publishing, coverage, logging,
    decoding, motion), and rays/s."""
    if sim_seconds <= 0:
        fail("--sim-seconds: must be > 0")
    if agents < 1:
        fail("--agents: must be >= 1")
    if shipped_scenario(world) is None:
        fail(f"--world: {world!r} is not one of {', '.join(shipped_names())}")
    from launch.benchmarks.world import world_bench

    world_bench(json_out=json_out, world=world, uavs=agents, sim_seconds=sim_seconds)


def bench_netem(json_out: bool = _JSON) -> None:
    """Messages/s and MB/s netem relays (3 and 10 agents, 200 B and 10 KB, Glob, no loss)."""
    from launch.benchmarks.netem import netem_bench

    netem_bench(json_out=json_out)


def bench_speed(
    world: str = typer.Option("maze", "--world", help="maze | subt | small."),
    json_out: bool = _JSON,
    max_time: float = typer.Option(None, "--max-time", help="Stop after this sim time."),
    agents: int = typer.Option(3, "--agents", help="UAVs (one agent process each)."),
    cold_cache: bool = typer.Option(False, "--cold-cache", help="Start from an empty kernel "
                                    "cache (the warm-up compiles every kernel first)."),
    template: bool = typer.Option(True, "--template/--no-template", help="Fork the children "
                                  "from a warm template, or start each as a new interpreter."),
) -> None:
    """Run the whole stack (voronoi, loc, ext) and report its speed-up, CPU per process and
    the start-up apart."""
    from launch.benchmarks.speed import speed_bench

    if shipped_scenario(world) is None:
        fail(f"--world: {world!r} is not one of {', '.join(shipped_names())}")
    if agents < 1:
        fail("--agents: must be >= 1")
    speed_bench(world, json_out, max_time, agents=agents, cold_cache=cold_cache,
                template=template)


def bench_view(
    world: str = typer.Option("small", "--world", help="maze | subt | small."),
    json_out: bool = _JSON,
    max_time: float = typer.Option(None, "--max-time", help="Stop after this sim time."),
    repeats: int = typer.Option(
        3, "--repeats", help="Runs per case, interleaved (median, spread, paired increase)."),
) -> None:
    """CPU per simulated s of one run without --view, with a viewer, and with a client."""
    from launch.benchmarks.view import view_bench

    if repeats < 1:
        fail("--repeats: must be >= 1")
    view_bench(world, json_out, max_time, repeats)
