"""The simulated mapping operator turns slowly at corners (issue 12): in the hard world a turn at
the robots' full 1 rad/s moved each frame 10 deg from the one before and blurred it by 6-12 px,
and the map of the south-east corner broke in two; at ``MAPPING_TURN_RATE`` it stays one part."""

from __future__ import annotations

from pathlib import Path

from onboard.sim.mission import build_map
from onboard.sim.robots import robot_config
from onboard.sim.world import hard_world
from onboard.vision.mapping import Mapper

#: the end of the bottom corridor, the turn at the south-east corner, the start of the east one
SOUTH_EAST_CORNER = [(9.6, 0.9), (10.1, 0.9), (10.6, 0.9), (11.1, 0.9), (11.1, 1.4), (11.1, 1.9), (11.1, 2.4)]


def test_the_hard_worlds_corner_maps_as_one_part(tmp_path: Path) -> None:
    cfg = robot_config("create")
    _, poses, _ = build_map(hard_world(0), cfg, tmp_path / "map.sqlite", SOUTH_EAST_CORNER, seed=0)
    headings = [p.yaw for p in poses.values()]
    assert max(headings) - min(headings) > 1.3  # the keyframes cover the turn
    with Mapper.open(tmp_path / "map.sqlite", cfg, readonly=True) as mapper:
        assert mapper.graph.components() == 1
