"""Image-to-image matching needs votes from the whole map (issue 12, ``vision.min_direct_votes``).

The hard world hangs the same fixtures at the same places along its bottom and top corridors.
The Create maps the bottom corridor facing east; the P3-AT stands in the top corridor facing
east, a view the map never saw. The whole DB's matching gives the bottom corridor's keyframes a
handful of votes (the ratio test against every feature finds few unique matches for repeated
fixtures), fewer than ``min_inliers``, so direct matching (the ratio test on one vertex's own
features, for sparse views whose votes split) is what verifies them, 4 m from the robot. A
vertex is matched directly only with ``min_direct_votes`` votes: raised above the handful here,
the view is refused. (The default, 6, is measured on the whole loop's maps, where a fixture is
held more often and such views get 2-5 votes: ``onboard bench places``; on this stretch they
get more, and only a floor above them refuses it.)
"""

from __future__ import annotations

import dataclasses
import math
from pathlib import Path

import numpy as np
import pytest

from onboard.sim.camera_effects import still_image
from onboard.sim.groundtruth import pose_error
from onboard.sim.mission import ROUTE_SPACING_M, build_map
from onboard.sim.pose import CameraPose, camera_pose
from onboard.sim.robots import robot_config
from onboard.sim.world import hard_world
from onboard.vision.camera import CameraModel
from onboard.vision.localize import LocalizeResult
from onboard.vision.mapping import Mapper

#: the bottom corridor's stretch the Create maps (x, m; y = 0.9 m, heading east)
MAPPED_X = (3.33, 9.16)
#: the P3-AT's camera in the top corridor, facing east (x, y m; heading deg)
QUERY = (5.806, 4.809, 10.87)
FLOOR = 12  # a floor above the votes this view gives any keyframe of the stretch


@pytest.fixture(scope="module")
def stretch(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, dict[int, CameraPose]]:
    path = tmp_path_factory.mktemp("aliased") / "map.sqlite"
    route = [(float(x), 0.9) for x in np.arange(MAPPED_X[0], MAPPED_X[1] + 1e-9, ROUTE_SPACING_M)]
    _, poses, _ = build_map(hard_world(0), robot_config("create"), path, route, seed=1)
    return path, poses


def localize(path: Path, min_direct_votes: int) -> tuple[LocalizeResult, CameraPose, int]:
    """The P3-AT's view under the navigating run's lighting and camera effects; also the most
    votes the whole DB's matching gave a vertex."""
    world = hard_world(0)
    base = robot_config("p3at")
    cfg = dataclasses.replace(base, vision=dataclasses.replace(base.vision, min_direct_votes=min_direct_votes))
    camera = CameraModel.from_config(cfg.camera)
    x, y, heading = QUERY
    pose = camera_pose(x, y, math.radians(heading), cfg.camera.mount)
    image = still_image(world, camera, pose, 27, navigating=True)
    with Mapper.open(path, cfg, readonly=True, create=False) as m:
        res, ev = m.localizer.localize(m.query(image, camera), m.n_vertices, False, m.graph.neighbours)
    assert ev is not None
    return res, pose, int(ev.counts.max())


def test_without_a_floor_direct_matching_sends_the_view_to_the_other_corridor(
        stretch: tuple[Path, dict[int, CameraPose]]) -> None:
    path, poses = stretch
    res, pose, votes = localize(path, 0)
    assert votes < robot_config("p3at").vision.min_inliers  # no vertex could verify on its votes
    assert res.ok and res.vertex is not None
    assert pose_error(pose, poses[res.vertex])[0] > 3.0  # a wrong place: the bottom corridor
    assert all(c.votes > votes for c in res.candidates)  # verified on direct matches


def test_a_floor_above_the_votes_refuses_the_view(stretch: tuple[Path, dict[int, CameraPose]]) -> None:
    path, _ = stretch
    res, _, votes = localize(path, FLOOR)
    assert votes < FLOOR
    assert not res.ok and res.vertex is None and not res.candidates  # nothing was verified
