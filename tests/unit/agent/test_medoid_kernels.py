"""The compiled 2-core medoid pass (agent/medoid_kernels.py) against numpy and scipy: its sort
sorts, its rows are scipy's to the bit, its sums are the in-order sums of those rows to the
bit, every bound it leaves is a valid lower bound above the tie slack, and the medoid it
leads to is the brute-force one, on hand-built and random graphs full of ties."""

from __future__ import annotations

import numpy as np
from scipy.sparse.csgraph import dijkstra

from agent.distances import Distances, Space
from agent.graph import ExplorationGraph
from agent.medoid_kernels import _value_order, core_pass
from agent.medoids import _LANDMARKS, _TIE_ATOL, _TIE_RTOL, Context, brute_medoid, core_medoid
from agent.partition import METRICS, _position_rank
from tests.unit.agent.test_medoids import context, grid_graph


def test_value_order_sorts_with_ties_and_outliers() -> None:
    rng = np.random.default_rng(3)
    cases = [np.empty(0), np.array([2.5]), np.full(9, 4.0), np.array([0.0, 1e300, 1e-300])]
    for trial in range(300):
        m = int(rng.integers(1, 80))
        x = np.round(rng.random(m) * (30 if trial % 2 else 2), 1)
        if trial % 5 == 0:
            x[rng.integers(0, m)] = 1e6  # one far value: all others in the first bucket
        cases.append(x)
    for x in cases:
        order = _value_order(x)
        assert np.array_equal(np.sort(order), np.arange(len(x)))
        assert np.array_equal(x[order], np.sort(x))


def random_graph(rng: np.random.Generator, n: int) -> ExplorationGraph:
    """A random geometric graph with random lengths (rounded: ties) and pendant chains."""
    g = ExplorationGraph()
    pts = rng.random((n, 3)) * [20.0, 20.0, 3.0]
    ids = [g.add_history(tuple(p)) for p in pts]
    for i in range(n):
        near = np.argsort(np.linalg.norm(pts - pts[i], axis=1))[1:4]
        for j in near:
            g.add_edge(ids[i], ids[int(j)], float(np.round(rng.random() * 3 + 0.5, 1)))
    for _ in range(n // 4):  # chains hanging off random nodes
        at = ids[int(rng.integers(0, n))]
        for _ in range(int(rng.integers(1, 4))):
            p = g.position(at) + rng.random(3)
            leaf = g.add_history(tuple(p))
            g.add_edge(at, leaf, float(np.round(rng.random() + 0.1, 1)))
            at = leaf
    return g


def hand_graph() -> ExplorationGraph:
    """Two unit squares sharing a corner, a tail on each: every sum ties with a mirror."""
    g = ExplorationGraph()
    xy = [(0, 0), (1, 0), (1, 1), (0, 1), (2, 1), (2, 2), (1, 2), (-1, 0), (3, 2)]
    ids = [g.add_history((2.0 * x, 2.0 * y, 1.0)) for x, y in xy]
    for a, b in ((0, 1), (1, 2), (2, 3), (3, 0), (2, 4), (4, 5), (5, 6), (6, 2), (0, 7), (5, 8)):
        g.add_edge(ids[a], ids[b], 1.0)
    return g


def pass_inputs(ctx: Context, members: np.ndarray, current: int) -> tuple:
    """core_pass's arguments as core_medoid builds them (no carried bound)."""
    space = ctx.space
    pend, cr = space.pendants, space.core_rows
    cand = members[~pend.peeled[members]]
    seen = np.asarray(ctx.landmarks, dtype=np.int64)
    a = cr.arrays
    return (a.indptr, a.indices, a.data, a.delta, a.max_len, cr.mat, cr.used, cr.slot,
            pend.core_local, space.coords, pend.root_local[members],
            float(pend.delta[members].sum()), cand, np.zeros(len(cand)), np.inf,
            seen[ctx.member_mask(members)[seen]], current, _LANDMARKS, _TIE_RTOL, _TIE_ATOL)


def check_pass(ctx: Context, members: np.ndarray, current: int) -> None:
    """One pass on a cold or warm row cache against scipy's core rows."""
    space = ctx.space
    pend, cr = space.pendants, space.core_rows
    args = pass_inputs(ctx, members, current)
    roots, const, cand = args[10], args[11], args[12]
    before = cr.slot.copy()
    lower, summed, picks, mat, used = core_pass(*args)
    cr.adopt(mat, used)
    ref = dijkstra(pend.core_csr, directed=True)
    have = np.flatnonzero(cr.slot >= 0)
    assert np.array_equal(np.sort(cr.slot[have]), np.arange(used))  # appended, one each
    assert np.all(before[before >= 0] == cr.slot[before >= 0])  # the cached rows stay put
    assert np.array_equal(mat[cr.slot[have]], ref[have])  # scipy's rows to the bit
    targets = np.flatnonzero(np.bincount(roots, minlength=ref.shape[0]))
    w = np.bincount(roots, minlength=ref.shape[0])[targets].astype(float)
    local = pend.core_local[cand]
    for i in summed:  # summed in order, as the kernel sums
        s = 0.0
        for j in range(len(targets)):
            s += w[j] * ref[local[i], targets[j]]
        assert lower[i] == s + const
    exact = ref[local][:, targets] @ w + const
    assert np.all(lower <= exact * (1.0 + 1e-12) + 1e-9)  # every bound is valid
    if len(summed):
        limit = float(lower[summed].min()) * (1.0 + _TIE_RTOL) + _TIE_ATOL
        rest = np.setdiff1d(np.arange(len(cand)), summed)
        assert np.all(lower[rest] > limit)  # all but the summed were pruned
        assert float(lower[summed].min()) <= float(exact.min()) * (1.0 + 1e-12) + 1e-9
    assert set(picks.tolist()) <= set(cand.tolist())
    ctx.landmarks.extend(picks.tolist())


def test_core_pass_rows_sums_and_bounds_on_random_graphs() -> None:
    rng = np.random.default_rng(11)
    graphs = [hand_graph()] + [random_graph(rng, int(n)) for n in (12, 30, 60, 120)]
    graphs += [grid_graph(rng, 9), grid_graph(rng, 14)]
    for g in graphs:
        ctx = context(g, "geodesic")
        n = len(ctx.space)
        for _ in range(6):  # the row cache and the landmarks warm up from one pass to the next
            members = np.flatnonzero(rng.random(n) < rng.uniform(0.3, 1.0))
            if len(members) == 0 or ctx.space.pendants.peeled[members].all():
                continue
            check_pass(ctx, members, int(members[rng.integers(0, len(members))]))


def test_core_medoid_is_the_brute_force_one_on_hand_built_and_random_graphs() -> None:
    rng = np.random.default_rng(5)
    graphs = [hand_graph()] + [random_graph(rng, int(n)) for n in (15, 40, 90)]
    for g in graphs:
        ctx = context(g, "geodesic")
        space = Space.of(g)
        brute = Context(space=space, dist=Distances(space, METRICS["geodesic"]),
                        uav_cols={}, mobile=np.zeros(len(space), dtype=bool),
                        rank=_position_rank(space.coords), medoid_update=brute_medoid)
        for _ in range(8):
            members = np.flatnonzero(rng.random(len(space)) < rng.uniform(0.2, 1.0))
            if len(members) == 0:
                continue
            current = int(members[rng.integers(0, len(members))])
            assert core_medoid(ctx, members, current) == brute_medoid(brute, members, current)
