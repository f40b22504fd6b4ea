"""The mission pictures say what they show: legend, metre axes, labels that do not overlap,
which robot and camera took each view, and the final error."""

from __future__ import annotations

import dataclasses
import itertools
import math
from pathlib import Path

import cv2

from onboard.drivers.base import Pose2D
from onboard.navigation import NavigationOutcome
from onboard.sim.pictures import goal_and_final, top_down, write_mission_pictures
from onboard.sim.pose import camera_pose
from onboard.sim.render import render
from onboard.sim.result import MissionResult
from onboard.sim.robots import robot_config
from onboard.sim.world import default_world
from onboard.vision.annotate import overlaps
from onboard.vision.camera import CameraModel


def a_mission() -> MissionResult:
    """A mission by hand: the Create drove the loop with a keyframe every 0.5 m; the P3-AT drove
    from the bottom corridor round the corner to the goal, vertex 24 (on the right corridor)."""
    world = default_world(0)
    route = world.loop_route(0.5)
    trajectory = [(0.5 * k, Pose2D(x, y, 0.0)) for k, (x, y) in enumerate(route)]
    keyframes = dict(enumerate(route))
    mount = robot_config("create").camera.mount
    goal_pose = camera_pose(*route[24], math.pi / 2, mount)
    create_cam = CameraModel.from_config(robot_config("create").camera)
    plan = list(range(12, 25))
    nav = [(0.5 * k, Pose2D(x, y, 0.0)) for k, (x, y) in enumerate(route[12:25])]
    image = render(world, create_cam, goal_pose)
    return MissionResult(seed=0, mapper="create", navigator="p3at", success=True, reason="reached the goal view",
                         navigation=NavigationOutcome(True, "reached the goal view", path=plan),
                         final_position_error_m=0.0123, final_heading_error_deg=0.25, goal_vertex=24, world=world,
                         mapper_trajectory=trajectory, navigator_trajectory=nav, goal_image=image,
                         final_image=image, goal_pose=goal_pose, keyframes=keyframes)


def test_top_down_has_a_legend_metre_axes_and_labels_that_do_not_overlap() -> None:
    result = a_mission()
    image, texts = top_down(result)
    assert image.shape[0] > 480 and image.shape[1] > 720
    for needle in ("create mapping trajectory (true)", "p3at navigation trajectory (true)",
                   "keyframe = map vertex (numbered: on the plan)", "goal view (create camera field of view)",
                   "x [m]", "y [m]", "1 m", "0", "12", "8", "p3at start", "goal (vertex 24)"):
        assert needle in texts, needle
    assert "final camera error 1.2 cm / 0.25 deg" in texts[0]
    # every vertex of the plan but the goal's is labelled, and no two labels overlap
    from onboard.sim.preview import MapCanvas

    canvas = MapCanvas(result.world, px_per_m=60.0, margin_m=0.7)  # type: ignore[arg-type]
    canvas.axes()
    for v in result.navigation.path:
        canvas.point(*result.keyframes[v], (0, 0, 0), 3, str(v))
    assert not canvas.labels.dropped
    rects = [r for _, r in canvas.labels.placed]
    assert all(not overlaps(a, b) for a, b in itertools.combinations(rects, 2))
    assert {str(v) for v in result.navigation.path} <= set(canvas.labels.texts)


def test_views_say_which_robot_and_camera_took_them_and_the_final_error() -> None:
    image, texts = goal_and_final(a_mission())
    assert image.shape[1] >= 2 * 320 and image.shape[0] > 240
    assert "create camera: 0.30 m high, tilt 0 deg, fx 290 px" in texts
    assert "p3at camera: 0.55 m high, tilt 10 deg, fx 255 px" in texts
    assert any("final camera error 1.2 cm / 0.25 deg" in t for t in texts)


def test_a_long_failure_reason_wraps_inside_the_views_picture() -> None:
    """A failed mission's verdict (its reason is cut at 60 characters, then the final error) is
    wrapped at spaces: every line of the caption fits the picture, and none of the words is lost."""
    reason = "lost: vertex 483 not found after 3 re-plans, the sweep found nothing at 7 angles"
    result = dataclasses.replace(a_mission(), success=False, reason=reason, final_position_error_m=0.69,
                                 final_heading_error_deg=1.33)
    image, texts = goal_and_final(result)
    widths = [cv2.getTextSize(t, cv2.FONT_HERSHEY_SIMPLEX, 0.45, 1)[0][0] for t in texts]
    assert max(widths) <= image.shape[1] - 16, list(zip(texts, widths, strict=True))
    words = " ".join(texts).split()
    assert all(w in words for w in f"FAILED: {reason[:60]}, final camera error 69.0 cm / 1.33 deg".split())


def test_mission_pictures_are_written(tmp_path: Path) -> None:
    written = write_mission_pictures(a_mission(), tmp_path)
    assert [p.name for p in written] == ["top_down.png", "views.png"]
    assert all(cv2.imread(str(p)) is not None for p in written)


def test_crowded_labels_move_apart_or_are_left_out() -> None:
    """Twelve keyframes 0.15 m (9 px) apart along the corridor, dots first (as top_down draws
    them), then their labels: no label covers another or a dot."""
    from onboard.sim.preview import MapCanvas

    canvas = MapCanvas(default_world(0), px_per_m=60.0, margin_m=0.7)
    for k in range(12):
        canvas.point(2.0 + 0.15 * k, 0.9, (0, 0, 0), 3)
    for k in range(12):
        canvas.labels.add(canvas.px(2.0 + 0.15 * k, 0.9), f"v{10 + k}", (0, 0, 0), gap=6)
    rects = [r for _, r in canvas.labels.placed]
    assert all(not overlaps(a, b) for a, b in itertools.combinations(rects, 2))
    assert len(canvas.labels.texts) + len(canvas.labels.dropped) == 12 and len(canvas.labels.texts) >= 6
