"""The renderer against the pinhole model: known 3-D points land where CameraModel says."""

from __future__ import annotations

import dataclasses
import math

import cv2
import numpy as np
import pytest

from onboard.config import MountConfig
from onboard.sim.pose import CameraPose, camera_pose
from onboard.sim.render import CEILING, FLOOR, render, surface
from onboard.sim.world import Mark, World, default_world
from onboard.vision.camera import CameraModel

CAMERAS = {
    "webcam": CameraModel(300.0, 300.0, 160.0, 120.0),
    "wide_distorted": CameraModel(255.0, 250.0, 166.0, 113.0, width=352, height=288,
                                  distortion=(-0.28, 0.09, 0.0015, -0.001, -0.01)),
    "narrow": CameraModel(480.0, 470.0, 150.0, 125.0),
}


def face_index(world: World, normal: tuple[float, float], x: float, y: float) -> int:
    """The face with this outward normal whose segment contains (x, y)."""
    for i, f in enumerate(world.faces):
        ux, uy = f.direction
        s = (x - f.x0) * ux + (y - f.y0) * uy
        off = (x - f.x0) * f.normal[0] + (y - f.y0) * f.normal[1]
        if f.normal == pytest.approx(normal) and abs(off) < 1e-9 and 0 <= s <= f.length:
            return i
    raise AssertionError(f"no face with normal {normal} at ({x}, {y})")


@pytest.fixture(scope="module")
def marked() -> World:
    base = default_world()
    marks = (
        Mark(face_index(base, (0.0, -1.0), 4.8, 1.8), 3.0, 0.4),  # central block, from the bottom corridor
        Mark(face_index(base, (1.0, 0.0), 0.0, 2.0), 2.0, 0.9),  # left outer wall
        Mark(face_index(base, (0.0, -1.0), 5.9, 8.0), 6.0, 0.3, size=0.16),  # back wall of room B
        Mark(face_index(base, (-1.0, 0.0), 12.0, 3.0), 5.0, 1.2, size=0.3),  # right outer wall
    )
    return dataclasses.replace(base, marks=marks)


def viewing_poses(world: World, mark: Mark) -> list[tuple[CameraPose, str]]:
    """Cameras at several distances, heights, tilts and pans, roughly facing the mark."""
    f = world.faces[mark.face]
    p = world.face_point(mark.face, mark.s, mark.z)
    nx, ny = f.normal
    out = []
    for dist, lateral, height, d_heading, pan in [(1.0, 0.0, 0.3, 0.0, 0.0), (0.6, 0.15, 0.25, 0.1, -0.3),
                                                   (1.6, -0.4, 0.5, -0.15, 0.5), (2.5, 0.6, 1.0, 0.2, -0.8)]:
        x = p[0] + dist * nx - lateral * ny
        y = p[1] + dist * ny + lateral * nx
        to_mark = math.atan2(p[1] - y, p[0] - x)
        elevation = math.degrees(math.atan2(p[2] - height, math.hypot(p[0] - x, p[1] - y)))
        for tilt in (-elevation - 6.0, -elevation + 9.0):
            mount = MountConfig(height_m=height, tilt_deg=tilt, offset_x_m=0.12, offset_y_m=-0.03)
            theta = to_mark + d_heading - pan  # heading + pan = where the camera looks
            out.append((camera_pose(x - 0.12 * math.cos(theta), y - 0.12 * math.sin(theta), theta, mount, pan),
                        f"d={dist} h={height} tilt={tilt:.0f} pan={pan}"))
    return out


@pytest.mark.parametrize("name", list(CAMERAS))
def test_marks_land_where_the_pinhole_model_projects_them(marked: World, name: str) -> None:
    cam = CAMERAS[name]
    checked = 0
    for mark in marked.marks:
        point = marked.face_point(mark.face, mark.s, mark.z)
        for pose, label in viewing_poses(marked, mark):
            pix, inside = pose.project(cam, point[None])
            u, v = pix[0]
            if not inside[0] or not (14 <= u < cam.width - 14 and 14 <= v < cam.height - 14):
                continue
            img = render(marked, cam, pose)
            assert surface(marked, cam, pose).face[round(v), round(u)] == mark.face, label
            start = np.array([[[u + 1.5, v - 1.0]]], np.float32)
            found = cv2.cornerSubPix(img, start, (5, 5), (-1, -1),
                                     (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 100, 1e-4)).reshape(2)
            assert np.hypot(*(found - pix[0])) < 0.5, f"{name} {label}: found {found}, pinhole {pix[0]}"
            # not mirrored: the squares up-right and down-left of the X-corner are the white ones
            ur, ul = img[round(v) - 3, round(u) + 3], img[round(v) - 3, round(u) - 3]
            dl, dr = img[round(v) + 3, round(u) - 3], img[round(v) + 3, round(u) + 3]
            assert min(int(ur), int(dl)) > max(int(ul), int(dr)) + 60, label
            checked += 1
    assert checked >= 12


def test_a_nearer_wall_hides_a_farther_one() -> None:
    """From the left corridor looking north, the room wall hides the building's back wall;
    the back wall shows only through the door of room A."""
    base = default_world()
    back = face_index(base, (0.0, -1.0), 1.0, 8.0)
    hidden = Mark(back, 1.0, 1.0)  # at x = 0.9, behind the wall x 0..1.5 at y 5.5
    seen = Mark(back, 2.3, 0.7)  # at x = 2.2, in line with the door x 1.5..2.5
    cam = CAMERAS["webcam"]
    pose = camera_pose(0.9, 0.9, math.pi / 2, MountConfig(height_m=0.3, tilt_deg=-10.0))
    plain = render(base, cam, pose)
    assert np.array_equal(render(dataclasses.replace(base, marks=(hidden,)), cam, pose), plain)
    with_seen = render(dataclasses.replace(base, marks=(seen,)), cam, pose)
    assert (with_seen != plain).sum() > 20
    # the geometry pass agrees: the hidden mark's pixel shows the room wall 4.6 m ahead
    pix, inside = pose.project(cam, base.face_point(back, 1.0, 1.0)[None])
    u, v = (round(c) for c in pix[0])
    assert inside[0]
    s = surface(base, cam, pose)
    room_wall = face_index(base, (0.0, -1.0), 0.9, 5.5)
    assert s.face[v, u] == room_wall
    assert s.points[v, u, 1] == pytest.approx(5.5, abs=1e-4)
    assert s.distance[v, u] == pytest.approx(np.linalg.norm(s.points[v, u] - pose.position), rel=1e-5)


def test_surface_distances_to_wall_floor_and_ceiling() -> None:
    world = default_world()
    cam = CAMERAS["webcam"]
    pose = camera_pose(5.0, 0.9, math.pi / 2, MountConfig(height_m=0.3, tilt_deg=0.0))  # facing the block
    s = surface(world, cam, pose)
    assert s.face[120, 160] == face_index(world, (0.0, -1.0), 5.0, 1.8)
    assert s.distance[120, 160] == pytest.approx(0.9, abs=1e-5)
    assert (s.face[-1] == FLOOR).all()
    # looking up along the corridor the top rows see the ceiling at 2.5 m
    up = camera_pose(1.0, 0.9, 0.0, MountConfig(height_m=0.3, tilt_deg=-40.0))
    s = surface(world, cam, up)
    top = s.face[0] == CEILING
    assert top.any() and s.points[0][top][:, 2] == pytest.approx(2.5, abs=1e-4)


def test_image_size_follows_the_camera_and_effects_behave() -> None:
    world = default_world()
    cam = CAMERAS["wide_distorted"]
    pose = camera_pose(0.9, 0.9, 0.0, MountConfig(height_m=0.3))
    clean = render(world, cam, pose)
    assert clean.shape == (288, 352) and clean.dtype == np.uint8
    a = render(world, cam, pose, noise=3.0, rng=np.random.default_rng(1))
    b = render(world, cam, pose, noise=3.0, rng=np.random.default_rng(1))
    c = render(world, cam, pose, noise=3.0, rng=np.random.default_rng(2))
    assert np.array_equal(a, b) and not np.array_equal(a, c)
    assert np.std(a.astype(float) - clean) == pytest.approx(3.0, rel=0.1)
    dark = render(world, cam, pose, exposure=0.5)
    assert dark.mean() == pytest.approx(clean.mean() / 2, rel=0.02)
    blurred = render(world, cam, pose, blur=1.5)
    assert cv2.Laplacian(blurred, cv2.CV_64F).var() < 0.3 * cv2.Laplacian(clean, cv2.CV_64F).var()
    with pytest.raises(ValueError, match="needs an rng"):
        render(world, cam, pose, noise=1.0)
    with pytest.raises(ValueError, match="must be >= 0"):
        render(world, cam, pose, blur=-1.0)


def test_renders_are_deterministic_by_seed_and_differ_between_seeds() -> None:
    cam = CAMERAS["webcam"]
    pose = camera_pose(3.0, 0.9, 0.0, MountConfig(height_m=0.3))
    a = render(default_world(0), cam, pose)
    assert np.array_equal(a, render(default_world(0), cam, pose))
    assert np.mean(a != render(default_world(1), cam, pose)) > 0.5
