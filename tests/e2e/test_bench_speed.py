"""``swarm bench speed`` through the real CLI: a short run of real processes, its CPU table."""

from __future__ import annotations

import json
import subprocess
import sys

from tests.paths import ROOT


def test_bench_speed_reports_every_process_and_the_launcher() -> None:
    out = subprocess.run(
        [sys.executable, "-m", "launch.cli", "bench", "speed", "--world", "small",
         "--max-time", "3", "--json"],
        cwd=ROOT, capture_output=True, text=True, timeout=180, check=True)
    result = json.loads(out.stdout.strip().splitlines()[-1])
    cpu = result["cpu_ms_per_sim_s"]
    assert {"router", "netem", "world", "agent-0", "agent-1", "launcher"} <= set(cpu)
    assert result["sim_time"] >= 3.0
    assert cpu["launcher"] > 0.0  # it watched the run: its own CPU is counted, not left out
    assert 0.0 < result["startup_cpu_s"]["launcher"] <= cpu["launcher"] * result["sim_time"] / 1e3
    assert abs(result["total_cpu_ms_per_sim_s"] - sum(cpu.values())) < 1e-6
