"""The feature database DB of the paper (IV-A): descriptors and the appearances of each feature.

Each DB feature is a uint8 SIFT descriptor (held by the :class:`~onboard.vision.index.SearchIndex`)
and the list of its *appearances*: the vertices whose images contain it, with the feature's
canonical zero-tilt normalized coordinates there (pixels, scale and orientation live in the map
file). The lists are linked through ``app_next`` so voting walks them with a few vectorized
steps and memory stays ~20 bytes per appearance.

Matching rule (paper IV-B.2 and its fix). The paper matches a query feature to its nearest DB
feature when it passes Lowe's 2-NN ratio test (d1 < 0.8 d2), and inserts every feature that
does not match as a new entry. Once a landmark has two near-identical entries, d1 ~ d2 for both
and every later view of it fails the test and is inserted again: duplicates multiply and the
share of matches collapses as the DB grows (DESIGN.md section 7).

``db_rule = "place"`` (default) keeps the ratio test but compares the nearest feature with the
nearest one *from another place*: among the ``PLACE_K`` nearest, a feature first seen in the
same vertex as the nearest one, or in a vertex joined to it by an edge, is another view of the
same scene and not a competitor. A duplicate of a landmark is only ever created from a nearby
view, so duplicates no longer veto the match, the next view becomes an appearance instead of a
new entry, and the DB stays one entry per landmark. When all ``PLACE_K - 1`` others are from the
same place, the K-th distance stands in for the competitor (a lower bound, so conservative).
``db_rule = "paper"`` is the paper's rule, kept for the benchmark that measures the difference.

Place rescue (approximate index only). An HNSW search that loses its way returns a far
neighbour, the query feature fails the rule, and the match is lost (at 1M features, 4 % of them
at ``ef_search`` 48). Those features are searched again, exactly, among the features of the
``map.rescue_places`` places the frame's matched features come from (their home vertices and
the vertices joined to them by an edge, at most ``map.rescue_max_features`` features and a
quarter of the DB): the frame's own votes say where it is, a lost feature's true neighbour is
almost always there, and an exact search over a few thousand features costs a few ms. The two neighbour lists are merged
(distances are exact in both), so the result only moves toward exact search; the first search
stays global on every frame, so a robot that is lost is found by it.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from onboard.config import MapConfig
from onboard.vision.index import SearchIndex, merge_topk

IntArray = NDArray[np.intp]

#: neighbours fetched per query feature by the place rule (the first one's competitors are 2..K)
PLACE_K = 4
#: edge keys pack (a, b) as a * EDGE_KEY + b
EDGE_KEY = 1 << 32
#: the place rescue searches at most this share of the DB: in a small map the frame's places are
#: most of it, and the rescue became an exact search beside the HNSW one (rendered 10k-feature
#: map: match 6 ms without the rescue, 28 ms with 8000 of its features, 12 ms with a quarter;
#: ratio recall 0.991, 0.9998, 0.9995)
RESCUE_MAX_SHARE = 0.25


class _Column:
    """A growable 1-D numpy buffer (amortized x1.5 growth)."""

    def __init__(self, dtype: type, capacity: int = 1024) -> None:
        self._buf: NDArray[Any] = np.zeros(capacity, dtype)
        self.n = 0

    def extend(self, values: NDArray[np.generic]) -> None:
        need = self.n + len(values)
        if need > len(self._buf):
            buf = np.zeros(max(need, int(1.5 * len(self._buf))), self._buf.dtype)
            buf[: self.n] = self._buf[: self.n]
            self._buf = buf
        self._buf[self.n:need] = values
        self.n = need

    @property
    def view(self) -> NDArray[np.generic]:
        return self._buf[: self.n]

    @property
    def nbytes(self) -> int:
        return int(self._buf.nbytes)


@dataclass(frozen=True)
class FeatureMatches:
    """Query features matched to DB features (one-to-one): query row, DB feature id, d1^2."""

    query: IntArray
    feature: IntArray
    dist2: NDArray[np.float32]

    def __len__(self) -> int:
        return len(self.query)


@dataclass(frozen=True)
class Votes:
    """Each matched query feature's vote for each vertex its DB feature appears in (paper IV-B.1)."""

    match: IntArray  # row into FeatureMatches
    vertex: IntArray
    appearance: IntArray


class FeatureDB:
    """Descriptors (in the search index) + appearance lists + the matching rule."""

    def __init__(self, cfg: MapConfig | None = None, ratio: float = 0.8) -> None:
        self.cfg = cfg or MapConfig()
        self.ratio = ratio
        self.index = SearchIndex(self.cfg)
        self.feat_first = _Column(np.int32)  # head of each feature's appearance list
        self.feat_home = _Column(np.int32)  # vertex where the feature was first seen
        self.app_vertex = _Column(np.int32)
        self.app_next = _Column(np.int32)  # next appearance of the same feature, -1 = end
        self.app_x = _Column(np.float32)  # canonical zero-tilt normalized coordinates
        self.app_y = _Column(np.float32)
        self._edge_keys = np.zeros(0, np.int64)  # sorted, both (a, b) and (b, a)

    # sizes ------------------------------------------------------------------------------------

    @property
    def n_features(self) -> int:
        return self.feat_first.n

    @property
    def n_appearances(self) -> int:
        return self.app_vertex.n

    @property
    def nbytes(self) -> int:
        """Memory of the index, the appearance lists and the adjacency used by the rule."""
        cols = (self.feat_first, self.feat_home, self.app_vertex, self.app_next, self.app_x, self.app_y)
        return self.index.nbytes + sum(c.nbytes for c in cols) + int(self._edge_keys.nbytes)

    # the rule ---------------------------------------------------------------------------------

    def match(self, descriptors: NDArray[np.uint8]) -> FeatureMatches:
        """Match query descriptors to DB features by the configured rule, one-to-one."""
        q = np.asarray(descriptors, np.uint8).reshape(-1, 128)
        if len(q) == 0 or self.n_features == 0:
            return FeatureMatches(np.zeros(0, np.intp), np.zeros(0, np.intp), np.zeros(0, np.float32))
        k = 2 if self.cfg.db_rule == "paper" else PLACE_K
        idx, d2 = self.index.search(q, k)
        ok = self._passes(idx, d2)
        lost = np.flatnonzero(~ok)
        if self.index.approximate and self.cfg.rescue_places and len(lost) and ok.any():
            rows = self._place_features(idx[ok, 0])
            li, ld = self.index.search_among(q[lost], rows, k)
            idx[lost], d2[lost] = merge_topk(idx[lost], d2[lost], li, ld, k)
            ok = self._passes(idx, d2)
        qi = np.flatnonzero(ok)
        return _one_to_one(qi, idx[qi, 0], d2[qi, 0])

    def _passes(self, idx: IntArray, d2: NDArray[np.float32]) -> NDArray[np.bool_]:
        competitor = d2[:, 1] if self.cfg.db_rule == "paper" else self._place_competitor(idx, d2)
        return np.asarray((idx[:, 0] >= 0) & (d2[:, 0] < (self.ratio * self.ratio) * competitor))

    def _place_features(self, matched: IntArray) -> IntArray:
        """The features first seen at the ``rescue_places`` home vertices of most ``matched``
        features and at the vertices joined to them, those places first, at most
        ``rescue_max_features`` and ``RESCUE_MAX_SHARE`` of the DB."""
        homes, count = np.unique(self.feat_home.view[matched], return_counts=True)
        top = homes[np.argsort(-count, kind="stable")[: self.cfg.rescue_places]].astype(np.int64)
        src = self._edge_keys // EDGE_KEY
        lo, hi = np.searchsorted(src, top, "left"), np.searchsorted(src, top, "right")
        near = np.concatenate([self._edge_keys[a:b] % EDGE_KEY for a, b in zip(lo, hi, strict=True)] or [top[:0]])
        places = np.concatenate((top, np.setdiff1d(near, top))).astype(self.feat_home.view.dtype)
        # ids grow with their home vertex (a vertex's new features get the next ids; were they not,
        # the rescue would only find fewer): a place's features are one range of ids
        home = self.feat_home.view
        lo, hi = np.searchsorted(home, places, "left"), np.searchsorted(home, places, "right")
        rows = np.concatenate([np.arange(a, b, dtype=np.intp) for a, b in zip(lo, hi, strict=True)])
        return rows[: min(self.cfg.rescue_max_features, int(RESCUE_MAX_SHARE * self.n_features))]

    def _place_competitor(self, idx: IntArray, d2: NDArray[np.float32]) -> NDArray[np.float32]:
        """d^2 of the nearest neighbour (2..K) not from the first one's place; else the K-th."""
        home = np.where(idx >= 0, self.feat_home.view[np.maximum(idx, 0)], -1).astype(np.int64)
        h1 = home[:, :1]
        other = home[:, 1:]
        same = (other == h1) | self._adjacent(np.broadcast_to(h1, other.shape), other)
        same &= idx[:, 1:] >= 0  # a missing neighbour (tiny DB) is +inf, a valid competitor
        comp = np.where(same, np.inf, d2[:, 1:])
        first = np.argmax(~same, axis=1)
        any_other = (~same).any(axis=1)
        out = np.where(any_other, comp[np.arange(len(comp)), first], d2[:, -1])
        return out.astype(np.float32)

    def _adjacent(self, a: NDArray[np.int64], b: NDArray[np.int64]) -> NDArray[np.bool_]:
        if len(self._edge_keys) == 0:
            return np.zeros(a.shape, bool)
        keys = a * EDGE_KEY + b
        pos = np.searchsorted(self._edge_keys, keys)
        pos = np.minimum(pos, len(self._edge_keys) - 1)
        return np.asarray((self._edge_keys[pos] == keys) & (a >= 0) & (b >= 0))

    def link(self, a: int, b: int) -> None:
        """Record an edge: features first seen at ``a`` and ``b`` are from one place."""
        new = np.array([a * EDGE_KEY + b, b * EDGE_KEY + a], np.int64)
        self._edge_keys = np.union1d(self._edge_keys, new)

    # voting -----------------------------------------------------------------------------------

    def votes(self, matches: FeatureMatches) -> Votes:
        """Walk each matched feature's appearance list: one vote per (match, vertex)."""
        m_parts, a_parts = [], []
        pos = np.arange(len(matches))
        app = self.feat_first.view[matches.feature].astype(np.intp)
        pos, app = pos[app >= 0], app[app >= 0]
        nxt = self.app_next.view
        while len(app):
            m_parts.append(pos)
            a_parts.append(app)
            app = nxt[app].astype(np.intp)
            keep = app >= 0
            pos, app = pos[keep], app[keep]
        match = np.concatenate(m_parts) if m_parts else np.zeros(0, np.intp)
        appearance = np.concatenate(a_parts) if a_parts else np.zeros(0, np.intp)
        return Votes(match, self.app_vertex.view[appearance].astype(np.intp), appearance)

    def pooled_votes(self, votes: Votes, n_vertices: int) -> IntArray:
        """Per vertex, the matches voting for it *or* for a vertex joined to it by an edge.

        Each match counts once per vertex however many of its neighbours it voted for, so the
        pooled count of a place whose votes split between neighbouring keyframes is what one
        keyframe there would have got (paper IV-B.1's majority, over a vertex's neighbourhood).
        """
        keys = self._edge_keys
        src, dst = keys // EDGE_KEY, keys % EDGE_KEY  # sorted by src: a CSR of the adjacency
        start = np.searchsorted(src, votes.vertex, "left")
        deg = np.searchsorted(src, votes.vertex, "right") - start
        rep = np.repeat(np.arange(len(votes.vertex)), deg)
        offset = np.arange(len(rep)) - np.repeat(np.cumsum(deg) - deg, deg)
        match = np.concatenate((votes.match, votes.match[rep])).astype(np.int64)
        target = np.concatenate((votes.vertex, dst[start[rep] + offset])).astype(np.int64)
        pairs = np.unique(match * max(1, n_vertices) + target)
        return np.bincount(pairs % max(1, n_vertices), minlength=n_vertices).astype(np.intp)

    def appearance_xy(self, appearance: IntArray) -> NDArray[np.float64]:
        return np.column_stack((self.app_x.view[appearance], self.app_y.view[appearance])).astype(np.float64)

    # growth -----------------------------------------------------------------------------------

    def add_appearances(self, vertex: int, feature: IntArray, xy: NDArray[np.floating]) -> IntArray:
        """Append appearances of existing features in ``vertex``; returns their rows."""
        feature = np.asarray(feature, np.intp)
        rows = np.arange(self.n_appearances, self.n_appearances + len(feature), dtype=np.intp)
        heads = self.feat_first.view
        self.app_next.extend(heads[feature])
        heads[feature] = rows
        self._append_xy(vertex, xy)
        return rows

    def add_features(self, vertex: int, descriptors: NDArray[np.uint8], xy: NDArray[np.floating]) -> IntArray:
        """New DB features first seen in ``vertex`` (one appearance each); returns their ids."""
        n = len(descriptors)
        ids = np.arange(self.n_features, self.n_features + n, dtype=np.intp)
        rows = np.arange(self.n_appearances, self.n_appearances + n, dtype=np.int32)
        self.index.add(descriptors)
        self.feat_first.extend(rows)
        self.feat_home.extend(np.full(n, vertex, np.int32))
        self.app_next.extend(np.full(n, -1, np.int32))
        self._append_xy(vertex, xy)
        return ids

    def _append_xy(self, vertex: int, xy: NDArray[np.floating]) -> None:
        xy = np.asarray(xy, np.float32).reshape(-1, 2)
        self.app_vertex.extend(np.full(len(xy), vertex, np.int32))
        self.app_x.extend(xy[:, 0])
        self.app_y.extend(xy[:, 1])

    def load(self, descriptors: NDArray[np.uint8], app_feature: NDArray[np.integer],
             app_vertex: NDArray[np.integer], app_xy: NDArray[np.floating],
             index_cache: tuple[bytes, int] | None = None) -> None:
        """Bulk-load a stored DB (features by id, appearances by row): rebuilds index and lists.

        ``index_cache``: a serialized search graph and how many of the features it holds.
        """
        f = np.asarray(app_feature, np.intp)
        n = len(descriptors)
        if index_cache is None:
            self.index.load(descriptors)
        else:
            self.index.load(descriptors, *index_cache)
        rows = np.arange(len(f), dtype=np.int32)
        order = np.lexsort((rows, f))  # by feature, then row: each feature's list in insertion order
        fo = f[order]
        nxt = np.full(len(f), -1, np.int32)
        same = np.zeros(len(f), bool)
        same[1:] = fo[1:] == fo[:-1]
        nxt[order[1:][same[1:]]] = order[:-1][same[1:]]  # newest first: each row points to the older one
        last = np.ones(len(f), bool)
        last[:-1] = fo[1:] != fo[:-1]
        first = np.full(n, -1, np.int32)
        first[fo[last]] = order[last]
        home = np.full(n, -1, np.int32)
        start = np.ones(len(f), bool)
        start[1:] = ~same[1:]
        home[fo[start]] = np.asarray(app_vertex, np.int32)[order[start]]
        self.feat_first.extend(first)
        self.feat_home.extend(home)
        self.app_next.extend(nxt)
        xy = np.asarray(app_xy, np.float32).reshape(-1, 2)
        self.app_vertex.extend(np.asarray(app_vertex, np.int32))
        self.app_x.extend(xy[:, 0])
        self.app_y.extend(xy[:, 1])


def _one_to_one(query: IntArray, feature: IntArray, dist2: NDArray[np.float32]) -> FeatureMatches:
    """When several query features pick one DB feature, the closest keeps it (like match_ratio)."""
    order = np.lexsort((dist2, feature))
    query, feature, dist2 = query[order], feature[order], dist2[order]
    first = np.ones(len(feature), bool)
    first[1:] = feature[1:] != feature[:-1]
    keep = np.sort(np.flatnonzero(first).astype(np.intp))
    back = np.argsort(query[keep], kind="stable")
    keep = keep[back]
    return FeatureMatches(query[keep].astype(np.intp), feature[keep].astype(np.intp), dist2[keep])
