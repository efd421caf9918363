"""The grid on a Dask cluster across 'hosts': the scheduler and the grid's client in one
network namespace, two workers in two others (tests/e2e/netns.py), each worker running whole
``swarm launch`` runs on its own loopback. The runs it gathers are the runs a local grid makes
for the same seeds, to the digit."""

from __future__ import annotations

import json
import subprocess
import sys
import time
from pathlib import Path

import pytest

from launch.grid import grid, run_grid
from tests.e2e.netns import Star, star, start_in, stop
from tests.paths import ROOT

pytestmark = pytest.mark.timeout(300)
PORT = 8786
CLOCK_KEYS = {"wall_time", "speedup", "log_ends", "tau"}
"""metrics.json fields that depend on the machine, not on the run."""
GRID = ["--world", "small", "--agents", "2", "--runs", "1", "--max-time", "8", "--comm", "loc",
        "--ext", "ext", "--method", "voronoi", "--method", "kmedoids", "--no-report"]
SPECS = grid(["small"], 1, methods=["voronoi", "kmedoids"], comms=["loc"], exts=["ext"],
             agents=2, max_time=8.0)
"""The runs GRID asks for."""


def _workers_joined(net: Star, log: Path, want: int, deadline: float) -> None:
    probe = ("import sys, distributed; c = distributed.Client(sys.argv[1], timeout='10s'); "
             "print(len(c.scheduler_info()['workers']))")
    while time.monotonic() < deadline:
        got = subprocess.run(["ip", "netns", "exec", net.hub, sys.executable, "-c", probe,
                              f"tcp://127.0.0.1:{PORT}"], capture_output=True, text=True,
                             timeout=60)
        if got.returncode == 0 and got.stdout.strip() == str(want):
            return
        time.sleep(1.0)
    pytest.fail(f"{want} workers never joined the scheduler:\n{log.read_text()[-2000:]}")


def _metrics(root: Path, spec_dir: Path) -> dict:
    m = json.loads((root / spec_dir / "metrics.json").read_text())
    return {k: v for k, v in m.items() if k not in CLOCK_KEYS}


def test_a_grid_on_workers_in_other_namespaces_equals_the_local_grid(tmp_path: Path) -> None:
    pytest.importorskip("distributed", reason="dask.distributed is not installed "
                        "(pip install 'swarm-explore[cluster]')")
    with star(2) as net:
        procs = [start_in(net.hub, tmp_path / "scheduler.log", "-m",
                          "distributed.cli.dask_scheduler", "--host", "0.0.0.0", "--port",
                          str(PORT), "--no-dashboard")]
        try:
            for k, ns in enumerate(net.spokes):
                procs.append(start_in(
                    ns, tmp_path / f"worker-{k}.log", "-m", "distributed.cli.dask_worker",
                    f"tcp://{net.hub_address(k)}:{PORT}", "--host", net.spoke_address(k),
                    "--nthreads", "1", "--nworkers", "1", "--no-dashboard"))
            _workers_joined(net, tmp_path / "scheduler.log", 2, time.monotonic() + 90)
            cluster_out = tmp_path / "cluster"
            client = subprocess.run(  # the README's `swarm bench paper --cluster tcp://...`
                ["ip", "netns", "exec", net.hub, sys.executable, "-m", "launch.cli", "bench",
                 "paper", *GRID, "--jobs", "2", "--cluster", f"tcp://127.0.0.1:{PORT}",
                 "--out", str(cluster_out)], cwd=ROOT, capture_output=True, text=True,
                timeout=200)
            assert client.returncode == 0, client.stderr[-3000:]
        finally:
            stop(procs)
    local_out = tmp_path / "local"
    assert all(o.ok for o in run_grid(SPECS, local_out, jobs=2, echo=lambda _m: None))
    for spec in SPECS:
        assert _metrics(cluster_out, spec.rel_dir) == _metrics(local_out, spec.rel_dir), spec
        assert (cluster_out / spec.rel_dir / "world.mcap").exists()
    # each run was made on a worker in its own namespace, one run each
    done = [line for line in client.stderr.splitlines() if line.startswith("[")]
    ran_on = sorted(line.rsplit(" on ", 1)[1].rsplit(":", 1)[0] for line in done)
    assert ran_on == [f"tcp://{net.spoke_address(k)}" for k in range(2)], client.stderr
