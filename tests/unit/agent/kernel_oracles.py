"""The mapping kernels as they were before they were made fast: plain numpy, kept as oracles.

Each reproduces, on arrays of its own, what the running code once did step by step; the tests
feed both the same map changes and require bit-identical results.
"""

from __future__ import annotations

import itertools

import numpy as np
from scipy.sparse import csr_matrix
from scipy.sparse.csgraph import dijkstra

from agent.freespace import _OFFSET_LEN, _OFFSETS, DistanceField, FreeChange, FreeSpace
from agent.mapping import FREE, OCCUPIED, UNKNOWN, ScanDelta, VoxelMap
from agent.update import GraphUpdater


class ReferenceGrid:
    """``FreeSpace.update`` as it was: ``np.unique`` over every touched cell, the kernel spread
    with a bounds test per entry, traversability re-read over all touched cells."""

    def __init__(self, fs: FreeSpace) -> None:
        self.fs = fs
        self.n_free = fs.n_free.copy()
        self.n_occ = fs.n_occ.copy()
        self.bad_near = np.ascontiguousarray(fs.bad_near).copy()
        self.trav = fs.trav.copy()

    def _clear(self, cells: np.ndarray) -> np.ndarray:
        return (self.n_free.reshape(-1)[cells] >= self.fs.min_free) & (
            self.n_occ.reshape(-1)[cells] == 0)

    def _trav_of(self, cells: np.ndarray) -> np.ndarray:
        return (self.bad_near.reshape(-1)[cells] == 0) & self.fs.inner.reshape(-1)[cells]

    def _spread(self, cells: np.ndarray, step: int) -> np.ndarray:
        fs = self.fs
        if cells.size == 0:
            return np.zeros(0, np.int64)
        ijk = np.stack(np.unravel_index(cells, fs.shape), axis=1)
        around = (ijk[:, None, :] + fs.kernel[None, :, :]).reshape(-1, 3)
        ok = np.all((around >= 0) & (around < fs.shape_arr), axis=1)
        flat = fs.flat_of(around[ok])
        counts = self.bad_near.reshape(-1)
        if step > 0:
            np.add.at(counts, flat, np.uint16(step))
        else:
            np.subtract.at(counts, flat, np.uint16(-step))
        return flat

    def _recount(self, cells: np.ndarray) -> None:
        fs, vm = self.fs, self.fs.vmap
        ijk = np.stack(np.unravel_index(cells, fs.shape), axis=1) * fs.cv
        vox = ijk[:, None, :] + fs._cell_voxels[None, :, :]
        ok = np.all(vox < np.asarray(vm.shape), axis=2)
        vstr = np.array([vm.shape[1] * vm.shape[2], vm.shape[2], 1], np.int64)
        flat = np.where(ok, np.where(ok[..., None], vox, 0) @ vstr, 0)
        states = np.where(ok, vm.grid.reshape(-1)[flat], 0)
        self.n_free.reshape(-1)[cells] = (states == FREE).sum(axis=1)
        self.n_occ.reshape(-1)[cells] = (states == OCCUPIED).sum(axis=1)

    def update(self, delta: ScanDelta) -> FreeChange:
        fs = self.fs
        if len(delta) == 0:
            return FreeChange(np.zeros(0, np.int64), np.zeros(0, np.int64))
        vijk = np.stack(np.unravel_index(delta.indices, fs.vmap.shape), axis=1)
        cells = np.unique(fs.flat_of(vijk // fs.cv))
        was_clear = self._clear(cells)
        self._recount(cells)
        now_clear = self._clear(cells)
        spread = np.concatenate([self._spread(cells[now_clear & ~was_clear], -1),
                                 self._spread(cells[was_clear & ~now_clear], +1)])
        touched = np.unique(np.concatenate([cells, spread]))
        flat_trav = self.trav.reshape(-1)
        before = flat_trav[touched]
        after = self._trav_of(touched)
        flat_trav[touched] = after
        return FreeChange(touched[after & ~before], touched[before & ~after])


def reference_sealed(vm: VoxelMap, g: int) -> bool:
    """``VoxelMap._sealed`` as it was: the whole block and its shell scanned on every call."""
    sl = vm.ges_voxel_slices(tuple(int(a) for a in np.unravel_index(g, vm.ges_shape)))
    lo = np.array([s.start for s in sl])
    hi = np.array([s.stop for s in sl])
    unknown = vm.grid[sl] == UNKNOWN
    if not unknown.any():
        return False
    plo = np.maximum(lo - 1, 0)
    phi = np.minimum(hi + 1, vm.shape)
    free = np.zeros(tuple(hi - lo + 2), bool)
    off = plo - (lo - 1)
    block = vm.grid[plo[0] : phi[0], plo[1] : phi[1], plo[2] : phi[2]] == FREE
    free[off[0] : off[0] + block.shape[0], off[1] : off[1] + block.shape[1],
         off[2] : off[2] + block.shape[2]] = block
    near_free = (free[:-2, 1:-1, 1:-1] | free[2:, 1:-1, 1:-1] | free[1:-1, :-2, 1:-1]
                 | free[1:-1, 2:, 1:-1] | free[1:-1, 1:-1, :-2] | free[1:-1, 1:-1, 2:])
    return not bool(np.any(unknown & near_free))


def window_graph(fs: FreeSpace, lo: np.ndarray, hi: np.ndarray) -> tuple[np.ndarray, csr_matrix]:
    """The sparse graph ``FreeSpace`` once built per window: traversable cells of [lo, hi) in
    node order, 26 slots per row, a missing neighbour as a self-loop (which never relaxes)."""
    sub = fs.trav[lo[0] : hi[0], lo[1] : hi[1], lo[2] : hi[2]]
    pad = np.pad(sub, 1)
    where = np.flatnonzero(pad)
    n = where.size
    ids = np.full(pad.size, -1, np.int32)
    node = np.arange(n, dtype=np.int32)
    ids[where] = node
    pstr = np.array([pad.shape[1] * pad.shape[2], pad.shape[2], 1], np.int64)
    nbr = np.take(ids, where[:, None] + (_OFFSETS @ pstr)[None, :])
    nbr = np.where(nbr < 0, node[:, None], nbr)
    weights = np.tile(_OFFSET_LEN * fs.cell, n)
    graph = csr_matrix((weights, nbr.reshape(-1), np.arange(0, 26 * n + 1, 26)), shape=(n, n))
    wijk = np.stack(np.unravel_index(where, pad.shape), axis=1) - 1 + lo
    return fs.flat_of(wijk), graph


def window_field(fs: FreeSpace, source_cell: int, lo: np.ndarray, hi: np.ndarray,
                 limit: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    """(cells, dist, pred) of scipy's dijkstra on that graph from ``source_cell``."""
    cells, graph = window_graph(fs, lo, hi)
    src = int(np.searchsorted(cells, source_cell))
    dist, pred = dijkstra(graph, directed=True, indices=src, return_predecessors=True,
                          limit=limit)
    return cells, dist, pred


def reference_traverse(p0: np.ndarray, p1: np.ndarray, shape: tuple[int, int, int]) -> np.ndarray:
    """``agent.mapping._traverse`` as it was: one numpy pass per axis over all rays."""
    d = p1 - p0
    v0 = np.floor(p0).astype(np.int64)
    counts = np.abs(np.floor(p1).astype(np.int64) - v0)
    strides = (shape[1] * shape[2], shape[2], 1)
    out = []
    if all(0 <= v0[a] < shape[a] for a in range(3)):
        out.append(np.array([int(np.dot(v0, strides))], np.int64))
    for a in range(3):
        c = counts[:, a]
        total = int(c.sum())
        if total == 0:
            continue
        first = np.repeat(np.cumsum(c) - c, c)
        k = np.arange(1, total + 1) - first
        da = np.repeat(d[:, a], c)
        neg = da < 0
        entered = np.where(neg, v0[a] - k, v0[a] + k)
        t = (entered + neg - p0[a]) / da
        flat = entered * strides[a]
        ok = (entered >= 0) & (entered < shape[a])
        for b in range(3):
            if b == a:
                continue
            ib = np.floor(p0[b] + t * np.repeat(d[:, b], c)).astype(np.int64)
            ok &= (ib >= 0) & (ib < shape[b])
            flat += ib * strides[b]
        out.append(flat[ok])
    return np.concatenate(out) if out else np.zeros(0, np.int64)


_CUBE = np.array(list(itertools.product((0, 1), repeat=3)), np.int64)


def reference_lines_of_sight(fs: FreeSpace, a: np.ndarray, bs: np.ndarray) -> np.ndarray:
    """``FreeSpace._los_many`` as it was: every sample of every segment at once."""
    seg = bs - a
    length = np.linalg.norm(seg, axis=1)
    n = np.maximum(np.ceil(length / (fs.params.los_step * fs.cell)).astype(np.int64), 1)
    n += 1
    seg_id = np.repeat(np.arange(bs.shape[0]), n)
    first = np.repeat(np.cumsum(n) - n, n)
    frac = (np.arange(int(n.sum())) - first) / np.repeat(n - 1, n)
    pts = a + seg[seg_id] * frac[:, None]
    q = np.floor((pts - fs.origin) / fs.cell - 0.5).astype(np.int64)
    corners = q[:, None, :] + _CUBE[None, :, :]
    ok = np.all((corners >= 0) & (corners < fs.shape_arr), axis=2)
    flat = np.where(ok, fs.flat_of(np.where(ok[..., None], corners, 0)), 0)
    good = np.all(ok & fs.trav.reshape(-1)[flat], axis=1)
    return np.logical_and.reduceat(good, np.cumsum(n) - n)


def reference_frontier_voxels(vm: VoxelMap, ges: tuple[int, int, int]) -> np.ndarray:
    """``VoxelMap.frontier_voxels`` as it was: a face dilation (scipy) of the free voxels of the
    GES and its rim, masked by unknown, listed by ``np.argwhere``."""
    from scipy import ndimage

    sl = vm.ges_voxel_slices(ges)
    lo = np.array([s.start for s in sl]) - 1
    hi = np.array([s.stop for s in sl]) + 1
    clip_lo, clip_hi = np.maximum(lo, 0), np.minimum(hi, vm.shape)
    window = np.zeros(tuple(hi - lo), bool)
    inner = tuple(slice(int(a), int(b)) for a, b in zip(clip_lo - lo, clip_hi - lo, strict=True))
    grid = vm.grid[tuple(slice(int(a), int(b)) for a, b in zip(clip_lo, clip_hi, strict=True))]
    window[inner] = grid == FREE
    faces = ndimage.generate_binary_structure(3, 1)
    beside_free = ndimage.binary_dilation(window, structure=faces)[1:-1, 1:-1, 1:-1]
    local = np.argwhere(beside_free & (vm.grid[sl] == UNKNOWN))
    return vm.origin + (local + lo + 1.5) * vm.voxel


def reference_varint_encode(values: np.ndarray) -> np.ndarray:
    """``mapping._varint_encode`` as it was: LEB128 vectorized over values, byte by byte."""
    v = values.astype(np.uint64)
    nbytes = np.ones(v.size, np.int64)
    for j in range(1, 10):
        nbytes += v >= np.uint64(1) << np.uint64(7 * j)
    ends = np.cumsum(nbytes)
    starts = ends - nbytes
    out = np.zeros(int(ends[-1]) if v.size else 0, np.uint8)
    for j in range(int(nbytes.max()) if v.size else 0):
        sel = nbytes > j
        byte = (v[sel] >> np.uint64(7 * j)) & np.uint64(0x7F)
        more = (nbytes[sel] - 1 > j).astype(np.uint64) << np.uint64(7)
        out[starts[sel] + j] = (byte | more).astype(np.uint8)
    return out


def reference_varint_decode(buf: np.ndarray, count: int) -> np.ndarray:
    """``mapping._varint_decode`` as it was (the same errors, in the same order)."""
    if buf.size == 0:
        if count:
            raise ValueError("varint stream too short")
        return np.zeros(0, np.int64)
    last = buf < 0x80
    if not last[-1]:
        raise ValueError("truncated varint")
    ends = np.flatnonzero(last)
    if ends.size != count:
        raise ValueError("varint count mismatch")
    starts = np.concatenate([[0], ends[:-1] + 1])
    if np.any(ends - starts >= 9):
        raise ValueError("varint too long")
    group = np.repeat(np.arange(count), ends - starts + 1)
    pos = np.arange(buf.size) - starts[group]
    parts = (buf & 0x7F).astype(np.uint64) << (7 * pos).astype(np.uint64)
    return np.bitwise_or.reduceat(parts, starts).astype(np.int64)


def reference_cell_centers(fs: FreeSpace, flat: np.ndarray) -> np.ndarray:
    """``FreeSpace.cell_centers`` as it was: numpy over an (..., 3) index array."""
    q = np.asarray(flat, np.int64)
    if q.size and (q.min() < 0 or q.max() >= fs.trav.size):
        raise ValueError("cell index out of range")
    _, sy, sz = fs.shape
    ijk = np.empty(q.shape + (3,), np.int64)
    ijk[..., 0] = q // (sy * sz)
    ijk[..., 1] = q // sz % sy
    ijk[..., 2] = q % sz
    return fs.origin + (ijk + 0.5) * fs.cell


def reference_note_change(up: GraphUpdater, change: FreeChange) -> tuple[np.ndarray, np.ndarray]:
    """``GraphUpdater._note_change`` as it was (masks over flat GES indices), on copies: the
    traversability and link versions it leaves."""
    trav, link = up._trav_version.copy(), up._link_version.copy()
    cells = np.concatenate([change.opened, change.closed])
    gx, gy, gz = up.vmap.ges_shape
    _, sy, sz = up.free.shape
    cg = up._cell_ges
    hit = np.zeros(up.vmap.n_ges, bool)
    hit[(cg[0][cells // (sy * sz)] * gy + cg[1][cells // sz % sy]) * gz + cg[2][cells % sz]] = True
    trav.reshape(-1)[hit] += 1
    around = np.array(list(np.ndindex(3, 3, 3)), np.int64) - 1
    g = np.flatnonzero(hit)
    gi = g[:, None] // (gy * gz) + around[None, :, 0]
    gj = g[:, None] // gz % gy + around[None, :, 1]
    gk = g[:, None] % gz + around[None, :, 2]
    ok = (gi >= 0) & (gi < gx) & (gj >= 0) & (gj < gy) & (gk >= 0) & (gk < gz)
    near = np.zeros(up.vmap.n_ges, bool)
    near[((gi * gy + gj) * gz + gk)[ok]] = True
    link.reshape(-1)[near] += 1
    return trav, link


def reference_entry(up: GraphUpdater, fld: DistanceField, ges: tuple[int, int, int],
                    radius: float) -> tuple[float, int] | None:
    """The numpy HF-edge entry ``GraphUpdater._hf_cost`` computed (``radius`` inf: the rule
    ``path_to_ges`` applied, which dropped a GES whose best cost is not finite)."""
    cells = up._ges_cells(ges)
    if cells.size == 0:
        return None
    d = fld.cell_distance(cells)
    ok = d <= radius
    if not ok.any():
        return None
    cells, d = cells[ok], d[ok]
    cost = d + np.linalg.norm(up.free.cell_centers(cells) - up.vmap.ges_center(ges), axis=1)
    i = int(np.argmin(cost))
    return (float(cost[i]), int(cells[i])) if np.isfinite(cost[i]) else None


def reference_hit_voxels(vm: VoxelMap, o: np.ndarray, e: np.ndarray, h: np.ndarray,
                         nudge: float) -> np.ndarray:
    """``VoxelMap.integrate``'s numpy hit voxels: each hit nudged on along its ray."""
    hit_pts = e[h]
    if hit_pts.size:
        d = hit_pts - o
        norm = np.linalg.norm(d, axis=1, keepdims=True)
        hit_pts = hit_pts + d / np.maximum(norm, 1e-12) * nudge
    flat, inside = vm.voxel_of_points(hit_pts)
    return flat[inside]
