"""Grid outputs (results.csv, table.md, figures), ``swarm report`` and ``swarm plot``."""

from __future__ import annotations

import csv
import json
import re
from pathlib import Path

import pytest
from typer.testing import CliRunner

import launch.evaluate
from launch.findings import bootstrap_ci
from launch.grid import COMMS, EXTS, METHODS
from launch.report import build, ranks, resample_curves
from swarm import logs
from swarm.logs import McapLog

PNG = b"\x89PNG"


cli = launch.evaluate.standalone_app


def run_config(run: Path, *, world: str = "small", method: str = "voronoi",
               comm: str = "loc", ext: str = "ext", seed: int = 0, agents: int = 2) -> None:
    run.mkdir(parents=True, exist_ok=True)
    (run / "config.toml").write_text(
        f'[run]\nid = "r{seed}"\nseed = {seed}\nagents = {agents}\ngoal = 0.95\n'
        f'[world]\nname = "{world}"\n[agent]\nmethod = "{method}"\nmetric = "geodesic"\n'
        f'ext = "{ext}"\n[netem]\ncomm = "{comm}"\n')


def fake_grid(root: Path, seeds: int = 3, world: str = "small",
              ) -> dict[tuple[str, str, str], float]:
    """A grid whose T_tot is known per configuration: base + seed; one run misses the goal."""
    base: dict[tuple[str, str, str], float] = {}
    for c, comm in enumerate(COMMS):
        for e, ext in enumerate(EXTS):
            for m, method in enumerate(METHODS):
                base[(comm, ext, method)] = 100.0 + 10 * (e * 2 + m) + 5 * c
                for seed in range(seeds):
                    run = root / "runs" / f"{world}-{method}-geodesic-{comm}-{ext}" / str(seed)
                    run_config(run, world=world, method=method, comm=comm, ext=ext, seed=seed)
                    t_tot = base[(comm, ext, method)] + seed
                    missed = (comm, ext, method, seed) == ("loc", "samp", "kmedoids", 2)
                    metrics = {"T_tot": None if missed else t_tot, "D_avg": 2 * t_tot,
                               "D_std": 1.0, "tau": 0.01, "rho_conn": 0.2, "B_tot": 50.0,
                               "V_s_disc": None if method == "voronoi" else 3.0,
                               "V_c_disc": None if method == "voronoi" else 4.0 + e,
                               "overlap": 0.3, "collisions": 0, "coverage_final": 0.96,
                               "sim_time": t_tot, "wall_time": 10.0, "stop_reason": "goal",
                               "lost_uavs": [], "interrupted_logs": [],
                               "coverage_curve": [[0, 0.1], [t_tot, 0.96]]}
                    (run / "metrics.json").write_text(json.dumps(metrics))
    return base


def table_rows(table: str) -> dict[tuple[str, str], list[str]]:
    out = {}
    for line in table.splitlines():
        cells = [c.strip() for c in line.strip("|").split("|")]
        if len(cells) == 12 and cells[0] in ("Std", "Ext (ours)", "Samp"):
            out[(cells[0], cells[1])] = cells[2:]
    return out


def test_results_csv_has_one_tidy_row_per_run(tmp_path: Path) -> None:
    fake_grid(tmp_path)
    build(tmp_path)
    with open(tmp_path / "results.csv") as f:
        rows = list(csv.DictReader(f))
    assert len(rows) == 2 * 3 * 2 * 3
    row = next(r for r in rows if r["config"] == "small-kmedoids-geodesic-glob-ext"
               and r["seed"] == "1")
    assert (row["world"], row["method"], row["metric"], row["comm"], row["ext"]) == (
        "small", "kmedoids", "geodesic", "glob", "ext")
    assert float(row["T_tot"]) == 100 + 10 * 3 + 1 and row["wall_time"] == "10.0"
    assert {"D_avg", "V_s_disc", "V_c_disc", "overlap", "B_tot", "tau"} <= set(row)


def test_table_has_the_paper_layout_with_cis_best_bold_second_underlined(tmp_path: Path) -> None:
    fake_grid(tmp_path)
    build(tmp_path)
    table = (tmp_path / "table.md").read_text()
    assert "Glob T_tot | Glob D_avg | Loc T_tot | Loc D_avg | Loc D_std | Loc rho_conn" in table
    rows = table_rows(table)
    assert len(rows) == 6
    # Glob T_tot: Std-Voronoi (100..102, mean 101) best, Std-K-medoid (111) second.
    assert rows[("Std", "Voronoi")][0].startswith("**101.0** [100.")
    assert rows[("Std", "K-medoid")][0].startswith("<u>111.0</u>")
    assert "**" not in rows[("Samp", "Voronoi")][0]
    # Loc Samp-K-medoid: 2 of 3 runs reached the goal (155, 156 -> 155.5).
    assert rows[("Samp", "K-medoid")][2].startswith("155.5") and "(2/3)" in \
        rows[("Samp", "K-medoid")][2]
    assert rows[("Std", "Voronoi")][7] == "--"  # V_s,disc: K-medoids only
    assert rows[("Std", "K-medoid")][8].startswith("**4.00**")  # V_c ranked, lower better
    assert not rows[("Std", "K-medoid")][5].startswith("**")  # rho_conn is not ranked


def test_the_subt_table_puts_the_papers_mean_under_each_cell_it_has(tmp_path: Path) -> None:
    fake_grid(tmp_path, world="subt")
    build(tmp_path)
    rows = table_rows((tmp_path / "table.md").read_text())
    assert rows[("Std", "Voronoi")][0].endswith("<br>paper 267.8")  # Glob T_tot
    assert rows[("Ext (ours)", "K-medoid")][4].endswith("<br>paper 5.50")  # Loc D_std
    assert "paper" not in rows[("Std", "K-medoid")][7]  # V_s,disc: not in our copy
    fake_grid(tmp_path / "m")
    build(tmp_path / "m")
    assert "paper" not in (tmp_path / "m" / "table.md").read_text()  # no paper cells


def test_report_is_deterministic_and_draws_the_figures(tmp_path: Path) -> None:
    fake_grid(tmp_path)
    info = build(tmp_path)
    first = (tmp_path / "table.md").read_text()
    assert build(tmp_path) == info and (tmp_path / "table.md").read_text() == first
    assert info["figures"] == ["fig_T_tot.png", "fig_D_avg.png", "fig_coverage.png"]
    for name in info["figures"]:
        assert (tmp_path / name).read_bytes()[:4] == PNG


def test_bootstrap_ci_is_seeded_and_brackets_the_mean() -> None:
    vals = [1.0, 2.0, 3.0, 4.0, 10.0]
    mean, lo, hi = bootstrap_ci(vals)
    assert mean == pytest.approx(4.0) and lo < mean < hi
    assert bootstrap_ci(vals) == (mean, lo, hi)
    assert bootstrap_ci([5.0, 5.0]) == (5.0, 5.0, 5.0)
    assert bootstrap_ci([]) is None
    assert ranks({"a": 3.0, "b": 1.0, "c": 2.0, "d": None}) == {"b": 1, "c": 2}


def test_curves_hold_their_last_value_after_a_run_ends() -> None:
    t, v = resample_curves([[[0, 0.0], [2, 1.0]], [[0, 0.0], [4, 0.5]]])
    assert list(t) == [0, 1, 2, 3, 4]
    assert list(v[0]) == [0, 0.5, 1, 1, 1]


# --------------------------------------------------------------------------- commands


def synthetic_run(run: Path) -> None:
    """A K-medoids run of 2 UAVs on the small world, 10 s, with one graph snapshot."""
    run_config(run, method="kmedoids")
    with McapLog(run / "world.mcap") as log:
        for k in range(101):
            t = k / 10
            log.write("/world/poses", t, {"k": k, "t": t, "uavs": [
                {"uav": i, "position": [1.5 + 0.3 * t, 1.5 + i, 1.25], "velocity": [0, 0, 0],
                 "distance": 0.3 * t, "collisions": 0, "lost": False} for i in range(2)]})
            log.write("/world/coverage", t, {"k": k, "t": t, "fraction": t / 20,
                                             "seen_m3": t, "free_m3": 20.0,
                                             "multi_seen_m3": t / 4})
        log.write("/world/drops", 10.0, {"t": 10.0, "k": 100, "final": True,
                                         "drops": {"malformed": 2}})
        log.write("/world/events", 10.0, {"t": 10.0, "k": 100, "event": "stop", "uav": -1,
                                          "detail": "goal"})
    with McapLog(run / "netem.mcap") as log:
        log.write("/netem/sent", 0.0, {"t": 0, "k": 0, "src": 0, "dst": -1, "bytes": 125000})
        log.write("/netem/drops", 10.0, {"t": 10.0, "k": 100, "final": True, "drops": {}})
    blue, orange = (0.12, 0.47, 0.71), (1.0, 0.5, 0.05)
    spheres = [logs.sphere((2, 2, 1), 0.6, logs.color(*blue)),
               logs.sphere((3, 2, 1), 0.45, logs.color(*orange)),
               logs.sphere((7, 7, 1), 0.45, logs.color(*orange, 0.35)),
               logs.sphere((2, 2, 1), 1.0, logs.color(*blue, 0.5))]
    grey = logs.color(0.3, 0.3, 0.3)
    lines = [logs.line_list([(2, 2, 1), (3, 2, 1), (3, 2, 1), (7, 7, 1)], grey),
             logs.line_list([(2, 2, 1), (3, 2, 1)], logs.color(1, 0, 0))]
    for i in range(2):
        with McapLog(run / f"agent-{i}.mcap") as log:
            log.write("/agent/status", 5.0, {"uav": i, "allocated": True, "tau_ms": 2.0,
                                             "medoids": {str(i): [2, 2, 1]}})
            log.write("/agent/graph", 5.0, logs.scene_update(
                [logs.entity(f"uav{i}/graph", 5.0, spheres=spheres, lines=lines)]))
            log.write("/agent/summary", 10.0, {"uav": i, "drops": {"wrong_type": i}})
    (run / "metrics.json").write_text(json.dumps({"wall_time": 3.5, "stop_reason": "goal",
                                                  "T_tot": 123.0}))


def test_report_run_dir_recomputes_and_keeps_the_launchers_keys(tmp_path: Path) -> None:
    synthetic_run(tmp_path)
    res = CliRunner().invoke(cli(), ["report", str(tmp_path), "--json"])
    assert res.exit_code == 0, res.output
    m = json.loads(res.stdout)
    assert m["T_tot"] is None and m["overlap"] == pytest.approx(0.25)
    assert m["B_tot"] == pytest.approx(0.5) and m["tau"] == pytest.approx(0.002)
    assert m["wall_time"] == 3.5 and m["stop_reason"] == "goal"
    assert json.loads((tmp_path / "metrics.json").read_text()) == m
    assert m["interrupted"] is False and m["interrupted_t"] is None
    assert m["drops"] == {"world": {"malformed": 2}, "netem": {}, "agent-0": {},
                          "agent-1": {"wrong_type": 1}} and m["drops_total"] == 3
    text = CliRunner().invoke(cli(), ["report", str(tmp_path)]).stdout
    assert re.search(r"D_avg\s+3\b", text) and re.search(r"interrupted\s+none", text)
    assert re.search(r"mean_speed\s+\d", text) and "targets ended" in text
    assert re.search(r"drops\s+3 \(agent-1: wrong_type 1; world: malformed 2\)", text)


def test_report_grid_dir_rebuilds_the_outputs(tmp_path: Path) -> None:
    fake_grid(tmp_path, seeds=2)
    res = CliRunner().invoke(cli(), ["report", str(tmp_path)])
    assert res.exit_code == 0, res.output
    assert "24 runs" in res.stdout and "| Scope | Method |" in res.stdout
    assert (tmp_path / "results.csv").exists() and (tmp_path / "fig_coverage.png").exists()


def test_plot_draws_walls_trajectories_and_the_graph(tmp_path: Path) -> None:
    synthetic_run(tmp_path / "run")
    png = tmp_path / "top.png"
    res = CliRunner().invoke(cli(), ["plot", str(tmp_path / "run"), "--png", str(png),
                                     "--time", "7", "--uav", "1"])
    assert res.exit_code == 0, res.output
    assert png.read_bytes()[:4] == PNG
    assert "t = 7.0 s" in res.stdout and "3 nodes, 1 extension, 1 medoids" in res.stdout
    res = CliRunner().invoke(cli(), ["plot", str(tmp_path / "run"), "--png", str(png),
                                     "--time", "2"])
    assert "0 nodes" in res.stdout  # no snapshot before 5 s


@pytest.mark.parametrize("args, message", [
    (["report", "/nonexistent/dir"], "neither a run directory"),
    (["plot", "/nonexistent/dir", "--png", "x.png"], "not a run directory"),
    (["bench", "paper", "--world", "atlantis", "--out", "g"], "--world: unknown world"),
    (["bench", "paper", "--world", "small", "--metric", "manhattan", "--out", "g"],
     "--metric"),
    (["bench", "paper", "--world", "small", "--ext", "big", "--out", "g"], "--ext"),
    (["bench", "paper", "--world", "small", "--runs", "0", "--out", "g"], "--runs"),
    (["bench", "paper", "--study", "celll", "--out", "g"], "--study: 'celll'"),
])
def test_bad_input_is_one_clear_line_and_a_nonzero_exit(args: list[str], message: str,
                                                        tmp_path: Path) -> None:
    res = CliRunner().invoke(cli(), args)
    assert res.exit_code == 2
    lines = res.stderr.strip().splitlines()
    assert len(lines) == 1 and lines[0].startswith("error: ") and message in lines[0]


def test_plot_rejects_a_uav_the_run_does_not_have(tmp_path: Path) -> None:
    synthetic_run(tmp_path)
    res = CliRunner().invoke(cli(), ["plot", str(tmp_path), "--png", str(tmp_path / "p.png"),
                                     "--uav", "5"])
    assert res.exit_code == 2 and "--uav: 5" in res.stderr


def test_a_run_of_a_users_world_file_is_named_after_the_file(tmp_path: Path) -> None:
    from launch.report import row_of

    run = tmp_path / "runs" / "caves-voronoi-geodesic-loc-ext" / "0"
    run_config(run, world="/home/me/worlds/caves.png")
    (run / "metrics.json").write_text(json.dumps({"T_tot": 50.0, "mean_speed": 1.04}))
    row = row_of(run, tmp_path)
    assert row["world"] == "caves" and row["config"] == "caves-voronoi-geodesic-loc-ext"
    assert row["mean_speed"] == 1.04
