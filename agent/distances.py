"""Metric spaces over an exploration graph and the caches of their distance rows.

No all-pairs shortest paths: every partition method asks a `Distances` cache for the rows it
needs (Dijkstra from a few sources), so one allocation costs O(sources * E log V) instead of the
paper's O(V^2). Geodesic rows run on the graph's 2-core (`Pendants`), the pendant trees added
back exactly; `CoreRows` caches the 2-core rows the medoid search (agent/medoids.py) reads too.
"""

from __future__ import annotations

import functools
from collections.abc import Sequence
from dataclasses import dataclass
from typing import Protocol

import numpy as np
from scipy.sparse import csr_matrix

from agent.graph import ExplorationGraph
from agent.graph_kernels import CsrArrays, dominated_rows, peel_pendants


@dataclass(frozen=True)
class Space:
    """A graph frozen as arrays: ids, CSR edge lengths, positions (rows aligned)."""

    graph: ExplorationGraph
    ids: np.ndarray
    index: dict[int, int]
    csr: csr_matrix
    coords: np.ndarray

    @staticmethod
    def of(graph: ExplorationGraph) -> Space:
        ids, csr, index = graph.to_csr()
        return Space(graph, ids, index, csr, graph.coords())

    def __len__(self) -> int:
        return len(self.ids)

    @functools.cached_property
    def pendants(self) -> Pendants:
        """Pendant trees and 2-core of the graph (computed once per allocation, on demand)."""
        return Pendants.of(self.csr)

    @functools.cached_property
    def csr_arrays(self) -> CsrArrays:
        """The CSR's arrays as the compiled Dijkstra takes them (converted once)."""
        return CsrArrays(self.csr)

    @functools.cached_property
    def core_rows(self) -> CoreRows:
        """Cache of Dijkstra rows on the 2-core (shared by full rows and medoid search)."""
        return CoreRows(self.pendants.core_csr)


class Metric(Protocol):
    def rows(self, space: Space, sources: np.ndarray) -> np.ndarray:
        """Distances (len(sources), n) from the source rows to every row; inf = unreachable."""
        ...

    def median_lower_bound(self, space: Space, members: np.ndarray) -> np.ndarray | None:
        """Optional lower bound on sum_u d(v, u) over `members`, per member v; None if none."""
        ...


class GeodesicMetric:
    """Shortest paths through the graph (compiled Dijkstra, scipy's values; the CSR is
    symmetric)."""

    graph_metric = True  # distances are path lengths in `space.csr` (enables pendant pruning)

    def rows(self, space: Space, sources: np.ndarray) -> np.ndarray:
        """Dijkstra on the 2-core only when the source is in it, pendant trees added back.

        A pendant node x hangs from one core node root(x) by a unique tree path of length
        delta(x), so d(s, x) = d(s, root(x)) + delta(x) for every core source s; pendant
        sources (rare: seeds, the odd candidate) run on the whole graph.
        """
        src = np.asarray(sources, dtype=np.int64).reshape(-1)
        comp = space.pendants
        peeled = comp.peeled[src]
        if not peeled.any():  # the usual case: no block to scatter into (same values)
            return space.core_rows.get(comp.core_local[src])[:, comp.root_local] + comp.delta
        out = np.empty((len(src), len(space)))
        if (~peeled).any():
            core_rows = space.core_rows.get(comp.core_local[src[~peeled]])
            out[~peeled] = core_rows[:, comp.root_local] + comp.delta
        if peeled.any():
            out[peeled] = space.csr_arrays.rows(src[peeled])
        return out

    def median_lower_bound(self, space: Space, members: np.ndarray) -> np.ndarray | None:
        return None


class EuclideanMetric:
    """Straight-line distances between node positions."""

    straight_line = True  # distances are |coords[a] - coords[b]| (enables the convex medoid)

    def rows(self, space: Space, sources: np.ndarray) -> np.ndarray:
        src = space.coords[np.asarray(sources, dtype=np.int64)]
        diff = src[:, None, :] - space.coords[None, :, :]
        return np.sqrt(np.einsum("ijk,ijk->ij", diff, diff))

    def median_lower_bound(self, space: Space, members: np.ndarray) -> np.ndarray | None:
        # sum_u |u - v| >= |sum_u (u - v)| = m |centroid - v|
        pts = space.coords[members]
        return len(members) * np.linalg.norm(pts - pts.mean(axis=0), axis=1)


class CoreRows:
    """Dijkstra rows of 2-core nodes over the 2-core only (core-local columns), cached.

    The medoid search works on the 2-core (pendant members folded into their roots as
    weights), so its rows are core-length; full rows are these plus the pendant offsets.
    One growing matrix, gathered by fancy indexing, no per-row Python work.
    """

    def __init__(self, core_csr: csr_matrix) -> None:
        self.csr = core_csr
        self.arrays = CsrArrays(core_csr)
        n = core_csr.shape[0]
        self.slot = np.full(n, -1, dtype=np.int64)
        self.mat = np.empty((min(n, 32), n))
        self.used = 0

    def get(self, local: np.ndarray) -> np.ndarray:
        """Rows (len(local), n_core) of the core-local nodes `local`."""
        local = np.asarray(local, dtype=np.int64).reshape(-1)
        slots = self.slot[local]
        missing = slots < 0
        if missing.any():
            need = np.unique(local[missing])
            self.put(need, self.arrays.rows(need))
            slots = self.slot[local]
        return self.mat[slots]

    def put(self, local: np.ndarray, block: np.ndarray) -> None:
        """Cache the rows `block` of the distinct, not yet cached core-local nodes `local`."""
        end = self.used + len(local)
        if end > len(self.mat):
            grown = np.empty((max(end, 2 * len(self.mat)), self.mat.shape[1]))
            grown[: self.used] = self.mat[: self.used]
            self.mat = grown
        self.mat[self.used : end] = block
        self.slot[local] = np.arange(self.used, end)
        self.used = end

    def adopt(self, mat: np.ndarray, used: int) -> None:
        """Take the matrix a compiled pass appended rows to (`medoid_kernels.core_pass`: it
        set their slots, and grew the matrix when full)."""
        self.mat, self.used = mat, used

    def has(self, local: np.ndarray) -> np.ndarray:
        return self.slot[local] >= 0


class Distances:
    """Row cache: each source row is computed once per allocation, in batches."""

    def __init__(self, space: Space, metric: Metric) -> None:
        self.space = space
        self.metric = metric
        self._rows: dict[int, np.ndarray] = {}

    def rows(self, cols: Sequence[int] | np.ndarray) -> np.ndarray:
        cols = [int(c) for c in cols]
        missing = list(dict.fromkeys(c for c in cols if c not in self._rows))
        if missing:
            block = self.metric.rows(self.space, np.asarray(missing, dtype=np.int64))
            for c, r in zip(missing, block, strict=True):
                r.setflags(write=False)
                self._rows[c] = r
        if not cols:
            return np.empty((0, len(self.space)))
        return np.stack([self._rows[c] for c in cols])

    def row(self, col: int) -> np.ndarray:
        return self.rows([col])[0]

    def cached_cols(self) -> list[int]:
        """Rows already computed, oldest first."""
        return list(self._rows)


@dataclass(frozen=True)
class Pendants:
    """Trees hanging off the 2-core, peeled leaf by leaf, round by round.

    Used for an exact pruning (shortest-path metrics only): if x was peeled with parent p, the
    subtree T of x is cut from the rest by p, so for every y in T and a member set of size m
    with k members in T: S(y) >= S(p) + (m - 2k) d(y, p). When p is a member, 2k < m and the
    edge x-p is longer than 0, no node of T can be the medoid.
    """

    rounds: list[np.ndarray]  # rows peeled in each round (leaves first)
    parent: np.ndarray  # per row: the neighbour it hung from when peeled, or -1
    length: np.ndarray  # per row: length of the edge to `parent`
    peeled: np.ndarray  # per row: in a pendant tree (not in the 2-core)
    root_local: np.ndarray  # per row: core-local index of the core node its tree hangs from
    delta: np.ndarray  # per row: tree-path length to that core node (0 in the core)
    core_local: np.ndarray  # per row: core-local index, -1 when peeled
    core_csr: csr_matrix  # the graph induced by the core (same distances among core nodes)
    order: np.ndarray  # peeled rows round after round (children before their parents)

    @staticmethod
    def of(csr: csr_matrix) -> Pendants:
        """Peel all current leaves at once, round by round (compiled, `peel_pendants`).

        Two adjacent leaves (a one-edge tree left over) would peel each other: the larger
        row stays, as the smaller one is peeled first.
        """
        n = csr.shape[0]
        order, ends, parent, length, root, delta = peel_pendants(
            np.ascontiguousarray(csr.indptr, dtype=np.int64),
            np.ascontiguousarray(csr.indices, dtype=np.int32),
            np.ascontiguousarray(csr.data, dtype=np.float64),
        )
        rounds = np.split(order, ends[:-1]) if len(ends) else []
        is_peeled = np.zeros(n, dtype=bool)
        is_peeled[order] = True
        core = np.flatnonzero(~is_peeled)
        core_local = np.full(n, -1, dtype=np.int64)
        core_local[core] = np.arange(len(core))
        core_csr = csr[core][:, core] if len(core) < n else csr
        return Pendants(
            rounds, parent, length, is_peeled, core_local[root], delta, core_local, core_csr,
            order,
        )


    def dominated(self, member_mask: np.ndarray, m: int) -> np.ndarray:
        """Per row: True when the rule above proves it is not the medoid of the members."""
        return dominated_rows(self.order, self.parent, self.length, self.peeled,
                              np.ascontiguousarray(member_mask, dtype=np.bool_), m)
