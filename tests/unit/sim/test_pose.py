"""Camera pose from robot pose, mount and pan, in the conventions of onboard.vision.camera."""

from __future__ import annotations

import math

import numpy as np
import pytest

from onboard.config import MountConfig
from onboard.sim.pose import camera_pose, level_rotation
from onboard.vision.camera import CameraModel


def test_level_camera_axes_for_heading_zero() -> None:
    pose = camera_pose(0.0, 0.0, 0.0, MountConfig(height_m=0.4, tilt_deg=0.0))
    r = pose.R_world_from_camera
    assert r[:, 0] == pytest.approx([0, -1, 0])  # camera x: right of +x is -y
    assert r[:, 1] == pytest.approx([0, 0, -1])  # camera y: down
    assert r[:, 2] == pytest.approx([1, 0, 0])  # optical axis along the heading
    assert pose.position == pytest.approx([0, 0, 0.4])
    assert np.linalg.det(r) == pytest.approx(1.0)


def test_tilt_looks_down_and_pan_turns_left() -> None:
    pose = camera_pose(0.0, 0.0, 0.0, MountConfig(height_m=0.3, tilt_deg=30.0))
    assert pose.optical_axis == pytest.approx([math.cos(math.radians(30)), 0, -math.sin(math.radians(30))])
    panned = camera_pose(0.0, 0.0, 0.0, MountConfig(), phi=math.pi / 2)
    assert panned.optical_axis == pytest.approx([0, 1, 0], abs=1e-12)
    assert panned.yaw == pytest.approx(math.pi / 2)


def test_the_optical_centre_sits_on_the_pan_axis_offset_in_the_robot_frame() -> None:
    mount = MountConfig(height_m=0.5, offset_x_m=0.2, offset_y_m=0.1)
    pose = camera_pose(1.0, 2.0, math.pi / 2, mount, phi=0.7)  # facing +y: forward is +y, left is -x
    assert pose.position == pytest.approx([0.9, 2.2, 0.5])


def test_a_world_point_ahead_projects_to_the_principal_point_and_below_is_lower() -> None:
    cam = CameraModel(300, 300, 160, 120)
    pose = camera_pose(0.0, 0.0, math.pi / 4, MountConfig(height_m=0.3, tilt_deg=0.0))
    ahead = [2 * math.cos(math.pi / 4), 2 * math.sin(math.pi / 4), 0.3]
    left = [ahead[0] - 0.2, ahead[1] + 0.2, 0.3]  # 0.28 m to the left of it
    low = [ahead[0], ahead[1], 0.1]
    pix, inside = pose.project(cam, np.array([ahead, left, low]))
    assert inside[0] and pix[0] == pytest.approx([160, 120])
    assert pix[1, 0] < 160
    assert pix[2, 1] > 120 and pix[2, 0] == pytest.approx(160)


@pytest.mark.parametrize("tilt_deg", [-20.0, 0.0, 15.0, 40.0])
def test_canonical_coordinates_equal_the_level_camera_view(tilt_deg: float) -> None:
    """Pixels of the tilted camera, corrected by CameraModel.to_canonical (paper eqs. 2-5),
    are the normalized coordinates the level camera at the same place and pan would see."""
    rng = np.random.default_rng(7)
    mount = MountConfig(height_m=0.35, tilt_deg=tilt_deg, offset_x_m=0.05)
    cam = CameraModel(310, 305, 158, 121, tilt_rad=math.radians(tilt_deg), distortion=(-0.2, 0.05, 0, 0, 0))
    pose = camera_pose(1.0, 1.0, 0.3, mount, phi=-0.2)
    level = camera_pose(1.0, 1.0, 0.3, MountConfig(height_m=0.35, tilt_deg=0.0, offset_x_m=0.05), phi=-0.2)
    points = pose.position + pose.R_world_from_camera @ np.array([0, 0, 3.0]) + rng.uniform(-0.8, 0.8, (50, 3))
    pix, inside = pose.project(cam, points)
    assert inside.sum() > 30
    canonical = cam.to_canonical(pix[inside])
    p_level = level.world_to_camera(points[inside])
    assert canonical == pytest.approx(p_level[:, :2] / p_level[:, 2:], abs=1e-6)


def test_level_rotation_is_a_rotation() -> None:
    for yaw in np.linspace(-3, 3, 7):
        r = level_rotation(float(yaw))
        assert r.T @ r == pytest.approx(np.eye(3))
        assert np.linalg.det(r) == pytest.approx(1.0)
