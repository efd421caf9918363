"""Graph extensions on hand-built graphs: the two cases of Fig. 4 and the Samp baseline."""

import numpy as np
import pytest

from agent.extension import (
    EXTENSIONS,
    NEIGHBOURS_18,
    connected_parent_sets,
    extend,
    register_extension,
)
from agent.graph import ExplorationGraph, ges_center
from agent.synthetic_graph import make_exploration_graph
from swarm.config import AgentSettings
from tests.unit.agent.oracles import (
    candidate_parents,
    history_parents,
    induced_connected,
    parents_connected,
    reference_candidates,
)

S = 2.0
RHO = 1.5
WINDOW, SAMPLES = AgentSettings().samp_window, AgentSettings().samp_samples
"""The run's Samp options: the core has no defaults of its own."""


def frontier(g: ExplorationGraph, ges: tuple[int, int, int]) -> int:
    return g.add_frontier(ges, ges_center(ges, S))


def everywhere(_ges: tuple[int, int, int]) -> bool:
    return True


def snapshot(g: ExplorationGraph) -> tuple:
    return (
        [(n, g.kind(n), tuple(g.position(n))) for n in g.nodes()],
        sorted(g.edges()),
    )


def fig4(shared_ancestry: bool) -> tuple[ExplorationGraph, int, int]:
    """F1 at GES (0,0,0) and F2 at (2,0,0), both face-adjacent to the candidate (1,0,0).

    Disjoint: F1 hangs from H1, F2 from H2, and H1, H2 only meet through H3 behind the wall,
    which is outside U. Shared: both hang from H1.
    """
    g = ExplorationGraph()
    h1 = g.add_history((1.0, -3.0, 1.0))
    h2 = g.add_history((5.0, -3.0, 1.0))
    h3 = g.add_history((3.0, -9.0, 1.0))
    g.add_edge(h1, h3, 6.5)
    g.add_edge(h2, h3, 6.5)
    f1 = frontier(g, (0, 0, 0))
    f2 = frontier(g, (2, 0, 0))
    g.add_edge(f1, h1, 2.0)
    g.add_edge(f2, h1 if shared_ancestry else h2, 2.0)
    return g, f1, f2


def only_middle(ges: tuple[int, int, int]) -> bool:
    return ges == (1, 0, 0)


def test_fig4_disjoint_history_sets_block_the_candidate() -> None:
    g, f1, f2 = fig4(shared_ancestry=False)
    out = extend(g, "ext", undiscovered=only_middle, penalty=RHO, ges_size=S)
    assert out.frontier_of((1, 0, 0)) is None
    assert len(out) == len(g)


def test_fig4_shared_ancestry_adds_the_candidate_with_penalized_edges() -> None:
    g, f1, f2 = fig4(shared_ancestry=True)
    out = extend(g, "ext", undiscovered=only_middle, penalty=RHO, ges_size=S)
    new = out.frontier_of((1, 0, 0))
    assert new is not None and out.kind(new) == "F" and out.is_extension(new)
    assert np.allclose(out.position(new), (3.0, 1.0, 1.0))
    assert out.neighbors(new) == pytest.approx({f1: RHO * 2.0, f2: RHO * 2.0})


def test_parents_joined_by_an_hh_edge_inside_u_are_connected() -> None:
    g, f1, f2 = fig4(shared_ancestry=False)
    h1, h2 = (n for n in g.nodes()[:2])
    g.add_edge(h1, h2, 4.0)
    out = extend(g, "ext", undiscovered=only_middle, penalty=RHO, ges_size=S)
    assert out.frontier_of((1, 0, 0)) is not None


def test_uav_nodes_count_ashistory_parents() -> None:
    g, f1, f2 = fig4(shared_ancestry=False)
    m = g.add_uav(0, (3.0, -2.0, 1.0))
    g.add_edge(m, f1, 2.0)
    g.add_edge(m, f2, 2.0)
    out = extend(g, "ext", undiscovered=only_middle, penalty=RHO, ges_size=S)
    assert out.frontier_of((1, 0, 0)) is not None


def test_face_and_edge_neighbours_only_not_corners() -> None:
    assert len(NEIGHBOURS_18) == 18 and (1, 1, 1) not in NEIGHBOURS_18
    g = ExplorationGraph()
    h = g.add_history((1.0, 1.0, 1.0))
    f = frontier(g, (0, 0, 0))
    g.add_edge(f, h, 0.5)
    out = extend(g, "ext", undiscovered=everywhere, penalty=RHO, ges_size=S)
    added = {out.ges_of(n) for n in out.nodes() if out.is_extension(n)}
    assert added == {tuple(o) for o in NEIGHBOURS_18}
    corner = (1, 1, 1)
    assert corner not in added and (1, 1, 0) in added and (1, 0, 0) in added
    edge_node = out.frontier_of((1, 1, 0))
    assert out.neighbors(edge_node)[f] == pytest.approx(RHO * S * np.sqrt(2.0))


def test_existing_and_discovered_ges_are_not_candidates() -> None:
    g = ExplorationGraph()
    h = g.add_history((1.0, 1.0, 1.0))
    a, b = frontier(g, (0, 0, 0)), frontier(g, (1, 0, 0))
    g.add_edge(a, h, 0.5)
    g.add_edge(b, h, 1.5)
    explored = {(0, 1, 0)}
    out = extend(g, "ext", undiscovered=lambda c: c not in explored, penalty=RHO, ges_size=S)
    assert out.frontier_of((1, 0, 0)) == b and not out.is_extension(b)
    assert out.frontier_of((0, 1, 0)) is None
    assert g.neighbors(b).items() <= out.neighbors(b).items()
    # a stage-1 GES next to both frontiers gets both as parents
    both = out.frontier_of((1, 1, 0))
    assert set(out.neighbors(both)) == {a, b}


def test_extension_never_mutates_and_std_is_a_copy() -> None:
    g, f1, f2 = fig4(shared_ancestry=True)
    g.add_uav(9, (3.0, -2.0, 1.0))
    before = snapshot(g)
    rng = np.random.default_rng(0)
    for mode in ("std", "ext", "samp"):
        out = extend(g, mode, undiscovered=everywhere, penalty=RHO, ges_size=S, rng=rng,
                     window=WINDOW, samples=SAMPLES)
        assert snapshot(g) == before
        assert out is not g
    std = extend(g, "std", undiscovered=everywhere, penalty=RHO)
    assert snapshot(std) == snapshot(g)


def test_candidate_order_does_not_matter() -> None:
    def build(order: list[int]) -> ExplorationGraph:
        g = ExplorationGraph()
        h = [g.add_history((1.0 + 4 * i, 1.0, 1.0)) for i in range(3)]
        g.add_edge(h[0], h[1], 4.0)
        cells = [(0, 1, 0), (2, 1, 0), (4, 1, 0), (5, 2, 0)]
        parents = [0, 1, 1, 2]
        for i in order:
            f = frontier(g, cells[i])
            g.add_edge(f, h[parents[i]], 2.0)
        return g

    def canon(g: ExplorationGraph) -> set:
        def key(n: int) -> tuple:
            return tuple(g.position(n).round(6))

        return {(frozenset((key(a), key(b))), round(w, 9)) for a, b, w in g.edges()}

    und = everywhere
    one = extend(build([0, 1, 2, 3]), "ext", undiscovered=und, penalty=RHO, ges_size=S)
    two = extend(build([3, 1, 0, 2]), "ext", undiscovered=und, penalty=RHO, ges_size=S)
    ges_one = {one.ges_of(n) for n in one.nodes()} - {None}
    assert ges_one == {two.ges_of(n) for n in two.nodes()} - {None}
    assert canon(one) == canon(two)
    # (3,1,0) touches (2,1,0) and (4,1,0), both children of H1: added.
    # (1,1,0) touches (0,1,0) [H0] and (2,1,0) [H1], with H0-H1 inside U: added.
    # (5,1,0) touches (4,1,0) [H1] and (5,2,0) [H2]; H1, H2 not adjacent: not added.
    assert one.frontier_of((3, 1, 0)) is not None and one.frontier_of((1, 1, 0)) is not None
    assert one.frontier_of((5, 1, 0)) is None


def samp_graph() -> ExplorationGraph:
    g = ExplorationGraph()
    hs = [g.add_history((1.0 + 2 * i, 1.0, 1.0)) for i in range(10)]
    for a, b in zip(hs, hs[1:], strict=False):
        g.add_edge(a, b, 2.0)
    g.add_uav(0, (1.2, 1.0, 1.0))
    g.add_uav(1, (15.0, 1.0, 1.0))
    g.add_edge(g.uav_node(0), hs[0], 0.2)
    g.add_edge(g.uav_node(1), hs[7], 0.0)
    return g


def off_corridor(ges: tuple[int, int, int]) -> bool:
    return ges[1] != 0


def test_samp_is_seeded_and_stays_in_the_window() -> None:
    g = samp_graph()

    def run(seed: int) -> ExplorationGraph:
        return extend(
            g,
            "samp",
            undiscovered=off_corridor,
            penalty=RHO,
            ges_size=S,
            rng=np.random.default_rng(seed),
            window=WINDOW,
            samples=5,
        )

    a, b, c = run(3), run(3), run(4)
    assert snapshot(a) == snapshot(b)
    added = [n for n in a.nodes() if a.is_extension(n)]
    assert len(added) == 10
    assert {a.ges_of(n) for n in added} != {c.ges_of(n) for n in c.nodes() if c.is_extension(n)}
    uavs = [g.position(m) for m in g.uavs().values()]
    for n in added:
        assert off_corridor(a.ges_of(n))
        assert min(np.linalg.norm(a.position(n) - p) for p in uavs) <= WINDOW + 1e-9


def test_samp_links_to_the_nearest_node_with_penalty() -> None:
    g = samp_graph()
    out = extend(
        g,
        "samp",
        undiscovered=off_corridor,
        penalty=RHO,
        ges_size=S,
        rng=np.random.default_rng(1),
        uav_positions={0: (5.0, 1.0, 1.0)},
        window=2.5,
        samples=SAMPLES,
    )
    added = [n for n in out.nodes() if out.is_extension(n)]
    assert added
    for n in added:
        ((nbr, length),) = out.neighbors(n).items()
        assert not out.is_extension(nbr)
        d = np.linalg.norm(g.coords() - out.position(n), axis=1)
        assert np.linalg.norm(out.position(nbr) - out.position(n)) == pytest.approx(d.min())
        assert length == pytest.approx(RHO * d.min())
        assert np.linalg.norm(out.position(n) - (5.0, 1.0, 1.0)) <= 2.5


def test_samp_needs_a_generator_and_its_options_and_bad_names_are_refused() -> None:
    g = samp_graph()
    with pytest.raises(ValueError, match="Generator"):
        extend(g, "samp", undiscovered=everywhere, penalty=RHO, window=WINDOW, samples=SAMPLES)
    rng = np.random.default_rng(0)
    with pytest.raises(ValueError, match="samples"):
        extend(g, "samp", undiscovered=everywhere, penalty=RHO, rng=rng, window=4.0)
    with pytest.raises(ValueError, match="window"):
        extend(g, "samp", undiscovered=everywhere, penalty=RHO, rng=rng, samples=8)
    with pytest.raises(ValueError, match="std, ext, samp"):
        extend(g, "nope", undiscovered=everywhere, penalty=RHO)
    with pytest.raises(ValueError):
        extend(g, "ext", undiscovered=everywhere, penalty=0.5)


def test_user_extension_can_be_registered() -> None:
    def nothing(graph: ExplorationGraph, **_: object) -> ExplorationGraph:
        return graph.copy()

    register_extension("test-nothing", nothing)
    try:
        g = samp_graph()
        assert len(extend(g, "test-nothing", undiscovered=everywhere, penalty=RHO)) == len(g)
        with pytest.raises(ValueError):
            register_extension("test-nothing", nothing)
    finally:
        EXTENSIONS.unregister("test-nothing")


def test_parent_set_check_agrees_with_an_induced_subgraph_walk() -> None:
    rng = np.random.default_rng(4)
    for _ in range(200):
        g = ExplorationGraph()
        hs = [g.add_history((float(i), 0.0, 1.0)) for i in range(int(rng.integers(1, 6)))]
        fs = [frontier(g, (i, 3, 0)) for i in range(int(rng.integers(2, 5)))]
        nodes = hs + fs
        for _ in range(int(rng.integers(0, 10))):
            a, b = (nodes[int(i)] for i in rng.choice(len(nodes), 2, replace=False))
            g.add_edge(a, b, 1.0)
        hist = {f: history_parents(g, f) for f in fs}
        members = set(fs).union(*hist.values())
        assert parents_connected(g, fs, hist) == induced_connected(g, members)


def test_vectorized_predicate_is_used_when_offered() -> None:
    calls: list[int] = []

    class Grid:
        def __call__(self, ges: tuple[int, int, int]) -> bool:
            raise AssertionError("per-GES call despite `many`")

        def many(self, cells: np.ndarray) -> np.ndarray:
            calls.append(len(cells))
            return cells[:, 2] == 0

    g, f1, f2 = fig4(shared_ancestry=True)
    out = extend(g, "ext", undiscovered=Grid(), penalty=RHO, ges_size=S)
    added = {out.ges_of(n) for n in out.nodes() if out.is_extension(n)}
    assert calls and added and all(c[2] == 0 for c in added)
    assert (1, 0, 0) in added


def test_vectorized_parent_sets_agree_with_the_graph_walk() -> None:
    rng = np.random.default_rng(9)
    for _ in range(60):
        g = ExplorationGraph()
        hs = [g.add_history((float(i), 0.0, 1.0)) for i in range(int(rng.integers(1, 7)))]
        fs = [frontier(g, (i, 3, 0)) for i in range(int(rng.integers(2, 7)))]
        nodes = hs + fs
        for _ in range(int(rng.integers(0, 14))):
            a, b = (nodes[int(i)] for i in rng.choice(len(nodes), 2, replace=False))
            g.add_edge(a, b, 1.0)
        sets = [sorted(rng.choice(fs, int(rng.integers(2, len(fs) + 1)), replace=False).tolist())
                for _ in range(8)]
        offsets = np.r_[0, np.cumsum([len(p) for p in sets])]
        got = connected_parent_sets(g, offsets, np.concatenate(sets))
        hist = {f: history_parents(g, f) for f in fs}
        want = [induced_connected(g, set(p).union(*(hist[f] for f in p))) for p in sets]
        assert got.tolist() == want


def test_candidates_agree_with_the_one_frontier_at_a_time_reading() -> None:
    rng = np.random.default_rng(12)
    for trial in range(40):
        g = ExplorationGraph()
        h = g.add_history((0.0, 0.0, 0.0))
        span = int(rng.integers(2, 9))
        cells = {tuple(int(x) for x in rng.integers(-span, span, 3)) for _ in range(30)}
        for ges in sorted(cells, key=lambda c: int(rng.integers(1000))):  # ids out of order
            g.add_edge(frontier(g, ges), h, 1.0)
        cut = int(rng.integers(-3, 3)) if trial % 5 else -span  # some layers discovered
        got = candidate_parents(g, lambda ges, cut=cut: ges[2] >= cut)
        assert got == reference_candidates(g, lambda ges, cut=cut: ges[2] >= cut)
        assert list(got) == sorted(got)
    base, undiscovered = make_exploration_graph(400, 3, np.random.default_rng(3))
    assert candidate_parents(base, undiscovered) == reference_candidates(base, undiscovered)


def test_ext_on_bench_graphs_matches_the_one_candidate_at_a_time_reading() -> None:
    """Algorithm 2 spelled out per candidate (dict walk) against the vectorized extension."""
    for seed in range(3):
        g, undiscovered = make_exploration_graph(300, 3, np.random.default_rng(seed))
        hist = {f: history_parents(g, f) for f in g.frontier_ges().values()}
        want = {
            ges: pf
            for ges, pf in candidate_parents(g, undiscovered).items()
            if len(pf) == 1 or parents_connected(g, pf, hist)
        }
        out = extend(g, "ext", undiscovered=undiscovered, penalty=RHO, ges_size=S)
        new = [n for n in out.nodes() if out.is_extension(n)]
        assert [out.ges_of(n) for n in new] == sorted(want)
        for n in new:
            parents = want[out.ges_of(n)]
            assert list(out.neighbors(n)) == parents
            centre = ges_center(out.ges_of(n), S)
            for p in parents:
                assert out.edge_length(n, p) == pytest.approx(
                    RHO * np.linalg.norm(g.position(p) - centre), rel=1e-12
                )


def test_voxel_map_predicate_batches_and_agrees_with_single_calls() -> None:
    from agent.mapping import VoxelMap
    from tests.unit.agent.scenario import explorer_params

    vm = VoxelMap(explorer_params((0.0, 0.0, 0.0), (8.0, 6.0, 2.0)).map)
    vm.integrate(np.array([1.0, 1.0, 1.0]), np.array([[3.0, 1.0, 1.0]]), np.array([True]))
    cells = np.array([(i, j, k) for i in range(-1, 6) for j in range(-1, 5) for k in range(-1, 3)])
    single = [vm.undiscovered(tuple(c)) for c in cells.tolist()]
    assert vm.undiscovered.many(cells).tolist() == single
    assert not all(single) and any(single)
    g, f1, f2 = fig4(shared_ancestry=True)
    a = extend(g, "ext", undiscovered=vm.undiscovered, penalty=RHO, ges_size=S)
    b = extend(g, "ext", undiscovered=lambda ges: vm.undiscovered(ges), penalty=RHO, ges_size=S)
    assert snapshot(a) == snapshot(b)
