"""Small-vector arithmetic that gives the same last bit on every CPU.

numpy hands a 1-D ``np.linalg.norm``, ``a.dot(b)`` and ``@`` of float arrays to BLAS, whose
kernel OpenBLAS picks by CPU: a dot there may fuse multiply-adds or sum in another order, so
its last bit depends on the machine, and a run whose choices hinge on it went another way on
another CPU (``OPENBLAS_CORETYPE`` moved a K-medoid run). Every process's run arithmetic uses
these instead: plain IEEE products summed left to right, in Python floats.
"""

from __future__ import annotations

import math
from collections.abc import Sequence

import numpy as np


def dot(a: np.ndarray | Sequence[float], b: np.ndarray | Sequence[float]) -> float:
    """Sum of products, left to right."""
    total = 0.0
    for x, y in zip(_floats(a), _floats(b), strict=True):
        total += x * y
    return total


def norm(v: np.ndarray | Sequence[float]) -> float:
    """Euclidean length: the square root of ``dot(v, v)`` (correctly rounded)."""
    total = 0.0
    for x in _floats(v):  # v read once
        total += x * x
    return math.sqrt(total)


def dot3(a: Sequence[float], b: Sequence[float]) -> float:
    """:func:`dot` of two 3-vectors already in Python floats (the same sum, from 0.0, so signed
    zeros come out as there), without converting them: a hot path's form."""
    return 0.0 + a[0] * b[0] + a[1] * b[1] + a[2] * b[2]


def norm3(v: Sequence[float]) -> float:
    """:func:`norm` of a 3-vector already in Python floats, without converting it."""
    return math.sqrt(v[0] * v[0] + v[1] * v[1] + v[2] * v[2])


def dot_rows(rows: np.ndarray, v: np.ndarray | Sequence[float]) -> np.ndarray:
    """``rows @ v`` for (n, k) rows: column products summed left to right, elementwise."""
    r = np.asarray(rows, dtype=np.float64)
    w = _floats(v)
    out = r[:, 0] * w[0]
    for j in range(1, len(w)):
        out = out + r[:, j] * w[j]
    return out


def matmul_rows(rows: np.ndarray, m: np.ndarray) -> np.ndarray:
    """``rows @ m`` for (n, k) rows and a (k, p) matrix, each column by :func:`dot_rows`."""
    mat = np.asarray(m, dtype=np.float64)
    return np.stack([dot_rows(rows, mat[:, j]) for j in range(mat.shape[1])], axis=1)


def _floats(v: np.ndarray | Sequence[float]) -> list[float]:
    return np.asarray(v, dtype=np.float64).reshape(-1).tolist()
