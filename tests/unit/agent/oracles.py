"""Reference implementations (oracles) the fast algorithm core is checked against.

Plain, slow and obviously right: the all-pairs allocation with brute-force medoids, and
Algorithm 2's parent-set check spelled out candidate by candidate. The running system never
calls them; they live with the tests that compare the core with them.
"""

from __future__ import annotations

from collections.abc import Iterable

import numpy as np
from scipy.sparse import csr_matrix

from agent.distances import Distances, Metric, Pendants, Space
from agent.extension import NEIGHBOURS_18, Undiscovered, candidate_arrays
from agent.graph import GES, ExplorationGraph
from agent.medoids import brute_medoid
from agent.partition import Allocation, allocate_with


# --------------------------------------------------------------------------- partition
class FullDistances(Distances):
    """Every row up front (all pairs, O(V^2)), so no row is ever computed on demand."""

    def __init__(self, space: Space, metric: Metric) -> None:
        super().__init__(space, metric)
        self.rows(np.arange(len(space)))


def allocate_reference(graph: ExplorationGraph, method: str, metric: str, *, max_iter: int,
                       rng: np.random.Generator | None = None) -> Allocation:
    """`allocate` (same arguments) from an all-pairs matrix and brute-force medoids."""
    return allocate_with(graph, method, metric, FullDistances, brute_medoid,
                         max_iter=max_iter, rng=rng)


def reference_peel(csr: csr_matrix) -> tuple[list[np.ndarray], np.ndarray, np.ndarray,
                                                np.ndarray, np.ndarray]:
    """`Pendants.of`'s peeling round by round in numpy (what `peel_pendants` replaced):
    (rounds, parent, length, root, delta)."""
    n = csr.shape[0]
    indptr, indices, data = csr.indptr, csr.indices.astype(np.int64), csr.data
    deg = np.diff(indptr).astype(np.int64)
    alive = np.ones(n, dtype=bool)
    parent = np.full(n, -1, dtype=np.int64)
    length = np.zeros(n)
    rounds: list[np.ndarray] = []
    leaves = np.flatnonzero(deg == 1)
    leaf = np.zeros(n, dtype=bool)
    while len(leaves):
        span = indptr[leaves + 1] - indptr[leaves]
        pos = np.repeat(indptr[leaves] - np.cumsum(span) + span, span) + np.arange(span.sum())
        owner = np.repeat(leaves, span)
        live = alive[indices[pos]]
        pos, owner = pos[live], owner[live]  # one live neighbour per leaf
        nb = indices[pos]
        leaf[leaves] = True
        go = ~(leaf[nb] & (nb < owner))
        leaf[leaves] = False
        x, y = owner[go], nb[go]
        alive[x] = False
        parent[x], length[x] = y, data[pos[go]]
        np.subtract.at(deg, y, 1)
        deg[x] = 0
        rounds.append(x)
        cand = np.unique(y)
        leaves = cand[alive[cand] & (deg[cand] == 1)]
    root = np.arange(n)
    delta = np.zeros(n)
    for r in reversed(rounds):  # parents were peeled later, or are in the core
        root[r] = root[parent[r]]
        delta[r] = delta[parent[r]] + length[r]
    return rounds, parent, length, root, delta


def reference_dominated(pend: Pendants, member_mask: np.ndarray, m: int) -> np.ndarray:
    """`Pendants.dominated` round by round in numpy (what the compiled kernel replaced)."""
    count = member_mask.astype(np.int64)
    for r in pend.rounds:
        np.add.at(count, pend.parent[r], count[r])
    dom = np.zeros(len(count), dtype=bool)
    for r in reversed(pend.rounds):
        p = pend.parent[r]
        own = member_mask[p] & (2 * count[r] < m) & (pend.length[r] > 0)
        dom[r] = own | (dom[p] & pend.peeled[p])
    return dom


# --------------------------------------------------------------------------- extension
def candidate_parents(graph: ExplorationGraph, undiscovered: Undiscovered) -> dict[GES, list[int]]:
    """Candidate GES -> its F parents, from the frontiers of `graph` only (sorted GES keys)."""
    cells, offsets, parents = candidate_arrays(graph, undiscovered)
    bounds, pars = offsets.tolist(), parents.tolist()
    return {
        (c[0], c[1], c[2]): pars[bounds[i] : bounds[i + 1]] for i, c in enumerate(cells.tolist())
    }


def reference_candidates(
    graph: ExplorationGraph, undiscovered: Undiscovered
) -> dict[GES, list[int]]:
    """`candidate_parents` spelled out: every frontier's 18 neighbours, one at a time."""
    frontiers = graph.frontier_ges()
    out: dict[GES, list[int]] = {}
    for ges, fid in frontiers.items():
        for d in NEIGHBOURS_18:
            cell = (ges[0] + d[0], ges[1] + d[1], ges[2] + d[2])
            if cell not in frontiers and undiscovered(cell):
                out.setdefault(cell, []).append(fid)
    return {cell: sorted(out[cell]) for cell in sorted(out)}


def history_parents(graph: ExplorationGraph, frontier: int) -> frozenset[int]:
    """P_H of one frontier: its H and M neighbours."""
    return frozenset(n for n, _ in graph.iter_neighbors(frontier) if graph.kind(n) != "F")


def induced_connected(graph: ExplorationGraph, members: Iterable[int]) -> bool:
    """True when the subgraph of `graph` induced by `members` is connected (empty: True)."""
    todo = set(members)
    if not todo:
        return True
    stack = [todo.pop()]
    while stack:
        node = stack.pop()
        for nbr, _ in graph.iter_neighbors(node):
            if nbr in todo:
                todo.remove(nbr)
                stack.append(nbr)
    return not todo


def parents_connected(
    graph: ExplorationGraph, parents: list[int], hist: dict[int, frozenset[int]]
) -> bool:
    """Is the subgraph induced by U = P_F | P_H connected? Same answer as `induced_connected`.

    Each F parent is adjacent to all of its own H parents, so U splits into groups
    {f} | P_H(f), and two groups touch exactly when they share an H node, or an edge joins an H
    of one to an H of the other, or joins the two F nodes (an F-H edge across groups would make
    that H a parent of both). Union-find over a handful of groups, no graph walk.
    """
    k = len(parents)
    root = list(range(k))

    def find(i: int) -> int:
        while root[i] != i:
            i = root[i]
        return i

    joined = 1
    for i in range(k):
        hi = hist[parents[i]]
        for j in range(i + 1, k):
            ri, rj = find(i), find(j)
            if ri == rj:
                continue
            hj = hist[parents[j]]
            if (
                not hi.isdisjoint(hj)
                or graph.has_edge(parents[i], parents[j])
                or any(graph.has_edge(a, b) for a in hi for b in hj)
            ):
                root[rj] = ri
                joined += 1
                if joined == k:
                    return True
    return joined == k
