"""Voxel map, ray integration, GES grid and GES stages (paper Sec. III-A).

Voxel states form a lattice UNKNOWN < FREE < OCCUPIED and every update is a ``max``: the world
is static, so a hit is definitive evidence and a voxel seen occupied stays occupied even if a
later ray grazes it (a ray through the corner of a voxel holding a wall surface would otherwise
erase the wall). Because ``max`` is commutative and idempotent, peers that exchange deltas
converge to the same map whatever the order of delivery.

GES stages only move forward: UNDISCOVERED -> FRONTIER -> EXPLORED | INFEASIBLE (the paper's
stage 3 "fully explored or deemed infeasible"; both are terminal).
"""

from __future__ import annotations

import struct
import zlib
from dataclasses import dataclass, field
from typing import Final

import numpy as np

from agent.graph import ges_center
from agent.kernels import (
    VARINT_COUNT,
    VARINT_LONG,
    VARINT_OK,
    VARINT_TRUNCATED,
    commit_states,
    frontier_cells,
    hit_voxels,
    traverse,
    varint_decode,
    varint_encode,
)

UNKNOWN: Final = 0
FREE: Final = 1
OCCUPIED: Final = 2

UNDISCOVERED: Final = 0
FRONTIER: Final = 1
EXPLORED: Final = 2
INFEASIBLE: Final = 3

Ges = tuple[int, int, int]
_HIT_NUDGE: Final = 1e-3  # voxels: how far past a hit point its occupied voxel is looked up


@dataclass(frozen=True)
class MapParams:
    """Geometry of the map (built from the scenario by ``agent.params``). ``ges_size`` must be
    a whole number of voxels."""

    box_min: tuple[float, float, float]
    box_max: tuple[float, float, float]
    voxel: float
    ges_size: float
    explored_fraction: float
    """Known share of its in-box voxels that makes a GES explored."""

    def __post_init__(self) -> None:
        lo, hi = np.asarray(self.box_min, float), np.asarray(self.box_max, float)
        if lo.shape != (3,) or hi.shape != (3,) or not np.all(hi > lo):
            raise ValueError("box_max must exceed box_min on every axis")
        if self.voxel <= 0:
            raise ValueError("voxel must be positive")
        ratio = self.ges_size / self.voxel
        if ratio < 1 or abs(ratio - round(ratio)) > 1e-6:
            raise ValueError("ges_size must be a whole multiple of voxel")
        if not 0.0 < self.explored_fraction <= 1.0:
            raise ValueError("explored_fraction must be in (0, 1]")


@dataclass(frozen=True)
class ScanDelta:
    """What one integration or merge changed: sorted unique flat voxel indices and their new
    states (ready for ``encode_delta``), the GES holding a changed voxel, and the stage moves
    this change caused (stage merges through ``set_stage`` are not included)."""

    indices: np.ndarray
    states: np.ndarray
    changed_ges: frozenset[Ges] = frozenset()
    stage_changes: dict[Ges, int] = field(default_factory=dict)

    def __len__(self) -> int:
        return int(self.indices.size)

    @staticmethod
    def empty() -> ScanDelta:
        return ScanDelta(np.zeros(0, np.int64), np.zeros(0, np.uint8))


class VoxelMap:
    """One byte per voxel over the exploration box, plus per-GES state counters and stages."""

    def __init__(self, params: MapParams) -> None:
        self.params = params
        self.voxel = float(params.voxel)
        self.origin = np.asarray(params.box_min, np.float64)
        self.box_max = np.asarray(params.box_max, np.float64)
        extent = (self.box_max - self.origin) / self.voxel
        nx, ny, nz = (int(np.ceil(e - 1e-6)) for e in extent)
        self.shape = (nx, ny, nz)
        self._shape_arr = np.asarray(self.shape)
        self.top = self.origin + np.asarray(self.shape) * self.voxel
        """Far corner of the voxel grid (the box's, to within a voxel)."""
        self.grid = np.zeros(self.shape, np.uint8)
        self._flat = self.grid.reshape(-1)
        self.version = 0
        """Bumped whenever a voxel changes (what is computed from the grid can be kept until)."""
        self.size = int(self._flat.size)
        self.vpg = int(round(params.ges_size / self.voxel))  # voxels per GES edge
        self.ges_size = float(params.ges_size)
        gx, gy, gz = (-(-n // self.vpg) for n in self.shape)
        self.ges_shape = (gx, gy, gz)
        self.n_ges = int(np.prod(self.ges_shape))
        self._ges_total = self._in_box_counts()
        self._n_free = np.zeros(self.n_ges, np.int64)
        self._n_occ = np.zeros(self.n_ges, np.int64)
        self._stages = np.zeros(self.ges_shape, np.int8)
        self._stages_flat = self._stages.reshape(-1)
        self.stage_version = 0
        """Bumped whenever a GES's stage changes."""
        self._frontiers: tuple[int, list[Ges]] | None = None  # (stage_version, frontiers())
        self._is_frontier = np.zeros(self.size, bool)
        """Per flat voxel: UNKNOWN with a FREE face neighbour (a frontier voxel of its GES)."""
        self._n_frontier = np.zeros(self.n_ges, np.int64)
        """Frontier voxels per GES, kept by ``_commit``."""
        every = np.stack(np.meshgrid(*map(np.arange, self.ges_shape), indexing="ij"), axis=-1)
        self._centres = ges_center(every, self.ges_size, self.origin, top=self.top)
        """``ges_center`` of every GES, computed at once (elementwise: the same floats)."""

    # ----------------------------------------------------------------- geometry
    def _in_box_counts(self) -> np.ndarray:
        """Voxels of each GES inside the box: a clipped top layer counts only what it holds."""
        per_axis = []
        for n, g in zip(self.shape, self.ges_shape, strict=True):
            starts = np.arange(g) * self.vpg
            per_axis.append(np.minimum(starts + self.vpg, n) - starts)
        return np.einsum("i,j,k->ijk", *per_axis).reshape(-1).astype(np.int64)

    def voxel_of_points(self, points: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
        """Flat voxel index of each point and a mask of the points inside the box."""
        v = np.floor((np.asarray(points, np.float64) - self.origin) / self.voxel).astype(np.int64)
        inside = np.all((v >= 0) & (v < self._shape_arr), axis=-1)
        flat = (v[..., 0] * self.shape[1] + v[..., 1]) * self.shape[2] + v[..., 2]
        return np.where(inside, flat, 0), inside

    def ges_of_flat(self, flat: np.ndarray) -> np.ndarray:
        """Flat GES index of flat voxel indices."""
        nx, ny, nz = self.shape
        _, gy, gz = self.ges_shape
        ix, rem = np.divmod(flat, ny * nz)
        iy, iz = np.divmod(rem, nz)
        v = self.vpg
        return ((ix // v) * gy + iy // v) * gz + iz // v

    def ges_of_point(self, point: np.ndarray) -> Ges | None:
        """GES holding ``point``, None outside the box."""
        flat, inside = self.voxel_of_points(np.asarray(point, np.float64).reshape(1, 3))
        if not inside[0]:
            return None
        g = np.unravel_index(int(self.ges_of_flat(flat)[0]), self.ges_shape)
        return (int(g[0]), int(g[1]), int(g[2]))

    def in_grid(self, ges: Ges) -> bool:
        a, b, c = ges
        gx, gy, gz = self.ges_shape
        return 0 <= int(a) < gx and 0 <= int(b) < gy and 0 <= int(c) < gz

    def ges_center(self, ges: Ges) -> np.ndarray:
        """Centre of the in-box part of the GES (``agent.graph.ges_center`` clipped to the voxel
        grid): the cube centre unless the box clips it, so a clipped top-layer GES keeps its
        node inside the exploration box."""
        i, j, k = ges
        if 0 <= i < self.ges_shape[0] and 0 <= j < self.ges_shape[1] and 0 <= k < self.ges_shape[2]:
            return self._centres[i, j, k].copy()  # callers may keep or change it
        return ges_center(ges, self.ges_size, self.origin, top=self.top)

    def ges_voxel_slices(self, ges: Ges) -> tuple[slice, slice, slice]:
        lo = np.asarray(ges, np.int64) * self.vpg
        hi = np.minimum(lo + self.vpg, self.shape)
        sx, sy, sz = (slice(int(a), int(b)) for a, b in zip(lo, hi, strict=True))
        return sx, sy, sz

    # ---------------------------------------------------------------- integrate
    def integrate(self, origin: np.ndarray, ends: np.ndarray, hits: np.ndarray) -> ScanDelta:
        """Integrate one scan; returns what changed.

        Every voxel a ray passes through is marked free (exact voxel traversal, so no voxel is
        skipped, which is stricter than half-voxel sampling) and the voxel just past each hit
        point is marked occupied: a ray-cast hit lies on the obstacle's face, which may sit on
        a voxel boundary, and the voxel behind the face is the obstacle's. Parts of rays
        outside the box and hits outside it are ignored.
        """
        o = np.asarray(origin, np.float64).reshape(3)
        e = np.asarray(ends, np.float64).reshape(-1, 3)
        h = np.asarray(hits, bool).reshape(-1)
        if h.size != e.shape[0]:
            raise ValueError("hits and ends differ in length")
        if e.shape[0] == 0:
            return ScanDelta.empty()
        p0 = (o - self.origin) / self.voxel
        p1 = (e - self.origin) / self.voxel
        free_flat = _traverse(p0, p1, self.shape, self._flat, FREE)  # what is not free yet
        # a hit on a face lying on a voxel boundary: take the voxel behind it
        hit_flat = hit_voxels(np.ascontiguousarray(e), np.ascontiguousarray(h), o, self.origin,
                              self.voxel, _HIT_NUDGE * self.voxel, self.shape)
        flat = np.concatenate([free_flat, hit_flat])
        obs = np.full(flat.size, FREE, np.uint8)
        obs[free_flat.size :] = OCCUPIED
        return self._commit(flat, obs)

    def apply(self, indices: np.ndarray, states: np.ndarray) -> ScanDelta:
        """Merge voxel states from a peer with the same max rule; returns only local changes."""
        idx = np.asarray(indices).reshape(-1)
        st = np.asarray(states).reshape(-1)
        if idx.size != st.size:
            raise ValueError("indices and states differ in length")
        if idx.size == 0:
            return ScanDelta.empty()
        if not np.issubdtype(idx.dtype, np.integer) or idx.min() < 0 or idx.max() >= self.size:
            raise ValueError("voxel index out of range")
        if st.min() < UNKNOWN or st.max() > OCCUPIED:
            raise ValueError("invalid voxel state")
        return self._commit(idx.astype(np.int64), st.astype(np.uint8))

    def _commit(self, flat: np.ndarray, obs: np.ndarray) -> ScanDelta:
        """Apply candidate (index, state) pairs with duplicates, max rule, and update GES."""
        idx, st, touched = commit_states(
            np.ascontiguousarray(flat, np.int64), np.ascontiguousarray(obs, np.uint8),
            self._flat, self.shape, self.vpg, self.ges_shape, self._is_frontier,
            self._n_frontier, self._n_free, self._n_occ)
        if idx.size == 0:
            return ScanDelta.empty()
        self.version += 1
        changes = self._update_stages(touched)
        return ScanDelta(idx, st, frozenset(self._ges_tuples(touched)), changes)

    # ------------------------------------------------------------------- stages
    def _ges_tuples(self, flat_ges: np.ndarray) -> list[Ges]:
        coords = np.unravel_index(flat_ges, self.ges_shape)
        return [(int(a), int(b), int(c)) for a, b, c in zip(*coords, strict=True)]

    def _update_stages(self, touched: np.ndarray) -> dict[Ges, int]:
        """Re-evaluate the stages of the touched GES only (counters are already updated)."""
        st = self._stages_flat[touched]
        new = st.copy()
        known = self._n_free[touched] + self._n_occ[touched]
        new[(st == UNDISCOVERED) & (known > 0)] = FRONTIER
        explored = (new == FRONTIER) & (
            known >= self.params.explored_fraction * self._ges_total[touched] - 1e-9
        )
        new[explored] = EXPLORED
        check = np.flatnonzero((new == FRONTIER) & (self._n_free[touched] > 0))
        new[check[self._sealed_many(touched[check])]] = INFEASIBLE
        moved = np.flatnonzero(new != st)
        if moved.size:
            self._stages_flat[touched[moved]] = new[moved]
            self.stage_version += 1
        return dict(zip(self._ges_tuples(touched[moved]), new[moved].tolist(), strict=True))

    def _sealed(self, g: int) -> bool:
        """True when no unknown voxel of GES ``g`` has a FREE 6-neighbour (possibly in another
        GES) while some of its voxels are still unknown: what is left unknown cannot be seen or
        reached from known free space now.

        Reading of the paper's "deemed infeasible": this is only asked of a FRONTIER GES that
        already holds FREE voxels, so a GES first seen as a bare wall surface (all its observed
        voxels occupied) is not condemned before anyone has looked into it.
        """
        return bool(self._sealed_many(np.array([g]))[0])

    def _sealed_many(self, g: np.ndarray) -> np.ndarray:
        """``_sealed`` of each flat GES index of ``g``."""
        known = self._n_free[g] + self._n_occ[g]
        return (known < self._ges_total[g]) & (self._n_frontier[g] == 0)

    def frontier_voxels(self, ges: Ges) -> np.ndarray:
        """Centres (m, 3) of the unknown voxels of the GES that can still be observed: those
        with a FREE face neighbour (in this GES or the next), the GES's frontier voxels.

        The completion rule (``Explorer``, paper stage 3 "fully explored") reads a GES as done
        when this count falls to a small tolerance. Why face neighbours: a ray reaches a voxel
        only through free space, so an unknown voxel with no known-free face neighbour is either
        inside a wall (never visible, it must not hold the GES open) or behind unknown space
        that is itself a frontier voxel somewhere; when none is left, nothing more of the GES
        can be seen from the free space known so far. Voxels at a wall surface that rays missed
        do count (a later ray may hit them), which is what the tolerance absorbs.
        """
        first, local = self._frontier_cells(ges)
        # np.argwhere's layout (column-major): the centroid a caller takes sums in that order
        return self.origin + (local.T + (first - 1) + 1.5) * self.voxel

    def frontier_count(self, ges: Ges) -> int:
        """``len(frontier_voxels(ges))``, kept up to date by every change (no block scan)."""
        return int(self._n_frontier[self._ges_flat(ges)])

    def _ges_flat(self, ges: Ges) -> int:
        """Flat index of a GES of the grid (``np.ravel_multi_index`` without its overhead)."""
        a, b, c = int(ges[0]), int(ges[1]), int(ges[2])
        gx, gy, gz = self.ges_shape
        if not (0 <= a < gx and 0 <= b < gy and 0 <= c < gz):
            raise ValueError(f"GES {ges} is outside the grid")
        return (a * gy + b) * gz + c

    def _frontier_cells(self, ges: Ges) -> tuple[np.ndarray, np.ndarray]:
        """The GES's first voxel and its frontier voxels relative to it, (3, m)."""
        sl = self.ges_voxel_slices(ges)
        first = np.array([s.start for s in sl])
        return first, frontier_cells(self.grid, first, np.array([s.stop for s in sl]),
                                     UNKNOWN, FREE)

    def stage(self, ges: Ges) -> int:
        return int(self._stages[tuple(ges)])

    def stages(self) -> np.ndarray:
        """Read-only view of the stage array (shape ``ges_shape``)."""
        view = self._stages.view()
        view.flags.writeable = False
        return view

    def set_stage(self, ges: Ges, stage: int) -> bool:
        """Merge a peer's stage, forward only; terminal stages never change. True if it moved."""
        if not self.in_grid(ges) or stage not in (UNDISCOVERED, FRONTIER, EXPLORED, INFEASIBLE):
            raise ValueError(f"bad GES {ges} or stage {stage}")
        key = (int(ges[0]), int(ges[1]), int(ges[2]))
        cur = int(self._stages[key])
        if cur in (EXPLORED, INFEASIBLE) or stage <= cur:
            return False
        self._stages[key] = stage
        self.stage_version += 1
        return True

    @property
    def undiscovered(self) -> _Undiscovered:
        """Callback for graph extension: `undiscovered(ges)` is True when the GES is in the grid
        and still UNDISCOVERED; `undiscovered.many(cells)` answers for a (k, 3) array at once
        (the extension asks thousands per allocation)."""
        return _Undiscovered(self)

    def undiscovered_many(self, cells: np.ndarray) -> np.ndarray:
        """Per row of a (k, 3) integer array of GES indices: in the grid and UNDISCOVERED."""
        c = np.asarray(cells, np.int64).reshape(-1, 3)
        inside = np.all((c >= 0) & (c < np.asarray(self.ges_shape)), axis=1)
        out = np.zeros(len(c), bool)
        i = c[inside]
        out[inside] = self._stages[i[:, 0], i[:, 1], i[:, 2]] == UNDISCOVERED
        return out

    def frontiers(self) -> list[Ges]:
        """The FRONTIER GES in index order (a new list: the last one is kept until a stage
        changes)."""
        if self._frontiers is None or self._frontiers[0] != self.stage_version:
            found = np.argwhere(self._stages == FRONTIER)
            self._frontiers = (self.stage_version,
                               [(int(a), int(b), int(c)) for a, b, c in found])
        return list(self._frontiers[1])

    def known_fraction(self, ges: Ges) -> float:
        g = self._ges_flat(ges)
        return float(self._n_free[g] + self._n_occ[g]) / float(self._ges_total[g])

    def ges_counts(self, ges: Ges) -> tuple[int, int, int]:
        """(free, occupied, in-box total) voxel counts of a GES."""
        g = self._ges_flat(ges)
        return int(self._n_free[g]), int(self._n_occ[g]), int(self._ges_total[g])


class _Undiscovered:
    """`VoxelMap.undiscovered`: a predicate per GES with a vectorized `many` beside it."""

    __slots__ = ("_map",)

    def __init__(self, vmap: VoxelMap) -> None:
        self._map = vmap

    def __call__(self, ges: Ges) -> bool:
        m = self._map
        return m.in_grid(ges) and int(m._stages[tuple(ges)]) == UNDISCOVERED

    def many(self, cells: np.ndarray) -> np.ndarray:
        return self._map.undiscovered_many(cells)


def _traverse(p0: np.ndarray, p1: np.ndarray, shape: tuple[int, int, int],
              grid: np.ndarray | None = None, below: int = OCCUPIED + 1) -> np.ndarray:
    """Flat indices of the in-box voxels crossed by segments p0 -> p1[i] (voxel units), with
    repeats; with ``grid`` (flat states), only those in a state below ``below``.

    Each boundary crossing enters exactly one voxel: on the crossing axis its index is known
    exactly and on the two others it is the floor of the crossing point. With the origin voxel
    this lists every traversed voxel without sorting the crossings along each ray (compiled:
    ``agent.kernels.traverse``).
    """
    if grid is None:
        grid = np.zeros(int(np.prod(shape)), np.uint8)
    return traverse(np.ascontiguousarray(p0, np.float64), np.ascontiguousarray(p1, np.float64),
                    (int(shape[0]), int(shape[1]), int(shape[2])), grid, int(below))


# ------------------------------------------------------------------ delta wire format
_MAGIC: Final = b"SXD1"
_HEADER: Final = struct.Struct("<QQ")  # voxel count, varint byte length
MAX_DELTA_VOXELS: Final = 1 << 26


def _varint_encode(values: np.ndarray) -> np.ndarray:
    """LEB128 of non-negative int64 values (compiled: ``agent.kernels.varint_encode``)."""
    return varint_encode(np.ascontiguousarray(values, np.int64))


def _varint_decode(buf: np.ndarray, count: int) -> np.ndarray:
    if buf.size == 0:
        if count:
            raise ValueError("varint stream too short")
        return np.zeros(0, np.int64)
    values, verdict = varint_decode(np.ascontiguousarray(buf, np.uint8), count)
    if verdict != VARINT_OK:
        raise ValueError(_VARINT_ERRORS[verdict])
    return values


_VARINT_ERRORS: Final = {VARINT_TRUNCATED: "truncated varint",
                         VARINT_COUNT: "varint count mismatch", VARINT_LONG: "varint too long"}


def encode_delta(indices: np.ndarray, states: np.ndarray) -> bytes:
    """Compact bytes for a voxel delta: sorted indices as varint gaps, 2-bit states, zlib."""
    idx = np.asarray(indices, np.int64).reshape(-1)
    st = np.asarray(states, np.int64).reshape(-1)
    if idx.size != st.size:
        raise ValueError("indices and states differ in length")
    if idx.size > MAX_DELTA_VOXELS:
        raise ValueError("delta too large")
    if idx.size and (idx.min() < 0 or st.min() < 0 or st.max() > OCCUPIED):
        raise ValueError("negative index or invalid state")
    order = np.argsort(idx, kind="stable")
    idx, st = idx[order], st[order].astype(np.uint8)
    if idx.size > 1 and np.any(idx[1:] == idx[:-1]):
        raise ValueError("duplicate voxel index")
    gaps = np.diff(idx, prepend=0)
    var = _varint_encode(gaps)
    padded = np.zeros(-(-idx.size // 4) * 4, np.uint8)
    padded[: idx.size] = st
    quad = padded.reshape(-1, 4)
    packed = quad[:, 0] | (quad[:, 1] << 2) | (quad[:, 2] << 4) | (quad[:, 3] << 6)
    body = _HEADER.pack(idx.size, var.size) + var.tobytes() + packed.astype(np.uint8).tobytes()
    return _MAGIC + zlib.compress(body, 6)


def decode_delta(data: bytes) -> tuple[np.ndarray, np.ndarray]:
    """Inverse of ``encode_delta``; raises ValueError on anything malformed."""
    if not isinstance(data, bytes | bytearray | memoryview):
        raise ValueError("delta must be bytes")
    data = bytes(data)
    if data[:4] != _MAGIC:
        raise ValueError("bad delta magic")
    limit = _HEADER.size + MAX_DELTA_VOXELS * 10 + MAX_DELTA_VOXELS // 4 + 1
    dec = zlib.decompressobj()
    try:
        body = dec.decompress(data[4:], limit)
    except zlib.error as exc:
        raise ValueError(f"corrupt delta: {exc}") from exc
    if dec.unconsumed_tail or not dec.eof or dec.unused_data:
        raise ValueError("delta truncated, oversized or with trailing bytes")
    if len(body) < _HEADER.size:
        raise ValueError("delta header missing")
    count, nvar = _HEADER.unpack_from(body)
    if count > MAX_DELTA_VOXELS or len(body) != _HEADER.size + nvar + -(-count // 4):
        raise ValueError("delta length mismatch")
    var = np.frombuffer(body, np.uint8, nvar, _HEADER.size)
    gaps = _varint_decode(var, int(count))
    if count > 1 and np.any(gaps[1:] <= 0):
        raise ValueError("indices not strictly increasing")
    idx = np.cumsum(gaps)
    if count and idx[-1] < 0:
        raise ValueError("index overflow")
    packed = np.frombuffer(body, np.uint8, offset=_HEADER.size + nvar)
    quad = np.stack([(packed >> s) & 3 for s in (0, 2, 4, 6)], axis=1).reshape(-1)
    st = quad[:count].astype(np.uint8)
    if np.any(quad[count:]) or (count and st.max() > OCCUPIED):
        raise ValueError("invalid voxel state")
    return idx, st
