"""Mapping edges and odometry (issue 12): identical fixtures at two places verify as one view (a
radiator 10.5 m from its twin gave a 15-inlier edge that 30 of 100 random plans took). An edge
to a keyframe of the same mapping run needs odometry to put it within ``odometry_gate_m`` plus
``odometry_drift`` times the distance driven between the two; a loop closed within that drift, a
keyframe of another run, or one without a pose keep their edges."""

from __future__ import annotations

from pathlib import Path

import pytest

from onboard.config import config_from_dict
from onboard.vision.mapping import Mapper
from onboard.vision.mapstore import VertexPose
from tests.unit.vision.walls import view, wall

RUN = "r 2026-01-01T00:00:00"


def mapper_at(path: Path, gate_m: float = 5.0) -> Mapper:
    """Every frame a keyframe (max_shared_features high), the gate at ``gate_m`` (drift 0.1/m)."""
    cfg = config_from_dict({"robot": {"name": "r"}, "camera": {"fx": 290.0, "fy": 290.0, "cx": 160.0, "cy": 120.0},
                            "vision": {"keyframe": {"max_shared_features": 100000, "odometry_gate_m": gate_m,
                                                    "odometry_drift": 0.1}}})
    return Mapper.open(path, cfg, synchronous="OFF")


def twin_views(m: Mapper, second: list[VertexPose | None]) -> tuple[int, ...]:
    """A fixture seen at odometry (0, 0), then poses ``second`` (the last one sees its twin, the
    others see nothing useful): the edges the twin's keyframe got."""
    scene = wall(3, 60, 60.0)
    first = m.process(view(scene, seed=1), "frame 0", pose=VertexPose(RUN, 0.0, 0.0, 0.0))
    assert first.inserted
    for k, pose in enumerate(second[:-1]):
        m.process(wall(100 + k, 0, 0.0).astype("uint8"), f"drive {k}", pose=pose)
    twin = m.process(view(scene, 4.0, 2.0, seed=2), "frame 1", pose=second[-1])
    assert twin.inserted
    return tuple(v for v, _ in twin.edges)


def test_a_twin_fixture_far_by_odometry_gets_no_edge(tmp_path: Path) -> None:
    # 12 m east, 12 m driven: farther than 5 + 0.1 x 12 m
    with mapper_at(tmp_path / "m.sqlite") as m:
        assert twin_views(m, [VertexPose(RUN, 6.0, 0.0, 0.0), VertexPose(RUN, 12.0, 0.0, 0.0)]) == ()


def test_without_the_gate_the_twin_is_linked(tmp_path: Path) -> None:
    with mapper_at(tmp_path / "m.sqlite", gate_m=0.0) as m:
        assert twin_views(m, [VertexPose(RUN, 6.0, 0.0, 0.0), VertexPose(RUN, 12.0, 0.0, 0.0)]) == (0,)


@pytest.mark.parametrize("name, poses", [
    # 27.5 m round a loop, back to 4.2 m from the start: within 5 + 0.1 x 27.5 m
    ("a closed loop", [VertexPose(RUN, 12.0, 0.0, 0.0), VertexPose(RUN, 12.0, 6.0, 0.0),
                       VertexPose(RUN, 3.0, 3.0, 0.0)]),
    ("another run's odometry", [VertexPose("r later", 12.0, 0.0, 0.0)]),
    ("no odometry", [None]),
])
def test_an_edge_odometry_allows_is_kept(tmp_path: Path, name: str, poses: list[VertexPose | None]) -> None:
    with mapper_at(tmp_path / "m.sqlite") as m:
        assert twin_views(m, poses) == (0,), name
