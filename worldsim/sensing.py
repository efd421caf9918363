"""Depth rays: a rotating spherical-band pattern cast with pybullet's ``rayTestBatch``.

The pattern is ``rays_h`` azimuths (360 degrees) by ``rays_v`` elevations spread over
``fov_v_deg`` about the horizon (120 degrees reaches the floor 1.25 m below and the ceiling
1.95 m above within 4 m). Each scan shifts both grids by a fraction of their step taken
from the R2 low-discrepancy sequence, so successive sparse scans interleave and fill space
densely over time instead of re-casting the same rays. All UAVs' rays of a tick go in as
few batches as possible, each below pybullet's limit, with numpy input; only the hit
fraction is read back, so converting results stays cheap.
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from operator import itemgetter

import numpy as np

from swarm.config import WorldSettings
from worldsim.physics import BulletWorld, pb

MAX_BATCH = 16383
"""rayTestBatch silently returns nothing for 16384 rays or more."""
RAY_THREADS = 1
"""Bullet's threads per batch: a second one cut the wall time of 864 rays by ~13% on a quiet
machine but cost ~25% more CPU (660 against 520 us), and every process shares the cores."""
_FRACTION = itemgetter(2)
"""A hit's fraction of the ray, in pybullet's result tuple."""
_R2 = 1.32471795724474602596
"""The plastic number: 1/g and 1/g^2 make the 2-D R2 sequence."""


@dataclass(frozen=True)
class RayPattern:
    rays_h: int
    rays_v: int
    fov_v: float
    """Vertical field of view in radians."""
    rotate: bool = True

    @classmethod
    def from_settings(cls, s: WorldSettings) -> RayPattern:
        return cls(s.rays_h, s.rays_v, math.radians(s.fov_v_deg), s.ray_rotation)

    @property
    def count(self) -> int:
        return self.rays_h * self.rays_v

    def offsets(self, scan: int) -> tuple[float, float]:
        """Fractions of a step by which scan number ``scan`` shifts the azimuth/elevation grids."""
        if not self.rotate:
            return 0.5, 0.5
        return (0.5 + scan / _R2) % 1.0, (0.5 + scan / _R2**2) % 1.0

    def directions(self, scan: int, yaw: float = 0.0) -> np.ndarray:
        """Unit vectors (rays_h * rays_v, 3), world frame, for scan number ``scan``."""
        fh, fv = self.offsets(scan)
        az = yaw + (np.arange(self.rays_h) + fh) * (2 * math.pi / self.rays_h)
        el = -self.fov_v / 2 + (np.arange(self.rays_v) + fv) * (self.fov_v / self.rays_v)
        ce, se = np.cos(el), np.sin(el)
        d = np.empty((self.rays_h, self.rays_v, 3))
        d[..., 0] = np.cos(az)[:, None] * ce[None, :]
        d[..., 1] = np.sin(az)[:, None] * ce[None, :]
        d[..., 2] = se[None, :]
        return d.reshape(-1, 3)


def cast(bullet: BulletWorld, origins: np.ndarray, dirs: np.ndarray, max_range: float,
         ) -> tuple[np.ndarray, np.ndarray]:
    """Rays from ``origins`` (n, 3) along unit ``dirs`` (n, 3) against the world's mesh
    (a client of its own without UAV bodies: UAVs are transparent to each other's rays).

    Returns end points (n, 3) float32 (the hit, or the ray's full range) and hit flags (n,).
    """
    starts = np.ascontiguousarray(origins, dtype=np.float64)
    ends = starts + dirs * max_range
    frac = np.ones(len(starts))
    for i in range(0, len(starts), MAX_BATCH):
        res = pb.rayTestBatch(starts[i:i + MAX_BATCH], ends[i:i + MAX_BATCH],
                              numThreads=RAY_THREADS, physicsClientId=bullet.ray_client)
        frac[i:i + len(res)] = np.fromiter(map(_FRACTION, res), dtype=np.float64,
                                           count=len(res))
    hits = frac < 1.0
    out = starts + (ends - starts) * frac[:, None]
    return out.astype(np.float32), hits
