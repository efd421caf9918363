"""Hostile input on a live run: thousands of bad frames on every key, nothing crashes or stalls.

A rogue Zenoh session joins a real ``swarm launch`` of the small world (2 agents) and publishes
random bytes, truncated frames, frames of another schema version, well-formed frames of the
wrong message type, frames with a mistyped field, and oversized (10 MiB) payloads on every key
expression of the run; never a valid frame of a key's own type (a valid Stop would end the
run). The run must still reach its goal with every process alive, and metrics.json must count
exactly what was injected, once per subscriber of each key.
"""

from __future__ import annotations

import json
import subprocess
import sys
import threading
import time
import tomllib
from collections import Counter
from pathlib import Path

import msgpack
import numpy as np
import zenoh

from swarm import wire
from swarm.config import ZenohSettings
from swarm.keys import Keys
from swarm.transport import open_session
from tests.paths import ROOT, SCENARIOS

AGENTS = 2
SEED = 20240607
PER_KEY = {"random": 100, "truncated": 60, "version": 30, "wrong_type": 30, "bad_field": 30}
"""Payloads of each kind per key; plus one 10 MiB and one just-over-the-limit payload."""
BIG = 10 * 1024 * 1024


def fuzz_scenario(path: Path) -> Path:
    """The scenario of the fuzzed run: the shipped small world, with an open router.

    The rogue session must be let in, so ``swarm launch``'s Zenoh access control (on by
    default, tests/test_security.py shows it drops these frames) is off here.
    """
    text = (SCENARIOS / "small.toml").read_text()
    text += "\n[zenoh]\naccess_control = false\n"
    path.write_text(text)
    return path


def key_types(keys: Keys) -> dict[str, type]:
    """Every key expression of a run and the message type it carries."""
    out: dict[str, type] = {keys.clock: wire.Tick, keys.poses: wire.Poses,
                            keys.coverage: wire.Coverage, keys.net_done: wire.NetDone,
                            keys.stop: wire.Stop, keys.world_info: wire.WorldInfo}
    for i in range(AGENTS):
        out |= {keys.tick(i): wire.AgentTick, keys.answer(i): wire.Answer,
                keys.status(i): wire.Status, keys.rx(i): wire.Rx}
    return out


def subscribers(keys: Keys) -> dict[str, list[str]]:
    """Who subscribes to each key (from worldsim/server.py, netem/broker.py, agent/node.py
    and launch/run.py); the status keys have no subscriber in a run, and a quiet launcher
    (this test's) hears only the Stop, not coverage and poses."""
    agents = [f"agent-{i}" for i in range(AGENTS)]
    out = {keys.clock: ["netem"], keys.poses: ["netem"],
           keys.coverage: [], keys.net_done: ["world"],
           keys.stop: ["world", "netem", *agents, "launch"], keys.world_info: agents}
    for i in range(AGENTS):
        out |= {keys.tick(i): [f"agent-{i}"], keys.answer(i): ["world", "netem"],
                keys.status(i): [], keys.rx(i): [f"agent-{i}"]}
    return out


def sample(cls: type, run: str) -> object:
    """A valid message of each type (its frames are then broken)."""
    arr = np.ones((4, 3), np.float32)
    tick = wire.Tick(run=run, k=7, t=0.7, agents=[0, 1], sensed=[0], expect={0: 1})
    state = wire.UavState(0, (1.0, 1.0, 1.0), (0.0, 0.0, 0.0), 0.0, 0.0, 0)
    scan = wire.Scan(k=7, t=0.7, uav=0, origin=(1.0, 1.0, 1.0), yaw=0.0, ends=arr,
                     hits=np.ones(4, bool))
    return {
        wire.Tick: tick,
        wire.Poses: wire.Poses(k=7, t=0.7, uavs=[state]),
        wire.Coverage: wire.Coverage(k=7, t=0.7, fraction=0.5, seen_m3=1.0, free_m3=2.0),
        wire.NetDone: wire.NetDone(k=7, due={0: 1, 1: 0}),
        wire.Stop: wire.Stop(reason="fuzz"),
        wire.WorldInfo: wire.WorldInfo(name="fuzz", box_min=(0.0, 0.0, 0.0),
                                       box_max=(1.0, 1.0, 1.0)),
        wire.AgentTick: wire.AgentTick(tick=tick, pose=state, scan=scan),
        wire.Status: wire.Status(k=7, t=0.7, uav=0, goal=None, medoids={}, part_sizes={},
                                 tau_ms=1.0, graph=wire.GraphSummary(1, 0, 0, 0), drops={}),
        wire.Answer: wire.Answer(k=7, src=0, path=arr,
                                 packets=[wire.Packet(dst=-1, payload=b"x" * 50)]),
        wire.Rx: wire.Rx(k_sent=6, k_due=7, src=1, dst=0, seq=0, payload=b"x" * 50),
    }[cls]


def payloads(cls: type, run: str, rng: np.random.Generator) -> list[tuple[str, bytes]]:
    """(kind, bytes) for one key carrying ``cls``: every one invalid for that key."""
    frame = wire.encode(sample(cls, run))
    body = msgpack.unpackb(frame, raw=False, strict_map_key=False,
                           ext_hook=lambda code, data: msgpack.ExtType(code, data))
    other = wire.Coverage if cls is wire.Stop else wire.Stop
    out = [("random", rng.bytes(int(rng.integers(0, 3000)))) for _ in range(PER_KEY["random"])]
    out += [("truncated", frame[:int(rng.integers(0, len(frame)))])
            for _ in range(PER_KEY["truncated"])]
    v = wire.SCHEMA_VERSION
    versions = [v - 1, v + 1, 255, str(v), None, float(v)]
    out += [("version", msgpack.packb([versions[n % len(versions)], *body[1:]],
                                      use_bin_type=True))
            for n in range(PER_KEY["version"])]
    out += [("wrong_type", wire.encode(sample(other, run)))
            for _ in range(PER_KEY["wrong_type"])]
    broken = [[*body[:2], ["bad"], *body[3:]], body[:2], [*body, *[0] * 12]]
    out += [("bad_field", msgpack.packb(broken[n % len(broken)], use_bin_type=True))
            for n in range(PER_KEY["bad_field"])]
    out += [("oversize", rng.bytes(BIG)), ("oversize", bytes(wire.MAX_MESSAGE_BYTES + 1))]
    return out


def reason_of(data: bytes, cls: type) -> str:
    """The counter a receiver expecting ``cls`` must bump; fails if the frame were valid."""
    try:
        wire.decode(data, cls)
    except wire.WireError as exc:
        return exc.reason
    raise AssertionError(f"a valid {cls.__name__} frame would be injected")


EXPECTED_REASON = {"truncated": "malformed", "version": "bad_version",
                   "wrong_type": "wrong_type", "bad_field": "bad_field", "oversize": "oversize"}


def wait_file(path: Path, proc: subprocess.Popen, timeout: float = 30.0) -> None:
    end = time.monotonic() + timeout
    while not path.exists():
        assert proc.poll() is None, proc.communicate()[1][-3000:]
        assert time.monotonic() < end, f"{path} never appeared"
        time.sleep(0.05)


def test_a_flood_of_bad_frames_is_counted_and_changes_nothing(tmp_path: Path) -> None:
    out = tmp_path / "fuzz"
    cmd = [sys.executable, "-m", "launch.cli", "launch", "--scenario",
           str(fuzz_scenario(tmp_path / "fuzz.toml")), "--out", str(out), "--quiet",
           "--wall-limit", "120"]
    proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE,
                            text=True)
    session = None
    try:
        wait_file(out / "config.toml", proc)
        time.sleep(0.2)  # written in one go, but do not race the writer
        cfg = tomllib.loads((out / "config.toml").read_text())
        keys = Keys(cfg["run"]["id"])
        wait_file(out / "logs" / "world.log", proc)  # the router is up before the world starts
        session = open_session(ZenohSettings(mode="client",
                                             connect=tuple(cfg["zenoh"]["connect"])))
        ticks: list[float] = []
        started = threading.Event()

        def on_tick(s: zenoh.Sample) -> None:
            ticks.append(wire.decode(s.payload.to_bytes(), wire.Tick).t)
            started.set()

        sub = session.declare_subscriber(keys.clock, on_tick,
                                         allowed_origin=zenoh.Locality.REMOTE)  # not our own
        assert started.wait(60), "the run never started ticking"

        rng = np.random.default_rng(SEED)
        injected: dict[str, Counter[str]] = {}
        kinds: Counter[str] = Counter()
        t0 = time.monotonic()
        for key, cls in key_types(keys).items():
            pub = session.declare_publisher(key, congestion_control=zenoh.CongestionControl.BLOCK)
            injected[key] = Counter()
            for kind, data in payloads(cls, keys.run, rng):
                reason = reason_of(data, cls)
                assert EXPECTED_REASON.get(kind, reason) == reason, (kind, reason)
                injected[key][reason] += 1
                kinds[kind] += 1
                pub.put(data)
            pub.undeclare()
        inject_wall, t_injected = time.monotonic() - t0, ticks[-1]
        _, err = proc.communicate(timeout=150)
        sub.undeclare()
    finally:
        if proc.poll() is None:
            proc.kill()
        if session is not None:
            session.close()

    m = json.loads((out / "metrics.json").read_text())
    print(f"injected {sum(kinds.values())} payloads {dict(kinds)} in {inject_wall:.1f} s wall, "
          f"up to t={t_injected:.1f}; run ended at t={m['sim_time']:.1f}, "
          f"drops {m['drops']} total {m['drops_total']}")
    assert proc.returncode == 0, err[-3000:]
    assert m["stop_reason"] == "goal" and m["failed_processes"] == [] and not m["interrupted"]
    assert m["sim_time"] > t_injected  # the flood was over before the run was
    expected: dict[str, Counter[str]] = {p: Counter() for p in m["drops"]}
    for key, who in subscribers(keys).items():
        for process in who:
            expected[process] += injected[key]
    assert m["drops"] == {p: dict(c) for p, c in expected.items()}
    assert m["drops_total"] == sum(sum(c.values()) for c in expected.values())
    assert set(m["drops"]) == {"world", "netem", "launch", *(f"agent-{i}" for i in
                                                            range(AGENTS))}
