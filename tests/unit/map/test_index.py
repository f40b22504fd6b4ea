"""The DB's k-NN index: exact search grows without rebuild; HNSW (faiss) agrees with it."""

from __future__ import annotations

import numpy as np
import pytest

from onboard.config import MapConfig
from onboard.errors import ConfigError
from onboard.vision.features import knn2
from onboard.vision.index import ExactIndex, SearchIndex, faiss_available

needs_faiss = pytest.mark.skipif(not faiss_available(), reason="faiss (the ann extra) is not installed")


def _brute(q: np.ndarray, t: np.ndarray, k: int) -> tuple[np.ndarray, np.ndarray]:
    d2 = ((q[:, None, :].astype(np.int64) - t[None].astype(np.int64)) ** 2).sum(-1)
    idx = np.argsort(d2, axis=1, kind="stable")[:, :k]
    return idx, np.take_along_axis(d2, idx, axis=1)


def test_exact_index_grown_in_pieces_equals_brute_force(pool: np.ndarray) -> None:
    rng = np.random.default_rng(0)
    train = pool[rng.choice(len(pool), 3000, replace=False)]
    query = pool[rng.choice(len(pool), 50, replace=False)]
    index = ExactIndex(capacity=16)  # forces several regrowths
    for part in np.array_split(train, 7):
        index.add(part)
    assert len(index) == 3000
    idx, d2 = index.search(query, 4)
    bi, bd = _brute(query, train, 4)
    assert np.array_equal(idx, bi)
    np.testing.assert_allclose(d2, bd, rtol=1e-4, atol=0.5)
    # the 2-NN agree with features.knn2 (the two-view matcher)
    ki, _kd = knn2(query, train)
    assert np.array_equal(idx[:, :2], ki)


def test_exact_index_pads_missing_neighbours() -> None:
    index = ExactIndex()
    empty_i, empty_d = index.search(np.zeros((2, 128), np.uint8), 3)
    assert (empty_i == -1).all() and np.isinf(empty_d).all()
    index.add(np.full((1, 128), 7, np.uint8))
    i, d = index.search(np.full((1, 128), 7, np.uint8), 3)
    assert i.tolist() == [[0, -1, -1]] and d[0, 0] == 0 and np.isinf(d[0, 1:]).all()


@needs_faiss
def test_auto_index_switches_to_hnsw_and_keeps_finding_true_neighbours(pool: np.ndarray) -> None:
    rng = np.random.default_rng(1)
    train = pool[rng.choice(len(pool), 5000, replace=False)]
    index = SearchIndex(MapConfig(index="auto", ann_threshold=2000))
    index.add(train[:1500])
    assert index.kind == "exact"
    index.add(train[1500:2500])
    assert index.kind == "hnsw" and len(index) == 2500
    index.add(train[2500:])
    assert len(index) == 5000
    query = train[rng.choice(5000, 200, replace=False)]  # each query is in the index at distance 0
    idx, d2 = index.search(query, 2)
    exact_i, _ = _brute(query, train, 1)
    assert (idx[:, 0] == exact_i[:, 0]).mean() >= 0.99
    assert (d2[:, 0] == 0).mean() >= 0.99
    assert index.nbytes < 300 * 5000  # lossless uint8 codes + M=8 links


def test_hnsw_without_faiss_is_a_config_error(monkeypatch: pytest.MonkeyPatch) -> None:
    import builtins

    real_import = builtins.__import__

    def no_faiss(name: str, *args: object, **kwargs: object) -> object:
        if name == "faiss":
            raise ImportError("no faiss here")
        return real_import(name, *args, **kwargs)  # type: ignore[arg-type]

    monkeypatch.setattr(builtins, "__import__", no_faiss)
    with pytest.raises(ConfigError, match="map.index"):
        SearchIndex(MapConfig(index="hnsw"))
    auto = SearchIndex(MapConfig(index="auto", ann_threshold=10))
    auto.add(np.zeros((20, 128), np.uint8))
    assert auto.kind == "exact"  # stays exact, still works
