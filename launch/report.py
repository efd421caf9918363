"""Grid outputs from the run directories alone: results.csv, table.md, and the figures.

Everything is rebuilt from ``DIR/runs/*/*/metrics.json`` and each run's config.toml (the
configuration is read from the config, never parsed from a directory name), so a report can
be remade at any time, and resampling is seeded so it is the same every time.

- results.csv: one tidy row per run.
- findings.md: the paper's claims checked against the runs (launch/findings.py).
- table.md: the layout of the paper's Table III, one table per world and distance metric:
  means over runs with bootstrap 95% CIs, best bold and second underlined where lower is
  better (T_tot, D_avg, D_std, B_tot, V_c,disc; rho_conn, V_s,disc and tau are not ranked,
  as in the paper). T_tot is averaged over the runs that reached the goal; a cell says how
  many did when not all.
- fig_T_tot*.png, fig_D_avg*.png: box plots per configuration, Glob and Loc side by side, one
  row per world (the paper's Fig. 5): whiskers min-max, box Q1-Q3, median line, mean marker;
  Ext filled, the others hatched. fig_coverage*.png: coverage vs time per configuration,
  median and interquartile band over seeds.
"""

from __future__ import annotations

import csv
import json
import tomllib
from collections import defaultdict
from pathlib import Path
from typing import Any

import numpy as np

from launch.findings import PAPER_TABLE_III, bootstrap_ci, findings_markdown
from launch.grid import COMMS, EXTS, METHODS, method_label, ordered, read_grid_file, world_name

EXT_LABEL = {"std": "Std", "ext": "Ext (ours)", "samp": "Samp"}
COMM_LABEL = {"glob": "Glob", "loc": "Loc"}
METRIC_COLUMNS = ("T_tot", "D_avg", "D_std", "tau", "rho_conn", "B_tot", "V_s_disc",
                  "V_c_disc", "overlap", "collisions", "coverage_final", "sim_time",
                  "mean_speed", "slow_share", "safety_net_share")
CSV_COLUMNS = ("world", "method", "metric", "comm", "ext", "seed", "config", *METRIC_COLUMNS,
               "lost_uavs", "interrupted_logs", "failed_processes", "stop_reason", "wall_time",
               "run_dir")
TABLE_COLUMNS = (("glob", "T_tot"), ("glob", "D_avg"), ("loc", "T_tot"), ("loc", "D_avg"),
                 ("loc", "D_std"), ("loc", "rho_conn"), ("loc", "B_tot"), ("loc", "V_s_disc"),
                 ("loc", "V_c_disc"), ("loc", "tau"))
RANKED = {"T_tot", "D_avg", "D_std", "B_tot", "V_c_disc"}
HEADER = {"T_tot": "T_tot", "D_avg": "D_avg", "D_std": "D_std", "rho_conn": "rho_conn",
          "B_tot": "B_tot", "V_s_disc": "V_s,disc", "V_c_disc": "V_c,disc", "tau": "tau"}


# --------------------------------------------------------------------------- rows


def run_dirs(grid_dir: Path) -> list[Path]:
    """Completed run directories (those with metrics.json), in a stable order."""
    return sorted(p.parent for p in (grid_dir / "runs").glob("*/*/metrics.json"))


def row_of(run_dir: Path, grid_dir: Path) -> dict[str, Any]:
    cfg = tomllib.loads((run_dir / "config.toml").read_text())
    m = json.loads((run_dir / "metrics.json").read_text())
    agent, world = cfg.get("agent", {}), cfg.get("world", {})
    row: dict[str, Any] = {
        "world": world_name(world.get("name", "")), "method": agent.get("method", ""),
        "metric": agent.get("metric", ""), "comm": cfg.get("netem", {}).get("comm", ""),
        "ext": agent.get("ext", ""), "seed": cfg.get("run", {}).get("seed", 0)}
    row["config"] = f"{row['world']}-{row['method']}-{row['metric']}-{row['comm']}-{row['ext']}"
    row |= {k: m.get(k) for k in METRIC_COLUMNS}
    row["lost_uavs"] = len(m.get("lost_uavs", []))
    row["interrupted_logs"] = " ".join(m.get("interrupted_logs", []))
    row["failed_processes"] = " ".join(m.get("failed_processes", []))
    row["stop_reason"] = m.get("stop_reason", "")
    row["wall_time"] = m.get("wall_time")
    row["run_dir"] = str(run_dir.relative_to(grid_dir))
    row["_curve"] = m.get("coverage_curve", [])
    row["_plugins"] = cfg.get("run", {}).get("plugins", [])
    return row


def collect(grid_dir: Path) -> list[dict[str, Any]]:
    return [row_of(d, grid_dir) for d in run_dirs(grid_dir)]


def load_labels(rows: list[dict[str, Any]]) -> None:
    """Load the plugins the runs used, for their labels; one that cannot be loaded here only
    costs its label (its methods are named as they are)."""
    from swarm import plugins

    for module in dict.fromkeys(p for r in rows for p in r.get("_plugins", [])):
        try:
            plugins.load([module], process="report")
        except plugins.PluginError:
            continue


def methods_of(rows: list[dict[str, Any]]) -> list[str]:
    """The paper's methods, then the plugins' that the rows hold."""
    return ordered((r["method"] for r in rows), METHODS)


def exts_of(rows: list[dict[str, Any]]) -> list[str]:
    return ordered((r["ext"] for r in rows), EXTS)


def ext_label(ext: str) -> str:
    if ext in EXT_LABEL:
        return EXT_LABEL[ext]
    from agent.extension import EXTENSIONS

    return EXTENSIONS.label(ext)


def config_order(rows: list[dict[str, Any]]) -> list[tuple[str, str]]:
    return [(m, e) for m in methods_of(rows) for e in exts_of(rows)]


def write_csv(rows: list[dict[str, Any]], path: Path) -> None:
    with open(path, "w", newline="") as f:
        writer = csv.DictWriter(f, fieldnames=CSV_COLUMNS, extrasaction="ignore")
        writer.writeheader()
        for row in rows:
            writer.writerow({k: "" if row.get(k) is None else row.get(k) for k in CSV_COLUMNS})


# --------------------------------------------------------------------------- statistics


def fmt(v: float) -> str:
    a = abs(v)
    if a >= 100:
        return f"{v:.1f}"
    if a >= 1:
        return f"{v:.2f}"
    return f"{v:.2g}" if a >= 1e-3 or a == 0 else f"{v:.1e}"


def ranks(means: dict[Any, float | None]) -> dict[Any, int]:
    """1 for the lowest mean, 2 for the second (ties share a rank)."""
    vals = sorted({v for v in means.values() if v is not None})
    return {k: vals.index(v) + 1 for k, v in means.items() if v is not None and
            vals.index(v) < 2}


# --------------------------------------------------------------------------- table.md


def table_markdown(rows: list[dict[str, Any]]) -> str:
    """One Table III per (world, distance metric) present in the rows."""
    parts = ["# Results\n",
             "Means over runs with bootstrap 95% CIs (seeded); **best**, <u>second</u> "
             "(lower is better) per column. T_tot over the runs that reached the goal "
             "(count shown when not all did). `--`: no value (V_s, V_c: K-medoids only).\n"]
    keys = sorted({(r["world"], r["metric"]) for r in rows})
    for world, metric in keys:
        sub = [r for r in rows if r["world"] == world and r["metric"] == metric]
        paper = world == "subt" and metric == "geodesic"
        parts.append(f"\n## {world}, {metric}\n\n"
                     + ("Below each of our cells, the paper's Table III mean (20 runs).\n\n"
                        if paper else "") + _table(sub, paper))
    return "\n".join(parts)


def _table(rows: list[dict[str, Any]], paper: bool = False) -> str:
    groups: dict[tuple[str, str, str], list[dict[str, Any]]] = defaultdict(list)
    for r in rows:
        groups[(r["comm"], r["ext"], r["method"])].append(r)
    lines = ["| Scope | Method | " + " | ".join(f"{COMM_LABEL[c]} {HEADER[k]}"
                                                for c, k in TABLE_COLUMNS) + " |",
             "|---|---|" + "---|" * len(TABLE_COLUMNS)]
    cells: dict[tuple[str, str], dict[tuple[str, str], str]] = defaultdict(dict)
    exts, methods = exts_of(rows), methods_of(rows)
    for comm, key in TABLE_COLUMNS:
        stats = {(e, m): _stat(groups.get((comm, e, m), []), key) for e in exts for m in methods}
        rank = ranks({k: s[0] if s else None for k, s in stats.items()}) if key in RANKED else {}
        for em, s in stats.items():
            cells[em][(comm, key)] = _cell(s, groups.get((comm, *em), []), key, rank.get(em))
            theirs = PAPER_TABLE_III.get(em, {}).get(f"{comm} {key}") if paper else None
            if theirs is not None:
                cells[em][(comm, key)] += f"<br>paper {fmt(theirs)}"
    for e in exts:
        for m in methods:
            lines.append(f"| {ext_label(e)} | {method_label(m)} | "
                         + " | ".join(cells[(e, m)][ck] for ck in TABLE_COLUMNS) + " |")
    return "\n".join(lines) + "\n"


def _stat(rows: list[dict[str, Any]], key: str) -> tuple[float, float, float] | None:
    return bootstrap_ci([r[key] for r in rows if r.get(key) is not None])


def _cell(stat: tuple[float, float, float] | None, rows: list[dict[str, Any]], key: str,
          rank: int | None) -> str:
    if stat is None:
        return f"-- (0/{len(rows)})" if key == "T_tot" and rows else "--"
    mean, lo, hi = stat
    text = fmt(mean)
    text = f"**{text}**" if rank == 1 else f"<u>{text}</u>" if rank == 2 else text
    text += f" [{fmt(lo)}, {fmt(hi)}]"
    have = sum(1 for r in rows if r.get(key) is not None)
    if key == "T_tot" and have < len(rows):
        text += f" ({have}/{len(rows)})"
    return text


# --------------------------------------------------------------------------- figures


def _pyplot() -> Any:
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    return plt


METHOD_COLOR = {"voronoi": "#3b75af", "kmedoids": "#e08b35"}
OTHER_COLORS = ("#4d9a50", "#b9473f", "#8565b0", "#8c5f52", "#d176b7", "#7f7f7f")
"""Plugins' methods, in the order methods_of gives them."""


def method_color(method: str, methods: list[str]) -> str:
    if method in METHOD_COLOR:
        return METHOD_COLOR[method]
    others = [m for m in methods if m not in METHOD_COLOR]
    return OTHER_COLORS[others.index(method) % len(OTHER_COLORS)]


def box_figure(rows: list[dict[str, Any]], key: str, path: Path, ylabel: str) -> None:
    """Fig. 5 style: one row per world, Glob and Loc groups of configuration boxes."""
    plt = _pyplot()
    worlds = sorted({r["world"] for r in rows})
    fig, axes = plt.subplots(len(worlds), 1, figsize=(10, 3.4 * len(worlds)), squeeze=False)
    for ax, world in zip(axes[:, 0], worlds, strict=True):
        _boxes(ax, [r for r in rows if r["world"] == world], key)
        ax.set_title(world)
        ax.set_ylabel(ylabel)
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def _boxes(ax: Any, rows: list[dict[str, Any]], key: str) -> None:
    data, pos, labels, styles = [], [], [], []
    order, methods = config_order(rows), methods_of(rows)
    for g, comm in enumerate(COMMS):
        for j, (m, e) in enumerate(order):
            vals = [r[key] for r in rows if (r["comm"], r["method"], r["ext"]) == (comm, m, e)
                    and r.get(key) is not None]
            data.append(vals if vals else [np.nan])
            pos.append(g * (len(order) + 1) + j)
            labels.append(f"{method_label(m)}-{COMM_LABEL[comm]}-{ext_label(e).split()[0]}")
            styles.append((m, e))
    bp = ax.boxplot(data, positions=pos, whis=(0, 100), widths=0.7, patch_artist=True,
                    showmeans=True, meanprops={"marker": "D", "markerfacecolor": "white",
                                               "markeredgecolor": "black", "markersize": 5},
                    medianprops={"color": "black", "linewidth": 1.5})
    for patch, (m, e) in zip(bp["boxes"], styles, strict=True):
        patch.set_facecolor(method_color(m, methods) if e == "ext" else "white")
        patch.set_edgecolor(method_color(m, methods))
        patch.set_linewidth(2.0 if e == "ext" else 1.0)
        if e != "ext":
            patch.set_hatch("//" if e == "std" else "..")
    ax.set_xticks(pos)
    ax.set_xticklabels(labels, rotation=40, ha="right", fontsize=8)
    for tick, (_, e) in zip(ax.get_xticklabels(), styles, strict=True):
        tick.set_fontweight("bold" if e == "ext" else "normal")
    ax.grid(axis="y", alpha=0.3)


def coverage_figure(rows: list[dict[str, Any]], path: Path) -> None:
    """Coverage vs time per configuration: median and interquartile band over seeds."""
    plt = _pyplot()
    worlds = sorted({r["world"] for r in rows})
    fig, axes = plt.subplots(len(worlds), len(COMMS), figsize=(11, 3.6 * len(worlds)),
                             squeeze=False, sharey=True)
    methods = methods_of(rows)
    for a, world in enumerate(worlds):
        for b, comm in enumerate(COMMS):
            ax = axes[a, b]
            for m, e in config_order(rows):
                runs = [r["_curve"] for r in rows if (r["world"], r["comm"], r["method"],
                                                      r["ext"]) == (world, comm, m, e)]
                _curve_band(ax, runs, f"{method_label(m)}-{ext_label(e).split()[0]}",
                            method_color(m, methods), e)
            ax.set_title(f"{world}, {COMM_LABEL[comm]}")
            ax.set_xlabel("sim time [s]")
            ax.grid(alpha=0.3)
        axes[a, 0].set_ylabel("coverage")
    axes[0, -1].legend(fontsize=7, loc="lower right")
    fig.tight_layout()
    fig.savefig(path, dpi=120)
    plt.close(fig)


def resample_curves(curves: list[list[list[float]]], step: float = 1.0,
                    ) -> tuple[np.ndarray, np.ndarray]:
    """Curves on one time grid; a run that ended holds its last value (it stopped there)."""
    end = max(c[-1][0] for c in curves)
    grid = np.arange(0.0, end + step / 2, step)
    values = np.array([np.interp(grid, [p[0] for p in c], [p[1] for p in c]) for c in curves])
    return grid, values


def _curve_band(ax: Any, curves: list, label: str, color: str, ext: str) -> None:
    curves = [c for c in curves if c]
    if not curves:
        return
    t, v = resample_curves(curves)
    style = "-" if ext == "ext" else "--" if ext == "std" else ":"
    ax.plot(t, np.median(v, axis=0), style, color=color, label=label,
            linewidth=2.0 if ext == "ext" else 1.2)
    ax.fill_between(t, np.percentile(v, 25, axis=0), np.percentile(v, 75, axis=0),
                    color=color, alpha=0.15)


# --------------------------------------------------------------------------- all of it


def build(grid_dir: Path, studies: list[Path] | None = None) -> dict[str, Any]:
    """(Re)build results.csv, table.md, findings.md and the figures; returns what was written.
    ``studies``: study grids kept in directories of their own, which findings.md compares with
    this grid's runs."""
    rows = collect(grid_dir)
    load_labels(rows)
    write_csv(rows, grid_dir / "results.csv")
    (grid_dir / "table.md").write_text(table_markdown(rows))
    study_rows = {_study_name(d): collect(d) for d in studies or []}
    (grid_dir / "findings.md").write_text(
        findings_markdown(rows, read_grid_file(grid_dir), study_rows))
    figures: list[str] = []
    metrics = sorted({r["metric"] for r in rows})
    for metric in metrics:
        sub = [r for r in rows if r["metric"] == metric]
        suffix = f"_{metric}" if len(metrics) > 1 else ""
        for key, label in (("T_tot", "T_tot [s]"), ("D_avg", "D_avg [m]")):
            name = f"fig_{key}{suffix}.png"
            box_figure(sub, key, grid_dir / name, label)
            figures.append(name)
        name = f"fig_coverage{suffix}.png"
        coverage_figure(sub, grid_dir / name)
        figures.append(name)
    return {"runs": len(rows), "csv": "results.csv", "table": "table.md",
            "findings": "findings.md", "figures": figures}


def _study_name(study_dir: Path) -> str:
    """The study a grid directory ran (its grid.json sessions say), else the directory's name."""
    named = {s.get("study") for s in (read_grid_file(study_dir) or {}).get("sessions", [])}
    named.discard(None)
    return ", ".join(sorted(named)) if named else study_dir.name
