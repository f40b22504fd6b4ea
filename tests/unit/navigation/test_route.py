"""Choosing the place global localization put the robot at (onboard/navigation/route.py)."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from onboard.navigation.route import MAX_PLACE_TURN_DEG, Destination, choose_place, no_place_reason
from onboard.vision.camera import CameraModel
from onboard.vision.features import Features
from onboard.vision.geometry import TwoView
from onboard.vision.localize import Candidate, LocalizeResult, Query

CAMERA = CameraModel(width=320, height=240, fx=300.0, fy=300.0, cx=160.0, cy=120.0)
DEST = Destination("goal.png", Query(Features.empty(), np.zeros((0, 2)), CAMERA), goal_vertex=3,
                   avoid=frozenset({9}), link_inliers=20, min_weight=0)


def _yaw(deg: float) -> np.ndarray:
    """A level camera turned by ``deg`` about its vertical (y, down) axis."""
    c, s = math.cos(math.radians(deg)), math.sin(math.radians(deg))
    return np.array([[c, 0.0, s], [0.0, 1.0, 0.0], [-s, 0.0, c]])


def _localized(vertex: int, turn_deg: float, candidates: tuple[Candidate, ...] = ()) -> LocalizeResult:
    tv = TwoView("ok", 40, 30, R=_yaw(turn_deg), t=np.array([0.0, 0.0, 1.0]))
    return LocalizeResult("ok", vertex, votes=40, inliers=30, verified_vertex=vertex, two_view=tv,
                          candidates=candidates)


@pytest.mark.parametrize("turn_deg", [0.0, 30.0, -44.0])
def test_a_view_turned_less_than_the_limit_is_the_place(turn_deg: float) -> None:
    assert choose_place(_localized(7, turn_deg), DEST) == 7


@pytest.mark.parametrize("turn_deg", [46.0, -60.0, 170.0])
def test_a_view_facing_away_from_the_robots_camera_is_refused(turn_deg: float) -> None:
    # a corridor's posters seen from its other end verify, but the robot is not at that camera
    res = _localized(7, turn_deg)
    assert choose_place(res, DEST) is None
    assert no_place_reason(res) == (f"only views turned more than {MAX_PLACE_TURN_DEG:g} deg from the robot's camera "
                                    "(by the verified motion or one that fits nearly as well)")


@pytest.mark.parametrize(("rival_deg", "place"), [(30.0, 7), (-20.0, 7), (97.0, None), (-60.0, None)])
def test_a_rival_motion_turned_away_refuses_the_place(rival_deg: float, place: int | None) -> None:
    # a plane's two decompositions: the verified one turns 8 deg, its rival (nearly as many
    # inliers) like the truth; the rotation alone cannot tell which, so the place is refused
    res = _localized(7, 8.0)
    assert res.two_view is not None
    res = replace(res, two_view=replace(res.two_view, rivals=(_yaw(rival_deg),)))
    assert choose_place(res, DEST) == place


def test_an_avoided_place_gives_way_to_the_best_other_candidate_seen_well() -> None:
    others = (Candidate(9, 40, 30, "ok"), Candidate(4, 35, 25, "ok"), Candidate(5, 30, 28, "ok"),
              Candidate(6, 30, 12, "ok"))
    res = _localized(9, 10.0, others)
    assert choose_place(res, DEST) == 5
    assert choose_place(_localized(9, 10.0), DEST) is None
    assert no_place_reason(_localized(9, 10.0)) == "only places a bump led away from"
    assert no_place_reason(LocalizeResult("votes_split", None)) == "votes_split"
