"""Worlds: volumes, the SubT design, user files and their errors, the `swarm worlds` CLI."""

from __future__ import annotations

import json
import subprocess
import sys

import numpy as np
import pytest
from matplotlib import image as mpimg

from swarm.config import WorldSettings
from tests.paths import ROOT
from worldsim.geometry import occupancy_2d
from worldsim.subt import CROSSROADS, DEAD_ENDS, carve, holes, subt_layout
from worldsim.worlds import WorldError, load_world

SWARM = [sys.executable, "-c", "from launch.cli import app; app()"]


@pytest.mark.parametrize(("module", "not_loaded"), [
    ("worldsim.geometry", ["worldsim.worlds", "worldsim.subt"]),
    ("worldsim.subt", ["worldsim.worlds"]),
])
def test_geometry_and_loaders_import_downwards_only(module: str, not_loaded: list[str]) -> None:
    """Loaders build on the geometry, never the other way round, and SubT needs no loader."""
    code = (f"import importlib, sys; importlib.import_module({module!r}); "
            f"print(sorted(m for m in {not_loaded!r} if m in sys.modules))")
    done = subprocess.run([sys.executable, "-c", code], cwd=ROOT, capture_output=True,
                          text=True, check=True)
    assert done.stdout.strip() == "[]"


def test_maze_is_the_shipped_maze4() -> None:
    w = load_world("maze")
    assert len(w.walls) == 39
    assert w.box_volume == pytest.approx(2560.0)
    assert 0.8 * 2560 < w.free_volume() < 2560
    assert np.allclose(w.starts[0], [0, 0, 1.25])


def test_subt_volume_and_topology() -> None:
    w = load_world("subt")
    assert w.box_volume == pytest.approx(13710, rel=0.03)
    assert w.box_max[2] == pytest.approx(3.2)
    lay = subt_layout(WorldSettings().seed)
    dead = [n for n in lay.nodes if lay.degree(n) == 1 and n != "E"]
    assert sorted(dead) == sorted(DEAD_ENDS) and len(dead) >= 4
    assert [lay.degree(n) for n in CROSSROADS] == [4, 4, 4]
    assert holes(carve(lay)) == 1  # one loop: exactly one rock island inside the network
    for tun in lay.tunnels:
        assert 3.0 <= tun.widths.min() and tun.widths.max() <= 6.0
        d = np.diff(tun.points, axis=0)
        turn = np.abs(np.diff(np.unwrap(np.arctan2(d[:, 1], d[:, 0]))))
        assert turn.max() < np.radians(10)  # low curvature: < 10 degrees per 0.2 m
    assert len(lay.obstacles) >= 3
    assert w.free_volume() > 2000


def test_subt_is_deterministic_and_seeded() -> None:
    a, b = load_world("subt", WorldSettings(seed=7)), load_world("subt", WorldSettings(seed=7))
    c = load_world("subt", WorldSettings(seed=8))
    assert a.walls == b.walls and np.array_equal(a.starts, b.starts)
    assert a.walls != c.walls


@pytest.mark.parametrize("name", ["maze", "subt", "small"])
def test_starts_are_free_with_clearance(name: str) -> None:
    w = load_world(name)
    occ = occupancy_2d(w, 1.25, 0.05)
    free_idx = np.argwhere(~occ) * 0.05 + w.box_min[:2] + 0.025
    for s in w.starts:
        assert np.all(w.box_min < s) and np.all(s < w.box_max)
        wall_cells = np.argwhere(occ) * 0.05 + w.box_min[:2] + 0.025
        assert np.min(np.hypot(*(wall_cells - s[:2]).T)) > 0.3
    assert len(free_idx) > 0


def test_small_world_two_rooms_and_a_door() -> None:
    w = load_world("small")
    assert w.box_volume == pytest.approx(320.0)
    occ = occupancy_2d(w, 1.25, 0.1)
    column = occ[50, :]  # x = 5.05 m: the dividing wall with its door
    door = np.flatnonzero(~column[1:-1]) * 0.1 + 0.15
    assert door.min() == pytest.approx(4.25, abs=0.06)
    assert door.max() == pytest.approx(5.75, abs=0.06)
    # outer walls are centred on the box faces (0.1 m inside), the divider is 0.2 m thick
    assert w.free_volume() == pytest.approx(3.2 * (100 - 40 * 0.1 - 8.8 * 0.2), rel=0.01)


def test_box_json_world(tmp_path) -> None:
    f = tmp_path / "room.json"
    f.write_text(json.dumps({"exploration_box": {"min": [0, 0, 0], "max": [4, 4, 3]},
                             "walls": [{"center": [2, 2, 1.5], "size": [1, 1, 3], "yaw": 0.5}]}))
    w = load_world(str(f))
    assert w.box_volume == pytest.approx(48.0)
    assert w.free_volume() == pytest.approx(48.0 - 3.0, abs=0.3)
    assert len(w.starts) > 0


@pytest.mark.parametrize("data, message", [
    ({"walls": []}, "exploration_box: missing"),
    ({"exploration_box": {"min": [0, 0], "max": [1, 1, 1]}, "walls": []}, "exploration_box.min"),
    ({"exploration_box": {"min": [0, 0, 0], "max": [4, 4, 3]},
      "walls": [{"center": [1, 1, 1], "size": [1, -1, 1]}]}, "walls[0].size"),
    ({"exploration_box": {"min": [0, 0, 0], "max": [4, 4, 3]}, "walls": [],
      "starts": [[9, 9, 1]]}, "starts[0]: outside"),
])
def test_bad_json_names_the_problem(tmp_path, data, message) -> None:
    f = tmp_path / "bad.json"
    f.write_text(json.dumps(data))
    with pytest.raises(WorldError, match=message.replace("[", r"\[").replace("]", r"\]")):
        load_world(str(f))


def test_png_world(tmp_path) -> None:
    img = np.ones((40, 60, 3))
    img[:, 30:32] = 0.0  # a wall 0.2 m thick across the image, with a door
    img[15:25, 30:32] = 1.0
    f = tmp_path / "plan.png"
    mpimg.imsave(f, img)
    w = load_world(str(f), WorldSettings(image_resolution=0.1, image_height=2.5))
    assert np.allclose(w.box_max, [6.0, 4.0, 2.5])
    assert w.free_volume() == pytest.approx((6 * 4 - 0.2 * 3.0) * 2.5, rel=0.01)
    bad = tmp_path / "broken.png"
    bad.write_bytes(b"not a png")
    with pytest.raises(WorldError, match="cannot read the image"):
        load_world(str(bad))


def test_cli_show_json_and_png(tmp_path) -> None:
    png = tmp_path / "small.png"
    r = subprocess.run([*SWARM, "worlds", "show", "small", "--png", str(png), "--json"],
                       capture_output=True, text=True, check=True, cwd=tmp_path)
    out = json.loads(r.stdout)
    assert out["name"] == "small" and out["box_volume_m3"] == pytest.approx(320.0)
    assert 250 < out["free_volume_m3"] < 320 and len(out["starts"]) >= 2
    assert png.stat().st_size > 1000


def test_cli_bad_world_fails_clearly(tmp_path) -> None:
    r = subprocess.run([*SWARM, "worlds", "show", str(tmp_path / "none.json")],
                       capture_output=True, text=True)
    assert r.returncode != 0
    assert "no such file" in r.stderr and len(r.stderr.strip().splitlines()) == 1
    r = subprocess.run([*SWARM, "worlds", "list"], capture_output=True, text=True, check=True)
    assert {"maze", "subt", "small"} <= {line.split()[0] for line in r.stdout.splitlines()}


def test_the_free_grid_keeps_the_starts_components_and_drops_enclosed_pockets() -> None:
    from worldsim.geometry import Box, World

    # A 6 x 2 x 1 m box cut in three rooms by two walls; starts in rooms 0 and 2, room 1 sealed.
    walls = (Box((2.0, 1.0, 0.5), (0.2, 2.0, 1.0)), Box((4.0, 1.0, 0.5), (0.2, 2.0, 1.0)))
    w = World("rooms", np.zeros(3), np.array([6.0, 2.0, 1.0]), walls,
              np.array([[1.0, 1.0, 0.5], [5.0, 1.0, 0.5]]))
    free = w.free_grid(0.1)
    x = (np.arange(60) + 0.5) * 0.1
    assert free[x < 1.85].all() and free[x > 4.15].all()  # both start rooms, whole
    assert not free[(x > 2.15) & (x < 3.85)].any()  # the sealed middle room: never seen
    one = World("rooms", np.zeros(3), np.array([6.0, 2.0, 1.0]), walls,
                np.array([[1.0, 1.0, 0.5]]))
    assert one.free_grid(0.1).sum() == free[x < 2.0].sum()
    inside = World("rooms", np.zeros(3), np.array([6.0, 2.0, 1.0]), walls,
                   np.array([[2.0, 1.0, 0.5]]))  # a start inside a wall
    with pytest.raises(WorldError, match="no start position lies in free space"):
        inside.free_grid(0.1)
