"""Property tests of the wire schema: round trips, and nothing but WireError on bad bytes."""

from __future__ import annotations

import dataclasses
import types
import typing
from typing import Any, Union

import msgpack
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from swarm import wire, wire_fast

_finite = st.floats(allow_nan=False, allow_infinity=False, width=64)
_ints = st.integers(min_value=-(2**40), max_value=2**40)
_dtypes = st.sampled_from(["float32", "float64", "int16", "int32", "uint8", "bool"])


@st.composite
def _arrays(draw: st.DrawFn) -> np.ndarray:
    dtype = np.dtype(draw(_dtypes))
    shape = tuple(draw(st.lists(st.integers(0, 5), min_size=1, max_size=3)))
    size = int(np.prod(shape))
    raw = draw(st.binary(min_size=size * dtype.itemsize, max_size=size * dtype.itemsize))
    return np.frombuffer(raw, dtype=dtype).reshape(shape).copy()


def strategy_for(tp: Any) -> st.SearchStrategy:
    """A hypothesis strategy derived from a wire annotation (mirrors the decoder's types)."""
    origin, args = typing.get_origin(tp), typing.get_args(tp)
    if origin in (Union, types.UnionType):
        inner = [a for a in args if a is not type(None)]
        return st.one_of(st.none(), strategy_for(inner[0]))
    if tp is np.ndarray:
        return _arrays()
    if tp is bool:
        return st.booleans()
    if tp is int:
        return _ints
    if tp is float:
        return _finite
    if tp is str:
        return st.text(max_size=20)
    if tp is bytes:
        return st.binary(max_size=64)
    if origin is tuple:
        return st.tuples(*(strategy_for(a) for a in args))
    if origin is list:
        return st.lists(strategy_for(args[0]), max_size=4)
    if origin is dict:
        return st.dictionaries(strategy_for(args[0]), strategy_for(args[1]), max_size=4)
    if dataclasses.is_dataclass(tp):
        hints = typing.get_type_hints(tp)
        return st.builds(tp, **{f.name: strategy_for(hints[f.name])
                                for f in dataclasses.fields(tp)})
    raise AssertionError(f"no strategy for {tp!r}")


ANY_MESSAGE = st.one_of(*(strategy_for(cls) for cls in wire.ALL_MESSAGES.values()))


@settings(max_examples=300, deadline=None)
@given(ANY_MESSAGE)
def test_every_message_type_round_trips(msg: Any) -> None:
    data = wire.encode(msg)
    back = wire.decode(data)
    assert type(back) is type(msg)
    assert back == msg
    assert wire.encode(back) == data


@pytest.mark.parametrize("cls", list(wire.ALL_MESSAGES.values()), ids=lambda c: c.TAG)
@settings(max_examples=20, deadline=None)
@given(data=st.data())
def test_each_type_decodes_only_as_itself(cls: type, data: st.DataObject) -> None:
    msg = data.draw(strategy_for(cls))
    assert wire.decode(wire.encode(msg), cls) == msg
    other = next(c for c in wire.ALL_MESSAGES.values() if c is not cls)
    with pytest.raises(wire.WireError):
        wire.decode(wire.encode(msg), other)


@settings(max_examples=500, deadline=None)
@given(st.binary(max_size=512))
def test_random_bytes_raise_only_wire_error(data: bytes) -> None:
    try:
        wire.decode(data)
    except wire.WireError:
        pass


@settings(max_examples=300, deadline=None)
@given(ANY_MESSAGE, st.data())
def test_truncated_frames_raise_only_wire_error(msg: Any, data: st.DataObject) -> None:
    frame = wire.encode(msg)
    cut = data.draw(st.integers(0, len(frame) - 1))
    with pytest.raises(wire.WireError):
        wire.decode(frame[:cut])


@settings(max_examples=300, deadline=None)
@given(ANY_MESSAGE, st.data())
def test_corrupted_frames_raise_only_wire_error(msg: Any, data: st.DataObject) -> None:
    frame = bytearray(wire.encode(msg))
    i = data.draw(st.integers(0, len(frame) - 1))
    frame[i] ^= data.draw(st.integers(1, 255))
    try:
        wire.decode(bytes(frame))
    except wire.WireError:
        pass


def test_wrong_schema_version_is_refused() -> None:
    for version in (wire.SCHEMA_VERSION + 1, float(wire.SCHEMA_VERSION), True, "1", None):
        frame = msgpack.packb([version, "stop", "x"])
        with pytest.raises(wire.VersionError, match="schema version"):
            wire.decode(frame)


def test_each_refusal_names_its_drop_reason() -> None:
    stop = wire.encode(wire.Stop(reason="x"))
    assert _reason(stop[:-1], wire.Stop) == "malformed"
    assert _reason(stop, wire.Tick) == "wrong_type"
    assert _reason(msgpack.packb([wire.SCHEMA_VERSION, "stop", 5]), wire.Stop) == "bad_field"
    assert _reason(msgpack.packb([wire.SCHEMA_VERSION, "stop"]), None) == "bad_field"
    assert _reason(bytes(wire.MAX_MESSAGE_BYTES + 1), None) == "oversize"


def _reason(data: bytes, expect: type | None) -> str:
    with pytest.raises(wire.WireError) as info:
        wire.decode(data, expect)
    return info.value.reason


def test_wrong_field_types_are_refused() -> None:
    with pytest.raises(wire.WireError, match="rx.src"):
        wire.decode(msgpack.packb([wire.SCHEMA_VERSION, "rx", 1, 2, "three", 4, 0, b""]))
    with pytest.raises(wire.WireError, match="fields"):
        wire.decode(msgpack.packb([wire.SCHEMA_VERSION, "rx", 1, 2]))


def test_array_header_must_match_its_bytes() -> None:
    bad = msgpack.ExtType(1, msgpack.packb(["<f4", [2, 3], b"\0" * 8]))
    frame = msgpack.packb([wire.SCHEMA_VERSION, "cmd", 1, 0, bad])
    with pytest.raises(wire.WireError, match="byte count"):
        wire.decode(frame)
    pickled = msgpack.ExtType(1, msgpack.packb(["|O", [1], b"\0" * 8]))
    with pytest.raises(wire.WireError):
        wire.decode(msgpack.packb([wire.SCHEMA_VERSION, "cmd", 1, 0, pickled]))


def test_size_limit_applies_both_ways() -> None:
    big = wire.Rx(k_sent=0, k_due=1, src=0, dst=1, seq=0,
                  payload=b"x" * (wire.MAX_MESSAGE_BYTES + 1))
    with pytest.raises(wire.WireError, match="limit"):
        wire.encode(big)
    with pytest.raises(wire.WireError, match="limit"):
        wire.decode(b"\0" * (wire.MAX_MESSAGE_BYTES + 1))


def test_non_messages_are_refused() -> None:
    with pytest.raises(wire.WireError):
        wire.encode({"k": 1})
    with pytest.raises(wire.WireError):
        wire.encode(wire.UavRecord(uav=1, t=0.0, position=(0.0, 0.0, 0.0), goal=None))


def test_scan_arrays_keep_dtype_and_shape() -> None:
    ends = np.arange(12, dtype=np.float32).reshape(4, 3)
    hits = np.array([True, False, True, True])
    scan = wire.Scan(k=3, t=0.3, uav=1, origin=(1.0, 2.0, 1.25), yaw=0.0, ends=ends, hits=hits)
    tick = wire.Tick(run="r", k=3, t=0.3, agents=[1], sensed=[1], expect={})
    back = wire.decode(wire.encode(wire.AgentTick(tick=tick, pose=None, scan=scan)),
                       wire.AgentTick).scan
    assert back is not None
    assert back.ends.dtype == np.float32 and back.ends.shape == (4, 3)
    assert back.hits.dtype == np.bool_
    np.testing.assert_array_equal(back.ends, ends)


def _reference_encode(msg: Any) -> bytes:
    """Schema 2's encoder: every value converted in Python before msgpack saw it. The encoder
    that lets msgpack's C packer walk lists, tuples and dicts must write the same bytes (B_tot
    sums the bytes of encoded Shares)."""

    def out(v: Any) -> Any:
        if type(v) in (int, float, str, bytes, bool, type(None), np.ndarray):
            return v
        if dataclasses.is_dataclass(v):
            return [out(getattr(v, f.name)) for f in dataclasses.fields(v)]
        if isinstance(v, (list, tuple)):
            return [out(x) for x in v]
        if isinstance(v, dict):
            return {k: out(x) for k, x in v.items()}
        if isinstance(v, np.generic):
            return v.item()
        return v

    body = [wire.SCHEMA_VERSION, type(msg).TAG, *out(msg)]
    return msgpack.packb(body, default=wire._pack_default, use_bin_type=True)


@settings(max_examples=300, deadline=None)
@given(ANY_MESSAGE)
def test_the_encoder_writes_the_bytes_the_python_walk_wrote(msg: Any) -> None:
    assert wire.encode(msg) == _reference_encode(msg)


def test_numpy_scalars_subclasses_and_tuples_encode_as_before() -> None:
    from collections import Counter

    share = wire.Share(
        src=np.int64(1), k=np.int32(7), t=np.float64(0.1) * 3, epoch=np.uint8(0),
        uavs=[wire.UavRecord(uav=np.int16(2), t=np.float32(0.7),
                             position=(np.float32(1.5), 2.25, np.float64(-3.0)),
                             goal=[np.float32(1.0), 2.0, 3.0])],  # type: ignore[arg-type]
        have=Counter({0: np.int64(4), 2: 9}),
        batches=[wire.Batch(origin=2, seq=1, t=np.float64(0.2), map_delta=b"\x00\x01",
                            ges_index=np.zeros((2, 3), np.int16),
                            ges_stage=np.ones(2, np.uint8),
                            history=np.asfortranarray(np.ones((3, 3), np.float32)))])
    assert wire.encode(share) == _reference_encode(share)
    assert wire.decode(wire.encode(share), wire.Share).uavs[0].goal == (1.0, 2.0, 3.0)


def _outcome(data: bytes, cls: type | None = None) -> Any:
    """What decode gives: the message, or the error's type and text."""
    try:
        return wire.decode(data, cls)
    except wire.WireError as exc:
        return type(exc), str(exc)


def _full_check_only(monkeypatch: pytest.MonkeyPatch) -> None:
    def no_fast_path(_cls: type) -> Any:
        raise wire_fast.Mismatch

    monkeypatch.setattr(wire, "_fast_builder", no_fast_path)


@settings(max_examples=300, deadline=None)
@given(ANY_MESSAGE)
def test_the_fast_path_builds_what_the_full_check_builds(msg: Any) -> None:
    data = wire.encode(msg)
    body = msgpack.unpackb(data, ext_hook=wire._unpack_ext, raw=False, strict_map_key=False)
    fast = wire._fast_builder(type(msg))(body[2:])  # an encoded message never needs the full check
    full = wire._build(type(msg), body[2:], body[1])
    assert fast == full == msg
    assert wire.encode(fast) == wire.encode(full)


_ODD = st.one_of(st.none(), st.booleans(), _ints, _finite, st.text(max_size=3),
                 st.binary(max_size=3), st.lists(_ints, max_size=3),
                 st.dictionaries(_ints, _ints, max_size=2), _arrays())


@settings(max_examples=400, deadline=None)
@given(ANY_MESSAGE, st.data())
def test_the_fast_path_accepts_and_refuses_what_the_full_check_does(msg: Any,
                                                                     data: st.DataObject) -> None:
    """A field (or an element of one) replaced by a value of any other type: decode gives the
    same message, or the same error with the same text, with or without the fast path."""
    body = msgpack.unpackb(wire.encode(msg), ext_hook=wire._unpack_ext, raw=False,
                           strict_map_key=False)
    i = data.draw(st.integers(2, len(body) - 1))
    odd = data.draw(_ODD)
    if isinstance(body[i], list) and body[i] and data.draw(st.booleans()):
        body[i][data.draw(st.integers(0, len(body[i]) - 1))] = odd
    else:
        body[i] = odd
    frame = msgpack.packb(body, default=wire._pack_default, use_bin_type=True)
    with_fast = _outcome(frame)
    with pytest.MonkeyPatch.context() as mp:
        _full_check_only(mp)
        full = _outcome(frame)
    assert type(with_fast) is type(full)
    assert with_fast == full
