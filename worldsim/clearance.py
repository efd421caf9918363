"""Where a UAV is provably clear of every solid: contact queries there can be skipped.

A coarse grid over the world (padded) flags the cells from whose every point each solid box
is farther than ``reach``: the exact point-to-box distance from the cell's centre, less half
the cell's diagonal, exceeds it. pybullet's sphere-box distance is never below the exact
one, so a query with a margin under ``reach`` minus the radius finds nothing anywhere in
such a cell. Outside the grid nothing is clear (the query is asked).
"""

from __future__ import annotations

import math

import numpy as np

from worldsim.geometry import Box

CELL = 0.2
"""Metres per side of a grid cell: fine enough to clear most of a 1 m wide corridor, coarse
enough to build in tens of ms for the largest world."""
PAD = 1.0
"""Metres the grid reaches beyond the world's box on every side."""


class Clearance:
    def __init__(self, solids: tuple[Box, ...], box_min: np.ndarray, box_max: np.ndarray,
                 reach: float, cell: float = CELL) -> None:
        self.cell = cell
        self.reach = reach
        self.lo = np.asarray(box_min, dtype=float) - PAD
        shape = np.ceil((np.asarray(box_max, dtype=float) + PAD - self.lo) / cell).astype(int)
        self.shape = (int(shape[0]), int(shape[1]), int(shape[2]))
        near = np.zeros(self.shape, dtype=bool)
        grow = reach + cell * math.sqrt(3) / 2  # from the centre to the cell's far corner
        for box in solids:
            _mark_near(near, box, self.lo, cell, grow)
        self.clear = ~near
        self._lo = (float(self.lo[0]), float(self.lo[1]), float(self.lo[2]))

    def is_clear(self, p: np.ndarray) -> bool:
        """Whether every solid is farther than ``reach`` from the point ``p``."""
        return self.is_clear_at(float(p[0]), float(p[1]), float(p[2]))

    def is_clear_at(self, x: float, y: float, z: float) -> bool:
        """``is_clear`` of the point (x, y, z)."""
        lo, h, n = self._lo, self.cell, self.shape
        u, v, w = (x - lo[0]) / h, (y - lo[1]) / h, (z - lo[2]) / h
        if not (0.0 <= u < n[0] and 0.0 <= v < n[1] and 0.0 <= w < n[2]):  # NaN too
            return False
        return bool(self.clear[int(u), int(v), int(w)])  # int() floors what is >= 0


def box_distance(box: Box, points: np.ndarray) -> np.ndarray:
    """Exact distance (m) from each of ``points`` (n, 3) to the solid ``box`` (0 inside)."""
    local = np.asarray(points, dtype=float) - np.array(box.center)
    c, s = math.cos(box.yaw), math.sin(box.yaw)
    u = c * local[:, 0] + s * local[:, 1]
    v = -s * local[:, 0] + c * local[:, 1]
    half = np.array(box.size) / 2
    q = np.maximum(np.abs(np.stack([u, v, local[:, 2]], axis=1)) - half, 0.0)
    return np.sqrt((q * q).sum(axis=1))


def _mark_near(near: np.ndarray, box: Box, lo: np.ndarray, cell: float, grow: float) -> None:
    """Flag the cells whose centre is within ``grow`` of ``box``."""
    (xc, yc, zc), (hx, hy, hz) = box.center, (d / 2 for d in box.size)
    c, s = math.cos(box.yaw), math.sin(box.yaw)
    ex, ey = hx * abs(c) + hy * abs(s), hx * abs(s) + hy * abs(c)  # the footprint's extent
    bounds = [(xc - ex, xc + ex), (yc - ey, yc + ey), (zc - hz, zc + hz)]
    idx = []
    for a, (b0, b1) in enumerate(bounds):
        i0 = max(0, math.floor((b0 - grow - lo[a]) / cell - 0.5))
        i1 = min(near.shape[a], math.ceil((b1 + grow - lo[a]) / cell + 0.5))
        if i0 >= i1:
            return
        idx.append(np.arange(i0, i1))
    xs, ys, zs = (lo[a] + (idx[a] + 0.5) * cell for a in range(3))
    # The distance splits into a horizontal part (the box's yaw) and a vertical one, which is
    # 0 over the box's height: those layers share one mask, the few above and below get theirs.
    dx, dy = xs[:, None] - xc, ys[None, :] - yc
    u = np.maximum(np.abs(c * dx + s * dy) - hx, 0.0)
    v = np.maximum(np.abs(-s * dx + c * dy) - hy, 0.0)
    flat = u * u + v * v
    w = np.maximum(np.abs(zs - zc) - hz, 0.0)
    rows = slice(int(idx[0][0]), int(idx[0][-1]) + 1)
    cols = slice(int(idx[1][0]), int(idx[1][-1]) + 1)
    level = np.flatnonzero(w == 0.0)
    if level.size:
        k0, k1 = int(idx[2][level[0]]), int(idx[2][level[-1]]) + 1
        near[rows, cols, k0:k1] |= (flat <= grow * grow)[:, :, None]
    for j in np.flatnonzero((w > 0.0) & (w <= grow)):
        near[rows, cols, int(idx[2][j])] |= flat <= grow * grow - w[j] * w[j]
