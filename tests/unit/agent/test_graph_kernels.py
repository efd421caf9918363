"""The allocation's compiled kernels (agent/graph_kernels.py) against what they replaced: scipy's
Dijkstra, to the bit, on hand-made and generated graphs."""

from __future__ import annotations

import numpy as np
import pytest
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from agent.distances import Pendants, Space
from agent.extension import extend
from agent.graph_kernels import CsrArrays
from agent.synthetic_graph import make_exploration_graph
from swarm.config import AgentSettings
from tests.unit.agent.oracles import reference_dominated, reference_peel

RUN = AgentSettings()


def random_csr(rng: np.random.Generator, n: int, lengths: np.ndarray) -> csr_matrix:
    """A symmetric graph as `ExplorationGraph.to_csr` builds one: unsorted columns, explicit
    zeros, isolated nodes and several components."""
    m = int(rng.integers(1, 3 * n))
    a, b = rng.integers(0, n, m), rng.integers(0, n, m)
    w = rng.choice(lengths, m)
    edges: dict[tuple[int, int], float] = {}
    for x, y, z in zip(a.tolist(), b.tolist(), w.tolist(), strict=True):
        if x != y:
            edges[(x, y)] = edges[(y, x)] = z
    if not edges:
        return csr_matrix((n, n))
    keys = np.array(list(edges), dtype=np.int64)
    vals = np.array(list(edges.values()))
    order = np.lexsort((rng.permutation(len(keys)), keys[:, 0]))  # rows sorted, columns not
    indptr = np.r_[0, np.cumsum(np.bincount(keys[order, 0], minlength=n))]
    return csr_matrix((vals[order], keys[order, 1].astype(np.int32), indptr), shape=(n, n))


@pytest.mark.parametrize("lengths", [
    np.array([0.0, 0.1, 0.3, 0.7, 1.0, 2.0]),  # ties everywhere, zero-length edges
    np.array([0.1, 0.2, 0.30000000000000004]),  # sums that round differently by path
])
def test_rows_are_scipys_to_the_bit_on_random_graphs(lengths: np.ndarray) -> None:
    rng = np.random.default_rng(5)
    for _ in range(200):
        n = int(rng.integers(1, 60))
        csr = random_csr(rng, n, lengths)
        src = rng.integers(0, n, 4)
        want = dijkstra(csr, directed=True, indices=src)
        assert np.array_equal(CsrArrays(csr).rows(src), want)


def test_rows_are_scipys_to_the_bit_with_random_lengths() -> None:
    rng = np.random.default_rng(6)
    for _ in range(100):
        n = int(rng.integers(2, 80))
        csr = random_csr(rng, n, rng.random(50) * 10.0)
        src = np.arange(n)
        assert np.array_equal(CsrArrays(csr).rows(src), dijkstra(csr, directed=True))


@pytest.mark.parametrize("ext", ["std", "ext", "samp"])
def test_rows_are_scipys_on_extended_exploration_graphs(ext: str) -> None:
    base, undiscovered = make_exploration_graph(600, 3, np.random.default_rng(2))
    g = extend(base, ext, undiscovered=undiscovered, penalty=RUN.rho_ff,
               rng=np.random.default_rng(0), window=RUN.samp_window, samples=RUN.samp_samples)
    space = Space.of(g)
    for csr in (space.csr, space.pendants.core_csr):
        src = np.arange(0, csr.shape[0], 7)
        assert np.array_equal(CsrArrays(csr).rows(src), dijkstra(csr, directed=True, indices=src))


def test_no_source_gives_an_empty_block() -> None:
    csr = random_csr(np.random.default_rng(1), 5, np.array([1.0]))
    assert CsrArrays(csr).rows(np.empty(0, dtype=np.int64)).shape == (0, 5)


def test_dominated_pendants_are_the_round_by_round_ones() -> None:
    rng = np.random.default_rng(7)
    for seed in range(3):
        base, undiscovered = make_exploration_graph(300, 3, np.random.default_rng(seed))
        for ext in ("std", "ext"):
            g = extend(base, ext, undiscovered=undiscovered, penalty=RUN.rho_ff)
            pend = Space.of(g).pendants
            for _ in range(20):
                mask = rng.random(len(g)) < rng.uniform(0.05, 0.9)
                m = int(mask.sum())
                assert np.array_equal(pend.dominated(mask, m), reference_dominated(pend, mask, m))


def _assert_peels_like_the_reference(csr: csr_matrix) -> None:
    rounds, parent, length, root, delta = reference_peel(csr)
    pend = Pendants.of(csr)
    assert [r.tolist() for r in pend.rounds] == [r.tolist() for r in rounds]
    assert np.array_equal(pend.parent, parent) and np.array_equal(pend.length, length)
    assert np.array_equal(pend.delta, delta)  # same additions in the same order: to the bit
    core_local = np.full(csr.shape[0], -1)
    core_local[~pend.peeled] = np.arange(int((~pend.peeled).sum()))
    assert np.array_equal(pend.root_local, core_local[root])


def test_compiled_peeling_is_the_round_by_round_one() -> None:
    rng = np.random.default_rng(11)
    for n in (1, 2, 3, 8, 30, 200):  # sparse random graphs: forests, one-edge trees, cycles
        for _ in range(10):
            _assert_peels_like_the_reference(random_csr(rng, n, np.array([0.0, 0.5, 1.25])))
    for seed in range(3):
        base, undiscovered = make_exploration_graph(300, 3, np.random.default_rng(seed))
        for ext in ("std", "ext"):
            g = extend(base, ext, undiscovered=undiscovered, penalty=RUN.rho_ff)
            _assert_peels_like_the_reference(g.to_csr()[1])
