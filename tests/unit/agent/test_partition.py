"""Partition and assignment: hand-built corridors, the Hungarian step, and the pruned K-medoids
checked against the all-pairs reference on random exploration-like graphs."""

import itertools
from collections.abc import Callable

import numpy as np
import pytest

from agent import partition
from agent.distances import GeodesicMetric, Space
from agent.extension import extend
from agent.graph import GES, ExplorationGraph
from agent.medoid_kernels import _landmark_bounds, _pair_bound
from agent.partition import METHODS, METRICS, Allocation, MethodResult, register_method
from agent.synthetic_graph import make_exploration_graph
from swarm.config import AgentSettings
from tests.unit.agent import oracles

COMBOS = list(itertools.product(("voronoi", "kmedoids"), ("geodesic", "euclidean")))
RUN = AgentSettings()
"""The run's parameters (K-medoids iterations, Samp options): the core has no defaults."""
ITERS = RUN.kmedoids_iters


def allocate(
    g: ExplorationGraph, method: str, metric: str, rng: np.random.Generator | None = None
) -> Allocation:
    return partition.allocate(g, method, metric, max_iter=ITERS, rng=rng)


def allocate_reference(g: ExplorationGraph, method: str, metric: str) -> Allocation:
    return oracles.allocate_reference(g, method, metric, max_iter=ITERS)


def run_extension(
    base: ExplorationGraph, ext: str, undiscovered: Callable[[GES], bool], seed: int
) -> ExplorationGraph:
    return extend(base, ext, undiscovered=undiscovered, penalty=RUN.rho_ff,
                  rng=np.random.default_rng(seed), window=RUN.samp_window,
                  samples=RUN.samp_samples)


def line(g: ExplorationGraph, pts: list[tuple[float, float]]) -> list[int]:
    ids = [g.add_history((x, y, 1.0)) for x, y in pts]
    for a, b in zip(ids, ids[1:], strict=False):
        g.add_edge(a, b, float(np.linalg.norm(g.position(a) - g.position(b))))
    return ids


def u_corridor() -> tuple[ExplorationGraph, int]:
    """Left arm x=0 up to y=10, across to x=4, right arm down to P=(4, 0) behind the wall."""
    g = ExplorationGraph()
    pts = [(0.0, float(y)) for y in range(0, 11, 2)] + [(2.0, 10.0)]
    pts += [(4.0, float(y)) for y in range(10, -1, -2)]
    ids = line(g, pts)
    a = g.add_uav(0, (0.0, 0.0, 1.0))
    b = g.add_uav(1, (0.0, 10.0, 1.0))
    g.add_edge(a, ids[0], 0.0)
    g.add_edge(b, ids[5], 0.0)
    return g, ids[-1]


def test_u_corridor_geodesic_and_euclidean_voronoi_disagree_behind_the_wall() -> None:
    g, behind = u_corridor()
    geo = allocate(g, "voronoi", "geodesic")
    euc = allocate(g, "voronoi", "euclidean")
    assert euc.owner[behind] == 0  # 4 m through the wall
    assert geo.owner[behind] == 1  # 14 m along the corridor vs 24 m
    assert geo.medoid == {0: g.uav_node(0), 1: g.uav_node(1)}
    assert geo.owner[g.uav_node(0)] == 0 and geo.owner[g.uav_node(1)] == 1


def random_graph(rng: np.random.Generator, n_h: int = 25, n_uav: int = 3) -> ExplorationGraph:
    """Random tree of H nodes plus a few loops, F leaves with one or two parents, UAVs on H."""
    g = ExplorationGraph()
    hs = [g.add_history((0.0, 0.0, 1.0))]
    for _ in range(n_h - 1):
        parent = hs[int(rng.integers(len(hs)))]
        step = rng.normal(size=2) * 3.0
        h = g.add_history(g.position(parent) + (step[0], step[1], 0.0))
        hs.append(h)
        g.add_edge(h, parent, float(np.linalg.norm(step)) * (1 + rng.random() * 0.3))
    for _ in range(n_h // 6):
        a, b = (hs[int(i)] for i in rng.choice(n_h, 2, replace=False))
        d = float(np.linalg.norm(g.position(a) - g.position(b)))
        if d < 8.0 and not g.has_edge(a, b):
            g.add_edge(a, b, d * 1.2)
    used: set[tuple[int, int, int]] = set()
    for h in hs:
        for _ in range(int(rng.integers(0, 3))):
            p = g.position(h) + (*(rng.normal(size=2) * 1.5), 0.0)
            ges = (int(np.floor(p[0] / 2)), int(np.floor(p[1] / 2)), 0)
            if ges in used:
                continue
            used.add(ges)
            f = g.add_frontier(ges, p)
            g.add_edge(f, h, float(np.linalg.norm(p - g.position(h))) * 1.1)
            if rng.random() < 0.3:
                h2 = hs[int(rng.integers(n_h))]
                g.add_edge(f, h2, float(np.linalg.norm(p - g.position(h2))) * 1.3)
    for u, i in enumerate(rng.choice(n_h, n_uav, replace=False)):
        h = hs[int(i)]
        m = g.add_uav(u, g.position(h) + (0.2, 0.1, 0.0))
        g.add_edge(m, h, float(np.hypot(0.2, 0.1)))
    return g


def same(a: Allocation, b: Allocation) -> None:
    assert a.owner == b.owner
    assert a.medoid == b.medoid


@pytest.mark.parametrize(("method", "metric"), COMBOS)
def test_fast_allocation_equals_all_pairs_reference(method: str, metric: str) -> None:
    rng = np.random.default_rng(11)
    for trial in range(25):
        g = random_graph(rng, n_h=int(rng.integers(4, 60)), n_uav=int(rng.integers(1, 5)))
        if trial % 3 == 1:
            g = extend(g, "ext", undiscovered=lambda ges: ges[2] == 0, penalty=1.5)
        same(allocate(g, method, metric), allocate_reference(g, method, metric))


def test_fast_equals_reference_with_a_component_no_uav_reaches() -> None:
    g = random_graph(np.random.default_rng(5), n_h=30)
    island = line(g, [(50.0, 50.0), (52.0, 50.0), (54.0, 50.0)])
    for method, metric in COMBOS:
        fast, ref = allocate(g, method, metric), allocate_reference(g, method, metric)
        same(fast, ref)
        if metric == "geodesic":
            assert not set(island) & set(fast.owner)  # nobody can fly there: unowned
        else:
            assert set(island) <= set(fast.owner)


def test_kmedoids_medoids_are_real_non_uav_nodes_one_per_uav() -> None:
    for seed in range(5):
        g = random_graph(np.random.default_rng(seed), n_h=40, n_uav=3)
        for metric in ("geodesic", "euclidean"):
            a = allocate(g, "kmedoids", metric)
            assert sorted(a.medoid) == [0, 1, 2]
            assert len(set(a.medoid.values())) == 3
            for uav, m in a.medoid.items():
                assert g.has_node(m) and g.kind(m) != "M"
                assert a.owner[m] == uav
            assert {a.owner[n] for n in g.uavs().values()} == {0, 1, 2}


def test_hungarian_assignment_is_optimal_over_all_permutations() -> None:
    for seed in range(8):
        g = random_graph(np.random.default_rng(100 + seed), n_h=40, n_uav=4)
        for metric in ("geodesic", "euclidean"):
            a = allocate(g, "kmedoids", metric)
            uavs = sorted(a.medoid)
            meds = [a.medoid[u] for u in uavs]
            col = {u: a.index[a.uav_node[u]] for u in uavs}
            rows = {m: a.medoid_rows[u] for u, m in a.medoid.items()}
            chosen = sum(rows[a.medoid[u]][col[u]] for u in uavs)
            best = min(
                sum(rows[m][col[u]] for m, u in zip(perm, uavs, strict=True))
                for perm in itertools.permutations(meds)
            )
            assert chosen == pytest.approx(best)


def test_a_registered_method_gets_the_callers_generator() -> None:
    g = random_graph(np.random.default_rng(3), n_h=40)
    given: list[np.random.Generator | None] = []

    def random_owners(ctx, *, rng, max_iter):  # noqa: ANN001, ANN202
        given.append(rng)
        uavs = np.asarray(list(ctx.uav_cols), dtype=np.int64)
        return MethodResult(uavs[rng.integers(len(uavs), size=len(ctx.space))], {})

    register_method("test-random", random_owners)
    try:
        gen = np.random.default_rng(7)
        a = allocate(g, "test-random", "geodesic", rng=gen)
        assert len(given) == 1 and given[0] is gen
        b = allocate(g, "test-random", "geodesic", rng=np.random.default_rng(7))
        c = allocate(g, "test-random", "geodesic", rng=np.random.default_rng(8))
        assert a.owner == b.owner
        assert a.owner != c.owner
    finally:
        METHODS.unregister("test-random")


def test_the_built_in_methods_draw_nothing_from_the_generator() -> None:
    g = random_graph(np.random.default_rng(3), n_h=40)
    for method, metric in COMBOS:
        without = allocate(g, method, metric)
        for seed in (7, 8):
            gen = np.random.default_rng(seed)
            state = gen.bit_generator.state
            same(allocate(g, method, metric, rng=gen), without)
            assert gen.bit_generator.state == state, (method, metric)


def relabelled(g: ExplorationGraph, rng: np.random.Generator) -> ExplorationGraph:
    """Same nodes, edges and positions, inserted in another order under other ids."""
    out = ExplorationGraph()
    new: dict[int, int] = {}
    for n in rng.permutation(g.nodes()):
        n = int(n)
        nid = 1000 + int(rng.integers(10**6))
        while out.has_node(nid):
            nid += 1
        if g.kind(n) == "F":
            new[n] = out.add_frontier(g.ges_of(n), g.position(n), node_id=nid)
        elif g.kind(n) == "M":
            new[n] = out.add_uav(g.uav_of(n), g.position(n), node_id=nid)
        else:
            new[n] = out.add_history(g.position(n), node_id=nid)
    for a, b, w in g.edges():
        out.add_edge(new[a], new[b], w)
    return out


def test_relabelling_nodes_gives_the_same_medoid_positions() -> None:
    rng = np.random.default_rng(21)
    for seed in range(5):
        g = random_graph(np.random.default_rng(seed), n_h=45)
        h = relabelled(g, rng)
        for metric in ("geodesic", "euclidean"):
            a, b = allocate(g, "kmedoids", metric), allocate(h, "kmedoids", metric)
            for uav in a.medoid:
                assert np.allclose(g.position(a.medoid[uav]), h.position(b.medoid[uav]))
            pos_a = {tuple(g.position(n)): u for n, u in a.owner.items()}
            pos_b = {tuple(h.position(n)): u for n, u in b.owner.items()}
            assert pos_a == pos_b


def test_more_uavs_than_nodes_and_empty_graphs() -> None:
    g = ExplorationGraph()
    assert allocate(g, "kmedoids", "geodesic").owner == {}
    h = g.add_history((0, 0, 0))
    for u in range(3):
        g.add_edge(g.add_uav(u, (u, 0, 0)), h, 1.0)
    a = allocate(g, "kmedoids", "geodesic")
    assert list(a.medoid.values()) == [h] and len(a.owner) == 4


def test_unknown_names_and_user_methods() -> None:
    g, _ = u_corridor()
    with pytest.raises(ValueError, match="voronoi, kmedoids"):
        allocate(g, "spectral", "geodesic")
    with pytest.raises(ValueError, match="geodesic, euclidean"):
        allocate(g, "voronoi", "manhattan")

    def everything_to_zero(ctx, *, rng, max_iter):  # noqa: ANN001, ANN202
        owner = np.zeros(len(ctx.space), dtype=np.int64)
        return MethodResult(owner, {0: ctx.uav_cols[0]})

    register_method("test-all-zero", everything_to_zero)
    try:
        a = allocate(g, "test-all-zero", "geodesic")
        assert set(a.owner.values()) == {0}
    finally:
        METHODS.unregister("test-all-zero")
    assert "geodesic" in METRICS


def test_geodesic_rows_through_the_2_core_equal_plain_dijkstra() -> None:
    from scipy.sparse.csgraph import dijkstra

    for seed in range(6):
        g = random_graph(np.random.default_rng(seed), n_h=30)
        line(g, [(80.0, 0.0), (82.0, 0.0), (84.0, 1.0)])  # a tree component
        g.add_history((90.0, 9.0, 1.0))  # an isolated node
        space = Space.of(g)
        want = dijkstra(space.csr, directed=False)
        got = GeodesicMetric().rows(space, np.arange(len(space)))
        assert np.allclose(got, want, rtol=1e-12, atol=1e-12)
        assert np.array_equal(np.isinf(got), np.isinf(want))
        assert space.pendants.peeled.any() and not space.pendants.peeled.all()


@pytest.mark.parametrize("ext", ["std", "ext", "samp"])
def test_fast_equals_reference_on_bench_shaped_graphs(ext: str) -> None:
    for seed in (1, 2):
        base, undiscovered = make_exploration_graph(250, 3, np.random.default_rng(seed))
        g = run_extension(base, ext, undiscovered, seed)
        for method, metric in COMBOS:
            same(allocate(g, method, metric), allocate_reference(g, method, metric))


def test_landmark_bounds_are_exact_sums_and_valid_lower_bounds() -> None:
    """The compiled search's bounds: one landmark's sum of |L(t) - L(v)| exactly, and the
    per-target best landmark, for candidates that are targets (the lowest, the highest, ties:
    values are rounded so that many repeat)."""
    rng = np.random.default_rng(8)
    for trial in range(200):
        a, m, k = (int(x) for x in rng.integers(1, (6, 40, 9)))
        vals = np.round(rng.random((a, m)) * (20 if trial % 2 else 2), 1)
        at = rng.integers(0, m, k)
        if trial % 3 == 0:
            at[0], at[-1] = np.argmin(vals[0]), np.argmax(vals[0])
        q = vals[:, at]
        w = rng.integers(1, 4, m).astype(float)
        const = float(rng.random())
        per_landmark = (w * np.abs(vals[:, None, :] - q[:, :, None])).sum(axis=2) + const
        scratch = (np.empty(m), np.zeros(m + 1), np.zeros(m + 1), np.empty(m, np.int64))
        for lm in range(a):
            bound = np.full(k, -np.inf)
            _landmark_bounds(vals, lm, np.argsort(vals[lm]), w, const, at, np.arange(k), k,
                             bound, scratch)
            assert np.allclose(bound, per_landmark[lm], rtol=1e-12, atol=1e-9)
        per_pair = (w * np.abs(vals[:, None, :] - q[:, :, None]).max(axis=0)).sum(axis=1) + const
        got = [_pair_bound(vals, a, w, const, int(at[i]), np.empty(m)) for i in range(k)]
        assert np.allclose(got, per_pair, rtol=1e-12, atol=1e-9)
        assert np.all(per_pair >= per_landmark.max(axis=0) - 1e-9)


@pytest.mark.parametrize("ext", ["std", "ext", "samp"])
def test_kmedoids_equals_reference_on_larger_bench_graphs(ext: str) -> None:
    """Small and large 2-cores, pendant-heavy and loop-heavy graphs."""
    for seed, size, uavs in ((3, 600, 3), (4, 900, 5)):
        base, undiscovered = make_exploration_graph(size, uavs, np.random.default_rng(seed))
        g = run_extension(base, ext, undiscovered, seed)
        for metric in ("geodesic", "euclidean"):
            same(allocate(g, "kmedoids", metric), allocate_reference(g, "kmedoids", metric))


def test_geodesic_rows_exact_on_cycles_loops_and_zero_lengths() -> None:
    from scipy.sparse.csgraph import dijkstra

    rng = np.random.default_rng(17)
    for trial in range(150):
        g = ExplorationGraph()
        n = int(rng.integers(1, 30))
        ids = [g.add_history(rng.normal(size=3)) for _ in range(n)]
        for _ in range(int(rng.integers(0, 2 * n + 1))):
            a, b = (int(i) for i in rng.choice(n, 2)) if n > 1 else (0, 0)
            if a != b:
                g.add_edge(ids[a], ids[b], 0.0 if rng.random() < 0.1 else float(rng.random()))
        ring = [g.add_history(rng.normal(size=3)) for _ in range(int(rng.integers(3, 6)))]
        for a, b in zip(ring, ring[1:] + ring[:1], strict=True):
            g.add_edge(a, b, float(rng.random()))
        g.add_edge(ring[0], g.add_history((0.0, 0.0, 0.0)), 1.0)
        g.add_edge(g.add_history((1.0, 0.0, 0.0)), g.add_history((2.0, 0.0, 0.0)), 1.0)
        space = Space.of(g)
        want = dijkstra(space.csr, directed=False)
        got = GeodesicMetric().rows(space, np.arange(len(space)))
        assert np.array_equal(np.isinf(got), np.isinf(want)), trial
        assert np.allclose(got, want, rtol=1e-12, atol=1e-12), trial
