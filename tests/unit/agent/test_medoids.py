"""The pruned medoid update (agent/medoids.py, its compiled 2-core search included) against the
brute-force one, member set by member set: same medoid to the last tie, also when bounds are
carried from one update to the next and on graphs full of exact ties."""

from __future__ import annotations

import numpy as np
import pytest

from agent.distances import Distances, Space
from agent.extension import extend
from agent.graph import ExplorationGraph
from agent.medoids import Context, brute_medoid, pruned_medoid
from agent.partition import METRICS, _position_rank
from agent.synthetic_graph import make_exploration_graph
from swarm.config import AgentSettings

RUN = AgentSettings()


def context(graph: ExplorationGraph, metric: str) -> Context:
    space = Space.of(graph)
    uav_cols = {u: space.index[n] for u, n in graph.uavs().items()}
    mobile = np.zeros(len(space), dtype=bool)
    mobile[list(uav_cols.values())] = True
    return Context(space=space, dist=Distances(space, METRICS[metric]), uav_cols=uav_cols,
                   mobile=mobile, rank=_position_rank(space.coords), medoid_update=pruned_medoid)


def cells(ctx: Context, rng: np.random.Generator, k: int) -> list[np.ndarray]:
    """Member sets as K-medoids makes them: the rows nearest to each of k random seeds."""
    seeds = rng.choice(len(ctx.space), size=k, replace=False)
    d = ctx.dist.rows(seeds)
    near = np.argmin(d, axis=0)
    reach = np.isfinite(d.min(axis=0))
    return [np.flatnonzero((near == i) & reach) for i in range(k)]


def grid_graph(rng: np.random.Generator, side: int) -> ExplorationGraph:
    """Unit streets on a grid with holes and F leaves: distances tie everywhere."""
    g = ExplorationGraph()
    node = {}
    for i in range(side):
        for j in range(side):
            if rng.random() < 0.85:
                node[i, j] = g.add_history((2.0 * i, 2.0 * j, 1.0))
    for (i, j), a in node.items():
        for di, dj in ((1, 0), (0, 1)):
            b = node.get((i + di, j + dj))
            if b is not None and rng.random() < 0.8:
                g.add_edge(a, b, 1.0)
        if rng.random() < 0.3:
            f = g.add_frontier((2 * i, 2 * j + 1, 0), (2.0 * i, 2.0 * j + 1.0, 1.0))
            g.add_edge(f, a, 0.5)
    return g


def check_updates(ctx: Context, brute: Context, rng: np.random.Generator, k: int) -> None:
    """A few rounds of updates on drifting member sets (bounds carried), each vs brute."""
    for members in cells(ctx, rng, k):
        if len(members) == 0:
            continue
        current = int(members[np.argmin(ctx.rank[members])])
        for _ in range(3):
            got = pruned_medoid(ctx, members, current)
            assert got == brute_medoid(brute, members, current)
            drop = rng.random(len(members)) < 0.03  # as a reassignment moves a few members
            members = members[~drop] if (~drop).any() else members
            current = got if got in members else int(members[0])


@pytest.mark.parametrize("ext", ["std", "ext", "samp"])
@pytest.mark.parametrize("metric", ["geodesic", "euclidean"])
def test_pruned_medoid_is_the_brute_force_one_on_exploration_graphs(ext: str, metric: str):
    rng = np.random.default_rng(3)
    for seed, size in ((1, 300), (2, 900)):
        base, undiscovered = make_exploration_graph(size, 3, np.random.default_rng(seed))
        g = extend(base, ext, undiscovered=undiscovered, penalty=RUN.rho_ff,
                   rng=np.random.default_rng(seed), window=RUN.samp_window,
                   samples=RUN.samp_samples)
        check_updates(context(g, metric), context(g, metric), rng, 3)


@pytest.mark.parametrize("metric", ["geodesic", "euclidean"])
def test_pruned_medoid_keeps_the_tie_rule_on_unit_grids(metric: str):
    rng = np.random.default_rng(4)
    for _ in range(12):
        g = grid_graph(rng, int(rng.integers(4, 16)))
        if len(g) < 4:
            continue
        check_updates(context(g, metric), context(g, metric), rng, int(rng.integers(1, 4)))
