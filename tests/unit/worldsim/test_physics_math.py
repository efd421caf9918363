"""The motion's own norm and clamp give numpy's values to the bit (the flight depends on them)."""

from __future__ import annotations

import math

import numpy as np

from worldsim.physics import clamp, norm3


def test_norm3_is_numpys_norm_to_the_bit() -> None:
    rng = np.random.default_rng(3)
    for scale in (1e-12, 1e-3, 1.0, 7.3, 1e6):
        for v in rng.normal(size=(5000, 3)) * scale:
            assert norm3(v) == float(np.linalg.norm(v))
    assert norm3(np.zeros(3)) == 0.0


def test_clamp_is_numpys_clip_to_the_bit() -> None:
    rng = np.random.default_rng(4)
    for x in [*(rng.normal(size=5000) * 2), -0.0, 0.0, -1.0, 1.0, math.inf, -math.inf]:
        ours, theirs = clamp(float(x), -1.0, 1.0), float(np.clip(x, -1.0, 1.0))
        assert ours == theirs and math.copysign(1, ours) == math.copysign(1, theirs)
    assert math.isnan(clamp(math.nan, -1.0, 1.0))
