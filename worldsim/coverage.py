"""Ground-truth coverage: the fraction of the world's free volume seen by any UAV's rays.

A free voxel is seen once a ray passes through it within range. Rays are sampled every half
voxel, all rays of a tick at once, one numpy pass per axis (no Python loop over rays). The
grid is padded by one voxel and samples are clipped into it, so a ray leaving the box lands
in padding, which is never free. Voxels that are not free start out "seen", so the voxels a
tick newly sees are exactly those still unseen: counting them keeps the fraction incremental.
"""

from __future__ import annotations

import math

import numpy as np

from worldsim.worlds import World


class CoverageGrid:
    def __init__(self, world: World, voxel: float, max_range: float) -> None:
        free = world.free_grid(voxel)
        self.voxel = voxel
        self._free = free
        self.shape = tuple(n + 2 for n in free.shape)
        padded = np.zeros(self.shape, dtype=bool)
        padded[1:-1, 1:-1, 1:-1] = free
        self._unseen = padded.ravel()
        """True for free voxels not seen yet."""
        self.free_count = int(np.count_nonzero(free))
        self.seen_count = 0
        self._origin = world.box_min.astype(np.float32) - np.float32(voxel)
        self._hi = np.array(self.shape, dtype=np.float32) - 1
        self._strides = (self.shape[1] * self.shape[2], self.shape[2], 1)
        step = voxel / 2
        n = math.ceil(max_range / step)
        self._t = np.arange(0, n + 1, dtype=np.float32) * np.float32(step / voxel)

    @property
    def fraction(self) -> float:
        return self.seen_count / self.free_count if self.free_count else 1.0

    @property
    def seen_m3(self) -> float:
        return self.seen_count * self.voxel**3

    @property
    def free_m3(self) -> float:
        return self.free_count * self.voxel**3

    def mark(self, origins: np.ndarray, ends: np.ndarray) -> int:
        """Mark voxels along rays ``origins[i] -> ends[i]`` (n, 3); returns how many are new."""
        if len(ends) == 0:
            return 0
        o = (np.asarray(origins, dtype=np.float32) - self._origin) / np.float32(self.voxel)
        e = (np.asarray(ends, dtype=np.float32) - self._origin) / np.float32(self.voxel)
        vec = e - o
        length = np.sqrt(np.einsum("ij,ij->i", vec, vec))
        unit = vec / np.maximum(length, np.float32(1e-6))[:, None]
        # Stop just short of the end point: a hit lies on a solid's surface.
        t = np.minimum(self._t[None, :], np.maximum(length - np.float32(1e-3), 0)[:, None])
        # Samples lie between the ends, so rays with both ends in the grid need no clipping.
        clip = not bool(np.all((e >= 0) & (e <= self._hi)) and np.all((o >= 0) & (o <= self._hi)))
        flat = self._axis(o[:, 0], unit[:, 0], t, 0, clip)
        flat += self._axis(o[:, 1], unit[:, 1], t, 1, clip)
        flat += self._axis(o[:, 2], unit[:, 2], t, 2, clip)
        flat = flat.ravel()
        new = flat[self._unseen[flat]]
        if len(new) == 0:
            return 0
        new = np.unique(new)
        self._unseen[new] = False
        self.seen_count += len(new)
        return len(new)

    def _axis(self, o: np.ndarray, u: np.ndarray, t: np.ndarray, axis: int, clip: bool,
              ) -> np.ndarray:
        f = u[:, None] * t
        f += o[:, None]
        if clip:
            np.clip(f, 0, self._hi[axis], out=f)
        i = f.astype(np.int32)
        if self._strides[axis] != 1:
            i *= self._strides[axis]
        return i

    def seen_grid(self) -> np.ndarray:
        """Bool (nx, ny, nz) of free voxels seen so far (for tests and pictures)."""
        unseen = self._unseen.reshape(self.shape)[1:-1, 1:-1, 1:-1]
        return self._free & ~unseen


def first_time(curve: list[tuple[float, float]], goal: float = 0.95) -> float | None:
    """T_tot: the first time the coverage curve [(t, fraction)] reaches ``goal``, or None."""
    for t, frac in curve:
        if frac >= goal:
            return t
    return None
