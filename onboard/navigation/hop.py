"""Driving to a waypoint by odometry when its view cannot be followed (past the paper).

A place the navigating robot's camera sees poorly (a plain wall close up, seen from another
camera height) can stop the servo for good on one waypoint: it times out or the view is never
found, and the paper's answer, localizing again and re-planning, brings the robot back to the
same waypoint. The map knows more than its images: each keyframe keeps where the mapping robot's
odometry put it (:class:`~onboard.vision.mapstore.VertexPose`). Once the servo has *reached* a
waypoint, the robot's camera is where that vertex's camera was, which ties the mapping run's
odometry frame to the navigating robot's (an :class:`Anchor`). A later vertex of the same
mapping run is then a pose in the robot's own odometry, and the robot can drive there blind
(:class:`~onboard.navigation.motion.Hop`) and look for the waypoint after it.

The mapping robot's pan axis is taken at its base's centre (the map does not keep its mount):
the camera's displacement is then off by the mount's offset times the turn between the two
keyframes, a few centimetres for a Create that turned 25 degrees.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from onboard.config import MountConfig
from onboard.drivers.base import Pose2D
from onboard.drivers.odometry import compose_pose, relative_pose
from onboard.vision.mapstore import VertexPose


def camera_in_odometry(base: Pose2D, phi: float, mount: MountConfig) -> Pose2D:
    """The camera's pose (pan axis position, optical axis heading) of a base at odometry pose
    ``base`` with the camera panned by ``phi`` (rad)."""
    return compose_pose(base, Pose2D(mount.offset_x_m, mount.offset_y_m, phi))


def base_for_camera(camera: Pose2D, mount: MountConfig) -> Pose2D:
    """The base pose that puts the pan axis at ``camera`` with the camera centred (pan 0)."""
    return compose_pose(camera, Pose2D(-mount.offset_x_m, -mount.offset_y_m, 0.0))


def _planar(pose: VertexPose) -> Pose2D:
    return Pose2D(pose.x, pose.y, pose.theta)


@dataclass(frozen=True)
class Anchor:
    """A waypoint the servo reached: the mapping robot's odometry pose of its vertex, and the
    navigating robot's camera pose (its own odometry) standing at that vertex's camera."""

    vertex: int
    mapped: VertexPose
    camera: Pose2D

    def reaches(self, pose: VertexPose | None, max_m: float) -> bool:
        """Whether a vertex mapped at ``pose`` can be driven to from here: the same mapping run,
        within ``max_m`` of the anchor's vertex (odometry drifts with distance)."""
        if pose is None or pose.frame != self.mapped.frame:
            return False
        return math.hypot(pose.x - self.mapped.x, pose.y - self.mapped.y) <= max_m

    def camera_at(self, pose: VertexPose) -> Pose2D:
        """Where the camera of the vertex mapped at ``pose`` is, in the navigating robot's odometry."""
        return compose_pose(self.camera, relative_pose(_planar(self.mapped), _planar(pose)))
