"""The goal's metric check (past the paper): two cameras at known, different heights give the
servo's baseline a length, so a servo that settles short of a goal it sees down a corridor is
driven the rest of the way by odometry (``control.goal_offset_m``).

The corridor map of the recovery tests (a Create's three keyframes), and the goal a photo by a
P3-AT's camera (0.55 m high, tilted 10 degrees; the Create's is 0.30 m and level) at the last
keyframe's place. ``control.err_pix_threshold_px`` is cut from 0.5 to 25 px, so stage 3 and stage
4's RETURN leg settle far short of the goal, as a weak Err_pix made them in the hard world.
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np

from onboard.config import Config
from onboard.sim.pose import camera_pose
from onboard.sim.render import render
from onboard.sim.result import SUCCESS_POSITION_M
from onboard.sim.robots import robot_config
from onboard.vision.camera import CameraModel
from tests.integration.app.test_navigation_recovery import CORRIDOR_Y, Corridor, Run, build_corridor, navigate

#: the Create's settle threshold on Err_pix with which it stops short (px)
COARSE_ERR_PIX_PX = 25.0


def _p3at_goal(corridor: Corridor) -> Corridor:
    """The same map, the goal photographed by a P3-AT's camera whose centre stands at the last keyframe's."""
    cfg = robot_config("p3at")
    camera = CameraModel.from_config(cfg.camera)
    at = camera_pose(corridor.goal_x, CORRIDOR_Y, 0.0, cfg.camera.mount)
    dx, dy = at.position[0] - corridor.goal_x, at.position[1] - CORRIDOR_Y
    pose = camera_pose(corridor.goal_x - dx, CORRIDOR_Y - dy, 0.0, cfg.camera.mount)
    assert math.hypot(pose.position[0] - corridor.goal_x, pose.position[1] - CORRIDOR_Y) < 1e-9
    return dataclasses.replace(corridor, goal_image=render(corridor.world, camera, pose), camera=camera)


def _coarse(cfg: Config, goal_offset_m: float) -> Config:
    return dataclasses.replace(cfg, control=dataclasses.replace(cfg.control, err_pix_threshold_px=COARSE_ERR_PIX_PX,
                                                                goal_offset_m=goal_offset_m))


def _camera_error_m(run: Run, corridor: Corridor) -> float:
    """How far the navigator's camera ended from the goal camera's centre (ground truth, floor plane)."""
    last = run.camera_truth[max(run.camera_truth)]
    return float(np.hypot(last.position[0] - corridor.goal_x, last.position[1] - CORRIDOR_Y))


def test_a_servo_settled_short_of_another_robots_goal_is_driven_the_rest_by_the_metric_baseline(
        tmp_path: Path) -> None:
    """Without the check (goal_offset_m 0) the Create claims the goal standing more than the
    success radius off it; with it (0.07 m, the default) the settled servo's views put the goal
    camera farther than that, the robot drives there by odometry ("correct", "corrected"), servos
    again, and ends within the success radius, with no re-plan."""
    corridor = _p3at_goal(build_corridor(tmp_path / "map.sqlite"))
    short = navigate(corridor, tmp_path / "short", cfg=_coarse(corridor.cfg, 0.0))
    assert short.outcome.success and short.outcome.reason == "reached the goal view", short.outcome
    assert "correct" not in short.events and short.outcome.corrections == 0
    assert _camera_error_m(short, corridor) > SUCCESS_POSITION_M

    corrected = navigate(corridor, tmp_path / "corrected", cfg=_coarse(corridor.cfg, 0.07))
    assert corrected.outcome.success and corrected.outcome.reason == "reached the goal view", corrected.outcome
    events = corrected.events
    assert events.count("correct") == corrected.outcome.corrections >= 1
    assert events[events.index("correct") + 1] == "corrected" and events[-1] == "goal"
    assert corrected.outcome.replans == 0 and corrected.outcome.hops == 0
    assert _camera_error_m(corrected, corridor) < SUCCESS_POSITION_M
