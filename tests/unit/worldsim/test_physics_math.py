"""The motion's norm and clamp, to the bit (the flight depends on them).

The norm is ``swarm.vecmath.norm``: the left-to-right IEEE length, not numpy's, whose 1-D norm
is a BLAS dot and so differs in its last bit from one CPU's kernel to another's."""

from __future__ import annotations

import math

import numpy as np

from swarm.vecmath import norm
from worldsim.physics import clamp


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
