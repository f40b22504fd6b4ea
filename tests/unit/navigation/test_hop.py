"""Hops by odometry (onboard.navigation.hop, motion.Hop): the anchor's geometry and the motion's legs."""

from __future__ import annotations

import math

import pytest

from onboard.config import MountConfig
from onboard.control.unicycle import Command
from onboard.drivers.base import Pose2D
from onboard.drivers.odometry import advance_pose
from onboard.navigation.hop import Anchor, base_for_camera, camera_in_odometry
from onboard.navigation.motion import Hop
from onboard.vision.mapstore import VertexPose

RUN = "create 2026-12-22T10:00:00"


def test_a_vertex_ahead_in_the_mapping_run_is_as_far_ahead_of_the_robots_camera() -> None:
    """The mapping run drove 0.5 m along +x, then turned left a quarter turn 0.5 m further on; the
    navigating robot's camera stood at the first vertex facing +y of its own odometry."""
    anchor = Anchor(3, VertexPose(RUN, 1.0, 0.0, 0.0), Pose2D(3.0, 2.0, math.pi / 2))
    ahead = anchor.camera_at(VertexPose(RUN, 1.5, 0.0, 0.0))
    assert (ahead.x, ahead.y, ahead.theta) == pytest.approx((3.0, 2.5, math.pi / 2))
    turned = anchor.camera_at(VertexPose(RUN, 1.5, 0.5, math.pi / 2))
    assert (turned.x, turned.y, turned.theta) == pytest.approx((2.5, 2.5, math.pi))


def test_only_vertices_of_the_anchors_mapping_run_within_reach_can_be_hopped_to() -> None:
    anchor = Anchor(3, VertexPose(RUN, 1.0, 0.0, 0.0), Pose2D())
    assert anchor.reaches(VertexPose(RUN, 1.6, 0.8, 2.0), 1.0)
    assert not anchor.reaches(VertexPose(RUN, 1.7, 0.8, 0.0), 1.0)  # 1.06 m away
    assert not anchor.reaches(VertexPose("p3at 2026-12-22T11:00:00", 1.1, 0.0, 0.0), 1.0)  # another run
    assert not anchor.reaches(None, 1.0)  # no odometry kept (an inserted goal, an old map)
    assert not anchor.reaches(VertexPose(RUN, 1.1, 0.0, 0.0), 0.0)  # hops off


def test_the_camera_is_the_pan_axis_ahead_of_the_base_and_back() -> None:
    mount = MountConfig(offset_x_m=0.15, offset_y_m=0.02)
    cam = camera_in_odometry(Pose2D(1.0, 2.0, math.pi / 2), 0.3, mount)
    assert (cam.x, cam.y, cam.theta) == pytest.approx((1.0 - 0.02, 2.15, math.pi / 2 + 0.3))
    base = base_for_camera(Pose2D(cam.x, cam.y, math.pi / 2), mount)  # the pan centred again
    assert (base.x, base.y, base.theta) == pytest.approx((1.0, 2.0, math.pi / 2))


def drive(hop: Hop, start: Pose2D, dt: float = 0.05, max_ticks: int = 2000) -> tuple[Pose2D, list[Command]]:
    """A unicycle following the hop's commands exactly (no ramps) until the hop ends."""
    pose, commands = start, []
    for k in range(max_ticks):
        cmd = hop.command(pose, k * dt)
        if cmd is None:
            return pose, commands
        commands.append(cmd)
        pose = advance_pose(pose, cmd.u1 * dt, cmd.u2 * dt)
    raise AssertionError(f"the hop did not end in {max_ticks} ticks: at {pose}, leg {hop.leg}")


@pytest.mark.parametrize("goal, backwards", [
    (Pose2D(0.6, 0.3, 0.4), False),  # ahead and to the left
    (Pose2D(-0.5, -0.2, -0.3), True),  # behind: it reverses rather than turning round
    (Pose2D(0.0, 0.0, 0.7), False),  # on the spot: only the final turn
])
def test_a_hop_ends_at_its_goal_driving_the_shorter_way_along_the_line(goal: Pose2D, backwards: bool) -> None:
    hop = Hop(goal, speed=0.15, rate=0.5, max_s=60.0)
    end, commands = drive(hop, Pose2D())
    assert hop.arrived
    assert math.hypot(end.x - goal.x, end.y - goal.y) < 0.02
    assert abs(math.remainder(end.theta - goal.theta, 2 * math.pi)) < math.radians(1.5)
    speeds = [c.u1 for c in commands if c.u1 != 0.0]
    assert all(v < 0 for v in speeds) if backwards else all(v > 0 for v in speeds)
    assert all(abs(c.u1) <= 0.15 and abs(c.u2) <= 0.5 for c in commands)
    assert all(c.u1 == 0.0 or c.u2 == 0.0 for c in commands)  # turn in place, or drive straight
    turned = sum(abs(c.u2) for c in commands) * 0.05
    assert turned < math.pi / 2 + abs(goal.theta)  # never turns round to drive forwards


def test_a_hop_that_cannot_get_there_in_time_ends_without_arriving() -> None:
    hop = Hop(Pose2D(1.0, 0.0, 0.0), speed=0.15, rate=0.5, max_s=2.0)
    pose = Pose2D()
    for k in range(100):  # the base does not move: a wheel held
        if hop.command(pose, k * 0.05) is None:
            break
    assert k == 40 and not hop.arrived
