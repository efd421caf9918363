"""Studies: named slices of the paper's grid with their own seeds and ``--set`` fields.

``swarm bench paper --study NAME`` (or ``--study FILE.toml``) runs one; a flag given beside it
overrides the study's value. The built-in studies are the readings the paper leaves open, at
10 seeds each (issue 17): Euclidean partitioning under Loc, the planning medoid ``cell`` and
the paper's allocation latency for Voronoi-Loc Std/Ext, and Euclidean-Loc with the other
reading of the planning metric. A study file holds the same fields as ``Study``
(``methods``, ``comms``, ``exts`` and ``settings`` as lists of strings).
"""

from __future__ import annotations

import tomllib
from dataclasses import dataclass, fields, replace
from pathlib import Path
from typing import Any


class StudyError(ValueError):
    """A study that cannot be read; the message names the bad field."""


@dataclass(frozen=True)
class Study:
    name: str
    about: str = ""
    world: str = "all"
    runs: int = 10
    metric: str = "geodesic"
    methods: tuple[str, ...] = ()
    """Empty: the paper's (as are ``comms`` and ``exts``)."""
    comms: tuple[str, ...] = ()
    exts: tuple[str, ...] = ()
    settings: tuple[str, ...] = ()
    """``--set KEY=VALUE`` fields every run gets."""

    def overridden(self, *, world: str | None = None, runs: int | None = None,
                   metric: str | None = None, methods: list[str] | None = None,
                   comms: list[str] | None = None, exts: list[str] | None = None,
                   settings: list[str] | None = None) -> Study:
        """This study with the flags given beside it: each replaces the study's field, but
        ``--set`` fields are added after the study's (a later one wins)."""
        return replace(self, world=world or self.world,
                       runs=self.runs if runs is None else runs, metric=metric or self.metric,
                       methods=tuple(methods or self.methods), comms=tuple(comms or self.comms),
                       exts=tuple(exts or self.exts),
                       settings=(*self.settings, *(settings or ())))


STUDIES = {s.name: s for s in (
    Study("paper", "The paper's grid: 24 configurations, 20 runs each.", runs=20),
    Study("euclidean-loc", "Euclidean partitioning under Loc, every method and extension; "
          "its configurations carry the metric in their names, so it can share the paper "
          "grid's directory and be compared with its geodesic runs.",
          metric="euclidean", comms=("loc",)),
    Study("cell", "Voronoi-Loc Std/Ext with the planning medoid 'cell' (a centre of the "
          "part) instead of the UAV.", methods=("voronoi",), comms=("loc",),
          exts=("std", "ext"), settings=("agent.planning_medoid=cell",)),
    Study("latency", "Voronoi-Loc Std/Ext with the paper's allocation latency (Table III's "
          "tau).", methods=("voronoi",), comms=("loc",), exts=("std", "ext"),
          settings=("agent.alloc_latency=paper",)),
    Study("planning-partition", "The Euclidean-Loc study with targets scored in the "
          "partition's metric, straight-line, instead of by path length.",
          metric="euclidean", comms=("loc",), settings=("agent.planning_metric=partition",)),
)}


def load_study(name_or_path: str) -> Study:
    """A built-in study by name, or a study file."""
    if name_or_path in STUDIES:
        return STUDIES[name_or_path]
    path = Path(name_or_path)
    if path.suffix != ".toml":
        raise StudyError(f"--study: {name_or_path!r} is neither a study "
                         f"({', '.join(STUDIES)}) nor a .toml study file")
    try:
        data = tomllib.loads(path.read_text())
    except OSError as exc:
        raise StudyError(f"--study: cannot read {path}: {exc.strerror or exc}") from None
    except tomllib.TOMLDecodeError as exc:
        raise StudyError(f"--study: {path}: {exc}") from None
    return _from_table(data, path)


def _from_table(data: dict[str, Any], path: Path) -> Study:
    known = {f.name: f for f in fields(Study)}
    values: dict[str, Any] = {"name": path.stem}
    for key, value in data.items():
        if key not in known:
            raise StudyError(f"--study: {path}: unknown field {key!r} "
                             f"(one of {', '.join(known)})")
        values[key] = _checked(path, key, value, known[key].type)
    return Study(**values)


def _checked(path: Path, key: str, value: Any, kind: Any) -> Any:
    if "tuple" in str(kind):
        if not isinstance(value, list) or not all(isinstance(v, str) for v in value):
            raise StudyError(f"--study: {path}: {key} must be a list of strings")
        return tuple(value)
    expected = {"int": int, "str": str}[str(kind)]
    if not isinstance(value, expected) or isinstance(value, bool):
        raise StudyError(f"--study: {path}: {key} must be {str(kind)}")
    return value
