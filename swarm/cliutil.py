"""What every ``swarm`` command shares: loading a scenario from flags, and failing clearly."""

from __future__ import annotations

import tomllib
from importlib import resources
from pathlib import Path
from typing import Any, NoReturn

import typer

from swarm import config, plugins
from swarm.config import ConfigError, Scenario

DEFAULT_SCENARIO = "maze"


def fail(message: str, code: int = 2) -> NoReturn:
    """One line on stderr naming what is wrong, and a non-zero exit."""
    typer.echo(f"error: {message}", err=True)
    raise typer.Exit(code)


SCENARIOS = Path(str(resources.files("swarm") / "scenarios"))
"""The scenario files shipped as package data of ``swarm`` (maze, subt, small)."""


def shipped_scenario(name: str) -> Path | None:
    """The shipped scenario file of that name, if there is one."""
    path = SCENARIOS / f"{name}.toml"
    return path if path.exists() else None


def shipped_names() -> list[str]:
    return sorted(p.stem for p in SCENARIOS.glob("*.toml"))


def scenario_path(name_or_path: str) -> Path:
    """A scenario file: a path, or the name of one shipped with the package."""
    path = Path(name_or_path)
    if path.suffix == ".toml" or path.exists():
        return path
    shipped = shipped_scenario(name_or_path)
    if shipped is None:
        fail(f"--scenario: no file {name_or_path!r} and no shipped scenario of that name")
    return shipped


SET_HELP = ("Set a scenario field, e.g. agent.replan=immediate or agent.alloc_latency=1.1 "
            "(the value is read as TOML, else as a string). Repeat.")


def parse_settings(items: list[str] | None) -> dict[str, Any]:
    """``--set KEY=VALUE`` flags as dotted overrides (validated with the scenario)."""
    out: dict[str, Any] = {}
    for item in items or []:
        key, sep, text = item.partition("=")
        if not sep or not key.strip():
            fail(f"--set: {item!r} is not KEY=VALUE (e.g. agent.replan=immediate)")
        try:
            value = tomllib.loads(f"v = {text}")["v"]
        except tomllib.TOMLDecodeError:
            value = text
        out[key.strip()] = value
    return out


def load_scenario(scenario: str | None, overrides: dict[str, Any] | None = None, *,
                  mode: str | None = None, connect: list[str] | None = None,
                  listen: list[str] | None = None, process: str = "swarm",
                  plugin: list[str] | None = None) -> Scenario:
    """Scenario from a file (or the defaults), dotted overrides, then Zenoh endpoint flags.

    The plugins (entry points, the file's ``run.plugins`` and ``plugin``, the ``--plugin``
    flags, which join ``run.plugins``) are loaded first, as ``process``, so the names they
    register validate."""
    merged = {k: v for k, v in (overrides or {}).items() if v is not None}
    if mode is not None:
        merged["zenoh.mode"] = mode
    if connect:
        merged["zenoh.connect"] = list(connect)
    if listen:
        merged["zenoh.listen"] = list(listen)
    try:
        data = {} if scenario is None else config.read(scenario_path(scenario))
        if plugin:
            merged["run.plugins"] = list(dict.fromkeys(plugins.requested(data) + plugin))
        load_plugins(plugins.requested(data, merged), process)
        return config.from_dict(data, merged)
    except ConfigError as exc:
        fail(str(exc))


def load_plugins(modules: list[str], process: str) -> list[str]:
    """``plugins.load``, a failure as one ``error:`` line naming the plugin and the process."""
    try:
        return plugins.load(modules, process=process)
    except plugins.PluginError as exc:
        fail(str(exc))


PLUGIN_HELP = ("Import MODULE first (it registers methods; added to run.plugins). Repeat. "
               "Installed plugins (entry points swarm_explore.plugins) load anyway.")
