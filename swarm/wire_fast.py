"""The wire codec's fast path: per message type, its field checks compiled once into Python.

``swarm.wire`` validates a decoded frame by walking each field's annotation (``typing``
introspection and an error location string per field and per element), which made a
253-byte Poses cost ~120 us. Here each record type becomes, once, the source of one function
that checks its fields inline (``type(v) is int``, a tuple's length, ...; no call per field or
per element of a scalar list) and accepts only the plainest well-typed values (exact ``int``,
``float``, ``list``...), raising :class:`Mismatch` on anything else; ``wire.decode`` then runs
the full check, which accepts what it always accepted with the result it always gave, or
raises the error it always raised. So the fast path changes the cost of a frame, never its
outcome (tests/unit/swarm/test_wire.py compares the two on every message and on mutated
frames).
"""

from __future__ import annotations

import dataclasses
import types
import typing
from collections.abc import Callable
from typing import Any, Union

import numpy as np

Hints = Callable[[type], dict[str, Any]]
_EXACT = {int: "int", bool: "bool", str: "str", bytes: "bytes", np.ndarray: "ndarray"}
"""Annotations a value must have exactly (a bool is no int here, an int is a fine float)."""


class Mismatch(Exception):
    """Not the plainest form of a well-typed value: let the full check decide."""


def builder(cls: type, hints: Hints) -> Callable[[list[Any]], Any]:
    """``values -> cls(...)`` for a dataclass whose fields arrive as a list, in order."""
    return _Compiler(hints).record(cls)


def field_names(cls: type) -> tuple[str, ...]:
    return tuple(f.name for f in dataclasses.fields(cls))


class _Compiler:
    """Writes and compiles the checking source of one record type and those it contains."""

    def __init__(self, hints: Hints) -> None:
        self.hints = hints
        self.ns: dict[str, Any] = {"Mismatch": Mismatch, "list": list, "dict": dict,
                                   "tuple": tuple, "float": float, "int": int, "bool": bool,
                                   "str": str, "bytes": bytes, "ndarray": np.ndarray}
        self.records: dict[type, str] = {}
        self.count = 0

    def name(self, prefix: str) -> str:
        self.count += 1
        return f"{prefix}{self.count}"

    def record(self, cls: type) -> Callable[[list[Any]], Any]:
        return self.ns[self._record_name(cls)]

    def _record_name(self, cls: type) -> str:
        """The name of ``cls``'s builder in the namespace (compiled on first use)."""
        if cls in self.records:
            return self.records[cls]
        fn, cls_name = self.name("build_"), self.name("cls_")
        self.records[cls] = fn
        self.ns[cls_name] = cls
        fields = dataclasses.fields(cls)
        required = sum(1 for f in fields if f.default is dataclasses.MISSING
                       and f.default_factory is dataclasses.MISSING)
        types_of = self.hints(cls)
        lines = [f"def {fn}(values):",
                 "    if type(values) is not list: raise Mismatch",
                 "    n = len(values)",
                 f"    if n < {required} or n > {len(fields)}: raise Mismatch"]
        names: list[str] = []
        for i, f in enumerate(fields):
            if i >= required:
                lines.append(f"    if n == {i}: return {cls_name}({', '.join(names)})")
            v = f"f{i}"
            names.append(v)
            lines.append(f"    {v} = values[{i}]")
            lines += self._check(types_of[f.name], v, "    ")
        lines.append(f"    return {cls_name}({', '.join(names)})")
        exec("\n".join(lines), self.ns)  # noqa: S102 - source written here, from annotations
        return fn

    def _check(self, tp: Any, v: str, pad: str) -> list[str]:
        """Lines that leave ``v`` (a local name) converted, or raise Mismatch."""
        origin, args = typing.get_origin(tp), typing.get_args(tp)
        if tp in _EXACT:
            return [f"{pad}if type({v}) is not {_EXACT[tp]}: raise Mismatch"]
        if tp is float:
            return [f"{pad}if type({v}) is not float:",
                    f"{pad}    if type({v}) is int: {v} = float({v})",
                    f"{pad}    else: raise Mismatch"]
        if origin in (Union, types.UnionType):
            inner = [a for a in args if a is not type(None)]
            if type(None) not in args or len(inner) != 1:
                return [f"{pad}raise Mismatch"]
            return [f"{pad}if {v} is not None:", *self._check(inner[0], v, pad + "    ")]
        if origin is tuple:
            parts = [self.name("t") for _ in args]
            lines = [f"{pad}if type({v}) is not list or len({v}) != {len(args)}: raise Mismatch",
                     f"{pad}{', '.join(parts)}{',' if len(parts) == 1 else ''} = {v}"]
            for a, p in zip(args, parts, strict=True):
                lines += self._check(a, p, pad)
            return [*lines, f"{pad}{v} = ({', '.join(parts)}{',' if len(parts) == 1 else ''})"]
        if origin is list:
            x = self.name("x")
            head = f"{pad}if type({v}) is not list: raise Mismatch"
            if args[0] in _EXACT:  # checked in place: the list itself is the value
                return [head, f"{pad}for {x} in {v}:", *self._check(args[0], x, pad + "    ")]
            return [head, f"{pad}{v} = [{self._function(args[0])}({x}) for {x} in {v}]"]
        if origin is dict:
            k, x = self.name("k"), self.name("x")
            head = f"{pad}if type({v}) is not dict: raise Mismatch"
            if args[0] in _EXACT and args[1] in _EXACT:
                return [head, f"{pad}for {k}, {x} in {v}.items():",
                        *self._check(args[0], k, pad + "    "),
                        *self._check(args[1], x, pad + "    ")]
            return [head, f"{pad}{v} = {{{self._function(args[0])}({k}): "
                          f"{self._function(args[1])}({x}) for {k}, {x} in {v}.items()}}"]
        if isinstance(tp, type) and dataclasses.is_dataclass(tp):
            return [f"{pad}{v} = {self._record_name(tp)}({v})"]
        return [f"{pad}raise Mismatch"]

    def _function(self, tp: Any) -> str:
        """The name of a one-argument converter of ``tp`` (for list and map elements)."""
        if isinstance(tp, type) and dataclasses.is_dataclass(tp):
            return self._record_name(tp)
        fn = self.name("convert_")
        lines = [f"def {fn}(v):", *self._check(tp, "v", "    "), "    return v"]
        exec("\n".join(lines), self.ns)  # noqa: S102 - source written here, from annotations
        return fn
