"""The wrong-place rules of issue 12: a localization more than 1 m or 45 degrees from the true camera;
an edge, skip or found between views that see different parts of the world."""

from __future__ import annotations

import math

import pytest

from onboard.config import MountConfig
from onboard.sim.groundtruth import (
    COVISIBLE_SHARE,
    Covisibility,
    is_wrong_place,
    mapping_wrong_links,
    navigation_wrong_places,
)
from onboard.sim.pose import CameraPose, camera_pose
from onboard.sim.world import make_world
from onboard.vision.camera import CameraModel

LOW = MountConfig(height_m=0.3, tilt_deg=0.0)
HIGH = MountConfig(height_m=0.55, tilt_deg=10.0)
CAM = CameraModel(290.0, 290.0, 160.0, 120.0)


def cam(x: float, y: float, heading_deg: float, mount: MountConfig = LOW, pan_deg: float = 0.0) -> CameraPose:
    return camera_pose(x, y, math.radians(heading_deg), mount, math.radians(pan_deg))


@pytest.mark.parametrize(("other", "wrong"), [
    (cam(0.999, 0.0, 0.0), False),  # just inside 1 m
    (cam(1.001, 0.0, 0.0), True),  # just outside
    (cam(0.0, -0.999, 0.0), False),
    (cam(0.6, 0.8 + 0.002, 0.0), True),  # 1.0016 m diagonally
    (cam(0.0, 0.0, 44.9), False),  # just inside 45 degrees
    (cam(0.0, 0.0, -45.1), True),  # just outside, turned the other way
    (cam(0.0, 0.0, 0.0, pan_deg=50.0), True),  # the pan turns the camera too
    (cam(0.0, 0.0, 20.0, pan_deg=20.0), False),  # 40 degrees in all
    (cam(0.0, 0.0, 0.0, HIGH), False),  # another robot's camera height and tilt: not a place error
    (cam(0.5, 0.5, 30.0, HIGH), False),
])
def test_the_rule_at_its_boundaries(other: CameraPose, wrong: bool) -> None:
    here = cam(0.0, 0.0, 0.0)
    assert is_wrong_place(here, other) is wrong
    assert is_wrong_place(other, here) is wrong  # symmetric


def test_headings_wrap_around() -> None:
    assert not is_wrong_place(cam(2.0, 1.0, 179.0), cam(2.0, 1.0, -179.0))  # 2 degrees apart
    assert is_wrong_place(cam(2.0, 1.0, 179.0), cam(2.0, 1.0, 120.0))


@pytest.fixture(scope="module")
def covisibility() -> Covisibility:
    return Covisibility(make_world("hard", 0))


def test_views_down_one_corridor_are_covisible_far_apart(covisibility: Covisibility) -> None:
    """The bottom corridor (y 0-1.8) seen looking east from x 2 and x 4.5: 2.5 m apart, one scene."""
    share = covisibility.share(CAM, cam(2.0, 0.9, 0.0), CAM, cam(4.5, 0.9, 0.0))
    assert share >= COVISIBLE_SHARE and is_wrong_place(cam(2.0, 0.9, 0.0), cam(4.5, 0.9, 0.0))
    assert covisibility.share(CAM, cam(2.0, 0.9, 0.0), CAM, cam(2.0, 0.9, 0.0)) == 1.0
    # the same spot looking the other way sees other walls
    assert covisibility.share(CAM, cam(2.0, 0.9, 0.0), CAM, cam(2.0, 0.9, 180.0)) < COVISIBLE_SHARE


def test_two_identical_fire_extinguishers_are_not_one_place(covisibility: Covisibility) -> None:
    """The hard world's extinguishers at x 3.4 and 7.9 on the central block, each seen from 0.9 m."""
    a, b = cam(3.4, 0.9, 90.0), cam(7.9, 0.9, 90.0)
    assert covisibility.share(CAM, a, CAM, b) == 0.0
    w = mapping_wrong_links([(0, 1)], {0: a, 1: b}, covisibility, CAM)
    assert w.wrong == {"link": 1} and w.listed[0][5] == 0.0


def test_navigation_acceptances_are_scored_by_what_each_claims(covisibility: Covisibility) -> None:
    """localize: the 1 m / 45 deg rule; skip and found: the frame sees the vertex's scene."""
    frames = {1: cam(2.0, 0.9, 0.0), 2: cam(2.0, 0.9, 0.0, HIGH), 3: cam(3.4, 0.9, 90.0),
              4: cam(2.0, 0.9, 180.0)}
    vertices = {10: cam(2.3, 1.0, 10.0), 11: cam(4.5, 0.9, 0.0), 12: cam(7.9, 0.9, 90.0)}
    accepted = [(1, 10, "localize"),  # right
                (1, 11, "localize"),  # 2.5 m off: wrong, though the views share the corridor
                (2, 11, "skip"),  # the taller robot sees the vertex's corridor: right
                (3, 12, "found"),  # the other extinguisher: wrong
                (4, 11, "found"),  # facing away from the vertex's view: wrong
                (5, 11, "found"),  # no ground truth for frame 5
                (1, 13, "skip")]  # nor for vertex 13
    w = navigation_wrong_places(accepted, frames, vertices, covisibility, CAM, CAM)
    assert (w.checked, w.unchecked, w.total) == (5, 2, 3)
    assert w.wrong == {"localize": 1, "found": 2}
    assert [x[:3] for x in w.listed] == [("localize", 1, 11), ("found", 3, 12), ("found", 4, 11)]
    assert w.listed[0][3] == pytest.approx(2.5, abs=0.01)
    assert w.worst_m == pytest.approx(4.5, abs=0.01) and w.worst_deg == pytest.approx(180.0)
    assert w.summary()["wrong"] == 3


def test_mapping_links_are_wrong_when_the_keyframes_see_different_walls(covisibility: Covisibility) -> None:
    keyframes = {0: cam(2.0, 0.9, 0.0), 1: cam(4.5, 0.9, 0.0), 2: cam(6.0, 4.6, 180.0), 3: cam(6.0, 4.6, 0.0)}
    w = mapping_wrong_links([(0, 1), (1, 2), (2, 3), (0, 4)], keyframes, covisibility, CAM)
    assert (w.checked, w.unchecked, w.wrong) == (3, 1, {"link": 2})
