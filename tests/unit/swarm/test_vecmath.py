"""swarm.vecmath: BLAS-free small-vector arithmetic, summed left to right in IEEE doubles."""

from __future__ import annotations

import math

import numpy as np
from hypothesis import given
from hypothesis import strategies as st

from swarm import vecmath

finite = st.floats(-1e6, 1e6, allow_nan=False)
vec3 = st.lists(finite, min_size=3, max_size=3)


@given(vec3, vec3)
def test_dot_is_the_left_to_right_sum_of_products(a: list[float], b: list[float]) -> None:
    assert vecmath.dot(np.array(a), b) == (a[0] * b[0] + a[1] * b[1]) + a[2] * b[2]
    assert vecmath.norm(a) == math.sqrt(vecmath.dot(a, a))


@given(st.lists(vec3, min_size=1, max_size=6), vec3)
def test_rows_products_are_each_rows_dot(rows: list[list[float]], v: list[float]) -> None:
    r = np.array(rows)
    assert vecmath.dot_rows(r, v).tolist() == [vecmath.dot(x, v) for x in rows]
    m = np.array([v, [1.0, -2.0, 0.5], [0.0, 3.0, 1.0]])
    got = vecmath.matmul_rows(r, m)
    assert got.shape == (len(rows), 3)
    assert got.tolist() == [[vecmath.dot(x, m[:, j]) for j in range(3)] for x in rows]
    assert np.allclose(got, r @ m, rtol=1e-12, atol=1e-6)


def test_lengths_of_known_vectors() -> None:
    assert vecmath.norm([3.0, 4.0, 0.0]) == 5.0
    assert vecmath.norm(np.zeros(3)) == 0.0
    assert vecmath.norm((1.0, 2.0)) == math.sqrt(5.0)


@given(st.lists(st.floats(-1e6, 1e6), min_size=3, max_size=3),
       st.lists(st.floats(-1e6, 1e6), min_size=3, max_size=3))
def test_the_3_vector_forms_are_norm_and_dot_to_the_bit(a, b) -> None:
    assert vecmath.norm3(a) == vecmath.norm(a)
    assert math.copysign(1, vecmath.dot3(a, b)) == math.copysign(1, vecmath.dot(a, b))
    assert vecmath.dot3(a, b) == vecmath.dot(a, b)
