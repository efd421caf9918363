"""The completion rule (agent.viewpoint): a GES is done when nothing more of it can be seen.

Hand-made voxel maps of one 2 m GES (20^3 voxels) in a 4 x 2 x 2 m box; every voxel not set
stays unknown. The old rule (97% of its voxels known) is checked beside it, to show what the
new one changes. Then the no-cycling rule, through ``Explorer.tick`` on the stall world of
test_explorer_rules: a target whose legs keep failing is deemed infeasible for good.
"""

from __future__ import annotations

import numpy as np

from agent.flight import MAX_STALLED_LEGS
from agent.freespace import FreeSpace
from agent.mapping import FREE, FRONTIER, INFEASIBLE, OCCUPIED, MapParams, VoxelMap
from agent.viewpoint import Sight, foci, is_seen, sees, turn_penalty, view_path
from tests.unit.agent.scenario import SCENARIO, explorer_params
from tests.unit.agent.test_explorer_rules import (
    Z,
    corridor_world,
    explorer,
    goal_is,
    peer_share,
    stalled_legs,
)

GES = (0, 0, 0)
TOL = SCENARIO.agent.seen_tolerance
RUN = explorer_params((0.0, 0.0, 0.0), (6.0, 4.0, 2.0))


def vmap() -> VoxelMap:
    return VoxelMap(MapParams(box_min=(0.0, 0.0, 0.0), box_max=(4.0, 2.0, 2.0), voxel=0.1,
                              ges_size=2.0, explored_fraction=0.97))


def setv(m: VoxelMap, where: np.ndarray, state: int) -> None:
    """Set the voxels of the boolean mask ``where`` (map shape) to ``state``."""
    idx = np.flatnonzero(where.reshape(-1))
    m.apply(idx, np.full(idx.size, state, np.uint8))


def ix() -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    return np.indices((40, 20, 20))  # type: ignore[return-value]


def half_in_a_wall() -> VoxelMap:
    """x < 1 m seen free, the wall's face at x = 1 m seen but for a few voxels the rays'
    gaps missed (one in 16 of the face, 25 voxels), the wall behind it unknown."""
    m = vmap()
    x, y, z = ix()
    setv(m, x < 10, FREE)
    setv(m, (x == 10) & ((y % 4 != 1) | (z % 4 != 1)), OCCUPIED)
    return m


def test_a_ges_half_inside_a_wall_is_done_once_its_free_side_is_seen():
    m = half_in_a_wall()
    assert m.stage(GES) == FRONTIER and m.known_fraction(GES) < 0.6  # never 97%
    assert len(m.frontier_voxels(GES)) == 25 and is_seen(m, GES, TOL)


def test_a_ges_whose_face_is_all_seen_was_already_closed_by_the_map():
    m = vmap()
    x, _, _ = ix()
    setv(m, x < 10, FREE)
    setv(m, x == 10, OCCUPIED)
    assert len(m.frontier_voxels(GES)) == 0 and m.stage(GES) == INFEASIBLE  # the seal rule


def test_the_free_side_not_yet_all_seen_keeps_it_open():
    m = vmap()
    x, y, z = ix()
    setv(m, (x < 10) & ~((x >= 3) & (x < 7) & (y >= 5) & (y < 15) & (z >= 5) & (z < 15)), FREE)
    setv(m, x == 10, OCCUPIED)  # a 0.4 x 1 x 1 m hole of unknown in the free half
    assert not is_seen(m, GES, TOL)


def test_unseen_free_space_behind_a_corner_keeps_it_open():
    # free x < 1 m; a wall at x = 1 m for y < 1.2 m, and around its corner (y >= 1.2 m) the
    # space goes on, unseen: the unknown beside the seen free space is a way on, not a wall
    m = vmap()
    x, y, z = ix()
    setv(m, x < 10, FREE)
    setv(m, (x == 10) & (y < 12), OCCUPIED)
    assert len(m.frontier_voxels(GES)) >= 8 * 20
    assert not is_seen(m, GES, TOL)
    (group,) = foci(m, GES)  # one group: the unknown around the corner
    focus = group[0]
    assert focus[0] > 1.0 and focus[1] > 1.2  # around the corner
    eyes = focus + np.array([[-0.6, 0.0, 0.0], [-0.6, 0.05, 0.4], [-0.3, -0.6, 0.0]])
    # straight on and from above see it; the third ray would cross the wall's unknown corner
    assert sees(m, eyes, focus).tolist() == [True, True, False]
    setv(m, (x == 7) & (z >= 11), OCCUPIED)  # a screen before the second eye
    assert sees(m, eyes, focus).tolist() == [True, False, False]


def test_a_line_of_sight_cannot_slip_between_voxels_touching_at_an_edge():
    m = vmap()
    setv(m, np.ones(m.shape, bool), FREE)
    # two occupied voxels meeting at an edge, on the diagonal between eye and point
    m.grid[10, 11, 10] = OCCUPIED
    m.grid[11, 10, 10] = OCCUPIED
    c = lambda i, j, k: m.origin + (np.array([i, j, k]) + 0.5) * m.voxel  # noqa: E731
    eye, point = c(8, 8, 10), c(13, 13, 10)
    assert sees(m, eye, point).tolist() == [False]
    m.grid[10, 11, 10] = FREE
    m.grid[11, 10, 10] = FREE
    assert sees(m, eye, point).tolist() == [True]


def test_frontier_voxels_on_two_sides_of_a_wall_are_two_foci_largest_first():
    m = vmap()
    x, y, z = ix()
    # free on both sides of an unknown slab; the far side only for y < 1 m: a smaller face
    setv(m, (x < 5) | ((x > 14) & (y <= 9)), FREE)
    near, far = foci(m, GES)
    assert (near[:, 0] < 1.0).all() and (far[:, 0] > 1.4).all()


def test_the_sight_is_the_sensors_cone():
    sight = Sight(range=4.0, half_fov=np.radians(55.0))
    eyes = np.array([[0, 0, 1.0], [0, 0, 2.5], [1.0, 0, 1.0], [5.0, 0, 0]])
    # level, straight above, 45 degrees below, out of range
    assert sight.covers(eyes, np.zeros(3)).tolist() == [False, False, True, False]
    assert sight.covers(np.array([[3.0, 0, 0.0]]), np.zeros(3)).tolist() == [True]


def test_a_ges_a_few_rays_only_grazed_stays_open():
    m = vmap()
    x, y, z = ix()
    setv(m, (y == 10) & (z == 10) & (x < 4), FREE)  # one ray's voxels at the GES's edge
    assert 0 < len(m.frontier_voxels(GES)) < TOL * 8000  # few, but more than what is free
    assert not is_seen(m, GES, TOL)


def test_the_turn_penalty_is_the_braking_detour_of_turning():
    pen = turn_penalty(np.zeros(3), np.array([1.2, 0.0, 0.0]), brake=1.5)
    ahead, side, back = pen(np.array([[3.0, 0, 0], [0, 3.0, 0], [-3.0, 0, 0]]))
    assert ahead == 0.0 and np.isclose(back, 1.2**2 / 1.5) and np.isclose(side, back / 2)
    assert turn_penalty(np.zeros(3), np.zeros(3), 1.5)(np.ones((1, 3)))[0] == 0.0


def test_a_target_whose_legs_keep_failing_is_deemed_infeasible_and_not_taken_again():
    ex = explorer()
    p = ex.params
    tries = p.settings.no_path_tries
    d = ex.tick(0, 0.0, np.array([0.5, 1.0, Z]), None, [peer_share(0, [corridor_world(ex)])])
    position, _ = stalled_legs(ex)
    aims = [goal_is(ex, d, (3, 0, 0))]
    for k in range(1, tries * (p.unreachable_ticks + 2 * MAX_STALLED_LEGS) + 50):
        aims.append(goal_is(ex, ex.tick(k, k * 0.1, position, None, [peer_share(k, [])]),
                            (3, 0, 0)))
    taken = sum(1 for a, b in zip([False, *aims], aims, strict=False) if b and not a)
    assert taken == tries  # set aside tries - 1 times, then given up for good
    assert ex.map.stage((3, 0, 0)) == INFEASIBLE and not any(aims[-50:])
    assert ex.target_ends["infeasible"] == 1 and ex.target_ends["no path"] == tries - 1


def walled_room(door_width: float) -> tuple[VoxelMap, FreeSpace]:
    """The 6 x 4 x 2 m room of test_freespace cut at x = 3 m by a wall (with a door when
    ``door_width`` > 0), all known but a pocket of unknown beyond the wall, in GES (1, 0, 0)."""
    vm = VoxelMap(RUN.map)
    x, y, z = vm.origin[:, None, None, None] + (np.indices(vm.shape) + 0.5) * vm.voxel
    grid = np.full(vm.shape, FREE, np.uint8)
    grid[(np.abs(x - 3.0) < 0.1) & (np.abs(y - 2.0) >= door_width / 2)] = OCCUPIED
    grid[:, :, 0] = OCCUPIED
    grid[(x > 3.3) & (x < 3.6) & (y > 0.5) & (y < 1.5) & (z > 0.5) & (z < 1.5)] = 0  # unknown
    idx = np.flatnonzero(grid.reshape(-1))
    vm.apply(idx, grid.reshape(-1)[idx])
    return vm, FreeSpace(vm, RUN.free)


def test_the_rest_of_a_ges_beyond_a_wall_is_unseeable_until_a_door_leads_there():
    start, ges = np.array([1.0, 1.0, 1.0]), (1, 0, 0)
    vm, fs = walled_room(0.0)
    aim = view_path(fs, vm, start, ges, 10.0, RUN.settings.view_distance, RUN.sight)
    assert aim.unseeable and aim.path is None
    vm, fs = walled_room(1.4)
    aim = view_path(fs, vm, start, ges, 10.0, RUN.settings.view_distance, RUN.sight)
    assert not aim.unseeable and aim.path is not None
    end = aim.path[-1]
    assert end[0] > 3.1  # seen from beyond the wall, through the door
    assert RUN.sight.covers(end[None, :], foci(vm, ges)[0]).any()
