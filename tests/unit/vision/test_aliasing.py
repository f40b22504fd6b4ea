"""Perceptual aliasing (issue 12): one fixture (a radiator, a door) hangs at two places of the map.
A view of a third place showing only that fixture verifies at both with nearly the same inliers:
it is refused as ``ambiguous``, not sent to either (and as a goal photo it is an error that says
so, rather than a new vertex linking the two places). A view of either mapped place, whose own
surroundings verify too, is told apart and localizes at its own vertex."""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator
from pathlib import Path

import numpy as np
import pytest

from onboard.clock import SimClock
from onboard.config import Config
from onboard.drivers.base import Pose2D
from onboard.errors import PlanningError
from onboard.navigation import NavigationMode
from onboard.sim.rig import SimRig
from onboard.sim.robots import robot_config
from onboard.sim.world import default_world
from onboard.vision.camera import CameraModel
from onboard.vision.features import FeatureExtractor
from onboard.vision.localize import ALIAS_SHARE, Query
from onboard.vision.mapping import Mapper
from onboard.vision.mapstore import VertexPose
from tests.unit.vision.walls import view, wall

RUN = "r 2026-01-01T00:00:00"


def scene_with_fixture(background: int) -> np.ndarray:
    """A textured wall (seed ``background``) with the same fixture on its left half."""
    img = wall(background, 100, 60.0)
    img[40:200, 10:130] = wall(99, 20, 60.0, 120, 160)
    return img


def twin_config() -> Config:
    """The simulated Create (a 320x240 camera), every frame a keyframe."""
    cfg = robot_config("create")
    return dataclasses.replace(cfg, vision=dataclasses.replace(
        cfg.vision, keyframe=dataclasses.replace(cfg.vision.keyframe, max_shared_features=100000)))


@pytest.fixture
def twins(tmp_path: Path) -> Iterator[tuple[Mapper, int, int]]:
    """Places A and B, 12 m apart by odometry in one mapping run (so not linked: the odometry gate),
    each with the fixture."""
    m = Mapper.open(tmp_path / "m.sqlite", twin_config(), synchronous="OFF")
    a = m.process(view(scene_with_fixture(1), seed=1), "A", pose=VertexPose(RUN, 0.0, 0.0, 0.0))
    m.process(wall(50, 0, 0.0).astype("uint8"), "corridor", pose=VertexPose(RUN, 6.0, 0.0, 0.0))
    b = m.process(view(scene_with_fixture(2), seed=2), "B", pose=VertexPose(RUN, 12.0, 0.0, 0.0))
    assert a.vertex is not None and b.vertex is not None and not b.edges  # two unlinked places
    yield m, a.vertex, b.vertex
    m.close()


def test_a_view_of_only_the_fixture_is_refused_as_ambiguous(twins: tuple[Mapper, int, int]) -> None:
    m, va, vb = twins
    res = m.localize(view(scene_with_fixture(3), 4, 3, 1.0, seed=3))  # a third, unmapped place
    assert res.status == "ambiguous" and res.vertex is None
    inliers = {c.vertex: c.inliers for c in res.candidates}
    assert min(inliers[va], inliers[vb]) >= ALIAS_SHARE * max(inliers[va], inliers[vb])  # both verified
    assert min(inliers[va], inliers[vb]) >= m.vision.min_inliers


@pytest.mark.parametrize("place", ["A", "B"])
def test_each_mapped_place_is_told_apart(twins: tuple[Mapper, int, int], place: str) -> None:
    m, va, vb = twins
    own, other, background = (va, vb, 1) if place == "A" else (vb, va, 2)
    res = m.localize(view(scene_with_fixture(background), -5, 2, -1.0, 1.02, seed=4))
    assert res.ok and res.vertex == own
    inliers = {c.vertex: c.inliers for c in res.candidates}
    assert inliers.get(other, 0) < ALIAS_SHARE * res.inliers


def test_a_goal_photo_of_only_the_fixture_is_refused(twins: tuple[Mapper, int, int]) -> None:
    m, va, vb = twins
    cfg = twin_config()
    camera = CameraModel.from_config(cfg.camera)
    goal = Query.from_features(FeatureExtractor(cfg.vision.sift).extract(view(scene_with_fixture(3), seed=5)), camera)
    rig = SimRig("aliasing", cfg, default_world(0), SimClock(), Pose2D(2.0, 0.93, 0.0), seed=1)
    try:
        places = rf"looks like several places of the map \(vertices ({va}, {vb}|{vb}, {va})\)"
        with pytest.raises(PlanningError, match=places):
            NavigationMode(rig.robot, m, goal, goal_label="photo")
    finally:
        rig.close()
    assert m.n_vertices == 2  # A and B (the blank corridor frame had no features): the photo was not inserted
