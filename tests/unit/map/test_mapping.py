"""Localization = mapping (paper IV-B) on a synthetic corridor: votes, verification, keyframes."""

from __future__ import annotations

import itertools

import numpy as np
import pytest

from onboard.bench.featureworld import CorridorWorld, sift_normalize
from onboard.errors import MapFileError
from onboard.vision.features import Features, match_ratio
from onboard.vision.mapping import Mapper
from onboard.vision.mapstore import MapStore
from tests.unit.map.conftest import CAM, CAM_OTHER, MapperFactory, build_corridor

ZS = [0.0, 2.0, 4.0, 6.0, 8.0]


def _z(mapper: Mapper, vertex: int | None) -> float:
    assert vertex is not None
    return float(mapper.vertex(vertex).source.split("=")[1])


def test_localizes_a_view_from_another_camera_at_the_right_vertex(make_mapper: MapperFactory,
                                                                  world: CorridorWorld) -> None:
    m = make_mapper()
    build_corridor(m, world, ZS)
    assert m.n_vertices == 5 and m.n_edges >= 4
    rng = np.random.default_rng(5)
    for z in (0.6, 3.1, 7.7):
        view = world.view(z, CAM_OTHER, rng, yaw=0.04)
        res = m.localize(view.features, camera=CAM_OTHER)
        assert res.ok, res.status
        assert abs(_z(m, res.vertex) - z) <= 1.0 + 1e-9  # the nearest keyframe
        assert res.votes >= res.inliers >= m.vision.min_inliers
        assert res.two_view is not None and res.two_view.matrix is not None and res.two_view.e_a is not None
        n = len(res.query_index)
        assert res.query_xy.shape == res.vertex_xy.shape == (n, 2) and res.inlier_mask.shape == (n,)
        np.testing.assert_allclose(res.query_xy, CAM_OTHER.to_canonical(view.features.xy[res.query_index]))
        # inlier pairs are the same landmarks: the vertex's appearance coordinates agree with the geometry
        assert res.inlier_mask.sum() == res.inliers
        assert not res.inserted and res.verified_vertex == res.vertex


def test_each_vote_is_backed_by_an_appearance_of_that_vertex(make_mapper: MapperFactory,
                                                             world: CorridorWorld) -> None:
    m = make_mapper()
    vids = build_corridor(m, world, ZS)
    view = world.view(4.0, CAM, np.random.default_rng(9))
    q = m.query(view.features)
    ev = m.localizer.evidence(q, m.n_vertices)
    for v in vids:
        vf = m.features_of(v)
        sel = ev.votes.vertex == v
        assert ev.counts[v] == sel.sum()
        feats = ev.matches.feature[ev.votes.match[sel]]
        assert set(feats.tolist()) <= set(vf.feature.tolist())  # it votes only where the feature appears
    assert int(np.argmax(ev.counts)) == vids[2]  # z=4 itself has the most votes


def test_failure_reasons(make_mapper: MapperFactory, world: CorridorWorld, pool: np.ndarray) -> None:
    m = make_mapper()
    empty = m.localize(Features.empty())
    assert empty.status == "no_features" and empty.vertex is None
    assert m.localize(world.view(0.0, CAM, np.random.default_rng(0)).features).status == "empty_map"
    build_corridor(m, world, ZS)
    rng = np.random.default_rng(1)
    # descriptors of nothing in the map (random vectors: far from every SIFT descriptor)
    view = world.view(2.0, CAM, rng).features
    noise = sift_normalize(rng.random((len(view), 128)) ** 4 * 255)
    assert m.localize(Features(view.xy, view.scale, view.orientation, noise)).status == "too_few_matches"
    # another corridor: a few chance look-alikes, spread over vertices or, when min_inliers of
    # them fall on one, without a consistent epipolar geometry
    other = m.localize(CorridorWorld(seed=77, pool=pool).view(2.0, CAM, rng).features)
    assert other.status in ("too_few_matches", "votes_split", "ransac_failed") and other.vertex is None
    # the map's own descriptors, geometry scrambled: votes but no consistent epipolar geometry
    view = world.view(4.0, CAM, rng).features
    shuffled = Features(view.xy[rng.permutation(len(view))], view.scale, view.orientation, view.descriptors)
    bad = m.localize(shuffled)
    assert bad.status == "ransac_failed" and bad.votes >= m.vision.min_inliers and bad.vertex is None
    # a few features from each of many places: matched, but no vertex gets min_inliers votes
    parts = []
    for z in (0.0, 4.0, 8.0):
        v = world.view(z, CAM, rng).features
        parts.append(v.subset(np.arange(0, len(v), 60)[:8]))
    mixed = Features(*(np.concatenate([getattr(p, f) for p in parts])
                       for f in ("xy", "scale", "orientation", "descriptors")))
    split = m.localize(mixed)
    assert split.status in ("votes_split", "too_few_matches")
    assert split.status == "votes_split" or split.matched < m.vision.min_inliers


def test_keyframe_policy_inserts_when_few_features_are_shared(make_mapper: MapperFactory,
                                                              world: CorridorWorld) -> None:
    m = make_mapper(vision={"keyframe": {"max_shared_features": 80}})
    rng = np.random.default_rng(2)
    inserted = []
    for k in range(24):
        z = 0.25 * k
        res = m.process(world.view(z, CAM, rng).features, f"z={z:g}")
        if res.inserted:
            inserted.append((z, res))
        else:
            assert res.ok and res.inliers > 80  # not inserted: a vertex already shares > N
    assert inserted[0][0] == 0.0 and len(inserted) >= 2
    assert len(inserted) < 12  # frames 25 cm apart mostly localize instead
    for z, res in inserted[1:]:
        assert res.status == "ok" and res.edges  # similar to an existing vertex, linked by an edge
        assert max(w for _, w in res.edges) <= 80 or z == 0.0
        assert m.graph.weight(res.vertex, res.edges[0][0]) == res.edges[0][1]
    assert m.graph.components() == 1
    # a frame with too few features never becomes a vertex
    few = world.view(30.0, CAM, rng).features
    m2 = make_mapper("few.map", vision={"keyframe": {"min_features": len(few) + 1}})
    assert not m2.process(few, "few").inserted and m2.n_vertices == 0


def test_require_link_drops_frames_unrelated_to_the_last_vertex(make_mapper: MapperFactory,
                                                                world: CorridorWorld) -> None:
    rng = np.random.default_rng(3)
    loose = make_mapper("loose.map")
    strict = make_mapper("strict.map", vision={"keyframe": {"require_link": True}})
    for m in (loose, strict):
        m.process(world.view(0.0, CAM, rng).features, "z=0")
        for _ in range(2):  # a kidnap: nothing in common; the second view confirms the new place
            far = m.process(world.view(40.0, CAM, rng).features, "z=40")
            assert far.status != "ok"
    assert loose.n_vertices == 2 and loose.graph.components() == 2  # a new part of the map
    assert strict.n_vertices == 1


def test_features_of_feeds_pairwise_matching(make_mapper: MapperFactory, world: CorridorWorld) -> None:
    m = make_mapper()
    vids = build_corridor(m, world, ZS)
    vf = m.features_of(vids[1])
    assert len(vf) == len(vf.descriptors) == len(vf.canonical) and vf.camera == m.camera and vf.source == "z=2"
    np.testing.assert_allclose(vf.canonical, CAM.to_canonical(vf.pixel), atol=1e-6)
    view = world.view(2.3, CAM_OTHER, np.random.default_rng(4)).features
    ia, _ib = match_ratio(view.descriptors, vf.descriptors)
    assert len(ia) >= 100


def test_localize_never_writes(make_mapper: MapperFactory, world: CorridorWorld, tmp_path) -> None:  # type: ignore[no-untyped-def]
    m = make_mapper("ro.map")
    build_corridor(m, world, ZS[:3])
    m.close()
    before = (tmp_path / "ro.map").read_bytes()
    with Mapper(MapStore.open(tmp_path / "ro.map", readonly=True), CAM) as ro:
        res = ro.localize(world.view(1.0, CAM, np.random.default_rng(6)).features)
        assert res.ok
        ro.process(world.view(30.0, CAM, np.random.default_rng(7)).features, "z=30")  # a new place's first view
        with pytest.raises(MapFileError, match="read-only"):
            ro.process(world.view(30.0, CAM, np.random.default_rng(8)).features, "z=30")
        assert ro.n_vertices == 3
    assert (tmp_path / "ro.map").read_bytes() == before


def test_refined_geometry_points_at_the_vertex_camera(make_mapper: MapperFactory, world: CorridorWorld) -> None:
    """The pairs feed the controller: E from them puts the vertex's camera along the corridor."""
    m = make_mapper()
    build_corridor(m, world, ZS)
    for zq in (2.9, 5.2):
        res = m.localize(world.view(zq, CAM_OTHER, np.random.default_rng(8)).features, camera=CAM_OTHER,
                         refine=True)
        assert res.ok and res.verified_vertex is not None
        dz = _z(m, res.verified_vertex) - zq
        tv = res.two_view
        assert tv is not None and tv.status == "ok" and tv.baseline_in_a is not None
        assert np.sign(dz) * tv.baseline_in_a[2] > 0.98  # straight ahead, or straight behind
        assert res.inlier_mask.sum() == res.inliers == tv.inliers


def _entries_per_landmark(rule: str, make_mapper: MapperFactory, world: CorridorWorld) -> tuple[float, float]:
    """Grow a DB along the corridor (each landmark in ~10 keyframes); DB entries per landmark and
    the share of a new frame's features that match."""
    m = make_mapper(f"{rule}.map", map={"db_rule": rule, "index": "exact"})
    rng = np.random.default_rng(0)
    entries = []
    for k in range(24):
        view = world.view(0.6 * k, CAM, rng)
        before = m.n_features
        res = m.insert(view.features, f"z={0.6 * k:g}")
        assert res.vertex is not None
        vf = m.features_of(res.vertex)
        row = {tuple(xy): i for i, xy in enumerate(view.features.xy.astype(np.float64).tolist())}
        entries += [int(view.landmark[row[tuple(p)]]) for p in vf.pixel[vf.feature >= before].tolist()]
    lm = np.array(entries)
    lm = lm[lm >= 0]
    q = m.localize(world.view(7.5, CAM, rng).features)
    return len(lm) / len(np.unique(lm)), q.matched / q.n_features


def test_place_rule_keeps_one_entry_per_landmark_where_the_paper_rule_duplicates(
        make_mapper: MapperFactory, world: CorridorWorld) -> None:
    paper_dup, paper_pass = _entries_per_landmark("paper", make_mapper, world)
    place_dup, place_pass = _entries_per_landmark("place", make_mapper, world)
    # measured: paper 1.40 entries per landmark, 79 % of a new frame's features pass; place 1.12, 87 %
    assert paper_dup > 1.3 and place_dup < 1.2
    assert place_pass > paper_pass + 0.04


@pytest.mark.parametrize("z0", [1.0, 3.0, 5.0])
def test_a_keyframe_that_stood_where_the_robot_stands_is_the_place_within_a_few_graph_edges(
        z0: float, make_mapper: MapperFactory, world: CorridorWorld) -> None:
    """Keyframes 0.5 m apart; the one at the robot's own spot (z0) was taken turned 0.6 rad, so it
    shares only part of the robot's view and verifies with fewer inliers than the one 0.5 m behind
    (the most inliers), but a pure rotation explains it (``no_baseline``). Given both
    verifications, Localizer.nearest takes it when the graph (a chain here) puts it two edges from
    the best; four edges away (beyond ALIAS_HOPS) it does not: a pure rotation also maps a
    fixture onto its twin elsewhere, and the place is then the best or a neighbour of it."""
    m = make_mapper()
    rng = np.random.default_rng(0)

    def keyframe(z: float, yaw: float = 0.0) -> int:
        vertex = m.insert(world.view(z, CAM, rng, yaw=yaw).features, f"z={z:g}").vertex
        assert vertex is not None
        return vertex

    behind, back2, at, ahead, ahead2 = (keyframe(z, 0.6 if z == z0 else 0.0)
                                        for z in (z0 - 0.5, z0 - 1.0, z0, z0 + 0.5, z0 + 1.0))
    far = [keyframe(z) for z in (30.0, 40.0)]
    q = m.query(world.view(z0, CAM_OTHER, rng).features, CAM_OTHER)

    def chain(*vertices: int) -> dict[int, list[int]]:
        graph: dict[int, list[int]] = {v: [] for v in vertices}
        for a, b in itertools.pairwise(vertices):
            graph[a].append(b)
            graph[b].append(a)
        return graph

    for graph, place_is_at in ((chain(ahead2, ahead, behind, back2, at), True),
                               (chain(ahead2, ahead, behind, back2, far[0], far[1], at), False)):
        ev = m.localizer.evidence(q, m.n_vertices)
        m.localizer.verify_candidates(ev, 3)
        view_at = m.localizer.verify(ev, at)
        best = ev.best()
        assert best is not None and best.vertex == behind
        assert view_at.accepted and view_at.two_view.status == "no_baseline" and view_at.inliers < best.inliers
        chosen = m.localizer.nearest(ev, graph.__getitem__)
        assert chosen is not None
        if place_is_at:
            assert chosen.vertex == at
        else:
            assert chosen.vertex != at and _z(m, chosen.vertex) in (z0 - 1.0, z0 - 0.5, z0 + 0.5)


@pytest.mark.parametrize("path", ["voted", "direct"])
def test_the_place_is_the_nearest_keyframe_by_the_features_range(path: str, make_mapper: MapperFactory,
                                                                  world: CorridorWorld) -> None:
    """Keyframes 0.5 m apart down a corridor see the same walls and verify with about the same
    inliers, so the most inliers picks the keyframe nearest the robot (within 0.25 m) in only 5
    of these 20 views; the features' angular sizes say which keyframe stood at the robot's range
    to the scene (Localizer.nearest). ``direct``: no vertex is verified on its votes
    (``max_candidates`` 0), only image to image, and the whole map's matching is stricter (the
    DB's ratio 0.35), so the neighbours get fewer votes than half the place's direct inliers, as
    a sparse place's do whose votes split: they are matched image to image too, and the nearest
    is chosen as well (issue 12; without that, 6 of these 20 views took the nearest keyframe)."""
    m = make_mapper()
    build_corridor(m, world, [0.5 * k for k in range(13)])
    if path == "direct":
        m.localizer.max_candidates = 0
        m.db.ratio = 0.35
    rng = np.random.default_rng(7)
    most_inliers = nearest = 0
    for z in rng.uniform(0.3, 5.7, 20):
        view = world.view(float(z), CAM_OTHER, rng, yaw=0.03)
        res = m.localize(view.features, camera=CAM_OTHER)
        best = m.localizer.localize(m.query(view.features, CAM_OTHER), m.n_vertices)[1]
        assert res.ok and best is not None and best.best() is not None
        assert best.best().direct == (path == "direct")  # type: ignore[union-attr]
        nearest += abs(_z(m, res.vertex) - z) <= 0.25
        most_inliers += abs(_z(m, best.best().vertex) - z) <= 0.25  # type: ignore[union-attr]
    assert most_inliers <= 6 and nearest >= 10, (most_inliers, nearest)
