"""``swarm bench speed``: how much faster than real time the whole multi-process stack runs.

CPU per process is split at the first tick the launcher hears of (the world's first coverage
report): what came before it is start-up (imports, Zenoh sessions, the kernels' cache loaded),
the rest is the run. The start-up's wall runs from the launcher's ``start`` (after the kernel
warm-up) to that tick, with the launcher's own steps on the way (the router listening, every
child started, its own session open), and the template's CPU (launch/zygote.py; it ends once
it has forked them) is start-up too. The launcher is this process: its row is its own CPU
from the start on (the kernel warm-up before it excluded), as a grid's forked launcher pays
it. ``--cold-cache`` points numba at an empty cache directory, so the launcher's warm-up
compiles every kernel first (its wall time is shown apart: no process runs meanwhile).
"""

from __future__ import annotations

import json
import os
import tempfile
import time
from pathlib import Path

import typer

from launch import kernel_cache
from launch.run import Launch, Progress, write_metrics
from launch.zygote import proc_cpu
from swarm import config
from swarm.cliutil import shipped_scenario


def speed_bench(world: str, json_out: bool, max_time: float | None, agents: int = 3,
                cold_cache: bool = False, template: bool = True) -> None:
    """One maze (or other) run, ``agents`` agents, voronoi / loc / ext, timed end to end."""
    scenario_file = shipped_scenario(world)
    assert scenario_file is not None, f"no shipped scenario {world!r} (the CLI checks)"
    overrides = {"agent.method": "voronoi", "netem.comm": "loc", "agent.ext": "ext",
                 "run.agents": agents}
    if max_time is not None:
        overrides["run.max_time"] = max_time
    scenario = config.load(scenario_file, overrides)
    with tempfile.TemporaryDirectory(prefix="swarm-speed-") as tmp:
        saved = os.environ.get(kernel_cache.CACHE_ENV)
        if cold_cache:
            os.environ[kernel_cache.CACHE_ENV] = str(Path(tmp) / "numba")
        try:
            result = _timed_run(Launch(scenario, Path(tmp) / "run", template=template))
        finally:
            if cold_cache:
                _restore_env(kernel_cache.CACHE_ENV, saved)
    result = {"world": world, "agents": agents, "cold_cache": cold_cache,
              "template": template, **result}
    if json_out:
        typer.echo(json.dumps(result))
        return
    _print(result)


def _timed_run(run: Launch) -> dict:
    """Run to the end; wall and CPU per process, start-up (up to the first tick heard) apart."""
    warm_start = time.monotonic()
    kernel_cache.warm()  # Launch.start warms too: then the stamp says done at once
    warm_wall = time.monotonic() - warm_start
    startup: dict[str, float] = {}
    first_tick_wall: list[float] = []

    def on_progress(p: Progress, _wall: float) -> None:
        if not first_tick_wall and p.t > 0:
            first_tick_wall.append(time.monotonic() - began)
            startup.update({c.name: c.cpu for c in run.sup.children})
            startup["launcher"] = _own_cpu() - own_began

    began, own_began = time.monotonic(), _own_cpu()
    run.start()
    try:
        reason, failed = run.watch(on_progress)
    finally:
        wall = time.monotonic() - run.started
        run.finish()
    metrics = write_metrics(run.run_dir, wall, {"stop_reason": reason})
    cpu = {c.name: c.cpu for c in run.sup.children}  # the router relays every frame
    if run.sup.template_cpu:  # the template's CPU is all start-up: it ends once all are forked
        cpu["template"] = startup["template"] = run.sup.template_cpu
    cpu["launcher"] = _own_cpu() - own_began
    sim = metrics["sim_time"]
    per_sim_s = {name: 1000 * s / sim if sim else 0.0 for name, s in cpu.items()}
    after = {name: 1000 * (s - startup.get(name, 0.0)) / sim if sim else 0.0
             for name, s in cpu.items()}
    return {
        "speedup": sim / wall if wall else 0.0, "sim_time": sim, "wall_time": wall,
        "T_tot": metrics["T_tot"], "stop_reason": reason, "failed": [c.name for c in failed],
        "cpu_ms_per_sim_s": per_sim_s,
        "total_cpu_ms_per_sim_s": sum(per_sim_s.values()),
        "startup_cpu_s": startup,
        "startup_wall_s": first_tick_wall[0] if first_tick_wall else None,
        "startup_phases_s": dict(run.phases),
        "kernel_warm_wall_s": warm_wall,
        "run_cpu_ms_per_sim_s": after,
    }


def _own_cpu() -> float:
    """CPU seconds of this process, every thread, as every other row is read."""
    return proc_cpu(os.getpid())


def _restore_env(name: str, value: str | None) -> None:
    if value is None:
        os.environ.pop(name, None)
    else:
        os.environ[name] = value


def _print(result: dict) -> None:
    sim, wall = result["sim_time"], result["wall_time"]
    typer.echo(f"{result['world']}, {result['agents']} agents: {sim:.1f} s simulated in "
               f"{wall:.1f} s wall = x{result['speedup']:.1f} real time "
               f"(T_tot {result['T_tot']}, {result['stop_reason']}; children "
               + ("forked from the template" if result["template"] else "new interpreters")
               + ")")
    start = result["startup_wall_s"]
    typer.echo(f"kernel warm-up {result['kernel_warm_wall_s']:.1f} s wall "
               f"({'cold' if result['cold_cache'] else 'warm'} cache); first tick after "
               + ("-" if start is None else f"{start:.2f} s") + " wall: "
               + ", ".join(f"{name.replace('_', ' ')} {s:.2f}"
                           for name, s in result["startup_phases_s"].items()))
    typer.echo(f"{'process':<10} {'CPU ms per sim s':>18} {'start-up CPU s':>15} "
               f"{'after it, ms/sim s':>19}")
    for name, ms in result["cpu_ms_per_sim_s"].items():
        typer.echo(f"{name:<10} {ms:>18.1f} {result['startup_cpu_s'].get(name, 0.0):>15.2f} "
                   f"{result['run_cpu_ms_per_sim_s'][name]:>19.1f}")
    typer.echo(f"{'total':<10} {result['total_cpu_ms_per_sim_s']:>18.1f} "
               f"{sum(result['startup_cpu_s'].values()):>15.2f} "
               f"{sum(result['run_cpu_ms_per_sim_s'].values()):>19.1f}")
