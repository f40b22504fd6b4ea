"""Feature DB: appearances, voting, the matching rules (paper's vs place-aware), reload."""

from __future__ import annotations

import numpy as np

from onboard.bench.featureworld import sift_normalize
from onboard.config import MapConfig
from onboard.vision.featuredb import FeatureDB


def _db(rule: str = "place") -> FeatureDB:
    return FeatureDB(MapConfig(db_rule=rule, index="exact"), ratio=0.8)  # type: ignore[arg-type]


def _landmarks(pool: np.ndarray, n: int, seed: int) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return sift_normalize(pool[rng.choice(len(pool), n, replace=False)].astype(np.float32)
                          + rng.normal(0, 20, (n, 128)))


def _observe(base: np.ndarray, seed: int, sigma: float = 6.0) -> np.ndarray:
    rng = np.random.default_rng(seed)
    return sift_normalize(base.astype(np.float32) + rng.normal(0, sigma, base.shape))


def test_votes_go_to_every_vertex_a_feature_appears_in(pool: np.ndarray) -> None:
    db = _db()
    lm = _landmarks(pool, 60, 0)
    xy = np.random.default_rng(0).uniform(-0.5, 0.5, (60, 2))
    db.add_features(0, lm[:40], xy[:40])  # vertex 0 sees landmarks 0..39
    m = db.match(_observe(lm[20:60], 1))  # vertex 1 sees 20..59: 20..39 match
    assert set(m.feature.tolist()) <= set(range(40)) and len(m) >= 18
    assert np.array_equal(m.feature, m.query + 20)  # each to its own landmark
    db.add_appearances(1, m.feature, xy[20:60][m.query])
    unmatched = np.setdiff1d(np.arange(40), m.query)
    db.add_features(1, lm[20:60][unmatched], xy[20:60][unmatched])
    assert db.n_features == 40 + len(unmatched) and db.n_appearances == 40 + 40
    q = db.match(_observe(lm[30:40], 2))  # landmarks seen by both vertices
    votes = db.votes(q)
    per_vertex = np.bincount(votes.vertex, minlength=2)
    shared = int(np.isin(q.feature, m.feature).sum())
    assert per_vertex[0] == len(q) and per_vertex[1] == shared >= 8
    # each vote carries the coordinates of that vertex's appearance
    xy_votes = db.appearance_xy(votes.appearance)
    for k in range(len(votes.match)):
        f = q.feature[votes.match[k]]
        expected = xy[f] if votes.vertex[k] == 0 else xy[20 + m.query[m.feature == f][0]]
        np.testing.assert_allclose(xy_votes[k], expected, atol=1e-6)


def test_one_query_feature_per_db_feature(pool: np.ndarray) -> None:
    db = _db()
    lm = _landmarks(pool, 30, 3)
    db.add_features(0, lm, np.zeros((30, 2)))
    twice = np.concatenate((_observe(lm[:5], 4, 3.0), _observe(lm[:5], 5, 9.0)))
    m = db.match(twice)
    assert sorted(m.feature.tolist()) == sorted(set(m.feature.tolist()))
    assert set(m.query.tolist()) <= set(range(5))  # the closer (less noisy) copy keeps each


def test_duplicates_from_one_place_veto_the_paper_rule_not_the_place_rule(pool: np.ndarray) -> None:
    """Two near-identical entries of one landmark: d1 ~ d2, so Lowe's test fails for the paper."""
    lm = _landmarks(pool, 50, 6)
    dup = _observe(lm, 7, 3.0)  # the same landmarks entered again (a duplicate of each)
    query = _observe(lm, 8, 8.0)
    results = {}
    for rule in ("paper", "place"):
        db = _db(rule)
        db.add_features(0, lm, np.zeros((50, 2)))
        db.add_features(1, dup, np.zeros((50, 2)))
        db.link(0, 1)  # vertices 0 and 1 are similar images (an edge): one place
        results[rule] = len(db.match(query))
    assert results["paper"] <= 10
    assert results["place"] >= 45


def test_a_lookalike_from_another_place_still_vetoes_the_place_rule(pool: np.ndarray) -> None:
    lm = _landmarks(pool, 50, 9)
    db = _db("place")
    db.add_features(0, lm, np.zeros((50, 2)))
    db.add_features(5, _observe(lm, 10, 3.0), np.zeros((50, 2)))  # vertex 5: no edge to 0
    assert len(db.match(_observe(lm, 11, 8.0))) <= 10  # ambiguous between places: rejected


def test_reload_rebuilds_the_same_lists(pool: np.ndarray) -> None:
    db = _db()
    lm = _landmarks(pool, 80, 12)
    rng = np.random.default_rng(0)
    db.add_features(0, lm[:50], rng.normal(size=(50, 2)))
    m = db.match(_observe(lm[30:80], 13))
    db.add_appearances(1, m.feature, rng.normal(size=(len(m), 2)))
    rest = np.setdiff1d(np.arange(50), m.query)
    db.add_features(1, lm[30:80][rest], rng.normal(size=(len(rest), 2)))
    db.link(0, 1)
    app_feature = np.zeros(db.n_appearances, np.intp)  # reconstruct "feature of each row" by walking
    for f in range(db.n_features):
        a = db.feat_first.view[f]
        while a >= 0:
            app_feature[a] = f
            a = db.app_next.view[a]
    other = _db()
    descs = np.concatenate((lm[:50], lm[30:80][rest]))
    xy = np.column_stack((db.app_x.view, db.app_y.view))
    other.load(descs, app_feature, db.app_vertex.view.copy(), xy)
    other.link(0, 1)
    q = _observe(lm[35:50], 14)
    a, b = db.votes(db.match(q)), other.votes(other.match(q))
    key = lambda v: sorted(zip(v.vertex.tolist(), v.appearance.tolist(), strict=True))  # noqa: E731
    assert key(a) == key(b)
    assert np.array_equal(db.feat_home.view, other.feat_home.view)
