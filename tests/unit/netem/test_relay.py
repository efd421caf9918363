"""netem's lockstep Relay alone, with a sink for what it publishes and logs."""

from __future__ import annotations

import random
from collections import Counter
from typing import Any

from netem import link as lm
from netem.relay import Relay
from swarm import config, wire


class Sink:
    """Collects what a Relay publishes and logs, in order."""

    def __init__(self) -> None:
        self.out: list[Any] = []
        self.log: list[tuple[str, float, dict[str, Any]]] = []

    def publish(self, dst: int, rx: wire.Rx) -> None:
        self.out.append(("rx", dst, rx))

    def done(self, msg: wire.NetDone) -> None:
        self.out.append(("done", msg))

    def write(self, topic: str, t: float, obj: dict[str, Any], *_: Any) -> None:
        self.log.append((topic, t, obj))


def relay_for(scenario: config.Scenario) -> tuple[Relay, Sink]:
    sink = Sink()
    model = lm.LinkModel(scenario.netem, scenario.run.seed, scenario.world.dt)
    return Relay(scenario, model, sink.publish, sink.done, sink), sink


def poses(k: int, positions: dict[int, tuple[float, float, float]]) -> wire.Poses:
    return wire.Poses(k=k, t=k * 0.1, uavs=[
        wire.UavState(uav=u, position=p, velocity=(0.0, 0.0, 0.0), yaw=0.0, distance=0.0,
                      collisions=0) for u, p in positions.items()])


def answer(k: int, src: int, packets: list[wire.Packet]) -> wire.Answer:
    return wire.Answer(k=k, src=src, path=wire.empty("float32", 3), packets=packets)


def tick_inputs(k: int, agents: list[int]) -> list[tuple[str, Any]]:
    pos = {a: (float(a) * 2.5 + 0.3 * k, 0.0, 1.0) for a in agents}
    events: list[tuple[str, Any]] = [
        ("poses", poses(k, pos)),
        ("tick", wire.Tick(run="t", k=k, t=k * 0.1, agents=agents, sensed=[], expect={})),
    ]
    for a in agents:
        pkts = [wire.Packet(dst=wire.BROADCAST, payload=bytes([a, k % 256]) * (k + 1)),
                wire.Packet(dst=(a + 1) % len(agents), payload=b"u" * (a + 3))]
        events.append(("tx", answer(k, a, pkts)))
    return events


def feed(relay: Relay, events: list[tuple[str, Any]]) -> None:
    for kind, msg in events:
        if kind == "poses":
            relay.on_poses(msg)
        elif kind == "tick":
            relay.on_tick(msg)
        else:
            relay.on_tx(msg.src, msg)


IMPAIRED = config.from_dict({"run": {"seed": 11}, "netem": {"r_c": 6.0, "profile": {
    "loss": "bernoulli", "p": 0.2, "delay": 0.12, "jitter": 0.1, "duplicate": 0.1,
    "rate_kbit": 4.0, "queue_bytes": 300}}})


def test_decisions_do_not_depend_on_arrival_order() -> None:
    agents = [0, 1, 2, 3]
    a, sink_a = relay_for(IMPAIRED)
    b, sink_b = relay_for(IMPAIRED)
    rng = random.Random(0)
    for k in range(40):
        events = tick_inputs(k, agents)
        feed(a, events)
        rng.shuffle(events)  # Tx before Tick, Poses last...: another Zenoh arrival order
        feed(b, events)
    assert sink_a.out == sink_b.out and sink_a.log == sink_b.log
    reasons = Counter(o["reason"] for t, _, o in sink_a.log if t == "/netem/messages")
    assert {lm.LOSS, lm.OUT_OF_RANGE, lm.QUEUE_FULL} <= set(reasons)  # every path exercised


def test_a_tick_is_logged_after_its_rx_and_netdone_are_out() -> None:
    order: list[str] = []
    sink = Sink()
    sink.write = lambda topic, *_: order.append("log")  # type: ignore[method-assign]
    relay = Relay(IMPAIRED, lm.LinkModel(IMPAIRED.netem, 11, 0.1),
                  lambda dst, rx: order.append("rx"), lambda msg: order.append("done"), sink)
    for k in range(10):
        feed(relay, tick_inputs(k, [0, 1, 2, 3]))
        assert order[-1] == "log" and "log" not in order[:order.index("done")], order
        order.clear()


def test_netdone_counts_exactly_the_rx_published_for_the_next_tick() -> None:
    relay, sink = relay_for(IMPAIRED)
    for k in range(40):
        feed(relay, tick_inputs(k, [0, 1, 2, 3]))
    batch: list[wire.Rx] = []
    dones = 0
    for item in sink.out:
        if item[0] == "rx":
            batch.append(item[2])
            continue
        done = item[1]
        assert Counter(r.dst for r in batch) == Counter({d: n for d, n in done.due.items() if n})
        assert all(r.k_due == done.k + 1 for r in batch)
        batch.clear()
        dones += 1
    assert dones == 40


def test_what_is_sent_at_k_is_published_at_the_end_of_k_and_due_at_k_plus_1() -> None:
    relay, sink = relay_for(config.from_dict({"netem": {"comm": "glob"}}))
    feed(relay, tick_inputs(0, [0, 1]))
    *rx, done = sink.out
    assert done == ("done", wire.NetDone(k=0, due={0: 2, 1: 2}))
    assert {(o[2].k_sent, o[2].k_due) for o in rx} == {(0, 1)}


def test_a_dead_agent_is_not_waited_for_and_its_mail_is_dropped() -> None:
    relay, sink = relay_for(config.from_dict({"netem": {"comm": "glob"}}))
    events = [e for e in tick_inputs(0, [0, 1, 2]) if not (e[0] == "tx" and e[1].src == 2)]
    feed(relay, events)
    assert relay.done_k == -1  # waiting for agent 2's Tx
    relay.on_alive(2, False)
    assert relay.done_k == 0
    lost = [o for t, _, o in sink.log if t == "/netem/messages" and o["dst"] == 2]
    assert lost and all(o["reason"] == lm.DST_LOST for o in lost)


def test_a_newer_tick_closes_an_incomplete_one() -> None:
    relay, sink = relay_for(config.from_dict({"netem": {"comm": "glob"}}))
    feed(relay, [e for e in tick_inputs(0, [0, 1]) if not (e[0] == "tx" and e[1].src == 1)])
    feed(relay, tick_inputs(1, [0, 1]))
    assert relay.done_k == 1 and relay.ignored["tick_forced"] == 1
    relay.on_tx(1, answer(0, 1, []))
    relay.on_tx(0, answer(5, 1, []))  # published on another agent's key
    assert relay.ignored["tx_late"] == 1 and relay.ignored["tx_wrong_src"] == 1


def test_a_resent_tick_gets_the_same_netdone_again() -> None:
    relay, sink = relay_for(config.from_dict({"netem": {"comm": "glob"}}))
    events = tick_inputs(0, [0, 1])
    feed(relay, events)
    n = len(sink.out)
    feed(relay, [e for e in events if e[0] == "tick"])  # the world re-sends Tick 0
    assert sink.out[n:] == [sink.out[n - 1]] and relay.done_k == 0


def test_a_tick_resent_before_its_tx_gets_the_rx_due_at_it_again() -> None:
    relay, sink = relay_for(config.from_dict({"netem": {"comm": "glob"}}))
    feed(relay, tick_inputs(0, [0, 1]))
    due_at_1 = [o for o in sink.out if o[0] == "rx"]
    assert sorted((dst, rx.seq) for _, dst, rx in due_at_1) == [(0, 0), (0, 1), (1, 0), (1, 1)]
    tick_1 = [e for e in tick_inputs(1, [0, 1]) if e[0] != "tx"]
    feed(relay, tick_1)
    n = len(sink.out)
    feed(relay, [e for e in tick_1 if e[0] == "tick"])  # re-sent: an agent may miss an Rx
    assert sink.out[n:] == due_at_1 and relay.counts["rx_resent"] == 4
    assert relay.done_k == 0  # still waiting for the Tx of tick 1


def test_the_tick_that_ends_the_run_is_not_relayed() -> None:
    # nobody answers it; were it taken, agents exiting on the Stop (their tokens gone) could
    # close it before netem read the Stop, adding a contacts record one run in a few
    relay, sink = relay_for(config.from_dict({"netem": {"comm": "glob"}}))
    feed(relay, tick_inputs(0, [0, 1]))
    n = len(sink.out)
    last = [e for e in tick_inputs(1, [0, 1]) if e[0] != "tx"]
    feed(relay, [("tick", wire.Tick(run="t", k=1, t=0.1, agents=[0, 1], sensed=[], expect={},
                                     stop=True)) if kind == "tick" else (kind, m)
                 for kind, m in last])
    relay.on_alive(0, False)
    relay.on_alive(1, False)
    assert relay.done_k == 0 and sink.out[n:] == []
    assert len([t for t, _, _ in sink.log if t == "/netem/contacts"]) == 1
