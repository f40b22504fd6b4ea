"""Localization by majority voting + RANSAC verification (paper IV-B.1).

Every query feature matched in the DB (the rule of :mod:`onboard.vision.featuredb`) votes for
every vertex its DB feature appears in. The best-voted vertices are verified by the essential
matrix between the query's and the vertex's canonical zero-tilt coordinates (5-point RANSAC,
:func:`~onboard.vision.geometry.estimate_essential`, thresholds in each camera's own pixels,
so a camera with other intrinsics or tilt localizes in the same map). A vertex is accepted when
the inliers reach ``vision.min_inliers``, exceed what chance gives among its pairs
(:data:`CHANCE_INLIERS_PER_SQRT`), and span ``vision.min_inlier_spread`` of the query's
view (:func:`inlier_spread`): inliers on one small patch are evidence of an *object*, which a
building repeats (doors, extinguishers, one poster at two places), not of a *place*. The most
inliers wins.

When no voted candidate verifies (the votes of a sparse place split between the DB entries and
keyframes of one landmark, or the place rule's competitors veto its matches), the
``direct_candidates`` best-voted vertices are matched image to image: the query's features
against the vertex's own appearances by the ratio test, verified the same way (issue 12; the
exhaustive reference of ``bench recall`` is this test against every frame), those with
``min_direct_votes`` votes or more: a vertex the whole map's matching gives fewer is matched
on features the map holds at several places (the ratio test against the DB rejects a fixture's
features when its twin holds them too, one view's ratio test does not).

A place is ``ambiguous`` when a view elsewhere in the map (more than :data:`ALIAS_HOPS` graph
edges away) verifies nearly as well (:data:`ALIAS_SHARE`), if only on a small patch: the twin of
an identical fixture, and the robot looks on rather than drive off from the wrong one
(:meth:`Localizer.twin`).

The robot's place is the nearest verified view (:meth:`Localizer.nearest`): keyframes along a
route are ~0.5 m apart and look at the same walls, so the best-voted one of two neighbours is as
often the one behind as the one at the robot. A monocular E has no scale, but the features do:
the median ratio of the inliers' angular sizes in the two views is the ratio of the two cameras'
ranges to the scene, 1 at the same range (:func:`range_log`). Nearer still is a view that a pure
rotation explains (``no_baseline``) near the best in the graph: its camera stood where the
robot's stands. A place matched image to image has
its neighbours matched the same way (:meth:`Localizer._neighbour_views`): their votes split too.

Verification runs in vote order and skips a candidate whose votes cannot beat the best accepted
inlier count (inliers never exceed votes) or reach ``min_inliers``. With ``vision.pool_votes`` the
order is by the votes of each vertex's neighbourhood (:meth:`FeatureDB.pooled_votes`): when a
revisited place's votes split between neighbouring keyframes, the place still wins the
verification slots over a lone vertex with a few more votes of its own, and each of its
keyframes is verified on its own pairs. Candidates are
verified without the Levenberg-Marquardt polish (RANSAC's inlier count is what decides);
``refine=True`` polishes the winner's geometry for a controller that uses its epipoles.
"""

from __future__ import annotations

import math
from collections.abc import Callable, Iterable
from dataclasses import dataclass, field, replace
from typing import Protocol

import numpy as np
from numpy.typing import NDArray

from onboard.vision.camera import CameraModel
from onboard.vision.featuredb import FeatureDB, FeatureMatches, Votes
from onboard.vision.features import Features, match_ratio
from onboard.vision.geometry import RansacParams, TwoView, estimate_essential

IntArray = NDArray[np.intp]
FloatArray = NDArray[np.float64]

#: TwoView statuses that count as a verified match (no_baseline: same place, epipoles undefined)
ACCEPTED = ("ok", "no_baseline")
#: the nearest view (Localizer.nearest): a neighbour competes with this share of the best's
#: inliers, and replaces it when its range to the scene is nearer the query's by this (ln, ~5 %).
#: Measured (default world, P3-AT frames at 120 random poses in the Create's map): the chosen
#: camera's mean distance 0.97 -> 0.89 m, places over 1 m or 45 deg away 50 -> 44 (before the
#: turn rule); on TUM long_office a 19-inlier neighbour beside a 123-inlier best, moved sideways
#: (no range change), was picked 1.4 m off without the share
NEAR_SHARE = 0.5
NEAR_MARGIN = 0.05
#: a view a pure rotation explains (``no_baseline``) with NEAR_SHARE of the best's inliers, within
#: ALIAS_HOPS of it in the graph, is the place. Measured (issue 12, hard world, the other robot's
#: views at 800 random poses in each robot's seed-1 campaign map, seed 5): 27 of the 503 places
#: taken change, 24 nearer the robot (median of the 27: 0.23 -> 0.14 m), 3 farther by <= 0.05 m;
#: places over 1 m away stay 12. Two of those 12 had such a view 0.09-0.2 m from the robot but
#: more than ALIAS_HOPS from the best: not taken, as a pure rotation maps a fixture onto its twin
#: a place matched image to image has its neighbours matched so too, this many of them (the
#: best-voted). Measured (issue 12, hard world, the other robot's views at 300 random poses in
#: each robot's map, bench places' draw, seeds 3 and 4): places 1.0-4.7 m from the robot 18 of 389
#: taken -> 10 of 386, the median distance to the place 0.31-0.33 -> 0.25-0.30 m; localize 64-73 ->
#: 76-95 ms of CPU per view there (all neighbours: 9 -> 4 of 180 on seed 3, at 112-140 ms; 3: 9 -> 5)
NEAR_DIRECT = 5
#: perceptual aliasing: a building repeats its fixtures (doors, radiators, extinguishers along a
#: wall), and a view of one verifies at its twin as well. A place is refused as ``ambiguous`` when
#: a view farther than ALIAS_HOPS edges from it in the graph verifies with ALIAS_SHARE of its
#: inliers, even on a patch too small to tell a place (:meth:`Localizer.twin`). Measured in the
#: hard world (issue 12): a Create facing a way the P3-AT never mapped verified keyframes 3.8 m
#: apart with 20 and 17 inliers, and was sent 4 m off; random-pose P3-AT views in the Create's
#: map (100, seed 1), places navigation accepts: 5 wrong of 43 -> 3 of 41, the 38 right kept.
#: Default world (150 views): none refused
ALIAS_SHARE = 0.7
ALIAS_HOPS = 3
#: RANSAC finds an E for pairs that are not two views of one scene too, and the more pairs the
#: more inliers: measured on random pixel pairs at 320x240 (40 seeds each), its best E explained
#: at most 12, 15, 18, 23, 22, 27, 31 of 100, 200, 300, 400, 600, 800, 1200 pairs (1.2 sqrt(n) at
#: most; the mean ~7 + 0.006 n); the corridor map's own descriptors with their positions
#: shuffled, 19 of 532, above min_inliers. A verification needs more inliers than this times
#: sqrt(pairs)
CHANCE_INLIERS_PER_SQRT = 1.5


class VertexAppearances(Protocol):
    """A vertex's own features: DB feature ids, descriptors, canonical coordinates."""

    @property
    def feature(self) -> IntArray: ...

    @property
    def descriptors(self) -> NDArray[np.uint8]: ...

    @property
    def canonical(self) -> FloatArray: ...

    @property
    def angular_size(self) -> FloatArray: ...


@dataclass(frozen=True)
class Query:
    """A frame's features with their canonical coordinates and the camera that took them."""

    features: Features
    canonical: FloatArray  # (N, 2) zero-tilt normalized coordinates
    camera: CameraModel

    @classmethod
    def from_features(cls, features: Features, camera: CameraModel) -> Query:
        """Tilt-correct (paper eqs. 2-5); features whose ray points behind the level camera are dropped."""
        canonical = camera.to_canonical(features.xy)
        ok = np.all(np.isfinite(canonical), axis=1)
        if not ok.all():
            keep = np.flatnonzero(ok)
            return cls(features.subset(keep), canonical[keep], camera)
        return cls(features, canonical, camera)

    def __len__(self) -> int:
        return len(self.features)

    @property
    def focal(self) -> float:
        return float(np.sqrt(self.camera.fx * self.camera.fy))


def needed_inliers(min_inliers: int, pairs: int) -> int:
    """Inliers that verify ``pairs`` matches: ``min_inliers``, and more than chance gives among
    them (:data:`CHANCE_INLIERS_PER_SQRT`)."""
    return max(min_inliers, math.ceil(CHANCE_INLIERS_PER_SQRT * math.sqrt(pairs)))


@dataclass(frozen=True)
class Verification:
    """The query matched to one vertex: the pairs that voted for it and their two-view geometry."""

    vertex: int
    votes: int
    two_view: TwoView
    query_index: IntArray  # rows of the query's features
    feature: IntArray  # DB feature ids
    vertex_xy: FloatArray  # canonical coordinates of the vertex's appearances
    min_inliers: int
    spread: float = 1.0  # inlier_spread of the inliers in the query
    min_spread: float = 0.0
    direct: bool = False  # matched image to image (Localizer.verify_direct), not through the DB's votes

    @property
    def inliers(self) -> int:
        return self.two_view.inliers

    @property
    def inlier_mask(self) -> NDArray[np.bool_]:
        return self.two_view.inlier_mask

    @property
    def needed(self) -> int:
        return needed_inliers(self.min_inliers, self.votes)

    @property
    def geometric(self) -> bool:
        """The pairs verify as two views of one scene (whatever the inliers' spread)."""
        return self.two_view.status in ACCEPTED and self.inliers >= self.needed

    @property
    def accepted(self) -> bool:
        return self.geometric and self.spread >= self.min_spread


@dataclass(frozen=True)
class Candidate:
    vertex: int
    votes: int
    inliers: int
    status: str


@dataclass(frozen=True)
class LocalizeResult:
    """Where a frame is in the map, or why not; and what the mapping step did with it.

    ``status``: ``ok`` or the reason localization failed (``no_features``, ``empty_map``,
    ``too_few_matches``, ``votes_split``, ``ransac_failed``, ``object_only``, ``ambiguous``).
    ``vertex`` is the robot's place: the accepted vertex, or the vertex just inserted
    (``inserted``; paper IV-B: "the added vertex is then returned as robot's current location"),
    else None. ``verified_vertex`` is the existing vertex the pairs and ``two_view`` (E, epipoles,
    R, t) refer to: the controller's actual view is the query (a), the desired view the vertex (b).
    """

    status: str
    vertex: int | None
    votes: int = 0
    inliers: int = 0
    inserted: bool = False
    verified_vertex: int | None = None
    two_view: TwoView | None = None
    query_index: IntArray = field(default_factory=lambda: np.zeros(0, np.intp))
    query_xy: FloatArray = field(default_factory=lambda: np.zeros((0, 2)))
    vertex_xy: FloatArray = field(default_factory=lambda: np.zeros((0, 2)))
    n_features: int = 0
    matched: int = 0
    candidates: tuple[Candidate, ...] = ()
    edges: tuple[tuple[int, int], ...] = ()  # (vertex, inliers) of the edges a new vertex got
    places: tuple[int, ...] = ()  # ambiguous: the vertices of the places that verified (Localizer.twin)

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    inlier_mask: NDArray[np.bool_] = field(default_factory=lambda: np.zeros(0, bool))


@dataclass
class Evidence:
    """Matches, votes and the verifications done so far for one query (reused by mapping)."""

    query: Query
    matches: FeatureMatches
    votes: Votes
    order: IntArray  # vertices by (pooled) votes, descending (only those with any vote)
    counts: IntArray  # votes per vertex id
    verified: dict[int, Verification] = field(default_factory=dict)

    def votes_for(self, vertex: int) -> int:
        return int(self.counts[vertex]) if 0 <= vertex < len(self.counts) else 0

    def best(self) -> Verification | None:
        ok = [v for v in self.verified.values() if v.accepted]
        return max(ok, key=lambda v: (v.inliers, v.votes, -v.vertex)) if ok else None


class Localizer:
    """Majority voting over a :class:`FeatureDB` and RANSAC verification of the candidates."""

    def __init__(self, db: FeatureDB, focal_of: Callable[[int], float], params: RansacParams,
                 max_candidates: int = 3, pool_votes: bool = False, *,
                 appearances_of: Callable[[int], VertexAppearances] | None = None, direct_candidates: int = 0,
                 min_direct_votes: int = 0, ratio: float = 0.8, min_spread: float = 0.0) -> None:
        self.db = db
        self.focal_of = focal_of
        self.params = params
        self.max_candidates = max_candidates
        self.pool_votes = pool_votes
        self.appearances_of = appearances_of
        self.direct_candidates = direct_candidates if appearances_of is not None else 0
        self.min_direct_votes = min_direct_votes
        self.ratio = ratio
        self.min_spread = min_spread

    def evidence(self, query: Query, n_vertices: int) -> Evidence:
        matches = self.db.match(query.features.descriptors)
        votes = self.db.votes(matches)
        counts = np.bincount(votes.vertex, minlength=n_vertices).astype(np.intp)
        voted = np.flatnonzero(counts)
        rank = self.db.pooled_votes(votes, n_vertices) if self.pool_votes else counts
        order = voted[np.lexsort((voted, -counts[voted], -rank[voted]))]
        return Evidence(query, matches, votes, order.astype(np.intp), counts)

    def verify(self, ev: Evidence, vertex: int) -> Verification:
        if vertex in ev.verified:
            return ev.verified[vertex]
        sel = np.flatnonzero(ev.votes.vertex == vertex)
        m = ev.votes.match[sel]
        qi = ev.matches.query[m]
        xa = ev.query.canonical[qi]
        xb = self.db.appearance_xy(ev.votes.appearance[sel])
        focal_b = self.focal_of(vertex)
        tv = estimate_essential(xa, xb, self.params, ev.query.focal, focal_b, refine=False)
        # no_baseline (the same place seen again): estimate_essential counts the rotation's inliers
        return self._verified(ev, Verification(vertex, len(sel), tv, qi, ev.matches.feature[m], xb,
                                               self.params.min_inliers))

    def _verified(self, ev: Evidence, ver: Verification) -> Verification:
        ver = replace(ver, spread=inlier_spread(ev.query, ver.query_index, ver.inlier_mask), min_spread=self.min_spread)
        ev.verified[ver.vertex] = ver
        return ver

    def verify_direct(self, ev: Evidence, vertex: int) -> Verification:
        """Match the query to ``vertex``'s own appearances (ratio test) and verify those pairs."""
        assert self.appearances_of is not None
        if vertex in ev.verified and ev.verified[vertex].direct:
            return ev.verified[vertex]
        app = self.appearances_of(vertex)
        qi, ai = match_ratio(ev.query.features.descriptors, app.descriptors, self.ratio)
        xb = app.canonical[ai]
        tv = estimate_essential(ev.query.canonical[qi], xb, self.params, ev.query.focal, self.focal_of(vertex),
                                refine=False)
        return self._verified(ev, Verification(vertex, len(qi), tv, qi, app.feature[ai], xb, self.params.min_inliers,
                                               direct=True))

    def verify_candidates(self, ev: Evidence, limit: int, exhaustive: bool = False) -> None:
        """Verify the first ``limit`` vertices of the order that have >= min_inliers votes.

        Unless ``exhaustive``, skip those whose votes cannot beat the best accepted inliers.
        """
        eligible = ev.order[ev.counts[ev.order] >= self.params.min_inliers]
        for v in eligible[:limit]:
            votes = int(ev.counts[v])
            best = ev.best()
            if not exhaustive and best is not None and best.inliers >= votes:
                continue
            self.verify(ev, int(v))

    def nearest(self, ev: Evidence, neighbours_of: Callable[[int], Iterable[int]]) -> Verification | None:
        """The best verification; or, of the views within :data:`ALIAS_HOPS` of it that verify with
        :data:`NEAR_SHARE` of its inliers, the one a pure rotation explains (``no_baseline``: its
        camera stood where the query's stands; the most inliers of those; farther off, a pure
        rotation also maps a fixture onto its twin), else the graph neighbour of it that verifies
        (on its own pairs, :meth:`_neighbour_views`) at a range to the scene nearer the query's by
        :data:`NEAR_MARGIN` or more (the least ``|range_log|``; module doc)."""
        best = ev.best()
        if best is None or self.appearances_of is None:
            return best
        near = [ver for ver in self._neighbour_views(ev, best, neighbours_of)
                if ver.accepted and ver.inliers >= NEAR_SHARE * best.inliers]
        place = within_hops(best.vertex, ALIAS_HOPS, neighbours_of)
        # ev.verified now holds the neighbours' verifications too (_neighbour_views above)
        still = [ver for ver in ev.verified.values() if ver.vertex in place and ver.accepted
                 and ver.two_view.status == "no_baseline" and ver.inliers >= NEAR_SHARE * best.inliers]
        if still:
            return max(still, key=lambda v: (v.inliers, v.votes, -v.vertex))
        if not near:
            return best
        appearances_of = self.appearances_of

        def off(ver: Verification) -> float:
            return abs(range_log(ev.query, ver, appearances_of(ver.vertex)))
        other = min(near, key=off)
        return other if off(other) <= off(best) - NEAR_MARGIN else best

    def _neighbour_views(self, ev: Evidence, best: Verification,
                         neighbours_of: Callable[[int], Iterable[int]]) -> list[Verification]:
        """``best``'s graph neighbours verified the way it was: on their own pairs from the DB's
        votes (those with ``min_inliers`` votes and :data:`NEAR_SHARE` of its inliers), or, when
        ``best`` was matched image to image (its place's votes split, and so do its neighbours'),
        image to image too: the :data:`NEAR_DIRECT` best-voted with ``min_direct_votes``."""
        neighbours = list(neighbours_of(best.vertex))
        if not best.direct:
            return [self.verify(ev, v) for v in neighbours
                    if ev.votes_for(v) >= max(self.params.min_inliers, NEAR_SHARE * best.inliers)]
        voted = sorted((v for v in neighbours if ev.votes_for(v) >= self.min_direct_votes),
                       key=lambda v: (-ev.votes_for(v), v))
        return [self.verify_direct(ev, v) for v in voted[:NEAR_DIRECT]]

    def twin(self, ev: Evidence, best: Verification,
             neighbours_of: Callable[[int], Iterable[int]]) -> Verification | None:
        """A view of another place that verifies with :data:`ALIAS_SHARE` of ``best``'s inliers
        (whatever their spread: the fixture alone is the twin), or None: the first of the verified
        candidates, then of the top ``max_candidates`` voted ones with votes enough, that lies more
        than :data:`ALIAS_HOPS` graph edges from ``best``."""
        near = within_hops(best.vertex, ALIAS_HOPS, neighbours_of)
        share = ALIAS_SHARE * best.inliers
        enough = max(self.params.min_inliers, share)
        voted = [int(v) for v in ev.order[:self.max_candidates] if ev.counts[v] >= enough]
        for v in dict.fromkeys([*ev.verified, *voted]):
            if v in near:
                continue
            ver = ev.verified.get(v) or self.verify(ev, v)
            if ver.geometric and ver.inliers >= share:
                return ver
        return None

    def localize(self, query: Query, n_vertices: int, refine: bool = False,
                 neighbours_of: Callable[[int], Iterable[int]] | None = None) -> tuple[LocalizeResult, Evidence | None]:
        """Vote, verify the top ``max_candidates``, accept the most inliers (>= min_inliers); with
        ``neighbours_of`` (the appearance graph's), refuse an ``ambiguous`` place (:meth:`twin`),
        else take the nearest verified view (:meth:`nearest`)."""
        n = len(query)
        if n == 0:
            return LocalizeResult("no_features", None), None
        if self.db.n_features == 0:
            return LocalizeResult("empty_map", None, n_features=n), None
        ev = self.evidence(query, n_vertices)
        self.verify_candidates(ev, self.max_candidates)
        if ev.best() is None:
            for v in ev.order[:self.direct_candidates]:
                if ev.counts[v] >= self.min_direct_votes:
                    self.verify_direct(ev, int(v))
        best = ev.best()
        twin = self.twin(ev, best, neighbours_of) if neighbours_of is not None and best is not None else None
        if best is not None and twin is not None:
            return result_from(ev, self.params.min_inliers, places=(best.vertex, twin.vertex)), ev
        chosen = self.nearest(ev, neighbours_of) if neighbours_of is not None else None
        res = result_from(ev, self.params.min_inliers, chosen=chosen)
        if refine and res.ok and res.two_view is not None and res.two_view.status == "ok":
            assert res.verified_vertex is not None
            tv = estimate_essential(res.query_xy, res.vertex_xy, self.params, query.focal,
                                    self.focal_of(res.verified_vertex), refine=True)
            if tv.status == "ok":
                res = replace(res, two_view=tv, inliers=tv.inliers, inlier_mask=tv.inlier_mask)
        return res, ev


def within_hops(vertex: int, hops: int, neighbours_of: Callable[[int], Iterable[int]]) -> set[int]:
    """The vertices at most ``hops`` graph edges from ``vertex`` (itself included)."""
    seen, frontier = {vertex}, [vertex]
    for _ in range(hops):
        frontier = [n for v in frontier for n in neighbours_of(v) if n not in seen]
        seen.update(frontier)
    return seen


def range_log(query: Query, ver: Verification, vertex: VertexAppearances) -> float:
    """ln of (the query camera's range to the scene / the vertex camera's): the median over the
    inliers of ln(angular size in the vertex's view / angular size in the query's), which is free
    of the two cameras' intrinsics and tilt (:meth:`~onboard.vision.camera.CameraModel.angular_size`).
    0 at the same range; > 0 when the vertex's camera stood nearer the scene."""
    feature = ver.feature[ver.inlier_mask]
    if len(feature) == 0:
        return float("inf")
    order = np.argsort(vertex.feature)
    at = order[np.searchsorted(vertex.feature, feature, sorter=order)]
    f = query.features
    qi = ver.query_index[ver.inlier_mask]
    size = query.camera.angular_size(f.xy[qi], f.scale[qi])
    return float(np.median(np.log(vertex.angular_size[at] / size)))


def inlier_spread(query: Query, index: IntArray, mask: NDArray[np.bool_]) -> float:
    """The share of the query's view the inliers span: the 10-90 percentile box of their canonical
    coordinates over the image's (a poster's patch, not the place around it, gives a few per cent)."""
    xy = query.canonical[index[mask]] if len(mask) == len(index) else np.zeros((0, 2))
    if len(xy) < 2:
        return 0.0
    (x0, x1), (y0, y1) = np.percentile(xy[:, 0], [10, 90]), np.percentile(xy[:, 1], [10, 90])
    cam = query.camera
    return float((x1 - x0) * (y1 - y0) / ((cam.width / cam.fx) * (cam.height / cam.fy)))


def views_agree(a: Query, b: Query, params: RansacParams, ratio: float) -> bool:
    """Two frames verify each other directly (ratio-test matches, E by RANSAC, :func:`needed_inliers`)."""
    ia, ib = match_ratio(a.features.descriptors, b.features.descriptors, ratio)
    tv = estimate_essential(a.canonical[ia], b.canonical[ib], params, a.focal, b.focal, refine=False)
    return tv.status in ACCEPTED and tv.inliers >= needed_inliers(params.min_inliers, len(ia))


def result_from(ev: Evidence, min_inliers: int, *, vertex: int | None = None, inserted: bool = False,
                edges: tuple[tuple[int, int], ...] = (), chosen: Verification | None = None,
                places: tuple[int, ...] = ()) -> LocalizeResult:
    """Summarize the evidence: the accepted vertex (``chosen``, default the most inliers) and its
    pairs, or the failure reason (``ambiguous`` when ``places`` verified, :meth:`Localizer.twin`)."""
    top_votes = int(ev.counts[ev.order[0]]) if len(ev.order) else 0
    cands = tuple(Candidate(v.vertex, v.votes, v.inliers, v.two_view.status)
                  for v in sorted(ev.verified.values(), key=lambda v: -v.votes))
    common = {"n_features": len(ev.query), "matched": len(ev.matches), "candidates": cands,
              "inserted": inserted, "edges": edges}
    best = chosen or ev.best()
    if places:
        return LocalizeResult("ambiguous", vertex, top_votes, 0, places=places, **common)  # type: ignore[arg-type]
    if best is None:
        if len(ev.matches) < min_inliers:
            status = "too_few_matches"
        elif any(v.geometric for v in ev.verified.values()):
            status = "object_only"  # verified, but on a patch too small to tell the place (min_spread)
        elif top_votes < min_inliers:
            status = "votes_split"
        else:
            status = "ransac_failed"
        return LocalizeResult(status, vertex, top_votes, 0, **common)  # type: ignore[arg-type]
    return LocalizeResult("ok", best.vertex if vertex is None else vertex, best.votes, best.inliers,
                          verified_vertex=best.vertex, two_view=best.two_view, query_index=best.query_index,
                          inlier_mask=best.inlier_mask,
                          query_xy=ev.query.canonical[best.query_index], vertex_xy=best.vertex_xy,
                          **common)  # type: ignore[arg-type]

