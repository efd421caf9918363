"""UAV motion: kinematic, velocity- and acceleration-limited, with pybullet collision queries.

Each UAV is a sphere body in a pybullet DIRECT world holding every solid of the World as
static boxes. A UAV follows its commanded path's waypoints in order. It moves in
sub-steps no longer than a fifth of its radius, so it cannot tunnel through a 0.2 m wall;
a sub-step that ends inside a solid is pushed back out along the contact normal and the
velocity into the wall is cancelled (the UAV stops at the wall, or slides along it).
A collision is counted once per contact onset.
"""

from __future__ import annotations

import ctypes
import math
import os
import sys
from collections.abc import Sequence
from dataclasses import dataclass, field
from types import ModuleType

import numpy as np

from swarm import vecmath
from swarm.config import BRAKE_FRACTION, WorldSettings
from worldsim.clearance import Clearance
from worldsim.geometry import Box, World

CONTACT_EPS = 1e-3
"""Closer than this (m) to a solid counts as touching it."""
CLEAR_SLACK = 0.05
"""Metres beyond radius + CONTACT_EPS that a skipped contact query keeps from every solid:
far more than any rounding in Bullet's sphere-box distance."""
PASS_RADIUS = 0.35
"""An intermediate waypoint is passed once the UAV is this close (m) and moving toward it or
toward the next one: it cuts corners, but a UAV still flying away from where a new path
leads comes back to the path first instead of cutting straight to a waypoint further on."""
ARRIVE_EPS = 0.02


def quiet_pybullet() -> ModuleType:
    """Import pybullet with its build-time banner kept off stdout (JSON output stays clean)."""
    if "pybullet" in sys.modules:
        return sys.modules["pybullet"]
    sys.stdout.flush()
    saved = os.dup(1)
    devnull = os.open(os.devnull, os.O_WRONLY)
    try:
        os.dup2(devnull, 1)
        import pybullet

        ctypes.CDLL(None).fflush(None)
    finally:
        os.dup2(saved, 1)
        os.close(saved)
        os.close(devnull)
    return pybullet


pb = quiet_pybullet()

WORLD_GROUP, UAV_GROUP = 1, 2
_CUBE = np.array([[x, y, z] for x in (-0.5, 0.5) for y in (-0.5, 0.5) for z in (-0.5, 0.5)])
_FACES = ((0, 1, 3), (0, 3, 2), (4, 6, 7), (4, 7, 5), (0, 4, 5), (0, 5, 1), (2, 3, 7),
          (2, 7, 6), (0, 2, 6), (0, 6, 4), (1, 5, 7), (1, 7, 3))


def _box_mesh(boxes: tuple[Box, ...]) -> tuple[list[list[float]], list[int]]:
    """Vertices and triangle indices of the surfaces of ``boxes`` (12 triangles each)."""
    vertices: list[list[float]] = []
    indices: list[int] = []
    for b in boxes:
        c, s = math.cos(b.yaw), math.sin(b.yaw)
        rot = np.array([[c, -s, 0.0], [s, c, 0.0], [0.0, 0.0, 1.0]])
        base = len(vertices)
        vertices += (vecmath.matmul_rows(_CUBE * np.array(b.size), rot.T)
                     + np.array(b.center)).tolist()
        indices += [base + i for face in _FACES for i in face]
    return vertices, indices


class BulletWorld:
    """A pybullet DIRECT client with the world's solids and one sphere per UAV."""

    def __init__(self, world: World, uav_radius: float, n_uavs: int) -> None:
        self.client = pb.connect(pb.DIRECT)
        # One body per solid: createCollisionShapeArray keeps only 16 children of a compound.
        self.world_bodies: set[int] = set()
        for b in world.solids():
            shape = pb.createCollisionShape(pb.GEOM_BOX, halfExtents=[s / 2 for s in b.size],
                                            physicsClientId=self.client)
            body = pb.createMultiBody(
                baseMass=0, baseCollisionShapeIndex=shape, basePosition=list(b.center),
                baseOrientation=pb.getQuaternionFromEuler([0, 0, b.yaw]),
                physicsClientId=self.client)
            pb.setCollisionFilterGroupMask(body, -1, WORLD_GROUP, WORLD_GROUP | UAV_GROUP,
                                           physicsClientId=self.client)
            self.world_bodies.add(body)
        self.radius = uav_radius
        # Rays go against one static triangle mesh of the same solids, alone in a second
        # client: Bullet's mesh BVH casts rays about twice as fast as its convex ray tests
        # against boxes, and the boxes' mere presence in the same world halves that again.
        self.ray_client = pb.connect(pb.DIRECT)
        vertices, indices = _box_mesh(world.solids())
        mesh = pb.createCollisionShape(pb.GEOM_MESH, vertices=vertices, indices=indices,
                                       physicsClientId=self.ray_client)
        pb.createMultiBody(baseMass=0, baseCollisionShapeIndex=mesh,
                           physicsClientId=self.ray_client)
        sphere = pb.createCollisionShape(pb.GEOM_SPHERE, radius=uav_radius,
                                         physicsClientId=self.client)
        self.uav_bodies = []
        for i in range(n_uavs):
            body = pb.createMultiBody(baseMass=0, baseCollisionShapeIndex=sphere,
                                      basePosition=world.starts[i].tolist(),
                                      physicsClientId=self.client)
            pb.setCollisionFilterGroupMask(body, -1, UAV_GROUP, WORLD_GROUP,
                                           physicsClientId=self.client)
            self.uav_bodies.append(body)
        self.clearance = Clearance(world.solids(), world.box_min, world.box_max,
                                   uav_radius + CONTACT_EPS + CLEAR_SLACK)
        """Where the queries below provably find nothing (most of the flight: ~8 us each)."""

    def contacts(self, uav: int, position: np.ndarray, margin: float = 0.0,
                 ) -> list[tuple[np.ndarray, float]]:
        """(normal pointing out of the solid, signed distance) for solids within ``margin``."""
        if margin <= CONTACT_EPS and self.clearance.is_clear(position):
            return []
        return self.query(uav, position, margin)

    def query(self, uav: int, position: np.ndarray, margin: float,
              ) -> list[tuple[np.ndarray, float]]:
        """``contacts`` as pybullet answers it, never skipped."""
        body = self.uav_bodies[uav]
        pb.resetBasePositionAndOrientation(body, position.tolist(), (0, 0, 0, 1),
                                           physicsClientId=self.client)
        reach = self.radius + margin + 0.01
        near = pb.getOverlappingObjects((position - reach).tolist(), (position + reach).tolist(),
                                        physicsClientId=self.client) or ()
        out = []
        for other in sorted({o[0] for o in near} & self.world_bodies):
            pts = pb.getClosestPoints(body, other, margin, physicsClientId=self.client)
            out += [(np.array(p[7]), float(p[8])) for p in pts]
        return out

    def close(self) -> None:
        for client in (self.client, self.ray_client):
            if pb.isConnected(client):
                pb.disconnect(client)


@dataclass
class UavMotion:
    """One UAV's kinematic state and the path it follows."""

    uav: int
    position: np.ndarray
    velocity: np.ndarray = field(default_factory=lambda: np.zeros(3))
    path: np.ndarray = field(default_factory=lambda: np.zeros((0, 3)))
    target: int = 0
    distance: float = 0.0
    collisions: int = 0
    in_contact: bool = False
    lost: bool = False
    yaw: float = 0.0

    def command(self, path: np.ndarray) -> None:
        """Follow ``path`` from its first waypoint; the same path again keeps the progress."""
        path = np.asarray(path, dtype=float).reshape(-1, 3)
        if path.shape == self.path.shape and np.array_equal(path, self.path):
            return
        self.path = path
        self.target = 0


def clamp(x: float, lo: float, hi: float) -> float:
    """``float(np.clip(x, lo, hi))`` of a scalar (the same min of max, NaN passing through)."""
    return min(max(x, lo), hi)


Vec3 = tuple[float, float, float]


def _sub(a: Sequence[float], b: Sequence[float]) -> Vec3:
    return a[0] - b[0], a[1] - b[1], a[2] - b[2]


def _scale(a: Sequence[float], k: float) -> Vec3:
    return a[0] * k, a[1] * k, a[2] * k


def turn_speed(max_speed: float, a: Sequence[float], b: Sequence[float]) -> float:
    """Speed allowed at a waypoint where the path turns from direction a to b."""
    na, nb = vecmath.norm3(a), vecmath.norm3(b)
    if na < 1e-9 or nb < 1e-9:
        return 0.0
    cos = clamp(vecmath.dot3(a, b) / (na * nb), -1.0, 1.0)
    return max_speed * ((1.0 + cos) / 2.0) ** 2


def passes(m: UavMotion, pos: Sequence[float], vel: Sequence[float]) -> bool:
    """Whether the UAV (at ``pos``, moving at ``vel``) is done with its intermediate
    waypoint: on it, or near it and moving toward it or toward the next one."""
    to = _sub(m.path[m.target].tolist(), pos)
    here = vecmath.norm3(to)
    if here >= PASS_RADIUS:
        return False
    return here < 1e-6 or vecmath.dot3(vel, to) >= 0.0 or \
        vecmath.dot3(vel, _sub(m.path[m.target + 1].tolist(), pos)) >= 0.0


def desired_velocity(m: UavMotion, s: WorldSettings) -> Vec3:
    """The velocity the UAV wants now: toward its waypoint, braking for turns and the end.

    In Python floats, as all of one tick's motion: numpy's elementwise roundings and
    vecmath's sums, at a fraction of the cost of 3-element arrays."""
    path = m.path
    pos, vel = m.position.tolist(), m.velocity.tolist()
    while m.target < len(path) - 1 and passes(m, pos, vel):
        m.target += 1
    if m.target >= len(path):
        return 0.0, 0.0, 0.0
    here = path[m.target].tolist()
    to = _sub(here, pos)
    dist = vecmath.norm3(to)
    last = m.target == len(path) - 1
    if last and dist < ARRIVE_EPS:
        return 0.0, 0.0, 0.0
    v_end = 0.0 if last else turn_speed(s.max_speed, to, _sub(path[m.target + 1].tolist(), here))
    brake = BRAKE_FRACTION * s.max_accel
    speed = min(s.max_speed, math.sqrt(v_end**2 + 2.0 * brake * max(0.0, dist - ARRIVE_EPS)))
    if last:
        speed = min(speed, dist / s.dt)
    return to[0] / dist * speed, to[1] / dist * speed, to[2] / dist * speed


def limit_velocity(v: Sequence[float], want: Sequence[float], s: WorldSettings) -> Vec3:
    """One tick of acceleration toward ``want``, at most max_accel * dt in all.

    The budget goes first to cancelling velocity across the wanted direction, so a UAV
    leaving a waypoint does not drift past it (into a floor, a ceiling or a door frame).
    """
    budget = s.max_accel * s.dt
    speed_want = vecmath.norm3(want)
    if speed_want < 1e-9:
        dv = (-v[0], -v[1], -v[2])
        n = vecmath.norm3(dv)
        step = _scale(dv, budget / n) if n > budget else dv
        return v[0] + step[0], v[1] + step[1], v[2] + step[2]
    d = (want[0] / speed_want, want[1] / speed_want, want[2] / speed_want)
    par = vecmath.dot3(v, d)
    perp = _sub(v, _scale(d, par))
    n_perp = vecmath.norm3(perp)
    fix = min(n_perp, budget)
    if n_perp > 0:
        perp = _scale(perp, 1.0 - fix / n_perp)
    rest = math.sqrt(max(0.0, budget**2 - fix**2))
    par += clamp(speed_want - par, -rest, rest)
    out = (par * d[0] + perp[0], par * d[1] + perp[1], par * d[2] + perp[2])
    speed = vecmath.norm3(out)
    return _scale(out, s.max_speed / speed) if speed > s.max_speed else out


class Motion:
    """Moves every UAV for one tick and counts collisions."""

    def __init__(self, bullet: BulletWorld, settings: WorldSettings) -> None:
        self.bullet = bullet
        self.s = settings
        self.max_sub = settings.uav_radius / 5

    def step(self, m: UavMotion) -> bool:
        """Advance one tick; True if a collision began during it."""
        if m.lost:
            m.velocity = np.zeros(3)
            return False
        v = limit_velocity(m.velocity.tolist(), desired_velocity(m, self.s), self.s)
        speed = vecmath.norm3(v)
        if speed < 1e-9:
            m.velocity = np.zeros(3)
            touching = bool(self.bullet.contacts(m.uav, m.position, CONTACT_EPS))
            return self._contact_onset(m, touching)
        m.velocity = np.array(v)
        if speed > 0.05:
            m.yaw = math.atan2(v[1], v[0])
        n_sub = max(1, math.ceil(speed * self.s.dt / self.max_sub))
        hit = False
        for _ in range(n_sub):
            hit |= self._sub_step(m, self.s.dt / n_sub)
        return self._contact_onset(m, hit)

    def _sub_step(self, m: UavMotion, h: float) -> bool:
        """Move for ``h`` s along the velocity, out of any solid entered; whether one was
        touched. Clear of every solid, in Python floats: numpy's elementwise roundings, and
        vecmath.norm's sum, at a fifth of the cost of 3-element arrays."""
        x, y, z = m.position.tolist()
        vx, vy, vz = m.velocity.tolist()
        px, py, pz = x + vx * h, y + vy * h, z + vz * h
        if self.bullet.clearance.is_clear_at(px, py, pz):  # _resolve would find no contact
            m.distance += vecmath.norm3((px - x, py - y, pz - z))
            m.position = np.array((px, py, pz))
            return False
        start = m.position
        pos, hit = self._resolve(m, np.array((px, py, pz)))
        m.distance += vecmath.norm(pos - start)
        m.position = pos
        return hit

    def _resolve(self, m: UavMotion, pos: np.ndarray) -> tuple[np.ndarray, bool]:
        """Push ``pos`` out of every solid it entered; cancel the velocity into them."""
        touched = False
        for _ in range(4):
            pen = self.bullet.contacts(m.uav, pos, CONTACT_EPS)
            if not pen:
                break
            touched = True
            inside = [(n, d) for n, d in pen if d < 0]
            for n, _d in pen:
                vn = vecmath.dot(m.velocity, n)
                if vn < 0:
                    m.velocity = m.velocity - vn * n
            if not inside:
                break
            n, d = min(inside, key=lambda c: c[1])
            pos = pos + n * (-d)
        return pos, touched

    @staticmethod
    def _contact_onset(m: UavMotion, touching: bool) -> bool:
        onset = touching and not m.in_contact
        m.in_contact = touching
        if onset:
            m.collisions += 1
        return onset
