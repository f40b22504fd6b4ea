"""Localization on sparse, aliased and relit imagery (issue 12), on real SIFT of synthetic images.

Scenes are seeded low-texture walls (a smooth grey with a few blobs of low contrast); a view is
the scene moved by a small image motion plus sensor noise. The map is a real SQLite map.
"""

from __future__ import annotations

from pathlib import Path

import pytest

from onboard.config import config_from_dict
from onboard.vision.mapping import Mapper
from tests.unit.vision.walls import view, wall


@pytest.fixture
def mapper(tmp_path: Path) -> Mapper:
    cfg = config_from_dict({"robot": {"name": "r"}, "camera": {"fx": 290.0, "fy": 290.0, "cx": 160.0, "cy": 120.0}})
    m = Mapper.open(tmp_path / "m.sqlite", cfg, synchronous="OFF")
    yield m  # type: ignore[misc]
    m.close()


def test_two_places_with_an_identical_object_are_told_apart(mapper: Mapper) -> None:
    """The same poster (a 70x70 patch) hangs in two different places; each place's view wins its own."""
    poster = wall(99, 25, 90.0, 70, 70)
    a, b = wall(1, 40, 60.0), wall(2, 40, 60.0)
    a[60:130, 40:110] = poster
    b[100:170, 200:270] = poster
    va = mapper.insert(view(a, seed=1), "A").vertex
    vb = mapper.insert(view(b, seed=2), "B").vertex
    for scene, own, other, motion in ((a, va, vb, (6, 3, 1.5, 1.02)), (b, vb, va, (-5, 2, -1.0, 0.98))):
        res = mapper.localize(view(scene, *motion, seed=3))
        assert res.status in ("ok", "too_few_matches", "votes_split", "ransac_failed")
        assert res.vertex != other  # never the other place
        assert res.ok and res.vertex == own  # and here told apart, not merely refused
        shared = {c.vertex: c.inliers for c in res.candidates}
        assert shared.get(other, 0) < res.inliers


@pytest.mark.parametrize("poster_seed", [97, 98, 99])
def test_an_unmapped_place_with_a_mapped_object_is_refused(mapper: Mapper, poster_seed: int) -> None:
    """Only A is mapped; C shows A's poster on another wall. The poster's 20-30 pairs verify (a
    pure rotation maps one copy onto the other) but span 1-3 % of the view: an object, not a place.
    C is refused; A's own view still localizes."""
    poster = wall(poster_seed, 25, 90.0, 70, 70)
    a, c = wall(1, 40, 60.0), wall(3, 40, 60.0)
    a[60:130, 40:110] = poster
    c[100:170, 180:250] = poster
    va = mapper.insert(view(a, seed=1), "A").vertex
    res = mapper.localize(view(c, 3, 2, seed=3))
    assert res.status == "object_only" and res.vertex is None
    (cand,) = res.candidates
    assert cand.vertex == va and cand.inliers >= mapper.vision.min_inliers  # the poster itself verifies
    own = mapper.localize(view(a, 3, 2, seed=4))
    assert own.ok and own.vertex == va


@pytest.mark.parametrize("seed", [1, 2])
def test_a_lighting_change_on_a_plain_wall_still_localizes(mapper: Mapper, seed: int) -> None:
    """Mapped in normal light, queried darker (gain 0.55, gamma 1.4): the dim wall falls under SIFT's
    default contrast threshold (no features at all), and the feature budget re-detects it."""
    scene = wall(1000 * seed + 40, 40, 20.0)
    v = mapper.insert(view(scene, seed=7), "lit").vertex
    res = mapper.localize(view(scene, 5, -3, seed=8, gain=0.55, gamma=1.4))
    assert res.n_features >= mapper.vision.keyframe.min_features
    assert res.ok and res.vertex == v


@pytest.mark.parametrize(("blobs", "seed"), [(8, 1), (8, 2)])
def test_a_sparse_pair_below_the_old_vote_threshold_verifies(tmp_path: Path, blobs: int, seed: int) -> None:
    """A wall with a handful of blobs: 17-21 votes, 17-19 inliers. The measured min_inliers 15
    accepts it; the old 20 refused it."""
    scene = wall(100 * blobs + seed, blobs, 40.0)
    for min_inliers, accepted in ((15, True), (20, False)):
        cfg = config_from_dict({"robot": {"name": "r"}, "camera": {"fx": 290.0, "fy": 290.0, "cx": 160.0, "cy": 120.0},
                                "vision": {"min_inliers": min_inliers}})
        with Mapper.open(tmp_path / f"m{min_inliers}.sqlite", cfg, synchronous="OFF") as m:
            v = m.insert(view(scene, seed=1), "a").vertex
            res = m.localize(view(scene, 5, -3, seed=2))
            assert res.ok is accepted
            if accepted:
                assert res.vertex == v and 15 <= res.inliers < 20 and res.votes <= 21


@pytest.mark.parametrize(("blobs", "seed"), [(12, 4), (14, 1)])
def test_a_sparse_view_turned_in_place_verifies_as_a_rotation(mapper: Mapper, blobs: int, seed: int) -> None:
    """The camera only turned (the image shifted 6 px): E is undefined and its RANSAC finds 1-2
    inliers among 26-29 votes; a rotation through two matches explains nearly all of them."""
    scene = wall(100 * blobs + seed, blobs, 40.0)
    v = mapper.insert(view(scene, seed=1), "a").vertex
    res = mapper.localize(view(scene, 5, -3, seed=2))
    assert res.ok and res.vertex == v
    assert res.two_view is not None and res.two_view.status == "no_baseline"
    assert res.votes == res.matched and res.inliers >= 0.8 * res.votes  # the DB's pairs, not a fallback's
