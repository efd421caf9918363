"""The wire codec's fast path: per message type, the field checks compiled once into closures.

``swarm.wire`` validates a decoded frame by walking each field's annotation (``typing``
introspection and an error location string per field and per element), which made a
253-byte Poses cost ~120 us. Here each annotation becomes, once, a converter that accepts only
the plainest well-typed values (exact ``int``, ``float``, ``list``...) and raises
:class:`Mismatch` on anything else; ``wire.decode`` then runs the full check, which accepts
what it always accepted with the result it always gave, or raises the error it always raised.
So the fast path changes the cost of a frame, never its outcome (tests/unit/swarm/test_wire.py
compares the two on every message and on mutated frames).
"""

from __future__ import annotations

import dataclasses
import types
import typing
from collections.abc import Callable
from typing import Any, Union

import numpy as np

Convert = Callable[[Any], Any]


class Mismatch(Exception):
    """Not the plainest form of a well-typed value: let the full check decide."""


def _fail(_v: Any) -> Any:
    raise Mismatch


def builder(cls: type, hints: Callable[[type], dict[str, Any]]) -> Callable[[list[Any]], Any]:
    """``values -> cls(...)`` for a dataclass whose fields arrive as a list, in order."""
    fields = dataclasses.fields(cls)
    required = sum(1 for f in fields if f.default is dataclasses.MISSING
                   and f.default_factory is dataclasses.MISSING)
    types_of = hints(cls)
    convert = [converter(types_of[f.name], hints) for f in fields]
    most = len(fields)

    def build(values: Any) -> Any:
        if type(values) is not list or not required <= len(values) <= most:
            raise Mismatch
        return cls(*[c(v) for c, v in zip(convert, values, strict=False)])

    return build


def converter(tp: Any, hints: Callable[[type], dict[str, Any]]) -> Convert:
    """The fast converter of one annotation (``_fail`` for what only the full check handles)."""
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin in (Union, types.UnionType):
        inner = [a for a in args if a is not type(None)]
        if type(None) not in args or len(inner) != 1:
            return _fail
        one = converter(inner[0], hints)
        return lambda v: None if v is None else one(v)
    if tp is np.ndarray:
        return _exact(np.ndarray)
    if tp is float:
        return _float
    if tp in (bool, int, str, bytes):
        return _exact(tp)
    if origin is tuple:
        parts = [converter(a, hints) for a in args]
        n = len(parts)

        def as_tuple(v: Any) -> Any:
            if type(v) is not list or len(v) != n:
                raise Mismatch
            return tuple([c(x) for c, x in zip(parts, v, strict=True)])

        return as_tuple
    if origin is list:
        item = converter(args[0], hints)

        def as_list(v: Any) -> Any:
            if type(v) is not list:
                raise Mismatch
            return [item(x) for x in v]

        return as_list
    if origin is dict:
        key, value = converter(args[0], hints), converter(args[1], hints)

        def as_dict(v: Any) -> Any:
            if type(v) is not dict:
                raise Mismatch
            return {key(k): value(x) for k, x in v.items()}

        return as_dict
    if isinstance(tp, type) and dataclasses.is_dataclass(tp):
        return builder(tp, hints)
    return _fail


def _exact(tp: type) -> Convert:
    def check(v: Any) -> Any:
        if type(v) is not tp:
            raise Mismatch
        return v

    return check


def _float(v: Any) -> float:
    t = type(v)
    if t is float:
        return v
    if t is int:
        return float(v)
    raise Mismatch


def field_names(cls: type) -> tuple[str, ...]:
    return tuple(f.name for f in dataclasses.fields(cls))
