"""The hard world's corners map as one part (issue 12).

South-east: the simulated mapping operator turns slowly at corners. A turn at the robots' full
1 rad/s moved each frame 10 deg from the one before and blurred it by 6-12 px, and the map of
the corner broke in two; at ``MAPPING_TURN_RATE`` it stays one part.

North-west: turning there the mapper faces the outer wall from 1.2 m, and that stretch of wall was
blank (still views 4 deg apart verified 4, 7 and 14 inliers, fewer than a link needs): both
robots' maps broke there at any turn rate. A fire extinguisher hangs on it now, as by a real
corridor's corner.

North-east: the east corridor ends at a blank wall 1.5 m ahead, and the P3-AT (camera 0.55 m up,
tilted 10 deg) verified the Create's views there 15 cm ahead of it with 7-21 inliers (mean 15):
the navigators were lost at those waypoints. A radiator stands under that wall now.
"""

from __future__ import annotations

import math
from pathlib import Path

import numpy as np
import pytest

from onboard.sim.camera_effects import still_image
from onboard.sim.mission import build_map
from onboard.sim.pose import camera_pose
from onboard.sim.robots import robot_config
from onboard.sim.world import hard_world
from onboard.vision.camera import CameraModel
from onboard.vision.features import FeatureExtractor, match_ratio
from onboard.vision.geometry import RansacParams, estimate_essential
from onboard.vision.localize import Query
from onboard.vision.mapping import Mapper

CORNERS = {
    # the end of the bottom corridor, the turn, the start of the east one
    "south-east": [(9.6, 0.9), (10.1, 0.9), (10.6, 0.9), (11.1, 0.9), (11.1, 1.4), (11.1, 1.9), (11.1, 2.4)],
    # the end of the top corridor, the turn, the start of the west one
    "north-west": [(2.4, 4.6), (1.9, 4.6), (1.4, 4.6), (0.9, 4.6), (0.9, 4.1), (0.9, 3.6), (0.9, 3.1)],
}


@pytest.mark.parametrize("corner", sorted(CORNERS))
def test_the_hard_worlds_corner_maps_as_one_part(tmp_path: Path, corner: str) -> None:
    cfg = robot_config("create")
    _, poses, _ = build_map(hard_world(0), cfg, tmp_path / "map.sqlite", CORNERS[corner], seed=0)
    headings = np.unwrap([poses[v].yaw for v in sorted(poses)])
    assert np.ptp(headings) > 1.3  # the keyframes cover the turn
    with Mapper.open(tmp_path / "map.sqlite", cfg, readonly=True) as mapper:
        assert mapper.graph.components() == 1


def _view(kind: str, x: float, y: float, heading_deg: float, seed: int) -> Query:
    cfg = robot_config(kind)
    camera = CameraModel.from_config(cfg.camera)
    image = still_image(hard_world(0), camera, camera_pose(x, y, math.radians(heading_deg), cfg.camera.mount), seed)
    return Query.from_features(FeatureExtractor(cfg.vision.sift).extract(image), camera)


def test_the_p3at_sees_the_creates_views_where_the_east_corridor_ends() -> None:
    params = RansacParams.from_config(robot_config("p3at").vision)
    inliers = []
    for y in (3.4, 3.6, 3.8, 4.0, 4.2):
        keyframe, navigator = _view("create", 11.1, y, 90.0, 1), _view("p3at", 11.1, y - 0.15, 90.0, 2)
        qi, ki = match_ratio(navigator.features.descriptors, keyframe.features.descriptors, 0.8)
        two_view = estimate_essential(navigator.canonical[qi], keyframe.canonical[ki], params, navigator.focal,
                                      keyframe.focal, refine=False)
        inliers.append(two_view.inliers)
    assert np.mean(inliers) >= 20
