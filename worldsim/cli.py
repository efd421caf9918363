"""``swarm worlds``, ``swarm world`` and ``swarm bench world`` (filled in by the worldsim work)."""

from __future__ import annotations

import typer


def register(app: typer.Typer, bench: typer.Typer) -> None:
    """Add this package's commands to the ``swarm`` app and its ``bench`` group."""
