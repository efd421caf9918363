"""grid.json: what a grid asked for, merged across invocations, and each session's record."""

from __future__ import annotations

import json
import subprocess
import sys
from pathlib import Path

from launch.grid import Outcome, code_version, grid, record_session, write_grid_file
from tests.paths import ROOT


def test_sessions_accumulate_and_a_study_adds_its_configurations(tmp_path: Path) -> None:
    paper = grid(["maze"], 2, methods=["voronoi"], comms=["loc"], exts=["std", "ext"])
    write_grid_file(tmp_path, paper, 2, None)
    record_session(tmp_path, 1000.0, 2, None, [Outcome(paper[0], True, 0, 10.0)])
    euclid = grid(["maze"], 1, metrics=["euclidean"], methods=["voronoi"], comms=["loc"])
    write_grid_file(tmp_path, euclid, 1, None)
    record_session(tmp_path, 2000.0, 1, None, [Outcome(euclid[0], False, 1, 5.0)],
                   "euclidean-loc", [s.config for s in euclid])
    info = json.loads((tmp_path / "grid.json").read_text())
    assert info["runs"] == 2 and info["jobs"] == 1
    assert "maze-voronoi-geodesic-loc-ext" in info["configs"]
    assert "maze-voronoi-euclidean-loc-samp" in info["configs"]
    assert [(s["started"], s["jobs"], s["runs"], s["ok"]) for s in info["sessions"]] == [
        (1000.0, 2, 1, 1), (2000.0, 1, 1, 0)]
    assert all(s["code"] == code_version() for s in info["sessions"])
    env = info["sessions"][0]["environment"]  # what the last digits depend on, beside the code
    import numpy
    assert env["numpy"] == numpy.__version__ and env["python"] == sys.version.split()[0]
    assert set(env) >= {"cpu", "scipy", "numba", "eclipse-zenoh", "pybullet"}
    assert [s["study"] for s in info["sessions"]] == ["paper", "euclidean-loc"]
    assert info["sessions"][0]["configs"] == ["maze-voronoi-geodesic-loc-std"]  # what it ran
    assert info["sessions"][1]["configs"] == sorted({s.config for s in euclid})


def test_the_code_version_is_the_checkouts_commit() -> None:
    head = subprocess.run(["git", "rev-parse", "--short=12", "HEAD"], cwd=ROOT,
                          capture_output=True, text=True)
    if head.returncode != 0:  # not a git checkout: the installed version
        assert code_version().startswith("swarm-explore ")
        return
    assert code_version().removesuffix("+dirty") == head.stdout.strip()
