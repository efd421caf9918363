from __future__ import annotations

import pytest

from swarm.keys import Keys


def test_keys_live_under_the_run() -> None:
    k = Keys("r1")
    assert k.clock == "swarm/r1/world/clock"
    assert k.tick(2) == "swarm/r1/uav/2/tick"
    assert k.answer("*") == "swarm/r1/uav/*/answer"
    assert k.alive("agent", 3) == "swarm/r1/ctl/alive/agent/3"
    assert {k.uav_of(k.tick(4)), k.uav_of(k.rx(4)), k.uav_of(k.answer(4))} == {4}
    assert k.alive_of(k.alive("world", "0")) == ("world", "0")


def test_two_runs_never_share_a_key() -> None:
    a, b = Keys("a"), Keys("b")
    assert not set(vars_of(a)) & set(vars_of(b))
    with pytest.raises(ValueError):
        a.uav_of(b.tick(1))


def vars_of(k: Keys) -> list[str]:
    return [k.clock, k.poses, k.coverage, k.tick(0), k.answer(0), k.status(0), k.rx(0),
            k.net_done, k.stop, k.alive("agent", 0)]


@pytest.mark.parametrize("bad", ["", "a/b", "a*", "x" * 65, "a b"])
def test_bad_run_ids_are_refused(bad: str) -> None:
    with pytest.raises(ValueError, match="run id"):
        Keys(bad)
