"""The Bus over a real Zenoh router on loopback: typed delivery, drop counting, liveliness."""

from __future__ import annotations

import threading
import time
from collections.abc import Iterator

import numpy as np
import pytest

from swarm import wire
from swarm.config import ZenohSettings
from swarm.keys import Keys
from swarm.transport import Bus, free_port, loopback, run_router
from tests.e2e.procs import wait_for


@pytest.fixture()
def router() -> Iterator[str]:
    endpoint = loopback(free_port())
    stop = threading.Event()
    thread = threading.Thread(target=run_router, args=((endpoint,), stop), daemon=True)
    thread.start()
    time.sleep(0.3)
    yield endpoint
    stop.set()
    thread.join(5)


def client(endpoint: str, run: str = "t") -> Bus:
    return Bus(ZenohSettings(mode="client", connect=(endpoint,)), Keys(run))


def test_messages_arrive_typed_and_bad_frames_are_counted(router: str) -> None:
    a, b = client(router), client(router)
    got: list[tuple[str, object]] = []
    b.subscribe(b.keys.tick("*"), lambda key, msg: got.append((key, msg)),
                expect=wire.AgentTick)
    time.sleep(0.3)
    scan = wire.Scan(k=1, t=0.1, uav=2, origin=(0.0, 0.0, 1.0), yaw=0.0,
                     ends=np.ones((3, 3), np.float32), hits=np.zeros(3, bool))
    tick = wire.Tick(run="t", k=1, t=0.1, agents=[2], sensed=[2], expect={})
    msg = wire.AgentTick(tick=tick, pose=None, scan=scan)
    a.publish(a.keys.tick(2), msg)
    a.publish_raw(a.keys.tick(2), b"\x93garbage")
    a.publish(a.keys.tick(2), wire.Stop(reason="not a tick"))
    a.publish_raw(a.keys.tick(2), b"\0" * (wire.MAX_MESSAGE_BYTES + 10))
    assert wait_for(lambda: sum(b.drops.values()) == 3 and len(got) == 1)
    assert got[0] == (b.keys.tick(2), msg)
    assert b.drops == {"malformed": 1, "wrong_type": 1, "oversize": 1}
    a.close()
    b.close()


def test_a_session_does_not_hear_itself(router: str) -> None:
    a = client(router)
    got: list[object] = []
    a.subscribe(a.keys.stop, lambda key, msg: got.append(msg))
    time.sleep(0.2)
    a.publish(a.keys.stop, wire.Stop(reason="x"))
    time.sleep(0.3)
    assert got == []
    a.close()


def test_liveliness_reports_arrivals_and_departures(router: str) -> None:
    watcher, agent = client(router), client(router)
    events: list[tuple[str, str, bool]] = []
    watcher.watch_alive(lambda role, inst, alive: events.append((role, inst, alive)))
    agent.announce("agent", 1)
    assert wait_for(lambda: ("agent", "1", True) in events)
    agent.close()
    assert wait_for(lambda: ("agent", "1", False) in events)
    watcher.close()


def test_runs_are_isolated(router: str) -> None:
    a, b = client(router, "runA"), client(router, "runB")
    got: list[object] = []
    b.subscribe("swarm/**", lambda key, msg: got.append(key))
    time.sleep(0.2)
    b_keys = Keys("runB")
    a.publish(a.keys.stop, wire.Stop(reason="a"))
    time.sleep(0.3)
    assert got == [a.keys.stop]  # visible on the wildcard, but never on run B's keys
    assert not any(str(k).startswith(b_keys.root) for k in got)
    a.close()
    b.close()
