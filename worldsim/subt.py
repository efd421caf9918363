"""The SubT world: a tunnel network generated from a seed, as rock boxes like every world.

The topology is designed, the geometry drawn from the seed: an entrance tunnel from the west
edge leads to three 4-way crossroads (A, B, F); five tunnels end blind; B and F are joined
twice (a straight-ish lower tunnel and a smooth arch), which makes the one loop. Tunnels are
Bezier curves with gentle bends (3-6 m wide, widths varying along them), carved out of solid
rock on a 0.2 m grid; the rock left is covered by boxes. Convex obstacles (square pillars
and blocks, one low enough to fly over) stand in the widest tunnels. A seed whose draw puts
two tunnels too close is redrawn, deterministically.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from scipy import ndimage

from swarm import vecmath
from worldsim.geometry import WALL_OVERLAP, Box, World, WorldError, boxes_from_mask

SIZE_X, SIZE_Y, HEIGHT = 70.0, 61.2, 3.2
"""70 x 61.2 x 3.2 m = 13709 m^3, the paper's SubT volume (13710 m^3)."""
CELL = 0.2
BORDER = 0.4
WIDTH_RANGE = (3.0, 6.0)
ROCK_BETWEEN = 2.0
"""Minimum rock (m) between two tunnels that do not meet, so no unplanned junction appears."""

# name -> base position (m); jittered by the seed.
NODES = {
    "E": (-1.0, 30.0), "A": (14.0, 31.0), "N1": (12.0, 54.0), "S1": (16.0, 7.0),
    "B": (33.0, 30.0), "D": (30.0, 8.0), "F": (55.0, 29.0), "H": (66.5, 27.0),
    "I": (57.0, 7.0),
}
FIXED = {"E"}
# (from, to, via control points): straight-ish edges get one random control point.
EDGES: tuple[tuple[str, str, tuple[tuple[float, float], ...]], ...] = (
    ("E", "A", ()), ("A", "N1", ()), ("A", "S1", ()), ("A", "B", ()), ("B", "D", ()),
    ("B", "F", ()), ("B", "F", ((31.0, 58.0), (58.0, 58.0))), ("F", "H", ()), ("F", "I", ()),
)
DEAD_ENDS = ("N1", "S1", "D", "H", "I")
CROSSROADS = ("A", "B", "F")


@dataclass(frozen=True)
class Tunnel:
    a: str
    b: str
    points: np.ndarray
    """(n, 2) centre line sampled every ~0.2 m."""
    widths: np.ndarray
    """(n,) width at each point."""


@dataclass(frozen=True)
class Layout:
    nodes: dict[str, tuple[float, float]]
    tunnels: tuple[Tunnel, ...]
    obstacles: tuple[Box, ...]
    starts: np.ndarray

    def degree(self, node: str) -> int:
        return sum((t.a == node) + (t.b == node) for t in self.tunnels)


def subt_world(seed: int) -> World:
    layout = subt_layout(seed)
    free = carve(layout)
    rock = ~free
    rock[: int(BORDER / CELL)] = rock[-int(BORDER / CELL):] = True
    rock[:, : int(BORDER / CELL)] = rock[:, -int(BORDER / CELL):] = True
    walls = boxes_from_mask(rock, CELL, HEIGHT) + layout.obstacles
    return World("subt", np.zeros(3), np.array([SIZE_X, SIZE_Y, HEIGHT]), walls,
                 layout.starts, f"worldsim.subt seed {seed}")


def subt_layout(seed: int, attempts: int = 200) -> Layout:
    """The first draw of ``seed``'s generator that keeps tunnels apart and obstacles passable."""
    rng = np.random.default_rng(seed)
    for _ in range(attempts):
        layout = _draw(rng)
        if _separated(layout):
            return layout
    raise WorldError(f"subt: seed {seed} gave no valid tunnel layout in {attempts} draws")


def _draw(rng: np.random.Generator) -> Layout:
    nodes = {n: (x, y) if n in FIXED else (x + rng.uniform(-1.5, 1.5), y + rng.uniform(-1.5, 1.5))
             for n, (x, y) in NODES.items()}
    tunnels = []
    for a, b, via in EDGES:
        p0, p1 = np.array(nodes[a]), np.array(nodes[b])
        if via:
            ctrl = [p0, *(np.array(v) + rng.uniform(-1.5, 1.5, 2) for v in via), p1]
        else:
            d = p1 - p0
            normal = np.array([-d[1], d[0]]) / vecmath.norm(d)
            bend = rng.uniform(0.06, 0.14) * vecmath.norm(d) * rng.choice([-1.0, 1.0])
            ctrl = [p0, (p0 + p1) / 2 + normal * bend, p1]
        lo, hi = (4.0, 5.0) if a == "E" else WIDTH_RANGE
        pts = _bezier(np.array(ctrl))
        w = np.linspace(rng.uniform(lo, hi), rng.uniform(lo, hi), len(pts))
        tunnels.append(Tunnel(a, b, pts, w))
    obstacles = _obstacles(tunnels, rng)
    return Layout(nodes, tuple(tunnels), obstacles, _starts(tunnels[0]))


def _bezier(ctrl: np.ndarray, step: float = 0.2) -> np.ndarray:
    length = float(np.sum(np.linalg.norm(np.diff(ctrl, axis=0), axis=1)))
    t = np.linspace(0.0, 1.0, max(2, int(length / step) + 1))[:, None]
    n = len(ctrl) - 1
    coef = [math.comb(n, i) * t**i * (1 - t) ** (n - i) for i in range(n + 1)]
    return np.asarray(sum(c * p for c, p in zip(coef, ctrl, strict=True)))  # typed for mypy


def _obstacles(tunnels: list[Tunnel], rng: np.random.Generator) -> tuple[Box, ...]:
    """Square pillars in the middle of the three widest tunnels, blocks against a wall in two
    others (one only 1.2 m tall); each leaves >= 1.6 m of passage."""
    order = sorted(range(1, len(tunnels)), key=lambda i: -float(tunnels[i].widths.mean()))
    boxes = []
    zc, zs = HEIGHT / 2, HEIGHT + 2 * WALL_OVERLAP
    for rank, i in enumerate(order[:5]):
        tun = tunnels[i]
        j = int(len(tun.points) * rng.uniform(0.35, 0.65))
        p, w = tun.points[j], float(tun.widths[j])
        d = tun.points[j + 1] - tun.points[j - 1]
        yaw = math.atan2(d[1], d[0])
        normal = np.array([-math.sin(yaw), math.cos(yaw)])
        if rank < 3 and w >= 4.8:
            side = 1.0
            boxes.append(Box((float(p[0]), float(p[1]), zc), (side, side, zs),
                             yaw + float(rng.uniform(0, math.pi / 2))))
        elif rank >= 3:
            depth = min(1.2, w - 1.6 - 0.2)
            c = p + normal * (w / 2 - depth / 2 + 0.2) * rng.choice([-1.0, 1.0])
            tall = rank == 3
            size_z, cz = (zs, zc) if tall else (1.2 + WALL_OVERLAP, (1.2 - WALL_OVERLAP) / 2)
            boxes.append(Box((float(c[0]), float(c[1]), cz), (2.0, depth + 0.4, size_z), yaw))
    return tuple(boxes)


def _starts(entrance: Tunnel) -> np.ndarray:
    """Twelve starts, 4 rows of 3 (1.5 m by 1.2 m apart), in the entrance tunnel."""
    pts = entrance.points
    out = []
    for row in range(4):
        along = 3.0 + 1.5 * row
        j = int(np.argmin(np.abs(pts[:, 0] - along)))
        d = pts[min(j + 1, len(pts) - 1)] - pts[max(j - 1, 0)]
        normal = np.array([-d[1], d[0]]) / vecmath.norm(d)
        for col in (-1, 0, 1):
            xy = pts[j] + normal * 1.2 * col
            out.append([float(xy[0]), float(xy[1]), 1.25])
    return np.array(out)


def _separated(layout: Layout) -> bool:
    """No two tunnels that share no node come closer than ROCK_BETWEEN of rock."""
    tun = layout.tunnels
    for i in range(len(tun)):
        for j in range(i + 1, len(tun)):
            if {tun[i].a, tun[i].b} & {tun[j].a, tun[j].b}:
                continue
            d = np.linalg.norm(tun[i].points[:, None, :] - tun[j].points[None, :, :], axis=2)
            need = (tun[i].widths[:, None] + tun[j].widths[None, :]) / 2 + ROCK_BETWEEN
            if np.any(d < need):
                return False
    return True


def carve(layout: Layout) -> np.ndarray:
    """Bool (nx, ny) on the CELL grid: True inside a tunnel."""
    nx, ny = round(SIZE_X / CELL), round(SIZE_Y / CELL)
    free = np.zeros((nx, ny), dtype=bool)
    for tun in layout.tunnels:
        for (x, y), w in zip(tun.points, tun.widths, strict=True):
            r = w / 2
            i0, i1 = max(0, int((x - r) / CELL)), min(nx, int((x + r) / CELL) + 2)
            j0, j1 = max(0, int((y - r) / CELL)), min(ny, int((y + r) / CELL) + 2)
            if i0 >= i1 or j0 >= j1:
                continue
            cx = (np.arange(i0, i1) + 0.5) * CELL - x
            cy = (np.arange(j0, j1) + 0.5) * CELL - y
            free[i0:i1, j0:j1] |= cx[:, None] ** 2 + cy[None, :] ** 2 <= r * r
    return free


def holes(free2d: np.ndarray) -> int:
    """Rock islands not touching the border (the loop's core plus free-standing pillars)."""
    labels, n = ndimage.label(~free2d)
    border = set(np.unique(np.concatenate([labels[0], labels[-1], labels[:, 0],
                                           labels[:, -1]]).tolist()))
    return len(set(range(1, n + 1)) - border)
