"""``swarm netem``, ``swarm replay`` and ``swarm bench netem`` (filled in by the netem work)."""

from __future__ import annotations

import typer


def register(app: typer.Typer, bench: typer.Typer) -> None:
    """Add this package's commands to the ``swarm`` app and its ``bench`` group."""
