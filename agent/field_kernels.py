"""Compiled distance fields on the planning grid: a window's traversable cells as a graph,
and Dijkstra over it; and the small per-tick chores around the grid (cell centres, the GES
versions a grid change bumps). Numba, cached on disk; launch/kernel_cache.py warms it.

The field is scipy.sparse.csgraph's Dijkstra on the same graph, value for value and
predecessor for predecessor (tests/unit/agent/test_kernels.py compares them); its own module
so agent/kernels.py stays a readable size (numba's cache keys a kernel on its own file, so
each file holds its kernels and the helpers they call).
"""

from __future__ import annotations

import numpy as np
from numba import njit

NO_PRED = -9999
"""Predecessor of the source and of unreached nodes (scipy.sparse.csgraph's value)."""


@njit(cache=True, nogil=True)
def window_dijkstra(where, ids, offsets, weights, source, limit):
    """Single-source shortest paths over the traversable cells of a padded window.

    ``where``: padded flat index of each node (ascending); ``ids``: node of each padded cell
    (-1 where none); ``offsets``/``weights``: the 26 neighbour offsets in the padded layout and
    their lengths, in the order the sparse graph listed them. Same result as scipy's
    ``dijkstra(..., limit=limit, return_predecessors=True)`` on that graph: the same queue
    order (nearer first, among equal distances the higher node index first: scipy pops the
    largest (-distance, index) pair of a max-heap), so the same predecessors wherever shortest
    paths tie.

    The queue is one FIFO per distinct edge length, not a heap: the distances popped never
    decrease, so what enters a FIFO over edges of one length never decreases either, and the
    nearest entry is at one of the FIFOs' heads. All entries at that distance are taken at
    once (relaxing them queues only farther ones) and scanned by node index, descending.
    Stale entries (the node got nearer since) are skipped, as scipy skips them. Distances and
    the queue live on padded cells (a node's neighbour is one offset away, with no lookup of
    its node; cells that are no node hold -inf, which no relaxation beats), mapped back to
    nodes at the end.
    """
    n = where.size
    pd = np.full(ids.size, -np.inf)  # distance by padded cell; -inf: no node, never relaxed
    for a in range(n):
        pd[where[a]] = np.inf
    pp = np.empty(ids.size, np.int32)  # predecessor by padded cell
    m = offsets.size
    lengths = np.unique(weights)
    nq = lengths.size
    fifo = np.zeros(m, np.int64)  # the FIFO of each neighbour offset
    head = np.zeros(nq, np.int64)  # first each FIFO's size, then its head in qd / qi
    for j in range(m):
        for q in range(nq):
            if weights[j] == lengths[q]:
                fifo[j] = q
                head[q] += n  # a node enters FIFO q at most once per neighbour of its length
    qd = np.empty(1 + head.sum(), np.float64)
    qi = np.empty(1 + head.sum(), np.int32)  # padded cells
    start = 0
    for q in range(nq):
        start, head[q] = start + head[q], start
    tail = head.copy()
    group = np.empty(n, np.int32)
    pd[where[source]] = 0.0
    qd[tail[0]] = 0.0
    qi[tail[0]] = where[source]
    tail[0] += 1
    while True:
        d = np.inf
        for q in range(nq):
            if head[q] < tail[q] and qd[head[q]] < d:
                d = qd[head[q]]
        if d == np.inf:
            break
        g = 0
        for q in range(nq):
            h = head[q]
            while h < tail[q] and qd[h] == d:
                if pd[qi[h]] == d:  # else stale
                    group[g] = qi[h]
                    g += 1
                h += 1
            head[q] = h
        if g > 32:  # padded cells sort as their nodes do (``where`` ascends)
            group[:g] = np.sort(group[:g])[::-1]
        else:
            for a in range(1, g):  # insertion sort, descending
                u, k = group[a], a
                while k > 0 and group[k - 1] < u:
                    group[k] = group[k - 1]
                    k -= 1
                group[k] = u
        for a in range(g):
            v = group[a]
            for j in range(m):
                u = v + offsets[j]
                nxt = d + weights[j]
                if pd[u] > nxt and nxt <= limit:
                    pd[u] = nxt
                    pp[u] = v
                    q = fifo[j]
                    qd[tail[q]] = nxt
                    qi[tail[q]] = u
                    tail[q] += 1
    dist = np.empty(n, np.float64)
    pred = np.full(n, NO_PRED, np.int32)
    for a in range(n):
        dist[a] = pd[where[a]]
        if a != source and dist[a] < np.inf:
            pred[a] = ids[pp[where[a]]]
    return dist, pred


@njit(cache=True, nogil=True)
def window_nodes(trav, lo, hi, strides):
    """Nodes of the window ``[lo, hi)`` of the boolean grid ``trav``: its traversable cells in
    row-major order, as padded flat indices (``where``; the window padded by one cell), the
    node of each padded cell (``ids``, -1 where none) and the global flat cells (``cells``)."""
    sx, sy, sz = hi[0] - lo[0], hi[1] - lo[1], hi[2] - lo[2]
    py, pz = sy + 2, sz + 2
    ids = np.full((sx + 2) * py * pz, -1, np.int32)
    where = np.empty(sx * sy * sz, np.int64)
    cells = np.empty(sx * sy * sz, np.int64)
    n = 0
    for i in range(sx):
        for j in range(sy):
            row = trav[lo[0] + i, lo[1] + j]
            p = ((i + 1) * py + j + 1) * pz + 1  # the padded index of (i, j, 0)
            c = (lo[0] + i) * strides[0] + (lo[1] + j) * strides[1] + lo[2]
            for k in range(sz):
                if row[lo[2] + k]:
                    ids[p + k] = n
                    where[n] = p + k
                    cells[n] = c + k
                    n += 1
    return where[:n], ids, cells[:n]


@njit(cache=True, nogil=True)
def cell_centres(flat, sy, sz, size, origin, cell):
    """Centres (n, 3) of the planning cells ``flat`` (global flat indices) of a grid of
    ``size`` cells, ``(sy, sz)`` its last two dimensions: ``origin + (ijk + 0.5) * cell``, as
    numpy computed it; and whether every index was in the grid (else the centres are junk)."""
    out = np.empty((flat.size, 3), np.float64)
    ok = True
    for a in range(flat.size):
        q = flat[a]
        if q < 0 or q >= size:
            ok = False
            continue
        out[a, 0] = origin[0] + (q // (sy * sz) + 0.5) * cell
        out[a, 1] = origin[1] + (q // sz % sy + 0.5) * cell
        out[a, 2] = origin[2] + (q % sz + 0.5) * cell
    return out, ok


@njit(cache=True, nogil=True)
def snap_cell(point, origin, cell, trav, reach, radius, tries, vgrid, voxel, occupied):
    """``FreeSpace._snap``: of the traversable cells of ``trav`` within ``reach`` cells of the
    point's own on each axis, the nearest by centre (ties in row-major order), among the first
    ``tries`` of them within ``radius``, whose straight hop from ``point`` crosses no
    ``occupied`` voxel of ``vgrid`` (3-D; sampled as ``np.linspace`` samples, or no test within
    one cell); its global flat index, or -1. Centres and distances as numpy computed them."""
    sx, sy, sz = trav.shape
    base = np.empty(3, np.int64)
    for c in range(3):
        base[c] = int(np.floor((point[c] - origin[c]) / cell))
    w = 2 * reach + 1
    best_d = np.empty(tries, np.float64)  # the nearest so far, ascending, stable
    best_q = np.empty(tries, np.int64)
    n = 0
    for a in range(w * w * w):
        i, j, k = base[0] + a // (w * w) - reach, base[1] + a // w % w - reach, \
            base[2] + a % w - reach
        if not (0 <= i < sx and 0 <= j < sy and 0 <= k < sz) or not trav[i, j, k]:
            continue
        dx = origin[0] + (i + 0.5) * cell - point[0]
        dy = origin[1] + (j + 0.5) * cell - point[1]
        dz = origin[2] + (k + 0.5) * cell - point[2]
        d = np.sqrt(dx * dx + dy * dy + dz * dz)
        if n == tries and d >= best_d[n - 1]:
            continue
        m = min(n, tries - 1)
        while m > 0 and best_d[m - 1] > d:
            best_d[m], best_q[m] = best_d[m - 1], best_q[m - 1]
            m -= 1
        best_d[m], best_q[m] = d, (i * sy + j) * sz + k
        n = min(n + 1, tries)
    for r in range(n):
        if best_d[r] > radius + 1e-9:
            break
        q = best_q[r]
        centre = np.empty(3, np.float64)
        centre[0] = origin[0] + (q // (sy * sz) + 0.5) * cell
        centre[1] = origin[1] + (q // sz % sy + 0.5) * cell
        centre[2] = origin[2] + (q % sz + 0.5) * cell
        if best_d[r] <= cell or not _hop_blocked(point, centre, best_d[r], vgrid, origin,
                                                  voxel, occupied):
            return q
    return -1


@njit(cache=True, nogil=True)
def _hop_blocked(a, b, length, vgrid, origin, voxel, occupied):
    """Whether the segment a-b (``length`` long) has a sample in an ``occupied`` voxel: samples
    every half voxel or less, as ``np.linspace(a, b, n)`` places them (its special case for a
    zero step component included)."""
    nx, ny, nz = vgrid.shape
    n = max(2, int(np.ceil(length / (voxel / 2))) + 1)
    div = n - 1
    zero = False
    for c in range(3):
        zero = zero or (b[c] - a[c]) / div == 0
    for s in range(n):
        v = np.empty(3, np.int64)
        for c in range(3):
            delta = b[c] - a[c]
            if s == n - 1:
                p = b[c]
            elif zero:
                p = s / div * delta + a[c]
            else:
                p = s * (delta / div) + a[c]
            v[c] = int(np.floor((p - origin[c]) / voxel))
        if 0 <= v[0] < nx and 0 <= v[1] < ny and 0 <= v[2] < nz \
                and vgrid[v[0], v[1], v[2]] == occupied:
            return True
    return False


@njit(cache=True, nogil=True)
def ges_entry(trav, lo, hi, cells, dist, radius, centre, origin, cell):
    """The HF-edge rule's entry into a GES, on the block ``[lo, hi)`` of ``trav`` (the cells
    whose centre lies in it): of its traversable cells that are nodes of a field (``cells``,
    ascending; ``dist`` float32) within ``radius`` (float32, compared as numpy compares a
    float32 array with a float), the one minimising ``dist + |centre of the cell - centre|``
    (the first in row-major order among equals, as ``argmin``); (that cost, global flat cell),
    or (inf, -1) when none has a finite cost."""
    _, sy, sz = trav.shape
    best, best_q = np.inf, -1
    for i in range(lo[0], hi[0]):
        for j in range(lo[1], hi[1]):
            for k in range(lo[2], hi[2]):
                if not trav[i, j, k]:
                    continue
                q = (i * sy + j) * sz + k
                p = np.searchsorted(cells, q)
                if p >= cells.size or cells[p] != q or not dist[p] <= radius:
                    continue
                dx = origin[0] + (i + 0.5) * cell - centre[0]
                dy = origin[1] + (j + 0.5) * cell - centre[1]
                dz = origin[2] + (k + 0.5) * cell - centre[2]
                cost = np.float64(dist[p]) + np.sqrt(dx * dx + dy * dy + dz * dz)
                if cost < best:
                    best, best_q = cost, q
    return best, best_q


@njit(cache=True, nogil=True)
def bump_versions(opened, closed, cell_ges_x, cell_ges_y, cell_ges_z, cshape, ges_shape,
                  trav_version, link_version, mark):
    """``GraphUpdater._note_change`` on flat views: +1 to the traversability version of every
    GES holding a cell of ``opened`` or ``closed`` (global flat cells of a grid of shape
    ``cshape``; ``cell_ges_*``: the GES index of each cell row, per axis), and +1 to the link
    version of those GES and their neighbours (26, within the grid); each GES at most once.
    ``mark`` (one byte per GES, all zero: bit 1 hit, bit 2 near) is left all zero."""
    _, sy, sz = cshape
    gx, gy, gz = ges_shape
    hit = np.empty(opened.size + closed.size, np.int64)
    n_hit = 0
    for part in (opened, closed):
        for c in part:
            g = (cell_ges_x[c // (sy * sz)] * gy + cell_ges_y[c // sz % sy]) * gz \
                + cell_ges_z[c % sz]
            if not mark[g] & 1:
                mark[g] |= 1
                hit[n_hit] = g
                n_hit += 1
    near = np.empty(27 * n_hit, np.int64)
    n_near = 0
    for a in range(n_hit):
        g = hit[a]
        trav_version[g] += 1
        gi, gj, gk = g // (gy * gz), g // gz % gy, g % gz
        for i in range(max(gi - 1, 0), min(gi + 2, gx)):
            for j in range(max(gj - 1, 0), min(gj + 2, gy)):
                for k in range(max(gk - 1, 0), min(gk + 2, gz)):
                    h = (i * gy + j) * gz + k
                    if not mark[h] & 2:
                        mark[h] |= 2
                        near[n_near] = h
                        n_near += 1
    for a in range(n_near):
        link_version[near[a]] += 1
        mark[near[a]] = 0
    for a in range(n_hit):
        mark[hit[a]] = 0


def warm_kernels() -> None:
    """Compile (or load from the cache) the kernels for the argument types FreeSpace passes."""
    from numba import types as t

    f8, i8, i4, b1 = t.float64, t.int64, t.int32, t.boolean
    window_dijkstra.compile((i8[::1], i4[::1], i8[::1], f8[::1], i8, f8))
    window_nodes.compile((t.Array(b1, 3, "C"), i8[::1], i8[::1], i8[::1]))
    cell_centres.compile((i8[::1], i8, i8, i8, f8[::1], f8))
    snap_cell.compile((f8[::1], f8[::1], f8, t.Array(b1, 3, "C"), i8, f8, i8,
                       t.Array(t.uint8, 3, "C"), f8, i8))
    ges_entry.compile((t.Array(b1, 3, "C"), i8[::1], i8[::1], i8[::1], t.float32[::1],
                       t.float32, f8[::1], f8[::1], f8))
    bump_versions.compile((i8[::1], i8[::1], i8[::1], i8[::1], i8[::1], t.UniTuple(i8, 3),
                           t.UniTuple(i8, 3), i8[::1], i8[::1], t.uint8[::1]))
