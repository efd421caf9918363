"""The clearance grid skips only contact queries that pybullet would answer with nothing."""

from __future__ import annotations

import numpy as np
import pytest

from worldsim.clearance import Clearance, box_distance
from worldsim.geometry import Box, World
from worldsim.physics import CLEAR_SLACK, CONTACT_EPS, BulletWorld
from worldsim.worlds import load_world

RADIUS = 0.25
YAWED = World("yawed", np.zeros(3), np.array([6.0, 5.0, 3.0]),
              (Box((2.0, 2.0, 1.5), (2.0, 0.2, 3.2), 0.5),
               Box((4.5, 3.0, 1.0), (0.3, 1.5, 2.0), -1.1),
               Box((3.0, 4.2, 2.5), (1.0, 1.0, 0.4))),
              np.array([[0.5, 0.5, 1.0]]))


def _points(world: World, n: int, rng: np.random.Generator) -> np.ndarray:
    """Random points in the box and beyond, half of them near a solid's surface."""
    lo, hi = world.box_min - 0.5, world.box_max + 0.5
    anywhere = rng.uniform(lo, hi, size=(n // 2, 3))
    boxes = world.solids()
    near = []
    for _ in range(n - n // 2):
        b = boxes[rng.integers(len(boxes))]
        c, s = np.cos(b.yaw), np.sin(b.yaw)
        local = rng.uniform(-0.5, 0.5, 3) * (np.array(b.size) + 1.2)
        near.append(np.array(b.center) + [c * local[0] - s * local[1],
                                          s * local[0] + c * local[1], local[2]])
    return np.concatenate([anywhere, near])


@pytest.mark.parametrize("name", ["yawed", "small", "maze"])
def test_a_clear_point_has_no_contact_even_with_most_of_the_slack(name: str) -> None:
    world = YAWED if name == "yawed" else load_world(name)
    bullet = BulletWorld(world, RADIUS, 1)
    try:
        rng = np.random.default_rng(7)
        # Most of the slack: the bound holds against pybullet itself, not by a wide margin.
        margin = CONTACT_EPS + 0.8 * CLEAR_SLACK
        clear = 0
        for p in _points(world, 3000, rng):
            if bullet.clearance.is_clear(p):
                clear += 1
                assert bullet.query(0, p, margin) == [], p
                assert bullet.contacts(0, p, CONTACT_EPS) == []
            else:
                assert _same(bullet.contacts(0, p, CONTACT_EPS), bullet.query(0, p, CONTACT_EPS))
        assert clear > 300  # the grid clears much of the open space: the skip does something
    finally:
        bullet.close()


def test_contacts_with_a_wider_margin_are_never_skipped() -> None:
    bullet = BulletWorld(YAWED, RADIUS, 1)
    try:
        normal = np.array([-np.sin(0.5), np.cos(0.5), 0.0])  # off the yawed wall's face
        p = next(p for p in (np.array([2.0, 2.0, 1.5]) + normal * d for d in (0.5, 0.6, 0.7))
                 if bullet.clearance.is_clear(p))
        assert bullet.contacts(0, p, CONTACT_EPS) == []
        assert bullet.contacts(0, p, 1.0) != []
    finally:
        bullet.close()


def test_box_distance_matches_dense_sampling_of_the_box() -> None:
    rng = np.random.default_rng(3)
    box = Box((1.0, -2.0, 0.5), (1.5, 0.4, 1.0), 0.7)
    c, s = np.cos(box.yaw), np.sin(box.yaw)
    g = np.stack(np.meshgrid(*[np.linspace(-h / 2, h / 2, 31) for h in box.size]), -1)
    g = g.reshape(-1, 3)
    solid = np.array(box.center) + np.stack([c * g[:, 0] - s * g[:, 1],
                                             s * g[:, 0] + c * g[:, 1], g[:, 2]], 1)
    pts = rng.uniform([-1, -4, -1.5], [3, 0, 2.5], size=(200, 3))
    dense = np.linalg.norm(pts[:, None, :] - solid[None], axis=2).min(axis=1)
    exact = box_distance(box, pts)
    assert np.all(exact <= dense + 1e-9)
    assert np.all(dense - exact < 0.06)  # the samples lie 0.05 m apart at most


def test_outside_the_grid_nothing_is_clear() -> None:
    grid = Clearance(YAWED.solids(), YAWED.box_min, YAWED.box_max, 0.3)
    assert not grid.is_clear(np.array([-5.0, 1.0, 1.0]))
    assert not grid.is_clear(np.array([1.0, 1.0, 50.0]))
    assert not grid.is_clear(np.array([1.0, np.nan, 1.0]))
    assert not grid.is_clear(np.array([np.inf, 1.0, 1.0]))


def _same(a: list[tuple[np.ndarray, float]], b: list[tuple[np.ndarray, float]]) -> bool:
    return len(a) == len(b) and all(np.array_equal(n1, n2) and d1 == d2
                                    for (n1, d1), (n2, d2) in zip(a, b, strict=True))
