"""Exact-arc dead reckoning shared by drivers and simulators."""

from __future__ import annotations

import math

import pytest

from onboard.drivers.base import Pose2D
from onboard.drivers.odometry import advance_pose, relative_pose, wrap_angle


def test_straight_and_arc() -> None:
    p = advance_pose(Pose2D(1.0, 2.0, math.pi / 2), 0.5, 0.0)
    assert (p.x, p.y) == pytest.approx((1.0, 2.5))
    # a quarter circle of radius 1, turning left from heading 0
    q = advance_pose(Pose2D(), math.pi / 2, math.pi / 2)
    assert (q.x, q.y, q.theta) == pytest.approx((1.0, 1.0, math.pi / 2))


def test_many_small_steps_equal_one_arc() -> None:
    p = Pose2D()
    for _ in range(1000):
        p = advance_pose(p, 0.002, 0.004)
    q = advance_pose(Pose2D(), 2.0, 4.0)
    assert (p.x, p.y, p.theta) == pytest.approx((q.x, q.y, q.theta), abs=1e-9)


def test_relative_pose_and_wrap() -> None:
    origin = Pose2D(1.0, 1.0, math.pi / 2)
    r = relative_pose(origin, Pose2D(1.0, 2.0, math.pi))
    assert (r.x, r.y, r.theta) == pytest.approx((1.0, 0.0, math.pi / 2))
    assert wrap_angle(3 * math.pi) == pytest.approx(math.pi)
    assert wrap_angle(-math.pi) == pytest.approx(math.pi)
    assert wrap_angle(-0.5) == -0.5
