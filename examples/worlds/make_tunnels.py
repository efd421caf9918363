"""Draw ``tunnels.png``: a world of winding tunnels (dark = rock) for ``swarm launch --world``.

32 x 24 m at 0.1 m per pixel (the scenario's ``world.image_resolution``), extruded 3.2 m high:
a serpentine main tunnel, a loop, and side branches that end blind, 2.4-3.2 m wide. Run
``python examples/worlds/make_tunnels.py`` to redraw it (the same image every time).
"""

from __future__ import annotations

from pathlib import Path

import numpy as np

RES = 0.1
WIDTH, HEIGHT = 32.0, 24.0
TUNNELS = [  # (control points in m, width in m)
    ([(2, 3), (8, 2.5), (13, 6), (12, 11), (6, 13), (4, 18), (9, 21.5), (16, 20), (20, 15),
      (26, 13), (29.5, 17), (27, 21.5)], 3.0),                      # the serpentine
    ([(13, 6), (19, 4), (25, 3.5), (29, 7), (26, 13)], 2.8),       # with it, a loop
    ([(12, 11), (17, 10.5), (19, 8.5)], 2.4),                      # a blind branch
    ([(4, 18), (2.5, 22)], 2.6),                                   # a short dead end
    ([(20, 15), (17, 15.5), (14.5, 14.5)], 2.4),                   # another
]


def catmull_rom(points: np.ndarray, per_segment: int = 40) -> np.ndarray:
    """A smooth curve through ``points`` (the ends repeated as phantom points)."""
    p = np.vstack([points[0], points, points[-1]])
    t = np.linspace(0.0, 1.0, per_segment, endpoint=False)[:, None]
    out = []
    for i in range(1, len(p) - 2):
        a, b, c, d = p[i - 1], p[i], p[i + 1], p[i + 2]
        out.append(0.5 * ((2 * b) + (-a + c) * t + (2 * a - 5 * b + 4 * c - d) * t**2
                          + (-a + 3 * b - 3 * c + d) * t**3))
    out.append(p[-2][None, :])
    return np.vstack(out)


def draw() -> np.ndarray:
    """Free-space mask, shape (rows, cols), row 0 at the top (image order)."""
    xs = (np.arange(int(WIDTH / RES)) + 0.5) * RES
    ys = (np.arange(int(HEIGHT / RES)) + 0.5) * RES
    gx, gy = np.meshgrid(xs, ys)
    free = np.zeros(gx.shape, bool)
    for points, width in TUNNELS:
        for cx, cy in catmull_rom(np.array(points, float)):
            free |= (gx - cx) ** 2 + (gy - cy) ** 2 <= (width / 2) ** 2
    return np.flipud(free)  # y up in the world, down in the image


def main() -> None:
    from matplotlib import image as mpimg

    out = Path(__file__).with_name("tunnels.png")
    mpimg.imsave(out, np.where(draw(), 1.0, 0.0), cmap="gray", vmin=0.0, vmax=1.0)
    print(f"{out}: {WIDTH:g} x {HEIGHT:g} m")


if __name__ == "__main__":
    main()
