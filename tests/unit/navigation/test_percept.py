"""An observation brought from its frame's capture to now (navigation.percept.aged)."""

from __future__ import annotations

import math

import pytest

from onboard.control.observation import ServoObservation
from onboard.navigation.percept import aged


def _obs(ahead: float, left: float, phi: float = 0.0) -> ServoObservation:
    return ServoObservation(t=2.0, phi=phi, fx=290.0, matches=40, inliers=30, status="ok", yaw_R=0.0,
                            err_pix0=0.0, err_pix_per_yaw=0.0, err_rot=0.0, desired_ahead_m=ahead,
                            desired_left_m=left)


def test_a_left_turn_of_the_base_puts_a_goal_camera_that_was_ahead_to_the_right() -> None:
    obs = aged(_obs(0.5, 0.0), math.radians(90.0), 0.0)
    assert obs.desired_ahead_m == pytest.approx(0.0, abs=1e-12)
    assert obs.desired_left_m == pytest.approx(-0.5)


def test_a_pan_that_cancels_the_base_turn_leaves_the_goal_camera_where_it_was() -> None:
    """The camera's yaw is base plus pan: turned 30 degrees left under a pan that turned 30 right."""
    obs = aged(_obs(0.4, -0.1, phi=0.0), math.radians(30.0), math.radians(-30.0))
    assert (obs.desired_ahead_m, obs.desired_left_m) == pytest.approx((0.4, -0.1))


def test_a_camera_turned_left_by_45_degrees_sees_a_goal_camera_ahead_left_straight_ahead() -> None:
    obs = aged(_obs(0.3, 0.3), math.radians(45.0), 0.0)
    assert obs.desired_ahead_m == pytest.approx(0.3 * math.sqrt(2.0))
    assert obs.desired_left_m == pytest.approx(0.0, abs=1e-12)
