"""Compiled hot loops of the allocation (numba, cached on disk like agent/kernels.py).

Every kernel and whatever it calls live in this file: numba's cache does not notice a change
in another file a cached kernel calls into. The Dijkstra and the 2-core medoid search are in
agent/medoid_kernels.py (the search runs Dijkstra in its loop); `CsrArrays` calls it from here.
"""

from __future__ import annotations

import numpy as np
from numba import njit
from scipy.sparse import csr_matrix

from agent.medoid_kernels import dijkstra_rows


@njit(cache=True, nogil=True, inline="always")
def _dist_to(pts, u, y):
    return np.sqrt((pts[u, 0] - y[0]) ** 2 + (pts[u, 1] - y[1]) ** 2 + (pts[u, 2] - y[2]) ** 2)


@njit(cache=True, nogil=True)
def _median_order(pts):
    """Rows of ``pts`` by distance to an approximate geometric median (3 Weiszfeld steps;
    it only orders a search, exactness never depends on it)."""
    m = pts.shape[0]
    y = np.empty(3)
    for c in range(3):
        y[c] = pts[:, c].mean()
    for _ in range(3):
        acc = np.zeros(3)
        total = 0.0
        for u in range(m):
            wu = 1.0 / max(_dist_to(pts, u, y), 1e-9)
            total += wu
            for c in range(3):
                acc[c] += pts[u, c] * wu
        y = acc / total
    d = np.empty(m)
    for u in range(m):
        d[u] = _dist_to(pts, u, y)
    return np.argsort(d, kind="mergesort")


@njit(cache=True, nogil=True)
def euclidean_search(pts, first, rtol, atol):
    """Members (rows of ``pts``) whose distance sum f(v) = sum_u |v - u| may be the least.

    f is convex, so the tangent plane at an evaluated member a, f(a) + g(a).(v - a) with
    g(a) = sum_{u != a} (a - u) / |a - u|, bounds it everywhere. ``first`` (or -1) is
    evaluated first, then the lowest bound (ties: nearest an approximate geometric median)
    until every bound exceeds the best sum with the tie slack. Returns the evaluated members
    and their sums (the caller sums the contenders again as the reference does).
    """
    m = pts.shape[0]
    order = _median_order(pts)
    pos = np.empty(m, np.int64)
    for r in range(m):
        pos[order[r]] = r
    bound = np.full(m, -np.inf)
    open_ = np.ones(m, np.bool_)
    done = np.empty(m, np.int64)
    sums = np.empty(m)
    n_done = 0
    best_sum = np.inf
    i = first if first >= 0 else order[0]
    while i >= 0:
        open_[i] = False
        s = 0.0
        g0 = g1 = g2 = 0.0
        for u in range(m):
            d0, d1, d2 = pts[i, 0] - pts[u, 0], pts[i, 1] - pts[u, 1], pts[i, 2] - pts[u, 2]
            d = np.sqrt(d0 * d0 + d1 * d1 + d2 * d2)
            s += d
            if d > 0.0:
                g0 += d0 / d
                g1 += d1 / d
                g2 += d2 / d
        done[n_done] = i
        sums[n_done] = s
        n_done += 1
        best_sum = min(best_sum, s)
        limit = best_sum * (1.0 + rtol) + atol
        nxt = -1
        for v in range(m):
            if not open_[v] or bound[v] > limit:
                continue
            b = s + g0 * (pts[v, 0] - pts[i, 0]) + g1 * (pts[v, 1] - pts[i, 1]) + g2 * (
                pts[v, 2] - pts[i, 2])
            if b > bound[v]:
                bound[v] = b
            if bound[v] <= limit and (nxt < 0 or bound[v] < bound[nxt] or (
                    bound[v] == bound[nxt] and pos[v] < pos[nxt])):
                nxt = v
        i = nxt
    return done[:n_done].copy(), sums[:n_done].copy()


PACK_BIAS = 1 << 20
"""GES indices are packed in 21 bits each (|i| < 2**20 cells: 2000 km at 2 m), as
agent.extension.pack_ges packs them."""
_BIAS = PACK_BIAS


@njit(cache=True, nogil=True, inline="always")
def _pack(i, j, k):
    return ((i + _BIAS) << 42) | ((j + _BIAS) << 21) | (k + _BIAS)


@njit(cache=True, nogil=True)
def candidate_cells(ges, fids, offsets):
    """The GES next to the frontier GES ``ges`` (ids ``fids``) by ``offsets`` that hold no
    frontier: (cells in sorted GES order, per cell its number of parents, the parents' ids
    sorted within each cell, end to end).

    Packing keeps the lexicographic order and an offset keeps a sorted list sorted, so the
    frontiers are sorted once and the offset lists merged (no sort of all the pairs).
    """
    n_f, n_off = ges.shape[0], offsets.shape[0]
    known = np.empty(n_f, np.int64)
    for f in range(n_f):
        known[f] = _pack(ges[f, 0], ges[f, 1], ges[f, 2])
    by_key = np.argsort(known)
    known = known[by_key]
    head = np.zeros(n_off, np.int64)  # next frontier (in key order) of each offset's list
    head_key = np.empty(n_off, np.int64)
    for o in range(n_off):
        head_key[o] = _offset_key(ges, by_key[0], offsets, o)
    e = n_f * n_off
    out_cells = np.empty((e, 3), np.int64)
    sizes = np.zeros(e, np.int64)
    parents = np.empty(e, np.int64)
    n_c = n_p = 0
    done = 0
    while done < e:
        key = head_key[0]
        for o in range(1, n_off):
            key = min(key, head_key[o])
        at = np.searchsorted(known, key)
        fresh = at == n_f or known[at] != key  # no frontier (hence no node) there yet
        start = n_p
        for o in range(n_off):
            if head_key[o] != key:
                continue  # a list holds each cell once at most: one frontier per GES
            f = by_key[head[o]]
            if fresh:
                p = fids[f]
                q = n_p
                while q > start and parents[q - 1] > p:  # a handful: insertion by id
                    parents[q] = parents[q - 1]
                    q -= 1
                parents[q] = p
                n_p += 1
                if n_p - start == 1:
                    for c in range(3):
                        out_cells[n_c, c] = ges[f, c] + offsets[o, c]
            head[o] += 1
            done += 1
            head_key[o] = (_offset_key(ges, by_key[head[o]], offsets, o) if head[o] < n_f
                           else np.iinfo(np.int64).max)
        if fresh:
            sizes[n_c] = n_p - start
            n_c += 1
    return out_cells[:n_c].copy(), sizes[:n_c].copy(), parents[:n_p].copy()


@njit(cache=True, nogil=True, inline="always")
def _offset_key(ges, f, offsets, o):
    return _pack(ges[f, 0] + offsets[o, 0], ges[f, 1] + offsets[o, 1], ges[f, 2] + offsets[o, 2])


@njit(cache=True, nogil=True)
def parent_sets_connected(indptr, indices, is_f, offsets, frow):
    """Per candidate c with F parents ``frow[offsets[c]:offsets[c + 1]]`` (graph rows): is the
    subgraph induced by U = its F parents and their non-F neighbours connected? A search from
    the first parent through U's nodes only."""
    n = indptr.size - 1
    n_cand = offsets.size - 1
    in_u = np.zeros(n, np.int64)  # stamp c + 1: in the U of candidate c
    seen = np.zeros(n, np.int64)
    stack = np.empty(n, np.int64)
    out = np.ones(n_cand, np.bool_)
    for c in range(n_cand):
        lo, hi = offsets[c], offsets[c + 1]
        if hi - lo <= 1:
            continue  # a lone F parent is adjacent to all of its H parents
        tag = c + 1
        size = 0
        for t in range(lo, hi):
            f = frow[t]
            if in_u[f] != tag:
                in_u[f] = tag
                size += 1
            for j in range(indptr[f], indptr[f + 1]):
                h = indices[j]
                if not is_f[h] and in_u[h] != tag:
                    in_u[h] = tag
                    size += 1
        seen[frow[lo]] = tag
        stack[0] = frow[lo]
        top, reached = 1, 1
        while top > 0:
            top -= 1
            v = stack[top]
            for j in range(indptr[v], indptr[v + 1]):
                u = indices[j]
                if in_u[u] == tag and seen[u] != tag:
                    seen[u] = tag
                    stack[top] = u
                    top += 1
                    reached += 1
        out[c] = reached == size
    return out


@njit(cache=True, nogil=True)
def peel_pendants(indptr, indices, data):
    """`distances.Pendants.of`: every current leaf peeled at once, round by round.

    Returns (order: peeled rows round after round, each round ascending; ends: where each
    round ends in ``order``; parent, length: the neighbour each peeled row hung from and the
    edge's length, -1 / 0 in the core; root, delta: per row the core row its tree hangs from
    and the tree-path length to it). Every decision of a round is taken on the state at its
    start; of two adjacent leaves the larger row stays.
    """
    n = indptr.size - 1
    deg = np.empty(n, np.int64)
    for v in range(n):
        deg[v] = indptr[v + 1] - indptr[v]
    alive = np.ones(n, np.bool_)
    leaf = np.zeros(n, np.bool_)
    parent = np.full(n, -1, np.int64)
    length = np.zeros(n)
    order = np.empty(n, np.int64)
    ends = np.empty(n + 1, np.int64)
    leaves = np.empty(n, np.int64)
    nb = np.empty(n, np.int64)
    at = np.empty(n, np.int64)
    n_leaves = 0
    for v in range(n):
        if deg[v] == 1:
            leaves[n_leaves] = v
            n_leaves += 1
    done = 0
    n_rounds = 0
    while n_leaves > 0:
        for t in range(n_leaves):
            x = leaves[t]
            leaf[x] = True
            nb[t] = -1
            for j in range(indptr[x], indptr[x + 1]):
                if alive[indices[j]]:  # the one live neighbour
                    nb[t] = indices[j]
                    at[t] = j
                    break
        start = done
        for t in range(n_leaves):
            x = leaves[t]
            if nb[t] >= 0 and not (leaf[nb[t]] and nb[t] < x):
                order[done] = x
                nb[done - start] = nb[t]
                at[done - start] = at[t]
                done += 1
        for t in range(n_leaves):
            leaf[leaves[t]] = False
        for t in range(done - start):
            x = order[start + t]
            alive[x] = False
            parent[x] = nb[t]
            length[x] = data[at[t]]
            deg[nb[t]] -= 1
            deg[x] = 0
        ends[n_rounds] = done
        n_rounds += 1
        cand = np.unique(nb[: done - start])
        n_leaves = 0
        for y in cand:
            if alive[y] and deg[y] == 1:
                leaves[n_leaves] = y
                n_leaves += 1
    root = np.arange(n)
    delta = np.zeros(n)
    for t in range(done - 1, -1, -1):  # parents were peeled in later rounds, or are core
        x = order[t]
        root[x] = root[parent[x]]
        delta[x] = delta[parent[x]] + length[x]
    return order[:done].copy(), ends[:n_rounds].copy(), parent, length, root, delta


@njit(cache=True, nogil=True)
def dominated_rows(order, parent, length, peeled, member_mask, m):
    """`distances.Pendants.dominated`: members counted up each pendant tree (children before
    parents in ``order``), then the rule applied from the core outwards."""
    count = member_mask.astype(np.int64)
    for x in order:
        count[parent[x]] += count[x]
    dom = np.zeros(member_mask.size, np.bool_)
    for t in range(order.size - 1, -1, -1):
        x = order[t]
        p = parent[x]
        dom[x] = (member_mask[p] and 2 * count[x] < m and length[x] > 0) or (dom[p] and peeled[p])
    return dom


class CsrArrays:
    """A CSR matrix's arrays in the dtypes the kernels are compiled for."""

    def __init__(self, csr: csr_matrix) -> None:
        self.indptr = np.ascontiguousarray(csr.indptr, dtype=np.int64)
        self.indices = np.ascontiguousarray(csr.indices, dtype=np.int32)
        self.data = np.ascontiguousarray(csr.data, dtype=np.float64)
        positive = self.data[self.data > 0.0]
        # Bucket width: the shortest edge (no node is scanned twice), unless that makes
        # too many empty buckets; any width gives the same distances.
        self.delta = max(float(positive.min()), float(positive.mean()) / 8.0) if len(
            positive) else 1.0
        self.max_len = float(self.data.max()) if len(self.data) else 0.0

    def rows(self, sources: np.ndarray) -> np.ndarray:
        """scipy's ``dijkstra(csr, directed=True, indices=sources)``, as (len(sources), n)."""
        src = np.ascontiguousarray(sources, dtype=np.int64).reshape(-1)
        return dijkstra_rows(self.indptr, self.indices, self.data, self.delta, self.max_len, src)


def warm_kernels() -> None:
    """Compile (or load from the cache) every kernel for the argument types the allocation
    passes (launch/kernel_cache.py runs this once per install)."""
    from numba import types as t

    f8, i8, i4 = t.float64, t.int64, t.int32
    euclidean_search.compile((f8[:, ::1], i8, f8, f8))
    peel_pendants.compile((i8[::1], i4[::1], f8[::1]))
    dominated_rows.compile((i8[::1], i8[::1], f8[::1], t.boolean[::1], t.boolean[::1], i8))
    candidate_cells.compile((i8[:, ::1], i8[::1], i8[:, ::1]))
    parent_sets_connected.compile((i8[::1], i4[::1], t.boolean[::1], i8[::1], i8[::1]))
