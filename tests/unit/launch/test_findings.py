"""The paper's claims checked on hand-made grid rows whose answers are known."""

from __future__ import annotations

from typing import Any

from launch.findings import compare, findings, findings_markdown, runs_summary
from launch.grid import COMMS, EXTS, METHODS


def grid_rows(world: str, t_tot: Any, d_std: Any, seeds: int = 5) -> list[dict[str, Any]]:
    """One row per configuration and seed; t_tot(comm, ext, method, seed) and d_std(...)."""
    rows = []
    for comm in COMMS:
        for ext in EXTS:
            for method in METHODS:
                for seed in range(seeds):
                    t = t_tot(comm, ext, method, seed)
                    rows.append({"world": world, "method": method, "comm": comm, "ext": ext,
                                 "metric": "geodesic",
                                 "config": f"{world}-{method}-geodesic-{comm}-{ext}",
                                 "seed": seed, "T_tot": t, "wall_time": 100.0 + seed,
                                 "coverage_final": 0.93 if t is None else 0.95,
                                 "collisions": 0, "sim_time": 1500.0 if t is None else t,
                                 "D_avg": 300.0, "D_std": d_std(comm, ext, method, seed),
                                 "rho_conn": 0.2, "B_tot": 20.0})
    return rows


def verdicts(rows: list[dict[str, Any]]) -> dict[tuple[str, str, str], str]:
    return {(f.claim, f.world, f.subject): f.verdict for f in findings(rows)}


def test_clear_differences_hold_and_reversed_ones_do_not() -> None:
    # SubT: Ext halves D_std for both methods; Voronoi 100 s faster; Glob 50 s faster.
    rows = grid_rows(
        "subt",
        t_tot=lambda c, e, m, s: 300.0 + (100 if m == "kmedoids" else 0)
        + (50 if c == "loc" else 0) + s,
        d_std=lambda c, e, m, s: (5.0 if e == "ext" else 10.0) + 0.1 * s)
    v = verdicts(rows)
    assert v[("Ext lowers D_std under Loc", "subt", "Voronoi-Loc: Ext vs Std")] == "holds"
    assert v[("Ext lowers D_std under Loc", "subt", "K-medoid-Loc: Ext vs Std")] == "holds"
    assert v[("Voronoi beats K-medoid on T_tot", "subt",
              "Loc, all extensions: Voronoi vs K-medoid")] == "holds"
    assert v[("Glob beats Loc in SubT", "subt", "Voronoi, all extensions: Glob vs Loc")] \
        == "holds"
    # The same grid with Loc faster: the SubT claim is reversed.
    rows = grid_rows("subt", t_tot=lambda c, e, m, s: 300.0 + (50 if c == "glob" else 0) + s,
                     d_std=lambda c, e, m, s: 10.0 + s)
    v = verdicts(rows)
    assert v[("Glob beats Loc in SubT", "subt", "K-medoid, all extensions: Glob vs Loc")] \
        == "does not hold"
    assert v[("Ext lowers D_std under Loc", "subt", "K-medoid-Loc: Ext vs Std")] \
        == "does not hold, within noise"


def test_maze_scope_matters_little_only_when_the_means_are_close() -> None:
    close = grid_rows("maze", t_tot=lambda c, e, m, s: 250.0 + (3 if c == "loc" else 0)
                      + 20 * ((s * 7 + len(e)) % 5), d_std=lambda *a: 5.0)
    assert verdicts(close)[("In Maze the comm scope matters little", "maze",
                            "Voronoi, all extensions: Glob vs Loc")] == "holds"
    # a consistent 3% (p < 0.05) is still little
    consistent = grid_rows("maze", t_tot=lambda c, e, m, s: 250.0 + (8 if c == "loc" else 0) + s,
                           d_std=lambda *a: 5.0)
    f = next(f for f in findings(consistent) if f.claim.startswith("In Maze")
             and f.subject.startswith("Voronoi"))
    assert f.comparison is not None and f.comparison.significant and f.verdict == "holds"
    far = grid_rows("maze", t_tot=lambda c, e, m, s: 250.0 + (100 if c == "loc" else 0) + s,
                    d_std=lambda *a: 5.0)
    assert verdicts(far)[("In Maze the comm scope matters little", "maze",
                          "Voronoi, all extensions: Glob vs Loc")] == "does not hold"


def test_a_missed_goal_counts_as_its_stop_time() -> None:
    # K-medoid never reaches the goal (stopped at 1500 s): Voronoi at 400 s beats it.
    rows = grid_rows("subt", t_tot=lambda c, e, m, s: None if m == "kmedoids" else 400.0 + s,
                     d_std=lambda *a: 5.0)
    f = next(f for f in findings(rows) if f.claim == "Voronoi beats K-medoid on T_tot")
    assert f.comparison is not None and f.comparison.mean_b == 1500.0
    assert f.verdict == "holds"


def test_compare_needs_two_runs_a_side_for_a_p_value() -> None:
    assert compare([], [1.0]) is None
    one = compare([1.0], [2.0, 3.0])
    assert one is not None and one.p is None and not one.significant
    same = compare([2.0, 2.0], [2.0, 2.0])
    assert same is not None and same.p == 1.0


def test_markdown_puts_subt_beside_the_papers_table() -> None:
    rows = grid_rows("subt", t_tot=lambda c, e, m, s: 400.0, d_std=lambda *a: 5.0)
    text = findings_markdown(rows)
    # Ext Voronoi: our Loc T_tot 400 beside the paper's 300.8, D_std 5 beside 4.9.
    line = next(x for x in text.splitlines() if x.startswith("| Ext | Voronoi |"))
    assert "400.0 / 300.8" in line and "5 / 4.9" in line
    assert text.count("| Ext lowers D_std under Loc | subt |") == 2


def test_the_summary_counts_missed_goals_and_turns_run_walls_into_grid_time() -> None:
    rows = grid_rows("maze", t_tot=lambda c, e, m, s: None if (s, e) == (4, "samp") else 300.0,
                     d_std=lambda *a: 5.0)
    rows[0]["collisions"] = 2
    text = "\n".join(runs_summary(rows, jobs=2))
    # 12 configurations x 5 seeds; seed 4 of the 4 Samp configurations missed at 93%
    assert "60 runs of 12 configurations, 5 seeds each: 56 reached the goal, 4 stopped" in text
    assert text.count("seed 4 at 93.0%") == 4
    assert f"2 collisions in all ({rows[0]['config']} seed {rows[0]['seed']}: 2)" in text
    # walls 100..104 s, 60 of them: 6120 s, 2 at once -> 0.85 h; 20 seeds -> 12*20*102/2 s
    assert "median 102 s, range 100-104 s" in text
    assert "1.7 h of run wall time, about 0.8 h at 2 at once" in text
    assert "would take about 3.4 h" in text
    assert "at once" not in "\n".join(runs_summary(rows))


def test_the_motion_table_gives_each_configurations_mean_speed_and_shares() -> None:
    from launch.findings import motion_table

    rows = [{"config": "maze-voronoi-geodesic-loc-ext", "T_tot": t, "D_avg": d,
             "mean_speed": d / t, "slow_share": slow, "safety_net_share": net, "sim_time": t}
            for t, d, slow, net in ((100.0, 100.0, 0.02, 0.0), (200.0, 220.0, 0.04, 0.02))]
    rows.append({"config": "subt-kmedoids-geodesic-glob-std", "T_tot": None, "D_avg": 50.0,
                 "mean_speed": None, "slow_share": None, "safety_net_share": None,
                 "sim_time": 900.0})
    lines = motion_table(rows)
    maze = next(x for x in lines if x.startswith("| maze-voronoi"))
    assert maze == "| maze-voronoi-geodesic-loc-ext | 2 | 150.0 | 160.0 | 1.05 | 3.0% | 1.0% |"
    subt = next(x for x in lines if x.startswith("| subt-kmedoids"))
    assert subt == "| subt-kmedoids-geodesic-glob-std | 1 | 900.0 | 50.0 | -- | -- | -- |"
    grid = grid_rows("maze", t_tot=lambda c, e, m, s: 200.0, d_std=lambda c, e, m, s: 5.0)
    assert "## How the UAVs flew" in findings_markdown(grid)


def test_the_extension_claims_read_voronoi_loc_and_kmedoid_glob() -> None:
    # Voronoi-Loc: Ext and Samp 20 s faster than Std; K-medoid-Glob: Samp 15% faster.
    def t(c: str, e: str, m: str, s: int) -> float:
        gain = 20 if (m, c) == ("voronoi", "loc") and e != "std" else 0
        gain += 45 if (m, c, e) == ("kmedoids", "glob", "samp") else 0
        return 300.0 - gain + s
    v = {(f.claim, f.subject, f.key): f.verdict
         for f in findings(grid_rows("subt", t_tot=t, d_std=lambda *a: 5.0))}
    claim = "Ext and Samp improve Voronoi under Loc (~20 s, ~20 m)"
    assert v[(claim, "Voronoi-Loc: Ext vs Std", "T_tot")] == "holds"
    assert v[(claim, "Voronoi-Loc: Samp vs Std", "T_tot")] == "holds"
    assert v[(claim, "Voronoi-Loc: Samp vs Std", "D_avg")] == "does not hold, within noise"
    assert v[("Samp improves K-medoid under Glob (~15%)", "K-medoid-Glob: Samp vs Std",
              "T_tot")] == "holds"
    assert v[("Ext keeps K-medoid's performance under Loc", "K-medoid-Loc: Ext vs Std",
              "T_tot")] == "holds"


def test_euclidean_runs_meet_geodesic_ones_only_in_the_metric_claim() -> None:
    geo = grid_rows("maze", t_tot=lambda c, e, m, s: 200.0 + s, d_std=lambda *a: 5.0)
    # Euclidean under Loc only, seeds 0-2, 50 s slower; its D_std would reverse the Ext claim.
    euc = [{**r, "metric": "euclidean", "T_tot": r["T_tot"] + 50,
            "D_std": 1.0 if r["ext"] == "std" else 50.0}
           for r in geo if r["comm"] == "loc" and r["seed"] < 3]
    fs = findings(geo + euc)
    metric = [f for f in fs if f.claim == "Euclidean vs geodesic depends on the world"]
    assert [f.subject for f in metric] == ["Voronoi-Loc, all extensions: Euclidean vs geodesic",
                                          "K-medoid-Loc, all extensions: Euclidean vs geodesic"]
    c = metric[0].comparison
    assert c is not None and (c.n_a, c.n_b) == (9, 9)  # the seeds both have, 3 extensions
    assert c.mean_a - c.mean_b == 50 and metric[0].verdict == "geodesic faster"
    d_std = next(f for f in fs if f.subject == "Voronoi-Loc: Ext vs Std")
    assert d_std.comparison is not None and d_std.comparison.n_a == 5  # geodesic rows only


def test_the_summary_states_the_grids_measured_wall_time_over_sessions() -> None:
    rows = grid_rows("maze", t_tot=lambda c, e, m, s: 360.0, d_std=lambda *a: 5.0)
    sessions = [{"wall": 3600.0, "runs": 40, "jobs": 2}, {"wall": 1800.0, "runs": 20, "jobs": 2}]
    text = "\n".join(runs_summary(rows, 2, sessions))
    # 60 runs x 360 s simulated = 21600 s in 5400 s of wall
    assert "measured wall time: 1.50 h over 2 sessions (60 runs run, 2 at once on this " \
        "machine); 4.0x real time in all" in text


def test_ratios_against_the_paper_divide_our_subt_means_by_its_table() -> None:
    from launch.findings import PAPER_TABLE_III, paper_ratios

    rows = grid_rows("subt", t_tot=lambda c, e, m, s: 2 * PAPER_TABLE_III[(e, m)][f"{c} T_tot"],
                     d_std=lambda *a: 5.0)
    lines = paper_ratios(rows)
    std_voronoi = next(x for x in lines if x.startswith("| Std | Voronoi |"))
    # T_tot doubled, D_avg 300 against the paper's 291.1 (glob) and 352.7 (loc)
    assert std_voronoi.startswith("| Std | Voronoi | 2.00 | 1.03 | 2.00 | 0.85 |")
    assert "T_tot: ours / the paper's 2.00-2.00, mean 2.00." in "\n".join(lines)


def test_the_twin_table_counts_extension_runs_that_end_as_their_std_twin() -> None:
    from launch.findings import unchanged_twins

    # Ext changes T_tot of seeds 0 and 1 under Loc only; Samp never changes a run.
    rows = grid_rows("maze", t_tot=lambda c, e, m, s: 300.0 - (5 if (e, c) == ("ext", "loc")
                                                                and s < 2 else 0),
                     d_std=lambda *a: 5.0)
    lines = unchanged_twins(rows)
    assert "| maze | Voronoi | Loc | 3 of 5 | 5 of 5 |" in lines
    assert "| maze | K-medoid | Glob | 5 of 5 | 5 of 5 |" in lines
    # a seed run without its Std twin is not counted
    rows = [r for r in rows if not (r["ext"] == "std" and r["seed"] == 4)]
    assert "| maze | Voronoi | Loc | 2 of 4 | 4 of 4 |" in unchanged_twins(rows)


def test_a_study_sharing_the_grids_directory_keeps_its_own_wall_time() -> None:
    from launch.findings import measured_times

    paper = grid_rows("maze", t_tot=lambda c, e, m, s: 360.0, d_std=lambda *a: 5.0)
    euclid = [{**r, "metric": "euclidean", "config": r["config"].replace("geodesic", "euclidean"),
               "sim_time": 180.0} for r in paper if r["comm"] == "loc"]
    sessions = [{"wall": 3600.0, "runs": 40, "jobs": 2},  # an old session: no study, no configs
                {"wall": 1800.0, "runs": 20, "jobs": 2, "study": "paper",
                 "configs": sorted({r["config"] for r in paper})},
                {"wall": 900.0, "runs": 30, "jobs": 2, "study": "euclidean-loc",
                 "configs": sorted({r["config"] for r in euclid})}]
    lines = measured_times(paper + euclid, sessions)
    # the paper's 60 runs x 360 s in 5400 s; the study's 30 x 180 s in 900 s
    assert lines[0].startswith("- The grid's measured wall time: 1.50 h over 2 sessions (60 runs")
    assert lines[0].endswith("4.0x real time in all.")
    assert lines[1].startswith("- The euclidean-loc study's measured wall time: 0.25 h over 1 "
                               "session (30 runs") and lines[1].endswith("6.0x real time in all.")


def test_each_claims_mean_carries_a_bootstrap_ci_that_brackets_it() -> None:
    rows = grid_rows("maze", t_tot=lambda c, e, m, s: 200.0 + 10 * s, d_std=lambda *a: 5.0)
    c = compare([1.0, 2.0, 3.0, 4.0], [5.0, 5.0])
    assert c is not None and c.ci_a[0] < c.mean_a < c.ci_a[1] and c.ci_b == (5.0, 5.0)
    line = next(x for x in findings_markdown(rows).splitlines()
                if x.startswith("| Voronoi beats K-medoid on T_tot | maze | Glob"))
    low, high = (float(v) for v in line.split("|")[5].split("[")[1].rstrip("] ").split(","))
    assert low < 220.0 < high  # mean 220 over seeds 0-4 of 200 + 10 s


def test_a_study_elsewhere_is_read_against_its_std_and_the_grids_same_seeds() -> None:
    from launch.findings import studies_section

    grid = grid_rows("subt", t_tot=lambda c, e, m, s: 300.0, d_std=lambda *a: 5.0)
    # the study: Voronoi-Loc Std as the grid's, Ext 20 s faster except seed 0, its Std twin
    study = [dict(r, T_tot=r["T_tot"] - (20 if r["ext"] == "ext" and r["seed"] else 0))
             for r in grid if r["method"] == "voronoi" and r["comm"] == "loc"
             and r["ext"] in ("std", "ext")]
    lines = studies_section({"latency": study}, grid)
    row = next(x for x in lines if x.startswith("| latency | subt | Voronoi-Loc-Ext |"))
    cells = [c.strip() for c in row.split("|")[1:-1]]
    assert cells[3:5] == ["300.0", "284.0"] and cells[9] == "1 of 5"
    assert cells[10] == "300.0 (5 runs)" and float(cells[11]) < 0.05
    assert not any("-Std |" in x for x in lines)  # Std is the study's baseline, not a row
    assert "## The studies" in findings_markdown(grid, None, {"latency": study})
