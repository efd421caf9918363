"""Name -> implementation registries shared by extension, partition and planner.

Configs, the CLI and result tables name algorithms by short strings; one registry type keeps the
lookup, the error message and user registration identical everywhere.
"""

from __future__ import annotations

from collections.abc import Iterator, Mapping
from typing import Generic, TypeVar

T = TypeVar("T")


class UnknownNameError(ValueError, KeyError):
    """Unknown registry name; a ValueError (the contract) that also satisfies `except KeyError`."""

    def __str__(self) -> str:
        return str(self.args[0]) if self.args else ""


class Registry(Mapping[str, T], Generic[T]):
    """Read-only mapping of names to implementations, extended only through `register`."""

    def __init__(self, what: str) -> None:
        self._what = what
        self._items: dict[str, T] = {}

    def register(self, name: str, item: T, *, replace: bool = False) -> T:
        """Add `item` under `name`; refuses to shadow an existing name unless `replace`."""
        if not isinstance(name, str) or not name:
            raise ValueError(f"{self._what} name must be a non-empty string, got {name!r}")
        if name in self._items and not replace:
            raise ValueError(f"{self._what} {name!r} is already registered")
        self._items[name] = item
        return item

    def unregister(self, name: str) -> None:
        """Remove a name (tests and plugins that clean up after themselves)."""
        self[name]
        del self._items[name]

    def names(self) -> tuple[str, ...]:
        return tuple(self._items)

    def __getitem__(self, name: str) -> T:
        try:
            return self._items[name]
        except (KeyError, TypeError):
            allowed = ", ".join(self._items)
            raise UnknownNameError(f"unknown {self._what} {name!r}; allowed: {allowed}") from None

    def __iter__(self) -> Iterator[str]:
        return iter(self._items)

    def __len__(self) -> int:
        return len(self._items)
