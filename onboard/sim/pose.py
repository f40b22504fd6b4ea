"""Where a robot's camera is in the world: robot pose + mount + pan angle -> camera pose.

Frames (all right-handed):

* **world**: metres, z up, angles counter-clockwise from +x (:mod:`onboard.sim.world`).
* **robot**: origin at the robot centre on the floor, x forward, y left; pose (x, y, theta).
* **level camera**: the camera with zero tilt: x right, y down, z forward along the horizontal
  heading theta + phi (the pan angle phi turns it left, + CCW seen from above).
* **camera**: the actual camera, tilted down by psi about its x axis, so that its optical axis
  is (0, sin psi, cos psi) in the level camera frame; this is
  :func:`onboard.vision.camera.tilt_rotation` (the paper's R_psi, eq. 4).

The optical centre sits on the pan axis, at ``mount.offset_x_m`` ahead of and
``mount.offset_y_m`` left of the robot centre, ``mount.height_m`` above the floor.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from onboard.config import MountConfig
from onboard.control.unicycle import pan_axis_offset
from onboard.vision.camera import CameraModel, tilt_rotation

FloatArray = NDArray[np.float64]


@dataclass(frozen=True, eq=False)
class CameraPose:
    """A camera in the world: optical centre and R_world_from_camera (columns = camera axes)."""

    position: FloatArray  # (3,), metres
    R_world_from_camera: FloatArray  # (3, 3): x right, y down, z forward, in world coordinates

    def world_to_camera(self, points: NDArray[np.floating]) -> FloatArray:
        """World points (N, 3) -> the same points in the camera frame."""
        p = np.asarray(points, dtype=np.float64).reshape(-1, 3)
        return (p - self.position) @ self.R_world_from_camera

    def project(self, camera: CameraModel,
                points: NDArray[np.floating]) -> tuple[FloatArray, NDArray[np.bool_]]:
        """Pixels of world points (N, 3) in ``camera`` (its intrinsics and distortion) and an
        in-image mask; points behind the camera give NaN."""
        return camera.project_camera_points(self.world_to_camera(points))

    @property
    def optical_axis(self) -> FloatArray:
        """Unit viewing direction in the world."""
        return np.asarray(self.R_world_from_camera[:, 2], dtype=np.float64)

    @property
    def yaw(self) -> float:
        """Heading of the level camera: CCW from +x, radians (theta + phi for a robot camera)."""
        r = self.R_world_from_camera
        fx, fy = r[0, 2], r[1, 2]
        if math.hypot(fx, fy) < 1e-9:  # looking straight down or up: the x axis tells the heading
            return math.atan2(r[1, 0], r[0, 0]) + math.pi / 2
        return math.atan2(fy, fx)


def level_rotation(yaw: float) -> FloatArray:
    """R_world_from_level for a level camera heading ``yaw``: columns right, down, forward."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[s, 0.0, c], [-c, 0.0, s], [0.0, -1.0, 0.0]])


def pan_axis_position(x: float, y: float, theta: float, mount: MountConfig) -> FloatArray:
    """World position of the pan axis (= optical centre) of a robot at (x, y, theta)."""
    dx, dy = pan_axis_offset(theta, mount.offset_x_m, mount.offset_y_m)
    return np.array([x + dx, y + dy, mount.height_m])


def camera_pose(x: float, y: float, theta: float, mount: MountConfig, phi: float = 0.0) -> CameraPose:
    """The camera pose of a robot at (x, y, theta) with its camera panned by ``phi`` radians.

    R_world_from_camera = R_world_from_level(theta + phi) @ R_psi with psi the mount tilt.
    """
    r = level_rotation(theta + phi) @ tilt_rotation(math.radians(mount.tilt_deg))
    return CameraPose(pan_axis_position(x, y, theta, mount), r)
