"""Compiled hot loops of the mapping core (numba, cached on disk so a run does not compile).

Each kernel computes exactly what the numpy code it replaced computed, operation for operation
in the same floating-point order (no fastmath), so results are bit-identical; the tests keep
the numpy versions as oracles (tests/unit/agent/kernel_oracles.py).
"""

from __future__ import annotations

import numpy as np
from numba import njit


@njit(cache=True, nogil=True)
def traverse(p0, p1, shape, grid, below):
    """Flat indices of the in-box voxels crossed by segments p0 -> p1[i] (voxel units), with
    repeats: the origin voxel, then per axis every boundary crossing of every ray (the voxel it
    enters: exact on the crossing axis, the floor of the crossing point on the two others);
    only those whose state in ``grid`` (flat) is below ``below`` (above every state: all)."""
    m = p1.shape[0]
    v0 = np.floor(p0).astype(np.int64)
    strides = (shape[1] * shape[2], shape[2], 1)
    counts = np.empty((m, 3), np.int64)
    total = 1
    for r in range(m):
        for a in range(3):
            c = abs(int(np.floor(p1[r, a])) - v0[a])
            counts[r, a] = c
            total += c
    out = np.empty(total, np.int64)
    n = 0
    if 0 <= v0[0] < shape[0] and 0 <= v0[1] < shape[1] and 0 <= v0[2] < shape[2]:
        out[0] = v0[0] * strides[0] + v0[1] * strides[1] + v0[2]
        n = 1 if grid[out[0]] < below else 0
    for a in range(3):
        for r in range(m):
            da = p1[r, a] - p0[a]
            neg = da < 0
            for k in range(1, counts[r, a] + 1):
                entered = v0[a] - k if neg else v0[a] + k
                if not 0 <= entered < shape[a]:
                    continue
                t = ((entered + neg) - p0[a]) / da
                flat = entered * strides[a]
                inside = True
                for b in range(3):
                    if b == a:
                        continue
                    ib = int(np.floor(p0[b] + t * (p1[r, b] - p0[b])))
                    if not 0 <= ib < shape[b]:
                        inside = False
                        break
                    flat += ib * strides[b]
                if inside and grid[flat] < below:
                    out[n] = flat
                    n += 1
    return out[:n]


@njit(cache=True, nogil=True)
def hit_voxels(ends, hits, o, origin, voxel, nudge, shape):
    """Flat indices of the in-box voxels holding the hit ends (rows of ``ends`` where ``hits``),
    each moved ``nudge`` m on along its ray from ``o``: ``e + d / max(|d|, 1e-12) * nudge``,
    then ``floor((p - origin) / voxel)``, as numpy computed them."""
    out = np.empty(ends.shape[0], np.int64)
    v = np.empty(3, np.int64)
    n = 0
    for r in range(ends.shape[0]):
        if not hits[r]:
            continue
        d0, d1, d2 = ends[r, 0] - o[0], ends[r, 1] - o[1], ends[r, 2] - o[2]
        norm = max(np.sqrt(d0 * d0 + d1 * d1 + d2 * d2), 1e-12)
        v[0] = int(np.floor((ends[r, 0] + d0 / norm * nudge - origin[0]) / voxel))
        v[1] = int(np.floor((ends[r, 1] + d1 / norm * nudge - origin[1]) / voxel))
        v[2] = int(np.floor((ends[r, 2] + d2 / norm * nudge - origin[2]) / voxel))
        if 0 <= v[0] < shape[0] and 0 <= v[1] < shape[1] and 0 <= v[2] < shape[2]:
            out[n] = (v[0] * shape[1] + v[1]) * shape[2] + v[2]
            n += 1
    return out[:n]


@njit(cache=True, nogil=True)
def segments_clear(a, bs, step, origin, cell, trav):
    """Per segment a -> bs[i]: every sample (``ceil(length / step)`` steps, at least one) has
    its 8 surrounding cells in the grid and traversable. The length is numpy's ``norm`` of
    ``bs[i] - a`` (squares summed left to right)."""
    shape = trav.shape
    out = np.ones(bs.shape[0], np.bool_)
    q = np.empty(3, np.int64)
    seg = np.empty(3, np.float64)
    for s in range(bs.shape[0]):
        for c in range(3):
            seg[c] = bs[s, c] - a[c]
        length = np.sqrt(seg[0] * seg[0] + seg[1] * seg[1] + seg[2] * seg[2])
        n = max(int(np.ceil(length / step)), 1) + 1
        for j in range(n):
            frac = j / (n - 1)
            for c in range(3):
                q[c] = int(np.floor((a[c] + seg[c] * frac - origin[c]) / cell - 0.5))
            if not _cube_clear(trav, shape, q[0], q[1], q[2]):
                out[s] = False
                break
    return out


@njit(cache=True, nogil=True, inline="always")
def _cube_clear(trav, shape, i, j, k):
    """The 2x2x2 cells from (i, j, k) up are all in the grid and traversable."""
    if i < 0 or j < 0 or k < 0 or i + 1 >= shape[0] or j + 1 >= shape[1] or k + 1 >= shape[2]:
        return False
    for di in range(2):
        for dj in range(2):
            for dk in range(2):
                if not trav[i + di, j + dj, k + dk]:
                    return False
    return True


@njit(cache=True, nogil=True)
def lines_free(eyes, point, grid, free):
    """Per row of ``eyes`` (voxel units, like ``point``): whether every voxel the segment
    eye -> point crosses, the point's own excepted, holds ``free`` in ``grid`` (3-D). An exact
    voxel walk (Amanatides-Woo): a segment cannot slip between two voxels that touch at an
    edge, as samples along it can."""
    shape = grid.shape
    end = np.floor(point).astype(np.int64)
    out = np.zeros(eyes.shape[0], np.bool_)
    v = np.empty(3, np.int64)
    step = np.empty(3, np.int64)
    left = np.empty(3, np.int64)
    t_next = np.empty(3, np.float64)
    t_delta = np.empty(3, np.float64)
    for r in range(eyes.shape[0]):
        for a in range(3):
            v[a] = int(np.floor(eyes[r, a]))
            d = point[a] - eyes[r, a]
            left[a] = abs(end[a] - v[a])
            step[a] = 1 if d > 0 else -1
            if d != 0.0:
                edge = v[a] + 1 if d > 0 else v[a]
                t_next[a] = (edge - eyes[r, a]) / d
                t_delta[a] = 1.0 / abs(d)
            else:
                t_next[a] = np.inf
                t_delta[a] = np.inf
        ok = True
        for _ in range(left[0] + left[1] + left[2]):
            if not (0 <= v[0] < shape[0] and 0 <= v[1] < shape[1] and 0 <= v[2] < shape[2]) \
                    or grid[v[0], v[1], v[2]] != free:
                ok = False
                break
            a = -1
            for b in range(3):
                if left[b] > 0 and (a < 0 or t_next[b] < t_next[a]):
                    a = b
            v[a] += step[a]
            t_next[a] += t_delta[a]
            left[a] -= 1
        out[r] = ok
    return out


@njit(cache=True, nogil=True)
def frontier_cells(grid, lo, hi, unknown, free):
    """Voxels of the box ``[lo, hi)`` of ``grid`` that are ``unknown`` with a ``free`` face
    neighbour in the grid, as indices relative to ``lo`` in row-major order: (3, m), what
    ``np.nonzero`` of a face dilation of the free voxels, masked by unknown, gave (its
    transpose is ``np.argwhere``'s column-major (m, 3), whose layout later sums follow)."""
    nx, ny, nz = grid.shape
    out = np.empty((3, (hi[0] - lo[0]) * (hi[1] - lo[1]) * (hi[2] - lo[2])), np.int64)
    n = 0
    for i in range(lo[0], hi[0]):
        for j in range(lo[1], hi[1]):
            for k in range(lo[2], hi[2]):
                if grid[i, j, k] != unknown:
                    continue
                if ((i > 0 and grid[i - 1, j, k] == free)
                        or (i + 1 < nx and grid[i + 1, j, k] == free)
                        or (j > 0 and grid[i, j - 1, k] == free)
                        or (j + 1 < ny and grid[i, j + 1, k] == free)
                        or (k > 0 and grid[i, j, k - 1] == free)
                        or (k + 1 < nz and grid[i, j, k + 1] == free)):
                    out[0, n] = i - lo[0]
                    out[1, n] = j - lo[1]
                    out[2, n] = k - lo[2]
                    n += 1
    return out[:, :n].copy()


@njit(cache=True, nogil=True, inline="always")
def _cell_counts(vgrid, nx, ny, nz, cv, ci, cj, ck):
    """FREE and OCCUPIED voxels of planning cell (ci, cj, ck) of the flat voxel grid (voxels
    outside the box count as unknown)."""
    free = occ = 0
    for i in range(ci * cv, min(ci * cv + cv, nx)):
        for j in range(cj * cv, min(cj * cv + cv, ny)):
            base = (i * ny + j) * nz
            for k in range(ck * cv, min(ck * cv + cv, nz)):
                state = vgrid[base + k]
                free += state == 1
                occ += state == 2
    return free, occ


@njit(cache=True, nogil=True)
def _sorted(a):
    """``np.sort`` of non-negative int64 ``a`` (a new array): LSD radix, 11-bit digits, several
    times faster than numba's quicksort on the few thousand voxel keys of a scan."""
    if a.size < 64:
        return np.sort(a)
    out, tmp = a.copy(), np.empty(a.size, np.int64)
    count = np.empty(2049, np.int64)
    top, shift = a.max(), 0
    while (top >> shift) > 0:
        count[:] = 0
        for x in out:
            count[((x >> shift) & 2047) + 1] += 1
        for b in range(2048):
            count[b + 1] += count[b]
        for x in out:
            d = (x >> shift) & 2047
            tmp[count[d]] = x
            count[d] += 1
        out, tmp = tmp, out
        shift += 11
    return out


@njit(cache=True, nogil=True)
def grid_update(voxels, vshape, cv, min_free, vgrid, n_free, n_occ, cshape, reach, bad_p,
                kernel_p, inner_p, mark, trav):
    """``FreeSpace.update`` on flat views of its arrays: recount the planning cells holding the
    changed ``voxels``, move the non-clear counts ``bad_p`` (padded layout) of the kernel
    neighbourhoods of cells that became clear or non-clear, and set ``trav`` where a count's
    zero-ness flipped in an inner cell. Returns (opened, closed, touched): the global cells that
    became traversable and not, ascending, and whether any cell's clearness changed. ``mark``
    (one byte per padded cell, all zero) is left all zero."""
    nx, ny, nz = vshape
    _, cy, cz = cshape
    py, pz = cy + 2 * reach, cz + 2 * reach
    cells = np.empty(voxels.size, np.int64)
    for i in range(voxels.size):
        v = voxels[i]
        ix, rest = v // (ny * nz), v % (ny * nz)
        cells[i] = ((ix // cv) * cy + (rest // nz) // cv) * cz + (rest % nz) // cv
    cells = _sorted(cells)
    n_cells = 0
    for c in cells:  # np.unique's values
        if n_cells == 0 or cells[n_cells - 1] != c:
            cells[n_cells] = c
            n_cells += 1
    cells = cells[:n_cells]
    changed = np.empty(cells.size, np.int64)  # padded index of cells whose clearness changed
    now_clear = np.empty(cells.size, np.bool_)
    n_changed = 0
    for c in cells:
        was = n_free[c] >= min_free and n_occ[c] == 0
        ci, cj, ck = c // (cy * cz), (c // cz) % cy, c % cz
        free, occ = _cell_counts(vgrid, nx, ny, nz, cv, ci, cj, ck)
        n_free[c] = free
        n_occ[c] = occ
        now = free >= min_free and occ == 0
        if now != was:
            changed[n_changed] = ((ci + reach) * py + cj + reach) * pz + ck + reach
            now_clear[n_changed] = now
            n_changed += 1
    if n_changed == 0:
        empty = np.zeros(0, np.int64)
        return empty, empty, False
    # a count's zero-ness only changes where it steps to or from zero: those targets are noted
    # at their first such step with the zero-ness they had until then ("mark" 1: zero, 2: not)
    targets = np.empty(n_changed * kernel_p.size, np.int64)
    n_t = 0
    for a in range(n_changed):
        step = -1 if now_clear[a] else 1
        for o in kernel_p:
            t = changed[a] + o
            before = bad_p[t]
            bad_p[t] = before + step
            if (before == 0 or before + step == 0) and mark[t] == 0:
                mark[t] = 1 if before == 0 else 2
                targets[n_t] = t
                n_t += 1
    flips = np.empty(n_t, np.int64)
    opens = np.empty(n_t, np.bool_)
    n_flips = 0
    for a in range(n_t):
        t = targets[a]
        was_zero = mark[t] == 1
        mark[t] = 0
        zero = bad_p[t] == 0
        if zero == was_zero or not inner_p[t]:
            continue
        i, j, k = t // (py * pz) - reach, (t // pz) % py - reach, t % pz - reach
        flips[n_flips] = (i * cy + j) * cz + k
        opens[n_flips] = zero
        n_flips += 1
    flips, opens = flips[:n_flips], opens[:n_flips]
    trav[flips] = opens
    return np.sort(flips[opens]), np.sort(flips[~opens]), True


@njit(cache=True, nogil=True)
def frontier_update(changed, old, grid, shape, vpg, ges_shape, is_frontier, n_frontier):
    """Keep ``is_frontier`` (per flat voxel: UNKNOWN with a FREE face neighbour in the grid)
    and its count per GES, ``n_frontier``, after the flat voxels ``changed`` went from the
    states ``old`` to theirs in ``grid`` (flat; states only grow). A changed voxel is no longer
    unknown; an unknown face neighbour of one that turned FREE is a frontier voxel now; one
    beside a FREE voxel that turned OCCUPIED is tested again."""
    nx, ny, nz = shape
    _, gy, gz = ges_shape
    sx, sy = ny * nz, nz
    for a in range(changed.size):
        v = changed[a]
        i, j, k = v // sx, (v // sy) % ny, v % nz
        if is_frontier[v]:
            is_frontier[v] = False
            n_frontier[((i // vpg) * gy + j // vpg) * gz + k // vpg] -= 1
        now_free = grid[v] == 1
        if not now_free and old[a] != 1:
            continue  # unknown -> occupied: no neighbour gained or lost a FREE neighbour
        for b in range(6):
            ci, cj, ck = i, j, k
            if b == 0:
                ci -= 1
            elif b == 1:
                ci += 1
            elif b == 2:
                cj -= 1
            elif b == 3:
                cj += 1
            elif b == 4:
                ck -= 1
            else:
                ck += 1
            if not (0 <= ci < nx and 0 <= cj < ny and 0 <= ck < nz):
                continue
            c = ci * sx + cj * sy + ck
            if grid[c] != 0:
                continue
            now = now_free or (
                (ci > 0 and grid[c - sx] == 1) or (ci + 1 < nx and grid[c + sx] == 1)
                or (cj > 0 and grid[c - sy] == 1) or (cj + 1 < ny and grid[c + sy] == 1)
                or (ck > 0 and grid[c - 1] == 1) or (ck + 1 < nz and grid[c + 1] == 1))
            if now != is_frontier[c]:
                is_frontier[c] = now
                n_frontier[((ci // vpg) * gy + cj // vpg) * gz + ck // vpg] += 1 if now else -1


@njit(cache=True, nogil=True)
def commit_states(flat, obs, grid, shape, vpg, ges_shape, is_frontier, n_frontier, n_free,
                  n_occ):
    """``VoxelMap._commit``'s voxel part on flat arrays: of the candidate (voxel, state) pairs
    those above the voxel's state now, the highest per voxel, written to ``grid``; the GES
    counters (free, occupied, frontier voxels) follow. Returns the changed voxels (ascending),
    their states and the GES holding them (ascending)."""
    key = np.empty(flat.size, np.int64)
    n = 0
    for a in range(flat.size):
        if obs[a] > grid[flat[a]]:
            key[n] = flat[a] * 4 + obs[a]
            n += 1
    key = _sorted(key[:n])
    idx = np.empty(n, np.int64)
    st = np.empty(n, np.uint8)
    m = 0
    for a in range(n):
        if a + 1 < n and key[a + 1] >> 2 == key[a] >> 2:
            continue  # the last of a voxel's keys holds its highest state
        idx[m] = key[a] >> 2
        st[m] = key[a] & 3
        m += 1
    idx, st = idx[:m], st[:m]
    old = np.empty(m, np.uint8)
    nx, ny, nz = shape
    _, gy, gz = ges_shape
    hit = np.zeros(n_free.size, np.bool_)
    for a in range(m):
        v = idx[a]
        old[a] = grid[v]
        grid[v] = st[a]
        g = (((v // (ny * nz)) // vpg) * gy + ((v // nz) % ny) // vpg) * gz + (v % nz) // vpg
        if st[a] == 1:
            n_free[g] += 1
        elif st[a] == 2:
            n_occ[g] += 1
        if old[a] == 1:
            n_free[g] -= 1
        hit[g] = True
    frontier_update(idx, old, grid, shape, vpg, ges_shape, is_frontier, n_frontier)
    return idx, st, np.flatnonzero(hit)


@njit(cache=True, nogil=True)
def grid_rebuild(vgrid, vshape, cv, min_free, n_free, n_occ, cshape, reach, bad_p, kernel_p,
                 inner_p, trav):
    """``FreeSpace.rebuild`` on flat views of its arrays: every cell's FREE / OCCUPIED voxel
    counts (voxels outside the box count as unknown), then per padded cell the non-clear cells
    within the kernel (``bad_p``, the padding never non-clear), then ``trav``."""
    nx, ny, nz = vshape
    cx, cy, cz = cshape
    py, pz = cy + 2 * reach, cz + 2 * reach
    bad_p[:] = 0
    for ci in range(cx):
        for cj in range(cy):
            for ck in range(cz):
                free, occ = _cell_counts(vgrid, nx, ny, nz, cv, ci, cj, ck)
                c = (ci * cy + cj) * cz + ck
                n_free[c] = free
                n_occ[c] = occ
                if not (free >= min_free and occ == 0):
                    p = ((ci + reach) * py + cj + reach) * pz + ck + reach
                    for o in kernel_p:
                        bad_p[p + o] += 1
    for ci in range(cx):
        for cj in range(cy):
            for ck in range(cz):
                p = ((ci + reach) * py + cj + reach) * pz + ck + reach
                trav[(ci * cy + cj) * cz + ck] = bad_p[p] == 0 and inner_p[p]


@njit(cache=True, nogil=True)
def varint_encode(values):
    """LEB128 of non-negative int64 values, concatenated (a voxel delta's index gaps)."""
    total = 0
    for v in values:
        total += 1
        while v >= 0x80:
            v >>= 7
            total += 1
    out = np.empty(total, np.uint8)
    n = 0
    for v in values:
        while v >= 0x80:
            out[n] = (v & 0x7F) | 0x80
            v >>= 7
            n += 1
        out[n] = v
        n += 1
    return out


VARINT_OK, VARINT_TRUNCATED, VARINT_COUNT, VARINT_LONG = 0, 1, 2, 3
"""varint_decode's verdicts, in the order the checks apply."""


@njit(cache=True, nogil=True)
def varint_decode(buf, count):
    """Inverse of ``varint_encode`` for ``count`` values: (values, verdict); the values are
    only meaningful when the verdict is VARINT_OK. A value may take at most 9 bytes. The
    output is allocated only once ``count`` matches the stream (an untrusted header's count
    must not size an allocation)."""
    none = np.zeros(0, np.int64)
    if buf.size == 0 or buf[buf.size - 1] >= 0x80:
        return none, VARINT_TRUNCATED
    ends, longest, run = 0, 0, 0
    for b in buf:
        run += 1
        if b < 0x80:
            ends += 1
            longest = max(longest, run)
            run = 0
    if ends != count:
        return none, VARINT_COUNT
    if longest > 9:
        return none, VARINT_LONG
    out = np.zeros(count, np.int64)
    i, shift, acc = 0, 0, 0
    for b in buf:
        acc |= np.int64(b & 0x7F) << shift
        shift += 7
        if b < 0x80:
            out[i] = acc
            i, shift, acc = i + 1, 0, 0
    return out, VARINT_OK


def warm_kernels() -> None:
    """Compile (or load from the cache) every kernel for the argument types the mapping core
    passes (launch/kernel_cache.py runs this once per install)."""
    from numba import types as t

    f8, i8, b1 = t.float64, t.int64, t.boolean
    grid = t.Array(b1, 3, "C")
    traverse.compile((f8[::1], f8[:, ::1], t.UniTuple(i8, 3), t.uint8[::1], i8))
    hit_voxels.compile((f8[:, ::1], b1[::1], f8[::1], f8[::1], f8, f8, t.UniTuple(i8, 3)))
    segments_clear.compile((f8[::1], f8[:, ::1], f8, f8[::1], f8, grid))
    frontier_cells.compile((t.Array(t.uint8, 3, "C"), i8[::1], i8[::1], i8, i8))
    lines_free.compile((f8[:, ::1], f8[::1], t.Array(t.uint8, 3, "C"), i8))
    u1, u2 = t.uint8[::1], t.uint16[::1]
    frontier_update.compile((i8[::1], u1, u1, t.UniTuple(i8, 3), i8, t.UniTuple(i8, 3), b1[::1],
                             i8[::1]))
    commit_states.compile((i8[::1], u1, u1, t.UniTuple(i8, 3), i8, t.UniTuple(i8, 3), b1[::1],
                           i8[::1], i8[::1], i8[::1]))
    grid_rebuild.compile((u1, t.UniTuple(i8, 3), i8, i8, u1, u1, t.UniTuple(i8, 3), i8, u2,
                          i8[::1], b1[::1], b1[::1]))
    grid_update.compile((i8[::1], t.UniTuple(i8, 3), i8, i8, u1, u1, u1, t.UniTuple(i8, 3), i8,
                         u2, i8[::1], b1[::1], u1, b1[::1]))
    varint_encode.compile((i8[::1],))
    varint_decode.compile((t.Array(t.uint8, 1, "C", readonly=True), i8))  # np.frombuffer
