"""What every ``swarm`` command shares: loading a scenario from flags, and failing clearly."""

from __future__ import annotations

import dataclasses
import sys
from pathlib import Path
from typing import Any, NoReturn

import typer

from swarm import config
from swarm.config import ConfigError, Scenario

DEFAULT_SCENARIO = "maze"


def fail(message: str, code: int = 2) -> NoReturn:
    """One line on stderr naming what is wrong, and a non-zero exit."""
    typer.echo(f"error: {message}", err=True)
    raise typer.Exit(code)


def scenario_path(name_or_path: str) -> Path:
    """A scenario file: a path, or the name of one shipped in ``launch/scenarios``."""
    path = Path(name_or_path)
    if path.suffix == ".toml" or path.exists():
        return path
    scenarios = Path(__file__).resolve().parent.parent / "launch" / "scenarios"
    shipped = scenarios / f"{name_or_path}.toml"
    if shipped.exists():
        return shipped
    fail(f"--scenario: no file {name_or_path!r} and no shipped scenario of that name")


def load_scenario(scenario: str | None, overrides: dict[str, Any] | None = None, *,
                  mode: str | None = None, connect: list[str] | None = None,
                  listen: list[str] | None = None) -> Scenario:
    """Scenario from a file (or the defaults), dotted overrides, then Zenoh endpoint flags."""
    merged = {k: v for k, v in (overrides or {}).items() if v is not None}
    if mode is not None:
        merged["zenoh.mode"] = mode
    if connect:
        merged["zenoh.connect"] = list(connect)
    if listen:
        merged["zenoh.listen"] = list(listen)
    try:
        if scenario is None:
            return config.from_dict({}, merged)
        return config.load(scenario_path(scenario), merged)
    except ConfigError as exc:
        fail(str(exc))


def describe(obj: Any) -> str:
    return ", ".join(f"{f.name}={getattr(obj, f.name)!r}" for f in dataclasses.fields(obj))


def stdout_is_tty() -> bool:
    return sys.stdout.isatty()
