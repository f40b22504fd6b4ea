"""The floor plan: free space, collisions, random poses, the loop route and horizontal ray casts."""

from __future__ import annotations

import math

import numpy as np
import pytest

from onboard.sim.world import Mark, Wall, World, box, default_world


@pytest.fixture(scope="module")
def world() -> World:
    return default_world()


def test_default_world_is_12_by_8_with_every_visible_face_inside(world: World) -> None:
    assert world.bounds == (0.0, 0.0, 12.0, 8.0)
    assert world.wall_height == 2.5
    for f in world.faces:
        nx, ny = f.normal
        mx, my = (f.x0 + f.x1) / 2 + 0.01 * nx, (f.y0 + f.y1) / 2 + 0.01 * ny
        assert -0.1 <= mx <= 12.1 and -0.1 <= my <= 8.1


@pytest.mark.parametrize(("x", "y", "radius", "free"), [
    (0.9, 0.9, 0.3, True),  # bottom corridor
    (6.0, 2.7, 0.1, False),  # inside the central block
    (1.6, 2.7, 0.1, True),  # 0.2 m from the block's left face ...
    (1.6, 2.7, 0.25, False),  # ... so a 0.25 m robot touches it
    (2.0, 5.55, 0.4, True),  # standing in the 1 m door of room A
    (2.0, 5.55, 0.6, False),  # too wide for the door
    (1.0, 5.55, 0.1, False),  # inside the wall beside the door
    (-0.5, 4.0, 0.1, False),  # outside the building
    (0.15, 4.0, 0.2, False),  # overlapping the outer wall
    (6.0, 6.8, 0.5, True),  # room B
])
def test_is_free(world: World, x: float, y: float, radius: float, free: bool) -> None:
    assert world.is_free(x, y, radius) is free


def test_random_free_poses_are_free_and_reproducible(world: World) -> None:
    a = [world.random_free_pose(np.random.default_rng(3), 0.25) for _ in range(3)]
    rng = np.random.default_rng(3)
    poses = [world.random_free_pose(rng, 0.25) for _ in range(200)]
    assert a[0] == a[1] == a[2] == poses[0]
    assert all(world.is_free(x, y, 0.25) and -math.pi <= th <= math.pi for x, y, th in poses)
    xs = np.array([p[0] for p in poses])
    ys = np.array([p[1] for p in poses])
    assert xs.min() < 2 and xs.max() > 10 and ys.min() < 1.5 and ys.max() > 6  # corridors and rooms


def test_random_free_pose_gives_up_when_nothing_fits(world: World) -> None:
    with pytest.raises(ValueError, match="no free pose"):
        world.random_free_pose(np.random.default_rng(0), radius=5.0, max_tries=50)


def test_loop_route_is_closed_dense_and_clear_of_walls(world: World) -> None:
    route = world.loop_route(spacing=0.5)
    assert route[0] == route[-1]
    steps = np.hypot(*np.diff(np.array(route), axis=0).T)
    assert steps.max() <= 0.5 + 1e-9
    assert steps.sum() == pytest.approx(2 * (10.2 + 3.7))
    assert all(world.is_free(x, y, 0.8) for x, y in route)  # 1.8 m corridors, the route in the middle


def test_ray_cast_hits_the_nearest_front_face(world: World) -> None:
    dist, face = world.ray_cast(0.9, 0.9, [0.0, math.pi / 2, math.pi, -math.pi / 2])
    assert dist == pytest.approx([11.1, 4.6, 0.9, 0.9])
    f = world.faces[int(face[1])]
    assert (f.y0, f.y1) == (5.5, 5.5) and f.normal == pytest.approx((0.0, -1.0))  # room wall, corridor side
    # through the door of room A to the top outer wall, and past the central block's corner
    d, _ = world.ray_cast(2.0, 4.6, [math.pi / 2])
    assert d[0] == pytest.approx(3.4)
    d, _ = world.ray_cast(0.9, 0.9, [math.atan2(0.9, 0.9)])
    assert d[0] == pytest.approx(math.hypot(0.9, 0.9))  # meets the block's corner (1.8, 1.8)


def test_ray_cast_from_outside_can_miss(world: World) -> None:
    dist, face = world.ray_cast(-1.0, -1.0, [math.pi])
    assert np.isinf(dist[0]) and face[0] == -1


def test_walls_can_be_rotated_and_face_outwards() -> None:
    w = World(walls=(box(-1, -1, 0, 5), box(4, -1, 5, 5), box(0, -1, 4, 0), box(0, 4, 4, 5),
                     Wall(1.0, 3.0, 3.0, 1.0, 0.2)), bounds=(0, 0, 4, 4))
    dist, _ = w.ray_cast(0.5, 0.5, [math.pi / 4])
    assert dist[0] == pytest.approx(math.hypot(1.5, 1.5) - 0.1, abs=1e-9)  # the diagonal block, 0.2 m thick
    assert not w.is_free(2.0, 2.0, 0.05) and w.is_free(0.5, 0.5, 0.3)


def test_a_mark_must_name_an_existing_face() -> None:
    with pytest.raises(ValueError, match="mark on face 999"):
        World(walls=default_world().walls, bounds=(0, 0, 12, 8), marks=(Mark(999, 0.0, 0.0),))
