"""Planar dead reckoning shared by the drivers (odometry) and the protocol simulators (truth)."""

from __future__ import annotations

import math

from onboard.drivers.base import Pose2D


def wrap_angle(theta: float) -> float:
    """Angle in (-pi, pi]."""
    wrapped = math.remainder(theta, 2.0 * math.pi)
    return math.pi if wrapped == -math.pi else wrapped


def advance_pose(pose: Pose2D, distance: float, dtheta: float) -> Pose2D:
    """Move along a circular arc of length ``distance`` (m) turning by ``dtheta`` (rad).

    Exact for a unicycle with constant (v, omega) over the step: with omega = 0 a straight line,
    otherwise the chord of the arc of radius distance / dtheta.
    """
    if abs(dtheta) < 1e-9:
        dx, dy = distance * math.cos(pose.theta), distance * math.sin(pose.theta)
    else:
        r = distance / dtheta
        th1 = pose.theta + dtheta
        dx, dy = r * (math.sin(th1) - math.sin(pose.theta)), -r * (math.cos(th1) - math.cos(pose.theta))
    return Pose2D(pose.x + dx, pose.y + dy, wrap_angle(pose.theta + dtheta))


def relative_pose(origin: Pose2D, pose: Pose2D) -> Pose2D:
    """``pose`` expressed in the frame of ``origin``."""
    c, s = math.cos(origin.theta), math.sin(origin.theta)
    dx, dy = pose.x - origin.x, pose.y - origin.y
    return Pose2D(c * dx + s * dy, -s * dx + c * dy, wrap_angle(pose.theta - origin.theta))


def compose_pose(origin: Pose2D, relative: Pose2D) -> Pose2D:
    """The pose that is ``relative`` in the frame of ``origin`` (the inverse of :func:`relative_pose`)."""
    c, s = math.cos(origin.theta), math.sin(origin.theta)
    return Pose2D(origin.x + c * relative.x - s * relative.y, origin.y + s * relative.x + c * relative.y,
                  wrap_angle(origin.theta + relative.theta))
