"""The kernel cache: the launcher compiles once per install, and what it compiles is what a run
calls (else every process would still compile at its first tick)."""

from __future__ import annotations

import os
import subprocess
import sys
import textwrap

from launch import kernel_cache

RUN_AFTER_WARM = textwrap.dedent("""
    import importlib

    import numpy as np
    from agent.explorer import Explorer
    from agent.params import ExplorerParams
    from swarm import config
    from swarm.cliutil import shipped_scenario
    from launch import kernel_cache
    from worldsim.sim import Simulation
    from worldsim.worlds import load_world

    from numba.core.registry import CPUDispatcher

    modules = [importlib.import_module(name) for name in kernel_cache.KERNEL_MODULES]
    KERNELS = [f for m in modules for f in vars(m).values()
               if isinstance(f, CPUDispatcher) and f.py_func.__module__ == m.__name__
               and f.targetoptions.get("inline") != "always"]
    for m in modules:
        m.warm_kernels()
    warmed = [set(f.signatures) for f in KERNELS]
    scenario = config.load(shipped_scenario("small"))
    world = load_world("small", scenario.world)
    sim = Simulation(world, scenario.world, 1, seed=3)
    params = ExplorerParams.build(scenario.agent, scenario.world, world.box_min, world.box_max)
    ex = Explorer(0, params, seed=3)
    for k in range(40):  # scans, coverage, an allocation, paths, line of sight
        scans = {s.uav: s for s in sim.sense([0])} if sim.senses_now() else {}
        pose, scan = sim.poses().uavs[0], scans.get(0)
        d = ex.tick(k, sim.t, np.array(pose.position),
                    None if scan is None else (np.array(scan.origin), scan.ends, scan.hits),
                    [], velocity=np.array(pose.velocity))
        sim.command(0, d.path)
        sim.step()
    sim.close()
    from agent.mapping import decode_delta
    decode_delta(ex.knowledge.batches[ex.knowledge.stream][1].map_delta)  # a peer's batch
    extra = [f.__name__ for f, w in zip(KERNELS, warmed) if set(f.signatures) != w]
    print("extra:", extra)
""")


def test_the_warm_up_compiles_the_signatures_a_run_calls(tmp_path):
    env = {**os.environ, kernel_cache.CACHE_ENV: str(tmp_path)}  # a cold cache of its own
    out = subprocess.run([sys.executable, "-c", RUN_AFTER_WARM], env=env, capture_output=True,
                         text=True, timeout=300, check=True).stdout
    assert "extra: []" in out, out


def test_the_launcher_compiles_only_when_the_stamp_is_missing(tmp_path, monkeypatch):
    monkeypatch.setenv(kernel_cache.CACHE_ENV, str(tmp_path))
    calls = []

    class Done:
        returncode = 0

    monkeypatch.setattr(kernel_cache.subprocess, "run", lambda *a, **k: calls.append(a) or Done)
    assert kernel_cache.warm() is True
    assert kernel_cache.warm() is False
    assert len(calls) == 1
    assert list(tmp_path.glob("warm-*")), "the stamp is left in the cache directory"


def test_the_cache_lives_in_the_users_cache_directory(monkeypatch, tmp_path):
    monkeypatch.delenv(kernel_cache.CACHE_ENV, raising=False)
    monkeypatch.setenv("XDG_CACHE_HOME", str(tmp_path))
    kernel_cache.use_user_cache()
    assert os.environ[kernel_cache.CACHE_ENV] == str(tmp_path / "swarm-explore" / "numba")
