"""Compiled hot loops of the viewpoint search and the path check (numba, cached on disk like
agent/kernels.py).

Every kernel and whatever it calls live in this file: numba's cache does not notice a change
in another file a cached kernel calls into. Each computes what the numpy code it replaced
computed, in the same floating-point order (no fastmath), so the booleans are the same; the
one exception is the cone's ``arctan2``, which numpy may evaluate with a vector library that
differs from libm's ``atan2`` in the last bit: the kernel leaves angles within ``CONE_MARGIN``
of the cone's edge to numpy (``agent.viewpoint.view_cell``).
"""

from __future__ import annotations

import math

import numpy as np
from numba import njit

OUT, IN, EDGE = 0, 1, 2
"""A candidate's cone status: outside, inside, too close to the edge for libm to decide."""
CONE_MARGIN = 1e-9
"""Radians: far beyond the few ulps (< 1e-15 rad) by which two atan2 implementations differ,
so outside the margin both give the same answer to ``angle <= half_fov``."""


@njit(cache=True, nogil=True)
def view_candidates(centres, focus, view_distance, reach, half_fov, margin):
    """Per row of ``centres``: whether ``focus`` lies within ``view_distance`` and within the
    sensor's cone (``reach``, ``half_fov``) from there; EDGE where the angle is within
    ``margin`` of ``half_fov`` (the caller decides those with numpy). The distances are
    numpy's ``norm`` (squares summed left to right)."""
    out = np.zeros(centres.shape[0], np.int8)
    for r in range(centres.shape[0]):
        dx = focus[0] - centres[r, 0]
        dy = focus[1] - centres[r, 1]
        dz = focus[2] - centres[r, 2]
        flat2 = dx * dx + dy * dy
        dist = np.sqrt(flat2 + dz * dz)
        if not (dist <= view_distance and dist <= reach):
            continue
        angle = abs(math.atan2(dz, np.sqrt(flat2)))
        if angle <= half_fov - margin:
            out[r] = IN
        elif angle <= half_fov + margin:
            out[r] = EDGE
    return out


@njit(cache=True, nogil=True)
def polyline_traversable(pts, steps, origin, cell, trav):
    """Whether every sample of the polyline ``pts`` lies in a traversable cell of ``trav``
    (3-D): segment i sampled at ``pts[i] + (j / steps[i]) * (pts[i + 1] - pts[i])`` for
    j < steps[i], then the last point; the cell of a point is ``floor((p - origin) / cell)``
    (agent.flight's ``_path_clear``, sample for sample)."""
    shape = trav.shape
    q = np.empty(3, np.int64)
    for i in range(pts.shape[0]):
        last = i == pts.shape[0] - 1
        m = 1 if last else steps[i]
        for j in range(m):
            for c in range(3):
                p = pts[i, c] if last else pts[i, c] + (j / m) * (pts[i + 1, c] - pts[i, c])
                q[c] = int(np.floor((p - origin[c]) / cell))
            if not (0 <= q[0] < shape[0] and 0 <= q[1] < shape[1] and 0 <= q[2] < shape[2]) \
                    or not trav[q[0], q[1], q[2]]:
                return False
    return True


def warm_kernels() -> None:
    """Compile (or load from the cache) every kernel for the argument types the viewpoint
    search passes (launch/kernel_cache.py runs this once per install)."""
    from numba import types as t

    f8 = t.float64
    view_candidates.compile((f8[:, ::1], f8[::1], f8, f8, f8, f8))
    polyline_traversable.compile((f8[:, ::1], t.int64[::1], f8[::1], f8,
                                  t.Array(t.boolean, 3, "C")))
