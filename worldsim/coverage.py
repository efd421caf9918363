"""Ground-truth coverage: the fraction of the world's free volume seen by any UAV's rays.

A free voxel is seen once a ray passes through it within range. Rays are sampled every half
voxel (float32, in a compiled loop: ``_mark_rays``), stopping at the ray's end: samples past it
would all repeat the end point. The grid is padded by one voxel and samples are clipped into
it, so a ray leaving the box lands in padding, which is never free. Voxels that are not free
start out "seen", so the voxels a tick newly sees are exactly those still unseen: counting
them keeps the fraction incremental.

With ``uavs > 0`` the grid also keeps, per voxel, a bit per UAV that has seen it, so the
overlap metric (share of the seen volume seen by more than one UAV) is counted incrementally
too: a voxel is counted when a second UAV's bit joins the first.
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

from worldsim.geometry import World


class CoverageGrid:
    def __init__(self, world: World, voxel: float, max_range: float, uavs: int = 0) -> None:
        free = world.free_grid(voxel)
        self.voxel = voxel
        self._free = free
        self.shape = tuple(n + 2 for n in free.shape)
        padded = np.zeros(self.shape, dtype=bool)
        padded[1:-1, 1:-1, 1:-1] = free
        self._unseen = padded.ravel()
        """True for free voxels not seen yet."""
        self.free_count = int(np.count_nonzero(free))
        self._seen_columns = np.zeros(self.shape[0] * self.shape[1], dtype=np.int32)
        self.seen_count = 0
        self.multi_count = 0
        """Free voxels seen by at least two UAVs (counted only with ``uavs > 0``)."""
        self._seen_by = _bit_array(uavs, padded.size)
        if self._seen_by is not None:  # non-free voxels carry every bit: never counted
            self._seen_by[~padded.ravel()] = np.iinfo(self._seen_by.dtype).max
        self._origin = world.box_min.astype(np.float32) - np.float32(voxel)
        self._hi = np.array(self.shape, dtype=np.float32) - 1
        self._strides = (self.shape[1] * self.shape[2], self.shape[2], 1)
        step = voxel / 2
        n = math.ceil(max_range / step)
        self._t = np.arange(0, n + 1, dtype=np.float32) * np.float32(step / voxel)

    @property
    def samples_per_ray(self) -> int:
        """The most samples ``mark`` takes of one ray (``most_new`` counts no more)."""
        return int(self._t.size)

    @property
    def fraction(self) -> float:
        return self.seen_count / self.free_count if self.free_count else 1.0

    @property
    def seen_m3(self) -> float:
        return self.seen_count * self.voxel**3

    @property
    def multi_seen_m3(self) -> float:
        return self.multi_count * self.voxel**3

    @property
    def free_m3(self) -> float:
        return self.free_count * self.voxel**3

    def mark(self, origins: np.ndarray, ends: np.ndarray, owners: np.ndarray | None = None,
             ) -> int:
        """Mark voxels along rays ``origins[i] -> ends[i]`` (n, 3); returns how many are new.

        ``owners[i]`` is the UAV that cast ray i; it feeds the overlap count (when enabled)."""
        if len(ends) == 0:
            return 0
        # float64 in (float32 ends widen exactly): the kernel rounds to float32 as numpy did.
        # C-contiguous and writable: the one array type warm_kernels compiles for.
        starts = np.require(np.broadcast_to(origins, np.shape(ends)), np.float64, ("C", "W"))
        stops = np.require(ends, np.float64, ("C", "W"))
        track = owners is not None and self._seen_by is not None
        bits = self._seen_by if track else np.zeros(1, np.uint8)
        who = np.asarray(owners, np.int64) if track else np.zeros(len(ends), np.int64)
        new, multi = _mark_rays(starts, stops, self._origin, np.float32(self.voxel), self._t,
                                self._hi, self._strides, self._unseen, self._seen_columns, bits,
                                who, track)
        self.seen_count += new
        self.multi_count += multi
        return new

    def most_new(self, origins: np.ndarray, ends: np.ndarray) -> int:
        """A cheap upper bound on what ``mark(origins, ends)`` would newly see: a ray is
        sampled every half voxel up to its end, each sample new at most once (the count is
        padded against float32 rounding), and never more than the voxels still unseen."""
        if len(ends) == 0:
            return 0
        vec = np.asarray(ends, dtype=np.float64) - np.asarray(origins, dtype=np.float64)
        halves = np.sqrt(np.einsum("ij,ij->i", vec, vec)) / (self.voxel / 2)
        samples = np.minimum(np.floor(halves) + 3, self._t.size)
        return int(min(samples.sum(), self.free_count - self.seen_count))

    def seen_columns(self) -> np.ndarray:
        """Per (x, y) column, how many of its free voxels are seen: (nx, ny) int32, counted
        as they are marked."""
        return self._seen_columns.reshape(self.shape[:2])[1:-1, 1:-1]

    def seen_grid(self) -> np.ndarray:
        """Bool (nx, ny, nz) of free voxels seen so far (for tests and pictures)."""
        unseen = self._unseen.reshape(self.shape)[1:-1, 1:-1, 1:-1]
        return self._free & ~unseen


@njit(cache=True, nogil=True)
def _mark_rays(origins, ends, lo, voxel, t, hi, strides, unseen, columns, seen_by, owners,
               track):
    """Mark the rays ``origins[i] -> ends[i]`` (metres): each in grid units (float32), its
    unit vector and where it stops, as ``_rays`` works them out, then ``_mark``. Returns
    (voxels newly seen, voxels that gained a second UAV)."""
    o = _grid_units(origins, lo, voxel)
    e = _grid_units(ends, lo, voxel)
    # Samples lie between the ends, so rays with both ends in the grid need no clipping.
    clip = not (_within(e, hi) and _within(o, hi))
    unit, stop = _rays(o, e)
    if unseen.size <= np.iinfo(np.int32).max:  # flat indices in int32: 8 to a SIMD lane
        narrow = (np.int32(strides[0]), np.int32(strides[1]), np.int32(strides[2]))
        return _mark(o, unit, stop, t, hi, narrow, clip, unseen, columns, seen_by, owners,
                     track, np.empty(t.size, np.int32))
    return _mark(o, unit, stop, t, hi, strides, clip, unseen, columns, seen_by, owners, track,
                 np.empty(t.size, np.int64))


@njit(cache=True, nogil=True)
def _grid_units(points, lo, voxel):
    """``(points as float32 - lo) / voxel``, elementwise in float32 (numpy's rounding)."""
    out = np.empty(points.shape, np.float32)
    for i in range(points.shape[0]):
        for c in range(3):
            out[i, c] = (np.float32(points[i, c]) - lo[c]) / voxel
    return out


@njit(cache=True, nogil=True)
def _within(p, hi):
    """Whether every point lies in [0, hi] (False for NaN, as numpy's comparisons)."""
    for i in range(p.shape[0]):
        for c in range(3):
            if not (p[i, c] >= 0 and p[i, c] <= hi[c]):
                return False
    return True


@njit(cache=True, nogil=True)
def _rays(o, e):
    """Unit vectors from ``o`` to ``e`` and each ray's stop just short of its end (a hit on a
    surface), in float32. The squared length sums left to right: numpy's einsum does so
    for three components (a test checks it), and so rounds the same."""
    n = o.shape[0]
    unit = np.empty((n, 3), np.float32)
    stop = np.empty(n, np.float32)
    for i in range(n):
        v0, v1, v2 = e[i, 0] - o[i, 0], e[i, 1] - o[i, 1], e[i, 2] - o[i, 2]
        length = np.sqrt(v0 * v0 + v1 * v1 + v2 * v2)
        d = max(length, np.float32(1e-6))
        unit[i, 0], unit[i, 1], unit[i, 2] = v0 / d, v1 / d, v2 / d
        stop[i] = max(length - np.float32(1e-3), np.float32(0.0))
    return unit, stop


@njit(cache=True, nogil=True)
def _mark(o, unit, stop, t, hi, strides, clip, unseen, columns, seen_by, owners, track, flats):
    """Sample ray i at ``o[i] + unit[i] * min(t[j], stop[i])`` up to the first sample at
    ``stop[i]`` (every later one repeats it), mark the voxels hit unseen -> seen and, with
    ``track``, set bit ``owners[i]`` in ``seen_by``, and count each newly seen voxel in
    ``columns`` at its (x, y) column (``flat // strides[1]``: a column holds strides[1]
    voxels). ``flats`` holds one ray's voxel indices: computing them all first, in a loop
    without branches, lets the compiler vectorize it."""
    new = 0
    multi = 0
    for i in range(o.shape[0]):
        bit = np.uint64(1) << np.uint64(owners[i])
        n = min(np.searchsorted(t, stop[i]) + 1, t.size)  # up to the first t[j] >= stop[i]
        _ray_voxels(o, unit, i, t, stop[i], n, hi, strides, clip, flats)
        for j in range(n):
            flat = flats[j]
            # A sample repeating the voxel before it finds it seen (and its bit set), so it
            # changes nothing; testing for repeats first cost more than it saved: whether a
            # sample crosses into a new voxel is a coin toss the branch predictor loses.
            if track:
                # A voxel holding this ray's bit is seen (bits are set as voxels are seen;
                # non-free voxels hold every bit): one read decides the common case.
                prev = np.uint64(seen_by[flat])
                if prev & bit == 0:
                    if unseen[flat]:
                        unseen[flat] = False
                        columns[flat // strides[1]] += 1
                        new += 1
                    if prev != 0 and prev & (prev - np.uint64(1)) == 0:
                        multi += 1
                    seen_by[flat] = prev | bit
            elif unseen[flat]:
                unseen[flat] = False
                columns[flat // strides[1]] += 1
                new += 1
    return new, multi


@njit(cache=True, nogil=True)
def _ray_voxels(o, unit, i, t, stop, n, hi, strides, clip, flats):
    """Flat voxel indices of ray i's first ``n`` samples into ``flats``. A coordinate is at
    most a few thousand voxels, so truncating it to int32 is int()'s truncation."""
    zero = np.float32(0.0)
    s0, s1, s2 = strides
    o0, o1, o2 = o[i, 0], o[i, 1], o[i, 2]
    u0, u1, u2 = unit[i, 0], unit[i, 1], unit[i, 2]
    if clip:
        h0, h1, h2 = hi[0], hi[1], hi[2]
        for j in range(n):
            tj = min(t[j], stop)
            flats[j] = (np.int32(min(max(u0 * tj + o0, zero), h0)) * s0
                        + np.int32(min(max(u1 * tj + o1, zero), h1)) * s1
                        + np.int32(min(max(u2 * tj + o2, zero), h2)) * s2)
    else:
        for j in range(n):
            tj = min(t[j], stop)
            flats[j] = (np.int32(u0 * tj + o0) * s0 + np.int32(u1 * tj + o1) * s1
                        + np.int32(u2 * tj + o2) * s2)


def _bit_array(uavs: int, size: int) -> np.ndarray | None:
    """The narrowest unsigned integer array with one bit per UAV, or None when not tracking."""
    if uavs <= 0:
        return None
    for dtype in (np.uint8, np.uint16, np.uint32, np.uint64):
        if uavs <= np.iinfo(dtype).bits:
            return np.zeros(size, dtype=dtype)
    raise ValueError(f"overlap tracking supports at most 64 UAVs, not {uavs}")


def first_time(curve: list[tuple[float, float]], goal: float = 0.95) -> float | None:
    """T_tot: the first time the coverage curve [(t, fraction)] reaches ``goal``, or None."""
    for t, frac in curve:
        if frac >= goal:
            return t
    return None


def warm_kernels() -> None:
    """Compile (or load from the cache) ``_mark_rays`` for the argument types ``mark`` passes,
    with the overlap bits of up to 8 and up to 16 UAVs (launch/kernel_cache.py)."""
    from numba import types as t

    f4, f8, i8, b1 = t.float32, t.float64, t.int64, t.boolean
    for bits in (t.uint8, t.uint16):
        _mark_rays.compile((f8[:, ::1], f8[:, ::1], f4[::1], f4, f4[::1], f4[::1],
                            t.UniTuple(i8, 3), b1[::1], t.int32[::1], bits[::1], i8[::1], b1))
