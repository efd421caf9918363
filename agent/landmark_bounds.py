"""Lower bounds on sums of distances from landmark rows (triangle inequality), vectorized.

For a landmark a with a known row, |d(a, u) - d(a, v)| <= d(u, v), so any cached row bounds
S(v) = sum_u w_u d(v, u) from below without computing v's own row. The generic exact medoid
search (agent/medoids.py `pruned_medoid`) prunes with these; every bound is valid, so pruning
never changes a result. The 2-core search compiles its own (agent/medoid_kernels.py).
"""

from __future__ import annotations

import numpy as np


def abs_dev_sums(x: np.ndarray, at: np.ndarray | None = None) -> np.ndarray:
    """out[r, i] = sum_j |x[r, j] - x[r, at[i]]| for a (rows, m) block (`at`: all columns).

    Sort each row once; a query's sum is x_v (2i - m) + total - 2 prefix_i, with i the number
    of entries below x_v, found by one searchsorted on the rows laid end to end.
    """
    x = np.atleast_2d(x)
    rows, m = x.shape
    q = x if at is None else x[:, at]
    xs = np.sort(x, axis=1)
    prefix = np.zeros((rows, m + 1))
    np.cumsum(xs, axis=1, out=prefix[:, 1:])
    lo, hi = float(xs[:, 0].min()), float(xs[:, -1].max())
    step = (hi - lo) + 1.0
    shift = (np.arange(rows) * step)[:, None]
    i = np.searchsorted((xs - lo + shift).ravel(), (q - lo + shift).ravel()).reshape(q.shape)
    i -= (np.arange(rows) * m)[:, None]
    p_i = np.take_along_axis(prefix, i, axis=1)
    return q * (2 * i - m) + prefix[:, -1:] - 2 * p_i


def tighten_with_rows(bound: np.ndarray, block: np.ndarray, at: np.ndarray) -> np.ndarray:
    """Raise bound[k] (candidate at[k]) with the abs-deviation bounds of finite rows."""
    block = block[np.all(np.isfinite(block), axis=1)]
    if len(block) == 0 or len(at) == 0:
        return bound
    return np.maximum(bound, abs_dev_sums(block, at).max(axis=0))
