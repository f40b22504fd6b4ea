"""The place rescue: features an approximate search lost are searched again exactly among the
features of the places the frame matched (map.rescue_places), and the exact pieces it uses."""

from __future__ import annotations

import dataclasses
from collections.abc import Iterator

import numpy as np
import pytest

from onboard.bench.featureworld import CorridorWorld
from onboard.config import MapConfig
from onboard.vision.featuredb import FeatureMatches
from onboard.vision.index import ExactIndex, SearchIndex, faiss_available, merge_topk
from tests.unit.map.conftest import CAM, MapperFactory, build_corridor

needs_faiss = pytest.mark.skipif(not faiss_available(), reason="faiss (the ann extra) is not installed")


@pytest.fixture
def one_faiss_thread() -> Iterator[None]:
    import faiss  # type: ignore[import-not-found,import-untyped,unused-ignore]

    before = faiss.omp_get_max_threads()
    faiss.omp_set_num_threads(1)
    yield
    faiss.omp_set_num_threads(before)


def _pairs(m: FeatureMatches) -> set[tuple[int, int]]:
    return set(zip(m.query.tolist(), m.feature.tolist(), strict=True))


def test_merged_neighbour_lists_count_a_row_found_by_both_once() -> None:
    ia, da = np.array([[3, 5]]), np.array([[1.0, 4.0]], np.float32)
    ib, db = np.array([[5, 7]]), np.array([[4.0, 2.0]], np.float32)
    i, d = merge_topk(ia, da, ib, db, 4)
    assert i.tolist() == [[3, 7, 5, -1]]
    assert d[0, :3].tolist() == [1.0, 2.0, 4.0] and np.isinf(d[0, 3])


@pytest.mark.parametrize("kind", ["exact", pytest.param("hnsw", marks=needs_faiss)])
def test_search_among_is_exact_over_the_given_rows_with_ids_of_the_whole_db(pool: np.ndarray, kind: str) -> None:
    rng = np.random.default_rng(4)
    train = pool[rng.choice(len(pool), 3000, replace=False)]
    index = SearchIndex(MapConfig(index=kind))  # type: ignore[arg-type]
    index.add(train)
    rows = np.sort(rng.choice(3000, 400, replace=False))
    query = pool[rng.choice(len(pool), 30, replace=False)]
    i, d = index.search_among(query, rows, 3)
    d2 = ((query[:, None, :].astype(np.int64) - train[rows][None].astype(np.int64)) ** 2).sum(-1)
    order = np.argsort(d2, axis=1, kind="stable")[:, :3]
    assert np.array_equal(i, rows[order])
    np.testing.assert_allclose(d, np.take_along_axis(d2, order, axis=1), rtol=1e-4, atol=0.5)
    empty_i, empty_d = index.search_among(query, np.zeros(0, np.intp), 2)
    assert (empty_i == -1).all() and np.isinf(empty_d).all()


def test_exact_index_returns_the_descriptors_it_holds(pool: np.ndarray) -> None:
    index = ExactIndex()
    index.add(pool[:100])
    assert np.array_equal(index.descriptors_of(np.array([7, 0, 99])), pool[[7, 0, 99]])


@needs_faiss
def test_rescue_recovers_the_matches_a_poor_hnsw_search_loses(make_mapper: MapperFactory, world: CorridorWorld,
                                                              one_faiss_thread: None) -> None:
    m = make_mapper(map={"index": "exact"})
    build_corridor(m, world, [1.5 * k for k in range(40)])
    descriptors = m.store.load().descriptors
    rng = np.random.default_rng(9)
    queries = [world.view(z, CAM, rng).features.descriptors for z in np.arange(0.7, 58.0, 2.9)]
    truth = [_pairs(m.db.match(q)) for q in queries]  # exact search
    assert sum(map(len, truth)) > 2000
    weak = SearchIndex(MapConfig(index="hnsw", hnsw_ef_search=4))  # the shipped graph, searched too narrowly
    weak.add(descriptors)  # one thread (the fixture): faiss builds the same graph on every run
    m.db.index = weak

    def recall(rescue_places: int) -> float:
        m.db.cfg = dataclasses.replace(m.db.cfg, rescue_places=rescue_places)
        found = [len(_pairs(m.db.match(q)) & t) for q, t in zip(queries, truth, strict=True)]
        return sum(found) / sum(map(len, truth))

    without, rescued = recall(0), recall(4)
    assert without < 0.97  # the narrow search really loses matches (0.952 when written)
    assert rescued >= 0.99  # 0.996 when written


def test_the_rescue_searches_the_frames_top_places_first_and_at_most_a_quarter_of_the_db(
        make_mapper: MapperFactory, world: CorridorWorld) -> None:
    m = make_mapper(map={"index": "exact"})
    build_corridor(m, world, [1.5 * k for k in range(12)])
    home = np.array([m.db.feat_home.view[i] for i in range(m.db.n_features)])
    matched = np.flatnonzero(home == 5)[:40]  # a frame whose matches all come from vertex 5
    rows = m.db._place_features(matched)
    assert len(rows) <= m.db.n_features // 4
    # vertex 5's own features lead, then its neighbours' fill the rest of the quarter
    assert np.array_equal(rows[: (home == 5).sum()], np.flatnonzero(home == 5))
    assert len(rows) > (home == 5).sum()
