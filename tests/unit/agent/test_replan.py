"""When partitions are recomputed and take effect (agent.replan, agent.alloc_latency), through
``Explorer.tick`` on the hand-built worlds of test_explorer_rules."""

from __future__ import annotations

import numpy as np
import pytest

from agent.explorer import Explorer
from agent.mapping import EXPLORED
from agent.params import ExplorerParams, alloc_latency
from swarm import config, wire
from tests.unit.agent.scenario import SCENARIO, explorer_params
from tests.unit.agent.test_explorer_rules import (
    BOX,
    PEER,
    TARGET,
    Z,
    fly,
    goal_is,
    inside_world,
    peer_batch,
    peer_share,
    voxel_centres,
)

OTHER = (2, 2, 0)
"""A second target GES: x and y in [4, 6) m."""


def explorer(**agent: object) -> Explorer:
    return Explorer(0, explorer_params(*BOX, **agent), seed=0)


def test_an_allocation_takes_effect_latency_over_dt_ticks_after_it_starts():
    ex = explorer(alloc_latency=0.5)
    latency, period = ex.params.alloc_latency_ticks, ex.params.alloc_ticks
    assert latency == 5 and period == 10
    flight = list(fly(ex, inside_world(ex), np.array([2.5, 3.0, Z]), range(3 * period)))
    started = [k for k, d, _ in flight if d.allocated]
    assert started == [0, period, 2 * period]
    in_force = [d.allocation for _, d, _ in flight]
    changed = [k for k in range(1, len(in_force)) if in_force[k] is not in_force[k - 1]]
    assert changed == [k + latency for k in started if k + latency < len(in_force)]
    assert all(d.goal is None for _, d, _ in flight[:latency])  # no partition in force yet
    assert goal_is(ex, flight[latency][1], TARGET)


def test_the_papers_tau_is_the_latency_of_every_configuration_but_voronoi_std():
    def ticks(method: str, ext: str) -> int:
        sc = config.replace(SCENARIO, {"agent.alloc_latency": "paper", "agent.method": method,
                                       "agent.ext": ext})
        return ExplorerParams.build(sc.agent, sc.world, *BOX).alloc_latency_ticks

    assert ticks("voronoi", "std") == 0  # 3e-4 s
    assert {ticks(m, e) for m in ("voronoi", "kmedoids") for e in ("std", "ext", "samp")
            if (m, e) != ("voronoi", "std")} == {11}  # 1.1 s
    assert alloc_latency(SCENARIO.agent) == 0.0


def two_targets(ex: Explorer) -> wire.Batch:
    """All known free but two unknown blocks: in TARGET and in OTHER."""
    c = voxel_centres(ex)
    first = np.all((c >= (3.0, 2.0, 0.0)) & (c < (4.0, 4.0, 2.0)), axis=-1)
    second = np.all((c >= (5.0, 4.0, 0.0)) & (c < (6.0, 6.0, 2.0)), axis=-1)
    return peer_batch(~(first | second))


def seen_by_peer(ges: tuple[int, int, int]) -> wire.Batch:
    """The peer's second batch: ``ges`` explored."""
    return wire.Batch(origin=PEER, seq=2, t=0.3, map_delta=b"",
                      ges_index=np.array([ges], np.int16), ges_stage=np.array([EXPLORED], np.uint8),
                      history=np.zeros((0, 3), np.float32))


@pytest.mark.parametrize("replan", ["paper", "immediate"])
def test_a_target_done_between_allocations_is_followed_by_the_next_one(replan: str):
    ex = explorer(replan=replan)
    world = two_targets(ex)
    position = np.array([2.5, 3.0, Z])
    first = ex.tick(0, 0.0, position, None, [peer_share(0, [world])])
    assert first.allocated and goal_is(ex, first, TARGET)
    for k in (1, 2):
        assert goal_is(ex, ex.tick(k, 0.1 * k, position, None, [peer_share(k, [])]), TARGET)
    d = ex.tick(3, 0.3, position, None, [peer_share(3, [seen_by_peer(TARGET)])])
    assert goal_is(ex, d, OTHER) and ex.target_ends["explored"] == 1
    # paper: picked from the partition of tick 0; immediate: a new allocation at once
    assert d.allocated == (replan == "immediate")
    assert (d.allocation is first.allocation) == (replan == "paper")
