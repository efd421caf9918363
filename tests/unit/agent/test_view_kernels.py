"""The compiled viewpoint checks (agent.view_kernels) against the numpy code they replaced,
kept here as the oracle: the same booleans, on random cells and on cells placed on the edges of
the view distance, the range and the cone, where a last-bit difference would show."""

from __future__ import annotations

import numpy as np
import pytest

from agent.view_kernels import EDGE, polyline_traversable, view_candidates
from agent.viewpoint import Sight, in_view


def oracle(eyes: np.ndarray, focus: np.ndarray, view_distance: float, sight: Sight) -> np.ndarray:
    """agent.viewpoint.view_cell's test before it was compiled."""
    return (np.linalg.norm(eyes - focus, axis=1) <= view_distance) & sight.covers(eyes, focus)


def edge_cells(rng: np.random.Generator, focus: np.ndarray, sight: Sight, view_distance: float,
               n: int) -> np.ndarray:
    """Cells from which the focus lies on (to rounding) the cone's edge, the range or the view
    distance."""
    az = rng.uniform(0, 2 * np.pi, n)
    el = rng.choice([-1.0, 1.0], n) * (sight.half_fov + rng.choice([-1, 0, 1], n) * 1e-16)
    r = rng.choice([sight.range, view_distance, 0.5 * view_distance], n)
    away = np.stack([np.cos(el) * np.cos(az), np.cos(el) * np.sin(az), np.sin(el)], axis=1)
    at_range = focus - r[:, None] * away
    level = focus - np.stack([r, np.zeros(n), np.zeros(n)], axis=1)  # exactly at r
    return np.ascontiguousarray(np.vstack([at_range, level]))


@pytest.mark.parametrize("seed", range(6))
def test_in_view_gives_the_numpy_booleans(seed):
    rng = np.random.default_rng(seed)
    sight = Sight(range=float(rng.uniform(2, 6)), half_fov=float(np.radians(rng.uniform(20, 60))))
    view_distance = float(rng.uniform(1.5, 5))
    focus = rng.uniform(-5, 5, 3)
    eyes = np.ascontiguousarray(np.vstack([
        focus + rng.uniform(-6, 6, (4000, 3)),
        np.round(focus + rng.uniform(-6, 6, (4000, 3)), 1) + 0.05,  # cell centres, voxel 0.1
        edge_cells(rng, focus, sight, view_distance, 2000),
    ]))
    got = in_view(eyes, focus, view_distance, sight)
    assert np.array_equal(got, oracle(eyes, focus, view_distance, sight))
    assert got.any() and not got.all()


def test_cells_on_the_cones_edge_are_left_to_numpy():
    sight = Sight(range=4.0, half_fov=float(np.radians(45.0)))
    focus = np.zeros(3)
    eyes = np.array([[-1.0, 0.0, -1.0], [-1.0, 0.0, -0.5], [-1.0, 0.0, -2.0]])
    status = view_candidates(eyes, focus, 5.0, sight.range, sight.half_fov, 1e-9)
    assert status.tolist() == [EDGE, 1, 0]
    assert in_view(eyes, focus, 5.0, sight).tolist() == oracle(eyes, focus, 5.0, sight).tolist()


def path_oracle(rest: np.ndarray, step: float, origin: np.ndarray, cell: float,
                trav: np.ndarray) -> bool:
    """agent.flight's ``_path_clear`` sampling before it was compiled, with
    ``FreeSpace.is_traversable``'s cell lookup."""
    seg = np.diff(rest, axis=0)
    n = np.maximum(np.ceil(np.linalg.norm(seg, axis=1) / step).astype(int), 1)
    samples = np.vstack([a + np.outer(np.arange(m) / m, d)
                         for a, d, m in zip(rest[:-1], seg, n, strict=True)] + [rest[-1:]])
    ijk = np.floor((samples - origin) / cell).astype(np.int64)
    ok = np.all((ijk >= 0) & (ijk < np.asarray(trav.shape)), axis=-1)
    return bool((ok & trav[tuple(np.where(ok[:, None], ijk, 0).T)]).all())


@pytest.mark.parametrize("seed", range(4))
def test_polyline_traversable_gives_the_numpy_answer(seed):
    rng = np.random.default_rng(seed)
    cell, origin = 0.2, np.array([-1.0, -2.0, 0.0])
    trav = rng.random((30, 25, 12)) < 0.97
    answers = []
    for _ in range(400):
        k = int(rng.integers(2, 6))
        # float32 waypoints like the commanded paths', some on cell boundaries, some outside
        rest = origin + rng.uniform(-0.3, 1.05, 3) * np.array([6.0, 5.0, 2.4]) \
            + np.cumsum(rng.normal(0, 0.4, (k, 3)), axis=0)
        rest = np.where(rng.random((k, 3)) < 0.2, np.round(rest / cell) * cell, rest)
        rest = rest.astype(np.float32).astype(np.float64)
        seg = np.diff(rest, axis=0)
        n = np.maximum(np.ceil(np.linalg.norm(seg, axis=1) / 0.1).astype(np.int64), 1)
        got = polyline_traversable(rest, n, origin, cell, trav)
        assert got == path_oracle(rest, 0.1, origin, cell, trav)
        answers.append(got)
    assert any(answers) and not all(answers)
