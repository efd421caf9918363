"""The compiled exact medoid search on the 2-core, and the Dijkstra it runs (numba, cached).

A kernel and whatever it calls live in one file (numba's cache does not notice a change in
another file), so the shortest-path rows (`dijkstra_rows`, `graph_kernels.CsrArrays`) are
here with the search that computes rows in its loop: `core_pass`, the 2-core part of
`medoids.core_medoid` in one call.

Shortest-path rows give the values scipy's ``dijkstra`` gives, to the bit: with non-negative
lengths its final distances are the fixpoint of d(v) = min_u fl(d(u) + w(u, v)), d(source) = 0,
reached from above (fl: float64 addition, rounding is monotone), and that fixpoint is unique:
by induction along scipy's settling order, any other fixpoint is <= it, and every value a
label-correcting search holds is the rounded length of a walk, so >= it. Any search that
scans a node each time its distance drops until nothing drops agrees, whatever its order.
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def _one_source(indptr, indices, data, source, dist, delta, heads, slot, enode, enext):
    """Fill ``dist`` (all inf on entry) with the distances from ``source``.

    A bucket queue of width ``delta`` (delta-stepping): a node is (re)scanned whenever its
    distance drops, so nothing depends on the order inside a bucket, and the result is the
    fixpoint above, whatever ``delta`` is. The queue (`_queue`, left empty): per bucket a
    stack of entries (``heads``; ``enode`` / ``enext``: an entry's node and the next entry),
    circular over the buckets one edge spans. A node whose distance drops into another
    bucket gets a new entry there (``slot``: the bucket of its newest entry, -1 when it has
    none); the entry it leaves behind is stale and skipped when popped. Popped entries are
    reused, so a node holds at most one entry per bucket.
    """
    n_buckets = heads.size
    inv = 1.0 / delta
    dist[source] = 0.0
    enode[0] = source
    enext[0] = -1
    heads[0] = 0
    slot[source] = 0
    used = 1  # entries ever taken; then the popped ones are reused (a free list)
    free = -1
    live = 1
    k = 0  # the current bucket, counted from the source's
    b = 0  # and its place in the ring
    while live > 0:
        e = heads[b]
        while e >= 0:
            heads[b] = enext[e]
            v = enode[e]
            enext[e] = free
            free = e
            live -= 1
            if slot[v] == b:  # else stale: v has a newer entry in an earlier bucket
                slot[v] = -1
                d = dist[v]
                for j in range(indptr[v], indptr[v + 1]):
                    u = indices[j]
                    nd = d + data[j]
                    if nd < dist[u]:
                        dist[u] = nd
                        t = b + (np.int64(nd * inv) - k)
                        if t >= n_buckets:
                            t -= n_buckets
                        elif t < 0:
                            t += n_buckets
                        if slot[u] != t:
                            if free >= 0:
                                f = free
                                free = enext[f]
                            else:
                                f = used
                                used += 1
                            enode[f] = u
                            enext[f] = heads[t]
                            heads[t] = f
                            slot[u] = t
                            live += 1
            e = heads[b]
        k += 1
        b += 1
        if b == n_buckets:
            b = 0


@njit(cache=True, nogil=True)
def _queue(n, delta, max_len):
    """An empty bucket queue over ``n`` nodes for `_one_source`: bucket heads, per node the
    bucket of its newest entry (-1: none), and room for one entry per node and bucket."""
    n_buckets = int(max_len / delta) + 3
    cap = n * n_buckets + 1
    return (np.full(n_buckets, -1, np.int64), np.full(n, -1, np.int64),
            np.empty(cap, np.int64), np.empty(cap, np.int64))


@njit(cache=True, nogil=True)
def dijkstra_rows(indptr, indices, data, delta, max_len, sources):
    """Distances (len(sources), n) from each source over the CSR graph; inf: unreachable."""
    n = indptr.size - 1
    out = np.full((sources.size, n), np.inf)
    heads, slot, enode, enext = _queue(n, delta, max_len)
    for r in range(sources.size):
        _one_source(indptr, indices, data, sources[r], out[r], delta, heads, slot, enode, enext)
    return out


@njit(cache=True, nogil=True)
def _landmark_bounds(lt, a, order, w, const, at, alive, n_alive, bound, scratch):
    """Raise bound[i] to sum_j w[j] |lt[a, j] - lt[a, at[i]]| + const for the candidates
    ``alive[:n_alive]`` (landmark a; candidate i is target at[i]; ``order`` sorts lt[a]).

    With the targets' values in sorted order, a candidate's sum is q (2 W_below - W) + X -
    2 X_below from prefix sums of w and w x over the values below q, whose count is where the
    run of values equal to q starts in the sorted order (no search: q is a target's value).
    """
    xs, cw, cx, below = scratch
    vals = lt[a]
    m = vals.size
    start = 0
    for r in range(m):
        j = order[r]
        xs[r] = vals[j]
        cw[r + 1] = cw[r] + w[j]
        cx[r + 1] = cx[r] + w[j] * xs[r]
        if r > 0 and xs[r] != xs[r - 1]:
            start = r
        below[j] = start
    for t in range(n_alive):
        i = alive[t]
        x = vals[at[i]]
        lo = below[at[i]]
        s = x * (2.0 * cw[lo] - cw[m]) + cx[m] - 2.0 * cx[lo] + const
        if s > bound[i]:
            bound[i] = s


@njit(cache=True, nogil=True)
def _pair_bound(lt, n_land, w, const, ti, best):
    """sum_j w[j] max_a |lt[a, j] - lt[a, ti]| + const over the first ``n_land`` (>= 1)
    landmarks, for the candidate that is target ``ti``: the best landmark for every target
    (``best``: scratch, one per target)."""
    m = lt.shape[1]
    q = lt[0, ti]
    row = lt[0]
    for j in range(m):
        best[j] = abs(row[j] - q)
    for a in range(1, n_land):
        q = lt[a, ti]
        row = lt[a]
        for j in range(m):
            best[j] = max(best[j], abs(row[j] - q))  # elementwise: vectorizes
    total = 0.0
    for j in range(m):
        total += w[j] * best[j]
    return total + const


@njit(cache=True, nogil=True)
def _prune(alive, n_alive, bound, limit):
    """Keep in ``alive[:n_alive]`` the candidates whose bound is <= limit; their count."""
    kept = 0
    for t in range(n_alive):
        if bound[alive[t]] <= limit:
            alive[kept] = alive[t]
            kept += 1
    return kept


_EXTRA_LANDMARKS = 32  # exact rows a search also uses as landmarks (they lie among the best)


@njit(cache=True, nogil=True)
def _core_search(indptr, indices, data, delta, targets, w, const, cand, at, bound,
                 lt, n_given, best_sum, rtol, atol, store, slot, queue):
    """Best-first exact search of the smallest S(v) = sum_j w[j] d(v, targets[j]) + const.

    ``cand``: candidate nodes (CSR rows), each a target too (``targets[at[i]] == cand[i]``);
    ``bound``: a valid lower bound on each one's S (raised in place: on return it holds each
    exact S evaluated, or the bound that pruned it); ``lt[:n_given]``: landmark rows at the
    targets, all finite (``lt`` has room for `_EXTRA_LANDMARKS` more). Bounds grow cheapest
    first: one landmark for the whole sum, then the best landmark per target; the lowest
    bound is then evaluated exactly (a Dijkstra row, which becomes a landmark too), until
    every bound exceeds the best sum with the tie slack ``rtol`` / ``atol``. The rows are
    appended to the row cache ``store`` / ``slot`` (`_add_row`; ``queue``: `_queue`'s);
    returns the evaluated candidates' indices into ``cand`` and the store.
    """
    k, m = cand.size, targets.size
    cap = lt.shape[0]
    scratch = (np.empty(m), np.zeros(m + 1), np.zeros(m + 1), np.empty(m, np.int64))
    best = np.empty(m)
    alive = np.arange(k)
    n_alive = k
    used = np.zeros(k, np.int64)  # landmarks in each one's per-target bound
    done = np.empty(k, np.int64)
    n_done = 0
    applied = 0  # given landmarks applied so far (the first, then the rest once a sum is known)
    n_cols = n_given  # landmark columns: the given ones, then exact rows
    heads, qslot, enode, enext = queue
    while True:
        n_alive = _prune(alive, n_alive, bound, best_sum * (1.0 + rtol) + atol)
        if applied < n_given and (applied == 0 or best_sum < np.inf):
            _landmark_bounds(lt, applied, _value_order(lt[applied]), w, const, at, alive,
                             n_alive, bound, scratch)
            applied += 1
            continue
        i = place = -1  # the lowest bound and its place in ``alive``
        for t in range(n_alive):
            c = alive[t]
            if i < 0 or bound[c] < bound[i]:
                i, place = c, t
        if i < 0:
            break
        if best_sum < np.inf and applied == n_given and used[i] < n_cols:
            b = _pair_bound(lt, n_cols, w, const, at[i], best)
            if b > bound[i]:
                bound[i] = b
            used[i] = n_cols
            continue
        # exact: a Dijkstra row (the first one probes, so that the limit can prune)
        store, row = _add_row(store, slot, cand[i])
        _one_source(indptr, indices, data, cand[i], row, delta, heads, qslot, enode, enext)
        s = _weighted_sum(row, targets, w, const)
        bound[i] = s
        n_alive -= 1  # out of the candidates: no landmark bound may raise its exact sum
        for t in range(place, n_alive):
            alive[t] = alive[t + 1]
        done[n_done] = i
        n_done += 1
        best_sum = min(best_sum, s)
        if n_cols < cap and _finite_at(row, targets):
            for j in range(m):
                lt[n_cols, j] = row[targets[j]]
            n_alive = _prune(alive, n_alive, bound, best_sum * (1.0 + rtol) + atol)
            _landmark_bounds(lt, n_cols, _value_order(lt[n_cols]), w, const, at, alive, n_alive,
                             bound, scratch)
            n_cols += 1
    return done[:n_done], store


@njit(cache=True, nogil=True)
def _value_order(x):
    """An argsort of the finite ``x``, ties in any order (the bounds read only the sorted
    values): a counting sort into as many equal-width value buckets as entries (monotone in
    x, so the buckets come in value order), then an insertion sort, linear on the near-sorted
    result. Four times numba's np.argsort on landmark rows (many ties)."""
    m = x.size
    order = np.empty(m, np.int64)
    if m == 0:
        return order
    lo, hi = x.min(), x.max()
    span = hi - lo
    count = np.zeros(m + 1, np.int64)
    bucket = np.zeros(m, np.int64)
    if span > 0.0:
        for j in range(m):
            bucket[j] = min(np.int64((x[j] - lo) / span * m), m - 1)
    for j in range(m):
        count[bucket[j] + 1] += 1
    for t in range(m):
        count[t + 1] += count[t]
    for j in range(m):
        order[count[bucket[j]]] = j
        count[bucket[j]] += 1
    for r in range(1, m):
        j = order[r]
        s = r
        while s > 0 and x[order[s - 1]] > x[j]:
            order[s] = order[s - 1]
            s -= 1
        order[s] = j
    return order


@njit(cache=True, nogil=True)
def _weighted_sum(row, targets, w, const):
    """sum_j w[j] row[targets[j]] + const, in order (every core sum is summed so)."""
    s = 0.0
    for j in range(targets.size):
        s += w[j] * row[targets[j]]
    return s + const


@njit(cache=True, nogil=True)
def _finite_at(row, targets):
    for j in range(targets.size):
        if not row[targets[j]] < np.inf:
            return False
    return True


@njit(cache=True, nogil=True)
def _add_row(store, slot, v):
    """Room for node v's row, all inf, at the end of the row cache ``store`` = (rows, count)
    (`distances.CoreRows`: rows doubled when full), and v's ``slot``; the store and the row."""
    rows, count = store
    if count == rows.shape[0]:
        grown = np.empty((max(2 * count, 8), rows.shape[1]))
        grown[:count] = rows[:count]
        rows = grown
    slot[v] = count
    row = rows[count]
    row[:] = np.inf
    return (rows, count + 1), row


@njit(cache=True, nogil=True, inline="always")
def _dist_to(pts, u, y):
    return np.sqrt((pts[u, 0] - y[0]) ** 2 + (pts[u, 1] - y[1]) ** 2 + (pts[u, 2] - y[2]) ** 2)


@njit(cache=True, nogil=True)
def farthest_points(pts, seeds, want):
    """Up to ``want`` rows of ``pts`` picked farthest-first in space from ``seeds`` and the
    rows picked before them (fewer when every row coincides with a pick)."""
    k = pts.shape[0]
    near = np.full(k, np.inf)
    for s in range(seeds.shape[0]):
        for i in range(k):
            near[i] = min(near[i], _dist_to(pts, i, seeds[s]))
    out = np.empty(want, np.int64)
    n = 0
    while n < want:
        i = np.argmax(near)
        if near[i] <= 0.0:
            break
        out[n] = i
        n += 1
        for u in range(k):
            near[u] = min(near[u], _dist_to(pts, u, pts[i]))
    return out[:n].copy()


@njit(cache=True, nogil=True)
def core_pass(indptr, indices, data, delta, max_len, mat, used, slot, core_local, coords, roots,
              const, cand, bound, best_sum, chosen, current, n_land, rtol, atol):
    """The 2-core part of `medoids.core_medoid` in one compiled pass.

    S(v) = sum_j w[j] d(v, targets[j]) + const over the core nodes the members hang from
    (``roots``: each member's core-local root; w: members per root). ``cand``: the core
    members (rows, ascending), ``bound``: a valid lower bound on each one's S, ``best_sum``:
    the least S known (inf: none); ``mat[:used]`` / ``slot``: the cached core rows
    (`distances.CoreRows`). Candidates with a cached row are summed; if others are left
    within the tie slack, landmarks (``chosen``: the earlier ones still in the cluster, then
    up to ``n_land`` in all, farthest-first in space from them or from the start) bound them,
    those with a row by then are summed, and `_core_search` takes the rest. Every row
    computed is appended to the cache (``slot`` set in place).
    Returns (per candidate its exact S or the bound that pruned it; the summed candidates'
    indices; the landmarks picked, as rows; the cache's matrix, maybe a new one, and its
    row count).
    """
    n, k = indptr.size - 1, cand.size
    targets, w, pos = _targets(roots, n)
    local = core_local[cand]
    lower = bound.copy()
    summed = np.zeros(k, np.bool_)
    store = (mat, used)
    best_sum = _sum_known(mat, slot, local, np.arange(k), targets, w, const, lower, summed,
                          best_sum)
    live = np.flatnonzero(~summed & (lower <= best_sum * (1.0 + rtol) + atol))
    picks = np.empty(0, np.int64)
    if live.size:
        start = current if best_sum < np.inf else cand[live[np.argmin(lower[live])]]
        seeds = _gather(coords, chosen if chosen.size else np.full(1, start))
        want = max(min(n_land, k) - chosen.size, 0)
        picks = cand[farthest_points(_gather(coords, cand), seeds, want)]
        queue = _queue(n, delta, max_len)
        lt, n_given, store = _landmark_rows(indptr, indices, data, delta, store, slot,
                                            core_local[np.concatenate((chosen, picks))],
                                            targets, queue)
        best_sum = _sum_known(store[0], slot, local, live, targets, w, const, lower, summed,
                              best_sum)
        rest = live[~summed[live]]
        bound_rest = lower[rest]
        done, store = _core_search(indptr, indices, data, delta, targets, w, const,
                                   local[rest], pos[local[rest]], bound_rest, lt, n_given,
                                   best_sum, rtol, atol, store, slot, queue)
        lower[rest] = bound_rest
        summed[rest[done]] = True
    return lower, np.flatnonzero(summed), picks, store[0], store[1]


@njit(cache=True, nogil=True)
def _targets(roots, n):
    """The core nodes members hang from (ascending), the members on each, and per core node
    its place among them (-1: none)."""
    w_all = np.zeros(n)
    for r in roots:
        w_all[r] += 1.0
    targets = np.flatnonzero(w_all)
    pos = np.full(n, -1, np.int64)
    pos[targets] = np.arange(targets.size)
    return targets, w_all[targets], pos


@njit(cache=True, nogil=True)
def _gather(coords, rows):
    """coords[rows] as a new C array (``coords`` may be read-only)."""
    out = np.empty((rows.size, 3))
    for i in range(rows.size):
        for c in range(3):
            out[i, c] = coords[rows[i], c]
    return out


@njit(cache=True, nogil=True)
def _sum_known(mat, slot, local, idx, targets, w, const, lower, summed, best_sum):
    """Sum exactly the candidates ``idx`` whose row is cached; the new best sum."""
    for i in idx:
        if slot[local[i]] >= 0:
            s = _weighted_sum(mat[slot[local[i]]], targets, w, const)
            lower[i] = s
            summed[i] = True
            best_sum = min(best_sum, s)
    return best_sum


@njit(cache=True, nogil=True)
def _landmark_rows(indptr, indices, data, delta, store, slot, land, targets, queue):
    """The landmarks' (core-local ``land``) values at the targets, those finite there, in
    order, with room for `_EXTRA_LANDMARKS` more; their count; the row cache ``store`` with
    the rows (Dijkstra) of the landmarks that had none."""
    lt = np.empty((land.size + _EXTRA_LANDMARKS, targets.size))
    heads, qslot, enode, enext = queue
    n_given = 0
    for v in land:
        if slot[v] >= 0:
            row = store[0][slot[v]]
        else:
            store, row = _add_row(store, slot, v)
            _one_source(indptr, indices, data, v, row, delta, heads, qslot, enode, enext)
        if _finite_at(row, targets):
            for j in range(targets.size):
                lt[n_given, j] = row[targets[j]]
            n_given += 1
    return lt, n_given, store


def warm_kernels() -> None:
    """Compile (or load from the cache) every kernel for the argument types the allocation
    passes (launch/kernel_cache.py runs this once per install)."""
    from numba import types as t

    f8, i8, i4 = t.float64, t.int64, t.int32
    dijkstra_rows.compile((i8[::1], i4[::1], f8[::1], f8, f8, i8[::1]))
    coords = t.Array(f8, 2, "C", readonly=True)  # `ExplorationGraph.coords` is read-only
    core_pass.compile((i8[::1], i4[::1], f8[::1], f8, f8, f8[:, ::1], i8, i8[::1], i8[::1],
                       coords, i8[::1], f8, i8[::1], f8[::1], f8, i8[::1], i8, i8, f8, f8))
