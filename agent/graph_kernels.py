"""Compiled hot loops of the allocation (numba, cached on disk like agent/kernels.py).

Shortest-path rows give the values scipy's ``dijkstra`` gives, to the bit: with non-negative
lengths a Dijkstra's final distances are the least fixpoint of d(v) = min_u fl(d(u) + w(u, v)),
whatever order ties are popped in, so any correct Dijkstra adding in float64 agrees.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from scipy.sparse import csr_matrix


@njit(cache=True, nogil=True, inline="always")
def _sift_up(hd, hi, k, d, i):
    """Place (d, i) at slot ``k`` of the min-heap or above it."""
    while k > 0:
        parent = (k - 1) >> 1
        if hd[parent] <= d:
            break
        hd[k] = hd[parent]
        hi[k] = hi[parent]
        k = parent
    hd[k] = d
    hi[k] = i


@njit(cache=True, nogil=True, inline="always")
def _sift_down(hd, hi, size, d, i):
    """Place (d, i) at the root of a min-heap of ``size`` entries or below it."""
    k = 0
    while True:
        c = 2 * k + 1
        if c >= size:
            break
        if c + 1 < size and hd[c + 1] < hd[c]:
            c += 1
        if hd[c] >= d:
            break
        hd[k] = hd[c]
        hi[k] = hi[c]
        k = c
    hd[k] = d
    hi[k] = i


@njit(cache=True, nogil=True)
def _one_source(indptr, indices, data, source, dist, hd, hi):
    """Fill ``dist`` (all inf on entry) with the distances from ``source``."""
    dist[source] = 0.0
    hd[0] = 0.0
    hi[0] = source
    size = 1
    while size > 0:
        d, v = hd[0], hi[0]
        size -= 1
        if size > 0:
            _sift_down(hd, hi, size, hd[size], hi[size])
        if dist[v] < d:
            continue  # stale: v was reached nearer after this entry was queued
        for e in range(indptr[v], indptr[v + 1]):
            u = indices[e]
            nxt = d + data[e]
            if nxt < dist[u]:
                dist[u] = nxt
                _sift_up(hd, hi, size, nxt, u)
                size += 1


@njit(cache=True, nogil=True)
def dijkstra_rows(indptr, indices, data, sources):
    """Distances (len(sources), n) from each source over the CSR graph; inf: unreachable."""
    n = indptr.size - 1
    out = np.full((sources.size, n), np.inf)
    # Each scan queues at most one entry per edge: the queue never outgrows 1 + nnz.
    hd = np.empty(1 + indices.size, np.float64)
    hi = np.empty(1 + indices.size, np.int64)
    for r in range(sources.size):
        _one_source(indptr, indices, data, sources[r], out[r], hd, hi)
    return out


class CsrArrays:
    """A CSR matrix's arrays in the dtypes the kernels are compiled for."""

    def __init__(self, csr: csr_matrix) -> None:
        self.indptr = np.ascontiguousarray(csr.indptr, dtype=np.int64)
        self.indices = np.ascontiguousarray(csr.indices, dtype=np.int32)
        self.data = np.ascontiguousarray(csr.data, dtype=np.float64)

    def rows(self, sources: np.ndarray) -> np.ndarray:
        """scipy's ``dijkstra(csr, directed=True, indices=sources)``, as (len(sources), n)."""
        src = np.ascontiguousarray(sources, dtype=np.int64).reshape(-1)
        return dijkstra_rows(self.indptr, self.indices, self.data, src)


def warm_kernels() -> None:
    """Compile (or load from the cache) every kernel for the argument types the allocation
    passes (launch/kernel_cache.py runs this once per install)."""
    from numba import types as t

    f8, i8, i4 = t.float64, t.int64, t.int32
    dijkstra_rows.compile((i8[::1], i4[::1], f8[::1], i8[::1]))
