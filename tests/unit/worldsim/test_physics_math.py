"""The motion's norm and clamp, to the bit (the flight depends on them).

The norm is ``swarm.vecmath.norm``: the left-to-right IEEE length, not numpy's, whose 1-D norm
is a BLAS dot and so differs in its last bit from one CPU's kernel to another's."""

from __future__ import annotations

import math

import numpy as np

from swarm import vecmath
from swarm.config import BRAKE_FRACTION, WorldSettings
from swarm.vecmath import norm
from worldsim.physics import (
    ARRIVE_EPS,
    PASS_RADIUS,
    UavMotion,
    clamp,
    desired_velocity,
    limit_velocity,
    turn_speed,
)


def test_the_motions_norm_is_the_left_to_right_length_to_the_bit() -> None:
    rng = np.random.default_rng(3)
    for scale in (1e-12, 1e-3, 1.0, 7.3, 1e6):
        for v in rng.normal(size=(5000, 3)) * scale:
            x, y, z = v.tolist()
            assert norm(v) == math.sqrt(x * x + y * y + z * z)
    assert norm(np.zeros(3)) == 0.0


def test_clamp_is_numpys_clip_to_the_bit() -> None:
    rng = np.random.default_rng(4)
    for x in [*(rng.normal(size=5000) * 2), -0.0, 0.0, -1.0, 1.0, math.inf, -math.inf]:
        ours, theirs = clamp(float(x), -1.0, 1.0), float(np.clip(x, -1.0, 1.0))
        assert ours == theirs and math.copysign(1, ours) == math.copysign(1, theirs)
    assert math.isnan(clamp(math.nan, -1.0, 1.0))


# The motion's numpy arithmetic before it moved to Python floats, as it was: the floats must
# round the same, signed zeros included (a -0.0 could turn a yaw from pi to -pi).


def _old_turn_speed(max_speed: float, a: np.ndarray, b: np.ndarray) -> float:
    na, nb = norm(a), norm(b)
    if na < 1e-9 or nb < 1e-9:
        return 0.0
    cos = clamp(vecmath.dot(a, b) / (na * nb), -1.0, 1.0)
    return max_speed * ((1.0 + cos) / 2.0) ** 2


def _old_passes(m: UavMotion) -> bool:
    to = m.path[m.target] - m.position
    here = norm(to)
    if here >= PASS_RADIUS:
        return False
    return here < 1e-6 or vecmath.dot(m.velocity, to) >= 0.0 or \
        vecmath.dot(m.velocity, m.path[m.target + 1] - m.position) >= 0.0


def _old_desired(m: UavMotion, s: WorldSettings) -> np.ndarray:
    path = m.path
    while m.target < len(path) - 1 and _old_passes(m):
        m.target += 1
    if m.target >= len(path):
        return np.zeros(3)
    to = path[m.target] - m.position
    dist = norm(to)
    last = m.target == len(path) - 1
    if last and dist < ARRIVE_EPS:
        return np.zeros(3)
    v_end = 0.0 if last else _old_turn_speed(s.max_speed, to,
                                             path[m.target + 1] - path[m.target])
    brake = BRAKE_FRACTION * s.max_accel
    speed = min(s.max_speed, math.sqrt(v_end**2 + 2.0 * brake * max(0.0, dist - ARRIVE_EPS)))
    if last:
        speed = min(speed, dist / s.dt)
    return to / dist * speed


def _old_limit(v: np.ndarray, want: np.ndarray, s: WorldSettings) -> np.ndarray:
    budget = s.max_accel * s.dt
    speed_want = norm(want)
    if speed_want < 1e-9:
        dv = -v
        n = norm(dv)
        return v + (dv * (budget / n) if n > budget else dv)
    d = want / speed_want
    par = vecmath.dot(v, d)
    perp = v - par * d
    n_perp = norm(perp)
    fix = min(n_perp, budget)
    if n_perp > 0:
        perp = perp * (1.0 - fix / n_perp)
    rest = math.sqrt(max(0.0, budget**2 - fix**2))
    par += clamp(speed_want - par, -rest, rest)
    v = par * d + perp
    speed = norm(v)
    return v * (s.max_speed / speed) if speed > s.max_speed else v


def _bits(v) -> bytes:
    return np.asarray(v, dtype=np.float64).tobytes()  # -0.0 and 0.0 differ here


def _vectors(rng: np.random.Generator, n: int) -> np.ndarray:
    """Random 3-vectors, some with zero and signed-zero components, some tiny."""
    v = rng.normal(size=(n, 3)) * rng.choice([1e-10, 0.05, 1.0, 3.0], size=(n, 1))
    v[rng.random((n, 3)) < 0.25] = 0.0
    v[rng.random((n, 3)) < 0.25] = -0.0
    return v


def test_the_float_motion_rounds_as_the_numpy_motion_did() -> None:
    rng = np.random.default_rng(11)
    s = WorldSettings()
    vs, wants = _vectors(rng, 20000), _vectors(rng, 20000)
    for v, want in zip(vs, wants, strict=True):
        assert _bits(limit_velocity(v.tolist(), want.tolist(), s)) == _bits(_old_limit(v, want, s))
    for _ in range(3000):
        n = int(rng.integers(1, 5))
        path = rng.normal(size=(n, 3)) * rng.choice([0.1, 0.5, 3.0])
        if n > 1 and rng.random() < 0.3:
            path[1] = path[0]  # a repeated waypoint: no turn
        pos = path[0] + _vectors(rng, 1)[0] * 0.3
        vel = _vectors(rng, 1)[0]
        ours, theirs = UavMotion(0, pos.copy(), vel.copy()), UavMotion(0, pos.copy(), vel.copy())
        ours.command(path)
        theirs.command(path)
        assert _bits(desired_velocity(ours, s)) == _bits(_old_desired(theirs, s))
        assert ours.target == theirs.target
        a, b = _vectors(rng, 2)
        assert turn_speed(1.1, a.tolist(), b.tolist()) == _old_turn_speed(1.1, a, b)
