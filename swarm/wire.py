"""Every message on the wire: typed dataclasses, msgpack-encoded, schema-versioned.

A frame is the msgpack array ``[SCHEMA_VERSION, tag, field_0, field_1, ...]``; fields go in
declaration order. numpy arrays travel as msgpack ext type 1 holding ``[dtype, shape, bytes]``.
Decoding checks the version, the tag, the field count and every field's type against the
dataclass annotations, so a receiver gets a well-typed message or one :class:`WireError`;
it never has to guess. The size limit bounds memory before anything is parsed.
"""

from __future__ import annotations

import dataclasses
import math
import types
import typing
from collections.abc import Callable
from dataclasses import dataclass
from typing import Any, TypeVar, Union, dataclass_transform

import msgpack
import numpy as np

from swarm import wire_fast

SCHEMA_VERSION = 3
"""2: Rx carries ``seq``. 3: one AgentTick per agent (tick, pose, scan) and one Answer per
agent (command and packets) per tick, instead of Tick + Poses + Scan and Cmd + Tx."""
MAX_MESSAGE_BYTES = 4 * 1024 * 1024
"""Frames above this are refused on both sides (a large share is chunked by its sender)."""

_ND_EXT = 1
_ALLOWED_DTYPES = frozenset(
    {"bool", "int8", "uint8", "int16", "uint16", "int32", "uint32", "int64", "uint64",
     "float32", "float64"}
)
_MAX_NDIM = 4
_DTYPES = {np.dtype(name).str: np.dtype(name) for name in _ALLOWED_DTYPES}
"""The allowed dtypes by the strings encode writes (np.dtype() of a string costs ~1 us)."""
_NAME_ALLOWED: dict[np.dtype, bool] = {}
"""Whether a dtype's name is allowed, by dtype (numpy works a dtype's name out in Python,
~2 us a time; a dtype hashes in ~0.1)."""

Vec3 = tuple[float, float, float]


class WireError(ValueError):
    """Any reason a frame cannot be encoded or decoded; ``reason`` names the drop counter."""

    reason = "malformed"


class OversizeError(WireError):
    """A frame over MAX_MESSAGE_BYTES (refused before parsing)."""

    reason = "oversize"


class VersionError(WireError):
    """Valid msgpack, but another schema version."""

    reason = "bad_version"


class WrongTypeError(WireError):
    """A well-formed message of another type than the key carries."""

    reason = "wrong_type"


class FieldError(WireError):
    """The right message type with a missing, extra or mistyped field."""

    reason = "bad_field"


_REGISTRY: dict[str, type] = {}
_HINTS: dict[type, dict[str, Any]] = {}
M = TypeVar("M")


@dataclass_transform(frozen_default=True, eq_default=False)
def message(tag: str) -> Callable[[type[M]], type[M]]:
    """Register a frozen dataclass as a wire message under a short unique tag."""

    def wrap(cls: type[M]) -> type[M]:
        if tag in _REGISTRY:
            raise ValueError(f"duplicate wire tag {tag!r}")
        cls = dataclass(frozen=True, eq=False)(cls)
        cls.TAG = tag  # type: ignore[attr-defined]
        cls.__eq__ = _message_eq  # type: ignore[method-assign]
        _REGISTRY[tag] = cls
        return cls

    return wrap


@dataclass_transform(frozen_default=True, eq_default=False)
def _struct(cls: type[M]) -> type[M]:
    """A nested record: a frozen dataclass encoded as a plain array, without a tag."""
    cls = dataclass(frozen=True, eq=False)(cls)
    cls.__eq__ = _message_eq  # type: ignore[method-assign]
    return cls


def _message_eq(a: Any, b: Any) -> bool:
    if type(a) is not type(b):
        return NotImplemented
    return all(_value_eq(getattr(a, f.name), getattr(b, f.name)) for f in dataclasses.fields(a))


def _value_eq(x: Any, y: Any) -> bool:
    if isinstance(x, np.ndarray) or isinstance(y, np.ndarray):
        return (
            isinstance(x, np.ndarray) and isinstance(y, np.ndarray)
            and x.dtype == y.dtype and x.shape == y.shape
            and bool(np.array_equal(x, y, equal_nan=x.dtype.kind == "f"))
        )
    if isinstance(x, (list, tuple)) and isinstance(y, (list, tuple)):
        return len(x) == len(y) and all(_value_eq(a, b) for a, b in zip(x, y, strict=True))
    if isinstance(x, dict) and isinstance(y, dict):
        return x.keys() == y.keys() and all(_value_eq(x[k], y[k]) for k in x)
    return x == y


def empty(dtype: str, *tail: int) -> np.ndarray:
    """An empty array with a given trailing shape, e.g. ``empty("float32", 3)`` is (0, 3)."""
    return np.zeros((0, *tail), dtype=dtype)


# --------------------------------------------------------------------------- messages
# Simulation clock and world state (worldsim -> everyone).


@message("tick")
class Tick:
    """Start of tick ``k``: who takes part, who has a scan, and how many Rx each must await.

    ``agents`` are the live UAVs the world waits for; ``sensed`` those with a Scan of tick k;
    ``expect[i]`` the number of Rx due at k for agent i (from netem's NetDone of tick k-1).
    """

    run: str
    k: int
    t: float
    agents: list[int]
    sensed: list[int]
    expect: dict[int, int]
    stop: bool = False


@_struct
class UavState:
    uav: int
    position: Vec3
    velocity: Vec3
    yaw: float
    distance: float
    collisions: int
    lost: bool = False


@message("poses")
class Poses:
    """Ground-truth poses at tick ``k`` (netem gates links with these; metrics log them)."""

    k: int
    t: float
    uavs: list[UavState]


@_struct
class Scan:
    """One UAV's depth rays at tick ``k``: end points (n, 3) float32 and hit flags (n,) bool."""

    k: int
    t: float
    uav: int
    origin: Vec3
    yaw: float
    ends: np.ndarray
    hits: np.ndarray


@message("worldinfo")
class WorldInfo:
    """What an agent needs of the world and cannot know from its scenario: the exploration
    box (m), so that an agent's host needs no world file. The world publishes it when an
    agent's token appears and with every re-sent tick; an agent waits for it before its
    first tick."""

    name: str
    box_min: Vec3
    box_max: Vec3


@message("agenttick")
class AgentTick:
    """Tick ``k`` for agent i (on ``uav/<i>/tick``), all in one message: the Tick, UAV i's
    state (None when the tick does not list i) and its scan (None unless ``tick.sensed`` has
    i)."""

    tick: Tick
    pose: UavState | None
    scan: Scan | None


@message("coverage")
class Coverage:
    k: int
    t: float
    fraction: float
    seen_m3: float
    free_m3: float


# Agent -> world and netem.


@_struct
class GraphSummary:
    nodes: int
    edges: int
    frontiers: int
    extended: int


@message("status")
class Status:
    """What an agent decided, for logs, metrics and viewers (not used by other agents)."""

    k: int
    t: float
    uav: int
    goal: Vec3 | None
    medoids: dict[int, Vec3]
    part_sizes: dict[int, int]
    tau_ms: float
    graph: GraphSummary
    drops: dict[str, int]
    allocated: bool = False


# Agent <-> netem <-> agent.


BROADCAST = -1


@_struct
class Packet:
    """One payload an agent hands to its radio: to ``dst`` or to everyone in range."""

    dst: int
    payload: bytes


@message("answer")
class Answer:
    """Exactly one per agent per tick, read by the world and netem: the command (a path (m, 3)
    float32 to follow; empty means hold position) and the packets for the radio (possibly
    none, so netem knows the agent is done)."""

    k: int
    src: int
    path: np.ndarray
    packets: list[Packet]


@message("rx")
class Rx:
    """A delivery: sent by ``src`` at tick ``k_sent``, due at ``dst`` at tick ``k_due``.

    ``seq`` numbers the deliveries due at ``dst`` at ``k_due`` from 0 (netem re-sends them when
    the world re-sends the tick; a receiver keeps one copy of each)."""

    k_sent: int
    k_due: int
    src: int
    dst: int
    seq: int
    payload: bytes


@message("netdone")
class NetDone:
    """netem has handled tick ``k``; ``due[i]`` deliveries for agent i are out for tick k+1."""

    k: int
    due: dict[int, int]


# What agents share (the payload of a Packet; paper III-A).


@_struct
class UavRecord:
    """The latest a sender holds about one UAV (its own, or relayed)."""

    uav: int
    t: float
    position: Vec3
    goal: Vec3 | None


@_struct
class Batch:
    """What one origin UAV observed in one share period: an immutable, numbered event.

    ``map_delta`` is compressed voxel updates (format owned by ``agent.mapping``);
    ``ges_index`` (g, 3) int16 with ``ges_stage`` (g,) uint8 the GES stages it changed;
    ``history`` (h, 3) float32 the History nodes it added. Batches of an origin are numbered
    1, 2, ... so that a version vector says exactly which ones a peer holds. ``origin`` is the
    UAV for its first instance, and a fresh stream id for a restarted one
    (``agent.knowledge.stream``), whose numbering starts again at 1.
    """

    origin: int
    seq: int
    t: float
    map_delta: bytes
    ges_index: np.ndarray
    ges_stage: np.ndarray
    history: np.ndarray


@message("share")
class Share:
    """Knowledge from one agent (paper III-A), relayed knowledge included.

    ``uavs``: the latest pose and goal it holds of every UAV; ``have``: its version vector
    (origin -> highest contiguous batch seq held), which tells peers what not to resend;
    ``batches``: the observation batches the addressee lacks (empty in a beacon);
    ``epoch``: the sender instance's epoch (0, or the tick a restarted agent rejoined at), so
    peers forget what an older instance of the same UAV held.
    """

    src: int
    k: int
    t: float
    uavs: list[UavRecord]
    have: dict[int, int]
    batches: list[Batch]
    epoch: int = 0


# Control.


@message("stop")
class Stop:
    reason: str


# The live view (docs/PROTOCOL.md, Live view): each owner's throttled visual stream.


@message("view")
class View:
    """One record of a process's visual stream, as its MCAP log would hold it: the JSON
    document ``data`` on MCAP topic ``topic`` with schema ``schema`` at simulated time ``t``.
    ``latched``: a viewer keeps it and hands it to every client that subscribes later (the
    walls, sent once)."""

    topic: str
    schema: str
    t: float
    data: bytes
    latched: bool = False


ALL_MESSAGES: dict[str, type] = _REGISTRY


# --------------------------------------------------------------------------- codec


def encode(msg: Any) -> bytes:
    """Encode a registered message; raises WireError if it is not one or is too large."""
    tag = getattr(type(msg), "TAG", None)
    if tag is None or _REGISTRY.get(tag) is not type(msg):
        raise WireError(f"not a wire message: {type(msg).__name__}")
    try:
        body = [SCHEMA_VERSION, tag, *_fields_out(msg)]  # msgpack asks _pack_default the rest
        data = msgpack.packb(body, default=_pack_default, use_bin_type=True)
    except WireError:
        raise
    except Exception as exc:  # noqa: BLE001 - anything msgpack raises becomes one error type
        raise WireError(f"cannot encode {tag}: {exc}") from exc
    if len(data) > MAX_MESSAGE_BYTES:
        raise OversizeError(f"{tag} is {len(data)} bytes, over the {MAX_MESSAGE_BYTES} limit")
    return data


def decode(data: bytes | bytearray | memoryview, expect: type[M] | None = None) -> M:
    """Decode one frame; with ``expect``, also require that message type."""
    if len(data) > MAX_MESSAGE_BYTES:
        raise OversizeError(f"frame of {len(data)} bytes is over the {MAX_MESSAGE_BYTES} limit")
    try:
        body = msgpack.unpackb(
            bytes(data), ext_hook=_unpack_ext, raw=False, strict_map_key=False
        )
    except WireError:
        raise
    except Exception as exc:  # noqa: BLE001
        raise WireError(f"not msgpack: {exc}") from exc
    if not isinstance(body, list) or len(body) < 2:
        raise WireError("frame is not [version, tag, ...]")
    version, tag, *values = body
    if type(version) is not int or version != SCHEMA_VERSION:  # 1.0 and True equal 1
        raise VersionError(f"schema version {version!r}, expected {SCHEMA_VERSION}")
    cls = _REGISTRY.get(tag) if isinstance(tag, str) else None
    if cls is None:
        raise WireError(f"unknown message tag {tag!r}")
    if expect is not None and cls is not expect:
        raise WrongTypeError(f"got {tag}, expected {expect.TAG}")  # type: ignore[attr-defined]
    try:
        return _fast_builder(cls)(values)
    except Exception:  # noqa: BLE001 - not the plainest form: the full check decides
        pass
    try:
        return _build(cls, values, tag)
    except WireError as exc:
        raise FieldError(str(exc)) from None


_BUILDERS: dict[type, Callable[[list[Any]], Any]] = {}
_NAMES: dict[type, tuple[str, ...]] = {}


def _fast_builder(cls: type) -> Callable[[list[Any]], Any]:
    fast = _BUILDERS.get(cls)
    if fast is None:
        fast = _BUILDERS[cls] = wire_fast.builder(cls, _hints)
    return fast


def _fields_out(obj: Any) -> list[Any]:
    names = _NAMES.get(type(obj))
    if names is None:
        names = _NAMES[type(obj)] = wire_fast.field_names(type(obj))
    return [getattr(obj, n) for n in names]


def _pack_default(obj: Any) -> Any:
    """What msgpack cannot pack itself: a record (its fields, in order), an array (ext type
    1), a numpy scalar (its Python value). Lists, tuples, dicts and Python scalars (their
    subclasses too) msgpack packs in C, as arrays, maps and scalars."""
    if isinstance(obj, np.ndarray):
        if not _allowed(obj.dtype):
            raise WireError(f"dtype {obj.dtype} is not allowed on the wire")
        arr = np.ascontiguousarray(obj)
        inner = msgpack.packb([arr.dtype.str, list(arr.shape), arr.tobytes()], use_bin_type=True)
        return msgpack.ExtType(_ND_EXT, inner)
    if isinstance(obj, np.generic):
        return obj.item()
    if dataclasses.is_dataclass(obj) and not isinstance(obj, type):
        return _fields_out(obj)
    raise WireError(f"cannot encode a {type(obj).__name__}")


def _allowed(dtype: np.dtype) -> bool:
    """``dtype.name in _ALLOWED_DTYPES``, remembered per dtype (of the arrays this process
    encodes: a few)."""
    ok = _NAME_ALLOWED.get(dtype)
    if ok is None:
        ok = _NAME_ALLOWED[dtype] = dtype.name in _ALLOWED_DTYPES
    return ok


def _unpack_ext(code: int, data: bytes) -> Any:
    if code != _ND_EXT:
        raise WireError(f"unknown ext type {code}")
    try:
        dtype_str, shape, raw = msgpack.unpackb(data, raw=False)
        dtype = _DTYPES.get(dtype_str) if type(dtype_str) is str else None
        known = dtype is not None  # one of the allowed: its name is
        if dtype is None:
            dtype = np.dtype(dtype_str)
    except Exception as exc:  # noqa: BLE001
        raise WireError(f"bad array header: {exc}") from exc
    if not (known or dtype.name in _ALLOWED_DTYPES) or not isinstance(raw, bytes):
        raise WireError(f"array dtype {dtype_str!r} not allowed")
    if (not isinstance(shape, list) or len(shape) > _MAX_NDIM
            or not all(isinstance(n, int) and 0 <= n <= MAX_MESSAGE_BYTES for n in shape)):
        raise WireError(f"bad array shape {shape!r}")
    if math.prod(shape) * dtype.itemsize != len(raw):  # exact: no int64 overflow
        raise WireError(f"array of shape {shape} and dtype {dtype} needs another byte count")
    return np.frombuffer(raw, dtype=dtype).reshape(shape).copy()


def _hints(cls: type) -> dict[str, Any]:
    hints = _HINTS.get(cls)
    if hints is None:
        hints = _HINTS[cls] = typing.get_type_hints(cls)
    return hints


def _build(cls: type[Any], values: list[Any], where: str) -> Any:
    fields = dataclasses.fields(cls)
    required = sum(
        1 for f in fields
        if f.default is dataclasses.MISSING and f.default_factory is dataclasses.MISSING
    )
    if not required <= len(values) <= len(fields):
        raise WireError(f"{where}: {len(values)} fields, expected {required}..{len(fields)}")
    hints = _hints(cls)
    kwargs = {
        f.name: _check(hints[f.name], v, f"{where}.{f.name}")
        for f, v in zip(fields, values, strict=False)
    }
    return cls(**kwargs)


_SCALARS: dict[type, tuple[type, ...]] = {
    bool: (bool,), int: (int,), float: (int, float), str: (str,), bytes: (bytes,)}


def _check(tp: Any, v: Any, where: str) -> Any:
    """Validate ``v`` against annotation ``tp`` and convert it to its Python form."""
    origin = typing.get_origin(tp)
    args = typing.get_args(tp)
    if origin in (Union, types.UnionType):
        if v is None and type(None) in args:
            return None
        inner = [a for a in args if a is not type(None)]
        if len(inner) == 1:
            return _check(inner[0], v, where)
        raise WireError(f"{where}: unsupported union")
    if tp is np.ndarray:
        if not isinstance(v, np.ndarray):
            raise WireError(f"{where}: expected an array")
        return v
    if tp in _SCALARS:
        # bool is an int in Python, and an int is a fine float: neither is accepted for int
        if not isinstance(v, _SCALARS[tp]) or (tp is not bool and isinstance(v, bool)):
            raise WireError(f"{where}: expected {tp.__name__}")
        return float(typing.cast(float, v)) if tp is float else v
    if origin is tuple:
        if not isinstance(v, list) or len(v) != len(args):
            raise WireError(f"{where}: expected {len(args)} values")
        return tuple(_check(a, x, f"{where}[{i}]") for i, (a, x) in enumerate(zip(args, v,
                                                                                  strict=True)))
    if origin is list:
        if not isinstance(v, list):
            raise WireError(f"{where}: expected a list")
        return [_check(args[0], x, f"{where}[{i}]") for i, x in enumerate(v)]
    if origin is dict:
        if not isinstance(v, dict):
            raise WireError(f"{where}: expected a map")
        return {_check(args[0], k, f"{where}.key"): _check(args[1], x, f"{where}[{k!r}]")
                for k, x in v.items()}
    if isinstance(tp, type) and dataclasses.is_dataclass(tp):
        if not isinstance(v, list):
            raise WireError(f"{where}: expected a record")
        return _build(tp, v, where)
    raise WireError(f"{where}: unsupported type {tp!r}")


__all__ = [
    "ALL_MESSAGES", "AgentTick", "Answer", "BROADCAST", "Batch", "FieldError",
    "MAX_MESSAGE_BYTES", "OversizeError", "VersionError", "WrongTypeError", "SCHEMA_VERSION",
    "Coverage", "GraphSummary", "NetDone", "Packet", "Poses", "Rx", "Scan", "Share", "Status",
    "Stop", "Tick", "UavRecord", "UavState", "WireError", "WorldInfo", "decode", "empty",
    "encode",
]
