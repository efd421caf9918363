"""A real `swarm agent` process answers a re-sent tick again and counts a re-sent delivery
as a copy, over real Zenoh on loopback: the wiring of swarm.lockstep.AgentInbox, whose rules
are tests/unit/swarm/test_lockstep.py's.

A lockstep world that hears nothing for a while re-sends its tick. The agent had answered it,
but its Answer may have been lost on the way to netem (seen once in a 120-run grid on an
overloaded machine: netem waited for that Tx, the world for netem, for good). So the agent
publishes the same Answer again; here the test plays the world.
"""

from __future__ import annotations

import subprocess
import sys
import threading
from collections import defaultdict
from pathlib import Path
from typing import Any

from swarm import config, wire
from swarm.keys import Keys
from swarm.logs import LogReader
from swarm.transport import Bus, free_port, loopback, run_router
from tests.e2e.procs import wait_for
from tests.paths import ROOT, SCENARIOS


def test_no_router_there_is_one_error_line(tmp_path: Path) -> None:
    r = subprocess.run([sys.executable, "-m", "launch.cli", "agent", "--id", "0", "--scenario",
                        "small", "--out", str(tmp_path), "--connect", loopback(free_port())],
                       cwd=ROOT, capture_output=True, text=True, timeout=60)
    lines = r.stderr.strip().splitlines()
    assert r.returncode != 0 and len(lines) == 1, r.stderr
    assert lines[0].startswith("error: cannot start agent 0: cannot open a Zenoh session")


def test_an_answered_tick_sent_again_gets_the_same_answer_again(tmp_path: Path) -> None:
    endpoint = loopback(free_port())
    stop_router, listening = threading.Event(), threading.Event()
    threading.Thread(target=run_router, args=((endpoint,), stop_router),
                     kwargs={"on_ready": listening.set}, daemon=True).start()
    assert listening.wait(30), "the router did not start"
    sc = config.load(SCENARIOS / "small.toml",
                     {"run.id": "resend", "run.agents": 1, "zenoh.connect": [endpoint]})
    keys = Keys(sc.run.id)
    world = Bus(sc.zenoh, keys, "world")
    got: dict[str, list[Any]] = defaultdict(list)
    alive: set[tuple[str, str]] = set()
    world.subscribe(keys.answer(0), lambda _k, m: got["answer"].append(m), expect=wire.Answer)
    world.watch_alive(lambda role, inst, up: (alive.add if up else alive.discard)((role, inst)))
    cfg = tmp_path / "config.toml"
    cfg.write_text(config.to_toml(sc))
    agent = subprocess.Popen([sys.executable, "-m", "launch.cli", "agent", "--id", "0",
                              "--scenario", str(cfg), "--out", str(tmp_path)],
                             cwd=ROOT, stderr=subprocess.PIPE, text=True)
    try:
        assert wait_for(lambda: ("agent", "0") in alive, 30), "the agent did not come up"
        state = wire.UavState(uav=0, position=(1.0, 1.0, 1.0), velocity=(0.0, 0.0, 0.0),
                              yaw=0.0, distance=0.0, collisions=0)
        tick = wire.Tick(run=sc.run.id, k=0, t=0.0, agents=[0], sensed=[], expect={})
        world.publish(keys.tick(0), wire.AgentTick(tick=tick, pose=state, scan=None))
        # the agent runs no tick before the world's box is here (test_lockstep.py's rule)
        world.publish(keys.world_info, wire.WorldInfo(name="small", box_min=(0.0, 0.0, 0.0),
                                                      box_max=(10.0, 10.0, 3.2)))
        assert wait_for(lambda: len(got["answer"]) == 1, 30), "no answer to tick 0"
        # as if its answer had been lost
        world.publish(keys.tick(0), wire.AgentTick(tick=tick, pose=state, scan=None))
        assert wait_for(lambda: len(got["answer"]) == 2, 10), "a re-sent tick got no answer"
        # Tick 1 is due two deliveries, the first one sent twice (that a copy is not counted
        # as a delivery is tests/unit/swarm/test_lockstep.py's; here: the summary counts it)
        rx = [wire.Rx(k_sent=0, k_due=1, src=1, dst=0, seq=i, payload=b"not a share")
              for i in (0, 0, 1)]
        tick1 = wire.Tick(run=sc.run.id, k=1, t=0.1, agents=[0], sensed=[], expect={0: 2})
        world.publish(keys.tick(0), wire.AgentTick(tick=tick1, pose=state, scan=None))
        for m in rx:
            world.publish(keys.rx(0), m)
        assert wait_for(lambda: len(got["answer"]) == 3, 10), "no answer to tick 1"
        world.publish(keys.stop, wire.Stop(reason="done"))
        _, err = agent.communicate(timeout=30)
    finally:
        if agent.poll() is None:
            agent.kill()
        world.close()
        stop_router.set()
    assert agent.returncode == 0, err
    assert [a.k for a in got["answer"]] == [0, 0, 1]
    assert got["answer"][0] == got["answer"][1]
    summary = [r.data for r in LogReader(tmp_path / "agent-0.mcap").records(["/agent/summary"])]
    assert summary[-1]["resent_answers"] == 1 and summary[-1]["ticks"] == 2
    assert summary[-1]["rx_copies"] == 1 and summary[-1]["drops"] == {"bad_share": 2}
