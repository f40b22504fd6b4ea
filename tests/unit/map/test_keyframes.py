"""The keyframe rule on sparse imagery (issue 12), with real SIFT on synthetic low-texture walls.

In the hard world a view 5 cm from its keyframe verifies only ~80-100 inliers and a blank wall
gives nothing but noise features; the absolute ``max_shared_features`` rule made a vertex of
every frame. The rule is now relative to the tracked overlap (``shared_fraction``) and a frame
that verifies against nothing must verify against the frame before it (``confirm_new_places``).
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from onboard.config import config_from_dict
from onboard.vision.mapping import Mapper
from tests.unit.vision.walls import view, wall

#: the relative rule as the hard world uses it (off by default: see KeyframeConfig.shared_fraction)
RELATIVE = 0.7


def mapper_at(path: Path, **keyframe: object) -> Mapper:
    """A mapper with the relative keyframe rule on unless ``keyframe`` says otherwise."""
    cfg = config_from_dict({"robot": {"name": "r"}, "camera": {"fx": 290.0, "fy": 290.0, "cx": 160.0, "cy": 120.0},
                            "vision": {"keyframe": {"shared_fraction": RELATIVE, **keyframe}}})
    return Mapper.open(path, cfg, synchronous="OFF")


def drive_past(m: Mapper, frames: int = 12) -> list[bool]:
    """A robot creeping along one sparse wall (3 px per frame): which frames were inserted."""
    scene = wall(7, 40, 40.0, w=640)
    return [m.process(view(scene, -3.0 * k, 0, seed=10 + k)[:, :320].copy(), f"frame {k}").inserted
            for k in range(frames)]


def noise_frame(seed: int) -> np.ndarray:
    """A blank wall under sensor noise: the feature budget fills it with features no other frame has."""
    rng = np.random.default_rng(seed)
    return np.clip(128 + cv2.GaussianBlur(rng.normal(0, 8, (240, 320)), (0, 0), 1.0), 0, 255).astype(np.uint8)


def test_a_sparse_wall_is_one_keyframe_not_one_per_frame(tmp_path: Path) -> None:
    """Every view shares 30-50 inliers with the first (< max_shared_features 60): the absolute rule
    inserts all twelve, the relative one none after the second (the first frame after the first
    keyframe has no tracked overlap to compare with; the overlap never falls to 0.7 of it)."""
    with mapper_at(tmp_path / "rel.sqlite") as m:
        assert drive_past(m) == [True, True] + [False] * 10
        assert 0 < m.tracked_peak <= m.vision.keyframe.max_shared_features
    with mapper_at(tmp_path / "abs.sqlite", shared_fraction=0.0) as m:
        inserted = drive_past(m)
        assert sum(inserted) >= 10


def test_the_relative_rule_still_inserts_when_the_overlap_falls(tmp_path: Path) -> None:
    """Past the first wall onto another: the overlap falls below the fraction, a keyframe follows."""
    first, second = wall(7, 40, 40.0), wall(8, 40, 40.0)
    scene = np.hstack((first, second))
    with mapper_at(tmp_path / "m.sqlite") as m:
        inserted = [m.process(view(scene, -20.0 * k, 0, seed=30 + k)[:, :320].copy(), f"frame {k}").inserted
                    for k in range(17)]
        assert inserted[0] and 2 <= m.n_vertices <= 8
        assert m.graph.components() == 1  # each new keyframe linked to the one before


def test_noise_frames_never_become_vertices(tmp_path: Path) -> None:
    with mapper_at(tmp_path / "m.sqlite") as m:
        drive_past(m, 2)
        results = [m.process(noise_frame(s), f"noise {s}") for s in range(5)]
        assert all(len(r.query_index) == 0 or not r.ok for r in results)
        assert [r.inserted for r in results] == [False] * 5 and m.n_vertices == 2
    with mapper_at(tmp_path / "loose.sqlite", confirm_new_places=False) as m:
        drive_past(m, 2)
        assert [m.process(noise_frame(s), f"noise {s}").inserted for s in range(5)] == [True] * 5


@pytest.mark.parametrize("seed", [1, 2])
def test_a_new_place_becomes_a_vertex_at_its_second_view(tmp_path: Path, seed: int) -> None:
    """Kidnapped to an unmapped wall: the first view is held back, the second confirms it."""
    with mapper_at(tmp_path / "m.sqlite") as m:
        drive_past(m, 2)
        elsewhere = wall(100 + seed, 40, 40.0)
        first = m.process(view(elsewhere, seed=60), "there 1")
        assert not first.ok and not first.inserted and m.n_vertices == 2
        second = m.process(view(elsewhere, 4, 2, seed=61), "there 2")
        assert second.inserted and m.n_vertices == 3 and m.graph.components() == 2
