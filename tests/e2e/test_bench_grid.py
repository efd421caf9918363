"""The paper grid: enumeration, a tiny real grid (resume, failures, interrupt), and Dask."""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import time
import tomllib
from pathlib import Path

import pytest
from typer.testing import CliRunner

import launch.evaluate
from launch.grid import RunSpec, grid, is_done, run_grid

pytestmark = pytest.mark.timeout(240)
TINY = ["--world", "small", "--agents", "2", "--runs", "1", "--max-time", "6",
        "--comm", "loc", "--ext", "ext", "--method", "voronoi", "--method", "kmedoids",
        "--set", "agent.replan=immediate"]
APP_SCRIPT = """
import typer, launch.evaluate
app = typer.Typer(); bench = typer.Typer(); app.add_typer(bench, name="bench")
app.callback()(lambda: None)
launch.evaluate.register(app, bench)
app()
"""


cli = launch.evaluate.standalone_app


def test_grid_enumerates_methods_comms_exts_seeds_per_world() -> None:
    specs = grid(["maze", "subt"], 20, metrics=["geodesic", "euclidean"])
    assert len(specs) == 2 * 2 * 2 * 2 * 3 * 20
    assert len({s.rel_dir for s in specs}) == len(specs)
    first = specs[: len(specs) // 20]
    assert {s.seed for s in first} == {0}  # every configuration before the next seed
    s = RunSpec("maze", "kmedoids", "euclidean", "loc", "samp", 3, 3, 100.0)
    assert s.rel_dir == Path("runs/maze-kmedoids-euclidean-loc-samp/3")
    argv = s.argv(Path("/o"))
    assert argv[1:4] == ["-m", "launch.cli", "launch"]
    for flag, value in (("--method", "kmedoids"), ("--metric", "euclidean"), ("--comm", "loc"),
                        ("--ext", "samp"), ("--seed", "3"), ("--agents", "3"),
                        ("--max-time", "100.0"), ("--out", "/o")):
        assert argv[argv.index(flag) + 1] == value
    assert "--quiet" in argv and "--wall-limit" not in argv
    (own,) = grid(["examples/worlds/tunnels.png"], 1, methods=["voronoi"], comms=["loc"],
                  exts=["ext"])
    assert own.config == "tunnels-voronoi-geodesic-loc-ext"  # a user's world by its name
    argv = own.argv(Path("/o"))
    assert Path(argv[argv.index("--world") + 1]) == Path("examples/worlds/tunnels.png").resolve()


def test_tiny_grid_runs_reports_and_resumes(tmp_path: Path, monkeypatch) -> None:
    out = tmp_path / "grid"
    monkeypatch.chdir(tmp_path)  # a relative --out, as docs/results is given
    res = CliRunner().invoke(cli(), ["bench", "paper", *TINY, "--jobs", "2", "--out", "grid"])
    assert res.exit_code == 0, res.output
    runs = sorted(p.parent for p in out.glob("runs/*/*/metrics.json"))
    assert [r.parent.name for r in runs] == ["small-kmedoids-geodesic-loc-ext",
                                             "small-voronoi-geodesic-loc-ext"]
    for r in runs:
        m = json.loads((r / "metrics.json").read_text())
        assert m["agents"] == 2 and m["sim_time"] == pytest.approx(6.0)
        assert m["overlap"] is not None and m["coverage_curve"]
    cfgs = [tomllib.loads((r / "config.toml").read_text()) for r in runs]
    assert len({c["run"]["id"] for c in cfgs}) == 2  # each run its own run id
    assert {c["agent"]["replan"] for c in cfgs} == {"immediate"}  # --set reached every run
    assert len({c["zenoh"]["connect"][0] for c in cfgs}) == 2  # and its own router port
    assert (out / "results.csv").read_text().count("\n") == 3
    assert (out / "table.md").exists() and (out / "fig_T_tot.png").exists()
    assert "2 runs, 0 already done, 2 to run" in res.output
    info = json.loads((out / "grid.json").read_text())
    assert info["jobs"] == 2 and [s["runs"] for s in info["sessions"]] == [2]
    assert info["sessions"][0]["wall"] > 0
    findings = (out / "findings.md").read_text()
    assert "h at 2 at once" in findings  # the grid's wall time, from its runs
    assert "measured wall time" in findings and "1 session (2 runs run" in findings

    stamps = {r: (r / "metrics.json").stat().st_mtime_ns for r in runs}
    (runs[0] / "metrics.json").unlink()  # as if that run had been cut short
    res = CliRunner().invoke(cli(), ["bench", "paper", *TINY, "--out", str(out)])
    assert res.exit_code == 0, res.output
    assert "2 runs, 1 already done, 1 to run" in res.output
    assert (runs[1] / "metrics.json").stat().st_mtime_ns == stamps[runs[1]]  # never redone
    assert (runs[0] / "metrics.json").exists()
    sessions = json.loads((out / "grid.json").read_text())["sessions"]
    assert [s["runs"] for s in sessions] == [2, 1]  # the grid's time is both sessions'


def test_failed_runs_are_recorded_and_do_not_stop_the_grid(tmp_path: Path) -> None:
    # The small world has 8 start positions: 9 UAVs make its world process fail at once.
    specs = grid(["small"], 1, methods=["voronoi"], comms=["glob"], exts=["std"], agents=9,
                 max_time=3.0)
    messages: list[str] = []
    outcomes = run_grid(specs, tmp_path, jobs=1, echo=messages.append)
    assert len(outcomes) == 1 and not outcomes[0].ok
    entry = json.loads((tmp_path / "failures.jsonl").read_text().splitlines()[0])
    assert entry["run"] == "small-voronoi-geodesic-glob-std/0" and entry["reason"]
    assert any("FAIL" in m for m in messages)


def _processes_mentioning(text: str) -> list[int]:
    pids = []
    for d in Path("/proc").iterdir():
        if d.name.isdigit() and int(d.name) != os.getpid():
            try:
                if text in (d / "cmdline").read_bytes().decode(errors="replace"):
                    pids.append(int(d.name))
            except OSError:
                continue
    return pids


@pytest.mark.parametrize("sig", [signal.SIGINT, signal.SIGTERM], ids=["sigint", "sigterm"])
def test_interrupted_grid_stops_its_runs_and_keeps_none_half_done(tmp_path: Path,
                                                                  sig: int) -> None:
    out = tmp_path / "grid"
    args = ["bench", "paper", *TINY[:6], "--max-time", "600", "--comm", "loc", "--ext", "ext",
            "--method", "voronoi", "--jobs", "1", "--no-report", "--out", str(out)]
    # SIGINT comes in ignored, as for a background job of a non-interactive shell (a CI
    # script): the grid must still stop on it.
    proc = subprocess.Popen([sys.executable, "-c", APP_SCRIPT, *args], cwd=tmp_path,
                            stderr=subprocess.PIPE, text=True,
                            preexec_fn=lambda: signal.signal(signal.SIGINT, signal.SIG_IGN))
    deadline = time.monotonic() + 60
    run_dir = out / "runs" / "small-voronoi-geodesic-loc-ext" / "0"
    while time.monotonic() < deadline and not (run_dir / "world.mcap").exists():
        time.sleep(0.2)
    time.sleep(0.5)  # into the run, well before a small run's goal even on a busy machine
    proc.send_signal(sig)
    try:
        _, err = proc.communicate(timeout=90)
    except subprocess.TimeoutExpired:
        proc.kill()
        log = run_dir / "launch.log"
        pytest.fail(f"the grid did not stop: {proc.communicate()[1]}\n"
                    f"{log.read_text() if log.exists() else 'no launch.log'}")
    assert proc.returncode == 130, err
    assert "run the same command again" in err
    assert not is_done(out, grid(["small"], 1, methods=["voronoi"], comms=["loc"],
                                 exts=["ext"])[0])
    assert (run_dir / "world.mcap").exists()  # the run finished its logs before stopping
    assert _processes_mentioning(str(run_dir)) == []


def test_grid_on_a_local_dask_cluster_gathers_the_run_directories(tmp_path: Path) -> None:
    pytest.importorskip("distributed", reason="dask.distributed is not installed "
                        "(pip install 'swarm-explore[cluster]')")
    from distributed import LocalCluster

    specs = grid(["small"], 1, methods=["voronoi", "kmedoids"], comms=["glob"], exts=["std"],
                 agents=2, max_time=6.0)
    with LocalCluster(n_workers=2, threads_per_worker=1, processes=True,
                      dashboard_address=None) as cluster:
        outcomes = run_grid(specs, tmp_path, jobs=2, cluster=cluster.scheduler_address,
                            echo=lambda _m: None)
    assert [o.ok for o in outcomes] == [True, True]
    for s in specs:
        run = tmp_path / s.rel_dir
        assert is_done(tmp_path, s)
        assert {"config.toml", "world.mcap", "netem.mcap", "agent-0.mcap", "agent-1.mcap",
                "launch.log"} <= {p.name for p in run.iterdir()}
        assert (run / "logs" / "world.log").exists()
        m = json.loads((run / "metrics.json").read_text())
        assert m["sim_time"] == pytest.approx(6.0) and m["interrupted_logs"] == []
