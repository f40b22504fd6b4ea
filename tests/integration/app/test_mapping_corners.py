"""The hard world's corners map as one part (issue 12).

South-east: the simulated mapping operator turns slowly at corners. A turn at the robots' full
1 rad/s moved each frame 10 deg from the one before and blurred it by 6-12 px, and the map of
the corner broke in two; at ``MAPPING_TURN_RATE`` it stays one part.

North-west: turning there the mapper faces the outer wall from 1.2 m, and that stretch of wall was
blank (still views 4 deg apart verified 4, 7 and 14 inliers, fewer than a link needs): both
robots' maps broke there at any turn rate. A fire extinguisher hangs on it now, as by a real
corridor's corner.
"""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from onboard.sim.mission import build_map
from onboard.sim.robots import robot_config
from onboard.sim.world import hard_world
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
