"""findings.md: the paper's claims checked against a grid's runs, with numbers.

Each claim is a comparison of two groups of runs (say Loc-Ext against Loc-Std D_std, per
method). A claim *holds* when the means point the paper's way; the two-sided Mann-Whitney U
test says whether the difference is more than seed noise (p < 0.05). "The comm scope matters
little" holds when the means differ by at most LITTLE.
For T_tot, a run that missed the goal counts with its stop time, a lower bound of its T_tot,
so that failures weigh against a configuration instead of vanishing from it.

Beside them, our SubT means next to the paper's Table III (means of its 20 runs), and first
what the runs were: how many reached the goal, and the wall time they took.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass
from typing import Any

import numpy as np
from scipy.stats import mannwhitneyu

from launch.grid import EXTS, METHOD_LABEL, METHODS

ALPHA = 0.05
LITTLE = 0.10
"""Relative difference of mean T_tot up to which a factor "matters little"."""

PAPER_COLUMNS = ("glob T_tot", "glob D_avg", "loc T_tot", "loc D_avg", "loc D_std",
                 "loc rho_conn", "loc B_tot")
PAPER_TABLE_III: dict[tuple[str, str], dict[str, float]] = {
    key: dict(zip(PAPER_COLUMNS, row, strict=True)) for key, row in {
        ("std", "voronoi"): (267.8, 291.1, 319.4, 352.7, 9.8, 0.14, 252.3),
        ("std", "kmedoids"): (351.4, 360.7, 316.6, 355.5, 9.8, 0.18, 221.8),
        ("ext", "voronoi"): (265.0, 295.0, 300.8, 335.9, 4.9, 0.17, 215.3),
        ("ext", "kmedoids"): (299.5, 316.0, 314.5, 364.3, 5.5, 0.18, 252.8),
        ("samp", "voronoi"): (307.1, 316.3, 298.6, 334.7, 6.6, 0.21, 225.3),
        ("samp", "kmedoids"): (273.6, 305.2, 319.7, 357.0, 18.5, 0.17, 229.0),
    }.items()
}
"""The paper's Table III (SubT, means over 20 runs), one row per (extension, method) in the
order of PAPER_COLUMNS; its V_s, V_c and tau are left out."""


BOOTSTRAP = 2000
"""Resamples of a bootstrap CI."""
SEED = 0
"""Its generator's seed: a report is the same every time."""


def bootstrap_ci(values: list[float], n: int = BOOTSTRAP, seed: int = SEED,
                 ) -> tuple[float, float, float] | None:
    """Mean and percentile 95% CI of the mean by resampling (seeded: the same every time)."""
    vals = np.asarray([v for v in values if v is not None and math.isfinite(v)], dtype=float)
    if len(vals) == 0:
        return None
    rng = np.random.default_rng(seed)
    means = vals[rng.integers(0, len(vals), size=(n, len(vals)))].mean(axis=1)
    return float(vals.mean()), float(np.percentile(means, 2.5)), float(np.percentile(means, 97.5))


@dataclass(frozen=True)
class Comparison:
    """Group a against group b on one metric."""

    mean_a: float
    mean_b: float
    n_a: int
    n_b: int
    p: float | None
    """Two-sided Mann-Whitney U p-value; None with fewer than two runs a side."""
    ci_a: tuple[float, float] = (math.nan, math.nan)
    ci_b: tuple[float, float] = (math.nan, math.nan)
    """Bootstrap 95% CIs of the two means."""

    @property
    def significant(self) -> bool:
        return self.p is not None and self.p < ALPHA


@dataclass(frozen=True)
class Finding:
    claim: str
    world: str
    subject: str
    """What was compared, e.g. "K-medoid: Ext vs Std"."""
    key: str
    comparison: Comparison | None
    verdict: str


def compare(a: list[float], b: list[float]) -> Comparison | None:
    if not a or not b:
        return None
    p = None
    if len(a) >= 2 and len(b) >= 2:
        p = 1.0 if len(set(a) | set(b)) == 1 else float(
            mannwhitneyu(a, b, alternative="two-sided").pvalue)
    return Comparison(float(np.mean(a)), float(np.mean(b)), len(a), len(b), p,
                      _ci(a), _ci(b))


def _ci(values: list[float]) -> tuple[float, float]:
    got = bootstrap_ci(values)
    return (math.nan, math.nan) if got is None else (got[1], got[2])


def value(row: dict[str, Any], key: str) -> float | None:
    """A run's metric; T_tot of a run that missed the goal is its stop time (a lower bound)."""
    v = row.get(key)
    if v is None and key == "T_tot":
        v = row.get("sim_time")
    return None if v is None else float(v)


def values(rows: list[dict[str, Any]], key: str, **where: str) -> list[float]:
    picked = (value(r, key) for r in rows if all(r.get(k) == v for k, v in where.items()))
    return [v for v in picked if v is not None]


def lower_wins(c: Comparison | None) -> str:
    """Verdict of a claim that group a is lower than group b."""
    if c is None:
        return "no data"
    if c.mean_a < c.mean_b:
        return "holds" if c.significant else "holds, within noise"
    return "does not hold" + ("" if c.significant else ", within noise")


def matters_little(c: Comparison | None) -> str:
    """Means within LITTLE of each other: a small difference may be consistent (p < 0.05)
    and still little, as the paper's "similar performance, occasionally slightly better"."""
    if c is None:
        return "no data"
    if abs(c.mean_a - c.mean_b) <= LITTLE * max(c.mean_b, 1e-9):
        return "holds"
    return "does not hold" + ("" if c.significant else ", within noise")


def findings(rows: list[dict[str, Any]]) -> list[Finding]:
    """The paper's claims, per world present in the rows (and per method). The paper's own
    claims are read on geodesic runs; Euclidean runs (a study) only meet them in the last one."""
    out: list[Finding] = []
    for world in sorted({r["world"] for r in rows}):
        every = [r for r in rows if r["world"] == world]
        w = [r for r in every if r.get("metric", "geodesic") == "geodesic"] or every
        out += _extension_claims(world, w)
        for comm in ("glob", "loc"):
            c = compare(values(w, "T_tot", comm=comm, method="voronoi"),
                        values(w, "T_tot", comm=comm, method="kmedoids"))
            out.append(Finding("Voronoi beats K-medoid on T_tot", world,
                               f"{comm.capitalize()}, all extensions: Voronoi vs K-medoid",
                               "T_tot", c, lower_wins(c)))
        if world in ("subt", "maze"):
            for m in METHODS:
                c = compare(values(w, "T_tot", comm="glob", method=m),
                            values(w, "T_tot", comm="loc", method=m))
                claim, verdict = (("Glob beats Loc in SubT", lower_wins(c)) if world == "subt"
                                  else ("In Maze the comm scope matters little",
                                        matters_little(c)))
                out.append(Finding(claim, world, f"{METHOD_LABEL[m]}, all extensions: Glob vs "
                                   "Loc", "T_tot", c, verdict))
        out += _metric_claims(world, every)
    return out


def _extension_claims(world: str, w: list[dict[str, Any]]) -> list[Finding]:
    """What the paper's Sec. V-B says the extensions do (its numbers are SubT's)."""
    out = []
    for m in METHODS:
        c = compare(values(w, "D_std", comm="loc", ext="ext", method=m),
                    values(w, "D_std", comm="loc", ext="std", method=m))
        out.append(Finding("Ext lowers D_std under Loc", world,
                           f"{METHOD_LABEL[m]}-Loc: Ext vs Std", "D_std", c, lower_wins(c)))
    for e in ("ext", "samp"):
        for key in ("T_tot", "D_avg"):
            c = compare(values(w, key, comm="loc", ext=e, method="voronoi"),
                        values(w, key, comm="loc", ext="std", method="voronoi"))
            out.append(Finding("Ext and Samp improve Voronoi under Loc (~20 s, ~20 m)", world,
                               f"Voronoi-Loc: {e.capitalize()} vs Std", key, c, lower_wins(c)))
    for key in ("T_tot", "D_avg"):
        c = compare(values(w, key, comm="glob", ext="samp", method="kmedoids"),
                    values(w, key, comm="glob", ext="std", method="kmedoids"))
        out.append(Finding("Samp improves K-medoid under Glob (~15%)", world,
                           "K-medoid-Glob: Samp vs Std", key, c, lower_wins(c)))
    c = compare(values(w, "T_tot", comm="loc", ext="ext", method="kmedoids"),
                values(w, "T_tot", comm="loc", ext="std", method="kmedoids"))
    out.append(Finding("Ext keeps K-medoid's performance under Loc", world,
                       "K-medoid-Loc: Ext vs Std", "T_tot", c, matters_little(c)))
    return out


def _metric_claims(world: str, every: list[dict[str, Any]]) -> list[Finding]:
    """Euclidean against geodesic partitioning, per method and scope where both ran, on the
    seeds both have (the paper: which is better depends on the world's topology)."""
    out = []
    for m in METHODS:
        for comm in ("glob", "loc"):
            mine = [r for r in every if r["method"] == m and r["comm"] == comm]
            both = ({(r["ext"], r["seed"]) for r in mine if r.get("metric") == "euclidean"}
                    & {(r["ext"], r["seed"]) for r in mine if r.get("metric") == "geodesic"})
            if not both:
                continue
            paired = [r for r in mine if (r["ext"], r["seed"]) in both]
            c = compare(values(paired, "T_tot", metric="euclidean"),
                        values(paired, "T_tot", metric="geodesic"))
            out.append(Finding("Euclidean vs geodesic depends on the world", world,
                               f"{METHOD_LABEL[m]}-{comm.capitalize()}, all extensions: "
                               "Euclidean vs geodesic", "T_tot", c, which_lower(c, "Euclidean",
                                                                                "geodesic")))
    return out


def which_lower(c: Comparison | None, a: str, b: str) -> str:
    """Verdict of a claim that only asks which of two is lower."""
    if c is None:
        return "no data"
    if c.mean_a == c.mean_b:
        return "equal"
    return (f"{a if c.mean_a < c.mean_b else b} faster"
            + ("" if c.significant else ", within noise"))


def _num(v: float) -> str:
    return f"{v:.3g}" if abs(v) < 10 else f"{v:.1f}"


def _with_ci(mean: float, ci: tuple[float, float]) -> str:
    return f"{_num(mean)} [{_num(ci[0])}, {_num(ci[1])}]"


def findings_markdown(rows: list[dict[str, Any]], grid_info: dict[str, Any] | None = None,
                      studies: dict[str, list[dict[str, Any]]] | None = None) -> str:
    """The whole of findings.md; ``grid_info``: grid.json (runs at once, the sessions' measured
    wall time); ``studies``: the rows of study grids kept elsewhere, by name."""
    info = grid_info or {}
    jobs = info.get("jobs") if _positive_int(info.get("jobs")) else None
    lines = ["# The paper's findings in these runs\n",
             *runs_summary(rows, jobs, info.get("sessions") or []), "",
             "## The claims\n",
             f"Means of group a vs group b with bootstrap 95% CIs (seeded); p: two-sided "
             f"Mann-Whitney U (significant below "
             f"{ALPHA}). T_tot of a run that missed the goal counts as its stop time. \"Matters "
             f"little\": means within {LITTLE:.0%} of each other.\n",
             "| claim | world | a vs b | metric | mean a | mean b | runs | p | verdict |",
             "|---|---|---|---|---|---|---|---|---|"]
    for f in findings(rows):
        c = f.comparison
        nums = ("--", "--", "--", "--") if c is None else (
            _with_ci(c.mean_a, c.ci_a), _with_ci(c.mean_b, c.ci_b), f"{c.n_a}/{c.n_b}",
            "--" if c.p is None else f"{c.p:.3f}")
        lines.append(f"| {f.claim} | {f.world} | {f.subject} | {f.key} | " + " | ".join(nums)
                     + f" | {f.verdict} |")
    subt = [r for r in rows if r["world"] == "subt" and r.get("metric", "geodesic") == "geodesic"]
    if subt:
        lines += ["", *_beside_paper(subt), "", *paper_ratios(subt)]
    lines += ["", *unchanged_twins(rows), "", *motion_table(rows)]
    if studies:
        lines += ["", *studies_section(studies, rows)]
    return "\n".join(lines) + "\n"


def studies_section(studies: dict[str, list[dict[str, Any]]],
                    grid: list[dict[str, Any]]) -> list[str]:
    """Each study's extensions against its Std, and against the grid's same configuration on
    the same seeds (what the study's reading changed)."""
    lines = ["## The studies", "",
             "Each study's Ext (Samp) runs against its own Std runs (means, two-sided "
             "Mann-Whitney p, runs equal to their Std twin), and against this grid's runs of "
             "the same configuration and seeds without the study's reading.", "",
             "| study | world | configuration | Std T_tot | T_tot | p | Std D_std | D_std | p | "
             "= Std twin | grid's T_tot | p |", "|---|---|---|---|---|---|---|---|---|---|---|---|"]
    grid_by = {_config_key(r): r for r in grid}
    for name, rows in studies.items():
        by = {_config_key(r): r for r in rows}
        for config in sorted({k[:5] for k in by if k[4] != "std"}):
            lines.append(_study_row(name, config, by, grid_by))
    return lines


def _config_key(r: dict[str, Any]) -> tuple[str, str, str, str, str, int]:
    return (r["world"], r["method"], r.get("metric", "geodesic"), r["comm"], r["ext"],
            int(r["seed"]))


def _study_row(name: str, config: tuple[str, ...], by: dict, grid_by: dict) -> str:
    world, method, metric, comm, ext = config
    seeds = sorted(k[5] for k in by if k[:5] == config and (*config[:4], "std", k[5]) in by)
    runs = [by[(*config, s)] for s in seeds]
    stds = [by[(*config[:4], "std", s)] for s in seeds]
    t, d = (compare(values(stds, k), values(runs, k)) for k in ("T_tot", "D_std"))
    same = sum(all(a.get(k) == b.get(k) for k in TWIN_KEYS)
               for a, b in zip(stds, runs, strict=True))
    base = [r for s in seeds if (r := grid_by.get((*config, s))) is not None]
    g = compare(values(base, "T_tot"), values(runs, "T_tot")) if base else None
    label = f"{METHOD_LABEL.get(method, method)}-{comm.capitalize()}-{ext.capitalize()}" + (
        "" if metric == "geodesic" else f" ({metric})")

    def cells(c: Comparison | None) -> str:
        if c is None:
            return "-- | -- | --"
        return f"{_num(c.mean_a)} | {_num(c.mean_b)} | " + ("--" if c.p is None else f"{c.p:.3f}")

    grid_cells = "-- | --" if g is None else (
        f"{_num(g.mean_a)} ({g.n_a} runs) | " + ("--" if g.p is None else f"{g.p:.3f}"))
    return (f"| {name} | {world} | {label} | {cells(t)} | {cells(d)} | {same} of {len(seeds)} "
            f"| {grid_cells} |")


TWIN_KEYS = ("T_tot", "D_avg", "D_std", "B_tot")


def unchanged_twins(rows: list[dict[str, Any]]) -> list[str]:
    """Per world, method and scope: of the seeds run with both, how many Ext (Samp) runs end
    exactly as their Std twin (T_tot, D_avg, D_std, B_tot equal), i.e. where the extension
    changed no decision of the run at all."""
    lines = ["## Runs the extension left unchanged", "",
             "Seeds whose Ext (Samp) run ends exactly as the Std run of the same seed "
             "(T_tot, D_avg, D_std and B_tot all equal to the last digit): runs are "
             "deterministic, so there the extension changed nothing the UAVs did.", "",
             "| world | method | scope | Ext = Std | Samp = Std |", "|---|---|---|---|---|"]
    by_key = {(r["world"], r["method"], r.get("metric", "geodesic"), r["comm"], r["ext"],
               r["seed"]): r for r in rows}
    for group in sorted({k[:4] for k in by_key}):
        world, method, metric, comm = group
        cells = []
        for ext in ("ext", "samp"):
            pairs = [(std, r) for key, r in by_key.items() if key[:5] == (*group, ext)
                     and (std := by_key.get((*group, "std", key[5]))) is not None]
            same = sum(all(a.get(k) == b.get(k) for k in TWIN_KEYS) for a, b in pairs)
            cells.append(f"{same} of {len(pairs)}" if pairs else "--")
        label = METHOD_LABEL.get(method, method) + ("" if metric == "geodesic" else f" ({metric})")
        lines.append(f"| {world} | {label} | {comm.capitalize()} | " + " | ".join(cells) + " |")
    return lines


MOTION_COLUMNS = ("mean_speed", "slow_share", "safety_net_share")


def motion_table(rows: list[dict[str, Any]]) -> list[str]:
    """How the UAVs flew, per configuration (means over its runs): mean speed D_avg / T_tot
    (the paper's Table III: 1.05-1.11 m/s), the share of UAV ticks under 0.1 m/s, and the share
    of targets the dwell safety net ended."""
    lines = ["## How the UAVs flew", "",
             "Means over each configuration's runs. Mean speed = D_avg / T_tot (paper: "
             "1.05-1.11 m/s); slow = share of UAV ticks under 0.1 m/s; safety net = share of "
             "targets the 2 s dwell ended.", "",
             "| config | runs | T_tot | D_avg | mean speed (m/s) | slow | safety net |",
             "|---|---|---|---|---|---|---|"]
    for config in sorted({r["config"] for r in rows}):
        group = [r for r in rows if r["config"] == config]
        cells = []
        for key in ("T_tot", "D_avg", *MOTION_COLUMNS):
            got = [v for r in group if (v := value(r, key)) is not None]
            share = key in ("slow_share", "safety_net_share")
            mean = _mean(got)
            cells.append("--" if mean is None else f"{mean:.1%}" if share else _num(mean))
        lines.append(f"| {config} | {len(group)} | " + " | ".join(cells) + " |")
    return lines


def _positive_int(v: Any) -> bool:
    return isinstance(v, int) and not isinstance(v, bool) and v > 0


def runs_summary(rows: list[dict[str, Any]], jobs: int | None = None,
                 sessions: list[dict[str, Any]] | None = None) -> list[str]:
    """Runs per configuration, goals missed, collisions, wall time per run, and the grid's wall
    time: measured (its sessions in grid.json) when known, else from the runs'."""
    if not rows:
        return ["No runs yet."]
    per_config = Counter(r["config"] for r in rows)
    lo, hi = min(per_config.values()), max(per_config.values())
    missed = [r for r in rows if r.get("T_tot") is None]
    where = "; ".join(f"{r['config']} seed {r['seed']} at "
                      f"{100 * float(r['coverage_final'] or 0):.1f}%" for r in missed)
    collided = [r for r in rows if int(r.get("collisions") or 0)]
    collisions = sum(int(r["collisions"]) for r in collided)
    hit = "; ".join(f"{r['config']} seed {r['seed']}: {r['collisions']}" for r in collided)
    lines = [f"- {len(rows)} runs of {len(per_config)} configurations, "
             f"{lo if lo == hi else f'{lo}-{hi}'} seeds each: {len(rows) - len(missed)} reached "
             f"the goal, {len(missed)} stopped before it{f' ({where})' if where else ''}; "
             f"{collisions} collisions in all{f' ({hit})' if hit else ''}."]
    walls = {w: [float(r["wall_time"]) for r in rows if r["world"] == w
                 and r.get("wall_time") is not None] for w in sorted({r["world"] for r in rows})}
    at_once = f" ({jobs} at once)" if jobs else ""
    lines += [f"- Wall time per {world} run{at_once}: median {np.median(wall):.0f} s, range "
              f"{min(wall):.0f}-{max(wall):.0f} s." for world, wall in walls.items() if wall]
    every = [w for wall in walls.values() for w in wall]
    if sessions:
        lines += measured_times(rows, sessions)
    if every and jobs:
        lines.append(_grid_time(rows, every, jobs, len(per_config)))
    elif every:
        lines.append(f"- The runs: {sum(every) / 3600:.1f} h of wall time in all.")
    return lines


def _grid_time(rows: list[dict[str, Any]], walls: list[float], jobs: int, configs: int) -> str:
    """The grid's wall time from its runs' (run ``jobs`` at once), and the paper's 20 seeds."""
    grid_s = sum(walls) / jobs
    sim = sum(float(r.get("sim_time") or 0.0) for r in rows)
    full_h = float(np.mean(walls)) * configs * 20 / jobs / 3600
    return (f"- The grid: {sum(walls) / 3600:.1f} h of run wall time, about {grid_s / 3600:.1f} h"
            f" at {jobs} at once, {sim / grid_s:.1f}x real time in all. 20 seeds of these "
            f"{configs} configurations would take about {full_h:.1f} h.")


def measured_times(rows: list[dict[str, Any]], sessions: list[dict[str, Any]]) -> list[str]:
    """The measured wall time of the grid, and apart of each study sharing its directory: a
    session counts for its ``study`` (the paper's when unnamed), over the rows of the
    configurations it ran (a session that does not name them: the rows no other claims)."""
    by_study: dict[str, list[dict[str, Any]]] = {}
    for s in sessions:
        by_study.setdefault(str(s.get("study") or "paper"), []).append(s)
    claimed = {c for s in sessions for c in s.get("configs") or ()}
    lines = []
    for name, group in by_study.items():
        named = {c for s in group for c in s.get("configs") or ()}
        unnamed = any(not s.get("configs") for s in group)
        mine = [r for r in rows if r["config"] in named
                or (unnamed and r["config"] not in claimed)]
        label = "The grid's" if name == "paper" else f"The {name} study's"
        lines.append(_measured_time(label, mine, group))
    return lines


def _measured_time(label: str, rows: list[dict[str, Any]], sessions: list[dict[str, Any]],
                   ) -> str:
    wall = sum(float(s.get("wall") or 0.0) for s in sessions)
    ran = sum(int(s.get("runs") or 0) for s in sessions)
    jobs = sorted({int(s.get("jobs") or 1) for s in sessions})
    where = sorted({s["cluster"] for s in sessions if s.get("cluster")})
    sim = sum(float(r.get("sim_time") or 0.0) for r in rows)
    return (f"- {label} measured wall time: {wall / 3600:.2f} h over {len(sessions)} "
            f"session{'s' if len(sessions) != 1 else ''} ({ran} runs run, "
            f"{'/'.join(map(str, jobs))} at once"
            f"{' on ' + ', '.join(where) if where else ' on this machine'}); "
            f"{sim / max(wall, 1e-9):.1f}x real time in all.")


def paper_ratios(subt: list[dict[str, Any]]) -> list[str]:
    """Our SubT means over the paper's, per cell of its Table III that is a time or a distance:
    how much longer our runs take and fly, and the mean speed each side implies."""
    lines = ["## SubT against the paper: ratios", "",
             "Our mean / the paper's mean (T_tot over the runs that reached the goal); speed "
             "= D_avg / T_tot of each side.", "",
             "| Scope | Method | glob T_tot | glob D_avg | loc T_tot | loc D_avg | "
             "our speed glob / loc | paper's speed glob / loc |",
             "|---|---|---|---|---|---|---|---|"]
    ratios: dict[str, list[float]] = {"T_tot": [], "D_avg": []}
    reached = [r for r in subt if r.get("T_tot") is not None]
    for e in EXTS:
        for m in METHODS:
            paper = PAPER_TABLE_III[(e, m)]
            cells, ours_speed, paper_speed = [], [], []
            for comm in ("glob", "loc"):
                t = _mean(values(reached, "T_tot", comm=comm, ext=e, method=m))
                d = _mean(values(reached, "D_avg", comm=comm, ext=e, method=m))
                for key, mean in (("T_tot", t), ("D_avg", d)):
                    if mean is None:
                        cells.append("--")
                        continue
                    ratios[key].append(mean / paper[f"{comm} {key}"])
                    cells.append(f"{ratios[key][-1]:.2f}")
                ours_speed.append("--" if t is None or d is None else f"{d / t:.2f}")
                paper_speed.append(f"{paper[f'{comm} D_avg'] / paper[f'{comm} T_tot']:.2f}")
            lines.append(f"| {e.capitalize()} | {METHOD_LABEL[m]} | " + " | ".join(cells)
                         + f" | {' / '.join(ours_speed)} | {' / '.join(paper_speed)} |")
    for key, got in ratios.items():
        if got:
            lines.append(f"\n{key}: ours / the paper's {min(got):.2f}-{max(got):.2f}, mean "
                         f"{np.mean(got):.2f}.")
    return lines


def _mean(got: list[float]) -> float | None:
    return float(np.mean(got)) if got else None


def _beside_paper(subt: list[dict[str, Any]]) -> list[str]:
    lines = ["## SubT beside the paper's Table III", "",
             "Ours (mean over our runs; T_tot over the runs that reached the goal) / the "
             "paper's (mean of 20 runs). B_tot in Mbit per UAV.", "",
             "| Scope | Method | " + " | ".join(PAPER_COLUMNS) + " |",
             "|---|---|" + "---|" * len(PAPER_COLUMNS)]
    for e in EXTS:
        for m in METHODS:
            cells = []
            for col in PAPER_COLUMNS:
                comm, key = col.split()
                ours = [float(r[key]) for r in subt if r["comm"] == comm and r["ext"] == e
                        and r["method"] == m and r.get(key) is not None]
                mine = _num(float(np.mean(ours))) if ours else "--"
                cells.append(f"{mine} / {_num(PAPER_TABLE_III[(e, m)][col])}")
            lines.append(f"| {e.capitalize()} | {METHOD_LABEL[m]} | " + " | ".join(cells) + " |")
    return lines
