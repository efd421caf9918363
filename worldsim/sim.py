"""The world's state machine without any network: sense, cover, move, one tick at a time.

The server wraps it in the lockstep protocol; the benchmark and tests drive it directly.
The only randomness is the seeded start jitter, so the same world, settings, seed and
commands give the same trajectory.
"""

from __future__ import annotations

import time
from dataclasses import dataclass

import numpy as np

from swarm import wire
from swarm.config import WorldSettings
from worldsim.coverage import CoverageGrid
from worldsim.geometry import START_CLEARANCE, World, WorldError, clearance_2d
from worldsim.physics import BulletWorld, Motion, UavMotion
from worldsim.sensing import RayPattern, cast


class Simulation:
    def __init__(self, world: World, settings: WorldSettings, n_uavs: int, seed: int = 0) -> None:
        if n_uavs > len(world.starts):
            raise WorldError(f"world {world.name} has {len(world.starts)} start positions, "
                             f"{n_uavs} UAVs need more")
        self.world = world
        self.s = settings
        self.bullet = BulletWorld(world, settings.uav_radius, n_uavs)
        self.motion = Motion(self.bullet, settings)
        self.pattern = RayPattern.from_settings(settings)
        self.coverage = CoverageGrid(world, settings.coverage_voxel, settings.sense_range,
                                     uavs=n_uavs)
        rng = np.random.default_rng([seed, 0x57A7])
        self.uavs = [UavMotion(i, p, yaw=yaw) for i, (p, yaw) in
                     enumerate(jittered_starts(world, n_uavs, settings.start_jitter, rng))]
        self.k = 0
        self.rays_cast = 0
        self.cast_seconds = 0.0
        self._uncovered: list[tuple[np.ndarray, np.ndarray, np.ndarray]] = []
        self._moved: dict[int, bool] = {}
        """UAVs moved ahead in this tick (``advance``), and whether a collision began."""
        self._ahead: dict[int, _Cast] = {}
        """Rays of the next tick, cast at ``advance`` (their coverage counts once scanned)."""

    @property
    def t(self) -> float:
        return round(self.k * self.s.dt, 9)

    def senses_now(self) -> bool:
        return self.k % self.s.sense_every == 0

    def sense(self, uavs: list[int]) -> list[wire.Scan]:
        """Cast the rays of ``uavs`` now, mark coverage, and return their Scan messages."""
        scans = self.scan(uavs)
        self.cover()
        return scans

    def scan(self, uavs: list[int]) -> list[wire.Scan]:
        """Cast the rays of ``uavs`` now (those cast at ``advance`` are taken as they are)
        and return their Scan messages; the coverage they add is marked by ``cover`` (so the
        scans can leave before that work is done)."""
        ahead, self._ahead = self._ahead, {}
        if not uavs:
            return []
        rays = ahead | self._cast([i for i in uavs if i not in ahead], self.k)
        mine = [rays[i] for i in uavs]
        self._uncovered.append((np.concatenate([r.origins for r in mine]),
                                np.concatenate([r.ends for r in mine]),
                                np.repeat(np.asarray(uavs), [len(r.ends) for r in mine])))
        return [wire.Scan(k=self.k, t=self.t, uav=i, origin=_vec(self.uavs[i].position),
                          yaw=float(self.uavs[i].yaw), ends=r.ends, hits=r.hits)
                for i, r in zip(uavs, mine, strict=True)]

    def _cast(self, uavs: list[int], k: int) -> dict[int, _Cast]:
        """The rays of tick ``k`` of ``uavs`` from where they are, in one batch."""
        if not uavs:
            return {}
        scan_no = k // self.s.sense_every
        dirs = [self.pattern.directions(scan_no, self.uavs[i].yaw) for i in uavs]
        origins = np.concatenate([np.broadcast_to(self.uavs[i].position, d.shape)
                                  for i, d in zip(uavs, dirs, strict=True)])
        t0 = time.perf_counter()
        ends, hits = cast(self.bullet, origins, np.concatenate(dirs), self.s.sense_range)
        self.cast_seconds += time.perf_counter() - t0
        self.rays_cast += len(ends)
        n = self.pattern.count
        return {i: _Cast(origins[j * n:(j + 1) * n], ends[j * n:(j + 1) * n],
                         hits[j * n:(j + 1) * n]) for j, i in enumerate(uavs)}

    def cover(self) -> None:
        """Mark the coverage of the rays cast since the last call."""
        for origins, ends, owners in self._uncovered:
            self.coverage.mark(origins, ends, owners)
        self._uncovered.clear()

    def coverage_bound(self) -> float:
        """The most the coverage fraction can be once ``cover`` has marked the rays cast
        since its last call (a bound, so that what depends on the fraction reaching a goal
        can be decided before the marking is done)."""
        c = self.coverage
        most = sum(c.most_new(origins, ends) for origins, ends, _ in self._uncovered)
        return (c.seen_count + most) / c.free_count if c.free_count else 1.0

    def may_reach(self, goal: float) -> bool:
        """``coverage_bound() >= goal``, most often decided by a looser bound that needs no
        ray's length: no ray adds more than its samples (the tight bound is never above it)."""
        c = self.coverage
        unseen = c.free_count - c.seen_count
        most = sum(min(len(ends) * c.samples_per_ray, unseen) for _, ends, _ in self._uncovered)
        loose = (c.seen_count + most) / c.free_count if c.free_count else 1.0
        return loose >= goal and self.coverage_bound() >= goal

    def command(self, uav: int, path: np.ndarray) -> None:
        self.uavs[uav].command(path)

    def advance(self, uav: int, sense: bool) -> None:
        """Move ``uav`` for dt now, ahead of the others (UAVs move independently: they do not
        collide with each other, nor do rays see them), and with ``sense``, on the way to a
        sensing tick, cast its rays of that tick; ``step`` ends the tick."""
        if uav in self._moved:
            return
        self._moved[uav] = self.motion.step(self.uavs[uav])
        if sense and (self.k + 1) % self.s.sense_every == 0:
            self._ahead |= self._cast([uav], self.k + 1)

    def step(self) -> list[int]:
        """Move every UAV not moved ahead for dt; returns the UAVs whose collision began in
        this step."""
        moved, self._moved = self._moved, {}
        onsets = [m.uav for m in self.uavs
                  if (moved[m.uav] if m.uav in moved else self.motion.step(m))]
        self.k += 1
        return onsets

    def states(self) -> list[wire.UavState]:
        return [wire.UavState(uav=m.uav, position=_vec(m.position), velocity=_vec(m.velocity),
                              yaw=float(m.yaw), distance=float(m.distance),
                              collisions=m.collisions, lost=m.lost) for m in self.uavs]

    def poses(self) -> wire.Poses:
        return wire.Poses(k=self.k, t=self.t, uavs=self.states())

    @staticmethod
    def agent_ticks(tick: wire.Tick, scans: list[wire.Scan],
                    states: list[wire.UavState]) -> list[wire.AgentTick]:
        """Every UAV's one message of ``tick``, in the order of ``states`` (every UAV's, by
        id; docs/PROTOCOL.md, Tick k): the tick, its state when the tick lists it, its scan
        when it has one. UAVs the tick does not list get it too, so that a lost agent sees it
        is not part of it."""
        scan_of = {s.uav: s for s in scans}
        listed = set(tick.agents)
        return [wire.AgentTick(tick=tick, pose=state if state.uav in listed else None,
                               scan=scan_of.get(state.uav))
                for state in states]

    def coverage_msg(self) -> wire.Coverage:
        c = self.coverage
        return wire.Coverage(k=self.k, t=self.t, fraction=float(c.fraction),
                             seen_m3=float(c.seen_m3), free_m3=float(c.free_m3))

    def close(self) -> None:
        self.bullet.close()


@dataclass(frozen=True)
class _Cast:
    """One UAV's rays of one tick: origins (n, 3), end points (n, 3) float32, hits (n,)."""

    origins: np.ndarray
    ends: np.ndarray
    hits: np.ndarray


def _vec(v: np.ndarray) -> tuple[float, float, float]:
    return (float(v[0]), float(v[1]), float(v[2]))


def jittered_starts(world: World, n: int, jitter: float,
                    rng: np.random.Generator) -> list[tuple[np.ndarray, float]]:
    """(position, yaw) per UAV: the world's start moved by up to ``jitter`` in x, y to a point
    that keeps START_CLEARANCE to every wall (else the start itself), and a random heading."""
    out = []
    clear = None
    for i in range(n):
        start = world.starts[i].astype(float).copy()
        yaw = float(rng.uniform(-np.pi, np.pi)) if jitter > 0 else 0.0
        if jitter > 0:
            if clear is None:
                clear = _clearance(world, float(start[2]))
            for _ in range(50):
                r, a = jitter * np.sqrt(rng.uniform()), rng.uniform(0, 2 * np.pi)
                p = start + np.array([r * np.cos(a), r * np.sin(a), 0.0])
                if clear(p) >= START_CLEARANCE:
                    start = p
                    break
        out.append((start, yaw))
    return out


def _clearance(world: World, z: float, cell: float = 0.05):
    """Distance (m) from a point at height ``z`` to the nearest wall or box side."""
    dist = clearance_2d(world, z, cell)

    def at(p: np.ndarray) -> float:
        ij = np.floor((p[:2] - world.box_min[:2]) / cell).astype(int)
        if np.any(ij < 0) or np.any(ij >= dist.shape):
            return 0.0
        return float(dist[ij[0], ij[1]])

    return at
