"""The launcher's children enter here: ``python -m launch.child ROLE --flag VALUE ...``.

The very command functions ``swarm ROLE`` runs, called with the argv ``swarm_command`` built,
but without the whole ``swarm`` app around them: building it imports every command group (the
viewer, reports, benchmarks), and typer 0.29 coerces each value through pydantic, together
~0.15-0.3 s of CPU per process at every start. Flags are the commands' own (``--id``,
``--scenario``, ...); a flag the command does not have exits 2, as ``swarm`` would.
"""

from __future__ import annotations

import importlib
import inspect
import sys
from collections.abc import Callable
from pathlib import Path
from typing import Any

ROLES = {
    "router": ("launch.router", "router"),
    "netem": ("netem.cli", "netem_command"),
    "agent": ("agent.cli", "agent"),
    "world": ("worldsim.cli", "world"),
    "view": ("launch.viewer", "view_command"),
}
"""The launcher's children: role -> (module, command function)."""

_SCALARS: dict[str, Callable[[str], Any]] = {"str": str, "int": int, "float": float,
                                             "Path": Path}


class ArgvError(ValueError):
    """An argv the command cannot take (the launcher built it wrong)."""


def parse(command: Callable[..., Any], argv: list[str]) -> dict[str, Any]:
    """The keyword arguments typer would pass ``command`` for ``argv`` (options only: the
    children take no positional arguments)."""
    kwargs: dict[str, Any] = {}
    flags: dict[str, tuple[str, str]] = {}
    for name, param in inspect.signature(command).parameters.items():
        info = param.default  # a typer OptionInfo
        default = info.default
        kwargs[name] = list(default) if isinstance(default, list) else default
        for decl in info.param_decls or (f"--{name.replace('_', '-')}",):
            flags[decl] = (name, str(param.annotation).removesuffix(" | None"))
    seen: set[str] = set()
    args = iter(argv)
    for flag in args:
        if flag not in flags:
            raise ArgvError(f"{flag}: no such option")
        name, kind = flags[flag]
        again = name in seen
        seen.add(name)
        if kind == "bool":
            kwargs[name] = True
            continue
        value = next(args, None)
        if value is None:
            raise ArgvError(f"{flag}: needs a value")
        if kind == "list[str]":
            kwargs[name] = [*(kwargs[name] if again else []), value]  # repeatable
        else:
            try:
                kwargs[name] = _SCALARS[kind](value)
            except ValueError as exc:
                raise ArgvError(f"{flag}: {exc}") from exc
    missing = [n for n, v in kwargs.items() if v is ... and n not in seen]
    if missing:
        raise ArgvError(f"missing {', '.join(missing)} (required)")
    return kwargs


def main(argv: list[str]) -> int:
    import typer

    if not argv or argv[0] not in ROLES:
        print(f"error: launch.child runs one of {', '.join(ROLES)}", file=sys.stderr)
        return 2
    module, function = ROLES[argv[0]]
    command = getattr(importlib.import_module(module), function)
    try:
        kwargs = parse(command, argv[1:])
    except ArgvError as exc:
        print(f"error: {exc}", file=sys.stderr)
        return 2
    try:
        command(**kwargs)
    except typer.Exit as exc:
        return exc.exit_code
    return 0


if __name__ == "__main__":
    sys.exit(main(sys.argv[1:]))
