"""k-nearest-neighbour search over the map's descriptors, growing as features are inserted.

The paper (IV-B.2) needs the two nearest DB features of every query feature and uses MPNN, an
approximate kd-tree that grows incrementally. Two backends here, both incremental (no rebuild
when features are added):

* :class:`ExactIndex`: exact L2 by BLAS (``|q|^2 + |t|^2 - 2 q.t``, as :func:`~onboard.vision.features.knn2`)
  over a growing float32 copy of the descriptors. Cost is linear in the DB size.
* :class:`HnswIndex`: faiss ``IndexHNSWSQ`` with the ``QT_8bit_direct`` scalar quantizer, i.e. an
  HNSW graph over the uint8 descriptors stored *losslessly* in 128 bytes each (distances are
  exact L2; only the graph search is approximate). faiss is the optional ``ann`` extra and is
  imported on first use.

:class:`SearchIndex` starts exact and moves to HNSW once the DB holds ``map.ann_threshold``
features (``map.index = auto``); the threshold is where HNSW overtakes exact search for a
320x240 frame's ~450 query features (``onboard bench localize`` measures it).
"""

from __future__ import annotations

import logging
import struct
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from onboard.config import MapConfig
from onboard.errors import ConfigError
from onboard.extras import install_command

log = logging.getLogger(__name__)

DIM = 128
#: train rows per BLAS block (bounds the Q x block distance matrix to a few tens of MB)
BLOCK_ROWS = 16384

IntArray = NDArray[np.intp]
DistArray = NDArray[np.float32]


class Backend(Protocol):
    kind: str

    def __len__(self) -> int: ...

    def add(self, descriptors: NDArray[np.uint8]) -> None: ...

    def search(self, query: NDArray[np.uint8], k: int) -> tuple[IntArray, DistArray]: ...

    def descriptors_of(self, rows: IntArray) -> NDArray[np.uint8]: ...

    @property
    def nbytes(self) -> int: ...


class ExactIndex:
    """Exact k-NN by sgemm over a growing float32 matrix (amortized doubling, no rebuild)."""

    kind = "exact"

    def __init__(self, capacity: int = 1024) -> None:
        self._f32 = np.zeros((capacity, DIM), np.float32)
        self._sq = np.zeros(capacity, np.float32)
        self._n = 0

    def __len__(self) -> int:
        return self._n

    @property
    def nbytes(self) -> int:
        return int(self._f32.nbytes + self._sq.nbytes)

    def add(self, descriptors: NDArray[np.uint8]) -> None:
        d = np.asarray(descriptors, np.float32).reshape(-1, DIM)
        need = self._n + len(d)
        if need > len(self._f32):
            cap = max(need, 2 * len(self._f32))
            f32 = np.zeros((cap, DIM), np.float32)
            f32[: self._n] = self._f32[: self._n]
            sq = np.zeros(cap, np.float32)
            sq[: self._n] = self._sq[: self._n]
            self._f32, self._sq = f32, sq
        self._f32[self._n:need] = d
        self._sq[self._n:need] = np.einsum("ij,ij->i", d, d)
        self._n = need

    def descriptors(self) -> NDArray[np.uint8]:
        return self._f32[: self._n].astype(np.uint8)

    def descriptors_of(self, rows: IntArray) -> NDArray[np.uint8]:
        return self._f32[rows].astype(np.uint8)

    def search(self, query: NDArray[np.uint8], k: int) -> tuple[IntArray, DistArray]:
        """Exact k nearest rows: ``(index, dist2)`` of shape (Q, k), ascending; -1/inf pad."""
        q = np.asarray(query, np.float32).reshape(-1, DIM)
        best_i = np.full((len(q), k), -1, np.intp)
        best_d = np.full((len(q), k), np.inf, np.float32)
        if len(q) == 0 or self._n == 0:
            return best_i, best_d
        qsq = np.einsum("ij,ij->i", q, q)[:, None]
        for start in range(0, self._n, BLOCK_ROWS):
            stop = min(self._n, start + BLOCK_ROWS)
            d2 = q @ self._f32[start:stop].T
            d2 *= -2.0
            d2 += self._sq[None, start:stop]
            part, vals = k_smallest(d2, min(k, stop - start))
            # the blocks are disjoint: nothing to de-duplicate
            best_i, best_d = _nearest(np.concatenate((best_i, part + start), axis=1),
                                      np.concatenate((best_d, vals + qsq), axis=1), k)
        np.maximum(best_d, 0.0, out=best_d)
        return best_i, best_d


def k_smallest(d2: DistArray, k: int) -> tuple[IntArray, DistArray]:
    """Column ids and values of each row's ``k`` smallest entries, ascending, by ``k`` argmin scans.

    For the few neighbours the match rules fetch (2-4) this is several times cheaper than a
    partition (one thread, 400 x 8000 distances: ``np.argpartition`` 9.3 ms, four scans 2.6 ms).
    Overwrites the entries it returns with +inf.
    """
    rows = np.arange(len(d2))
    index = np.empty((len(d2), k), np.intp)
    value = np.empty((len(d2), k), np.float32)
    for j in range(k):
        index[:, j] = col = np.argmin(d2, axis=1)
        value[:, j] = d2[rows, col]
        d2[rows, col] = np.inf
    return index, value


def merge_topk(ia: IntArray, da: DistArray, ib: IntArray, db: DistArray, k: int) -> tuple[IntArray, DistArray]:
    """The k nearest of two neighbour lists per row (ascending; a row found by both counts once)."""
    i = np.concatenate((ia, ib), axis=1)
    d = np.concatenate((da, db), axis=1)
    by_id = np.argsort(i, axis=1, kind="stable")
    i, d = np.take_along_axis(i, by_id, axis=1), np.take_along_axis(d, by_id, axis=1)
    repeat = np.zeros(i.shape, bool)
    repeat[:, 1:] = (i[:, 1:] == i[:, :-1]) & (i[:, 1:] >= 0)
    return _nearest(np.where(repeat, -1, i), np.where(repeat, np.inf, d).astype(np.float32), k)


def _nearest(i: IntArray, d: DistArray, k: int) -> tuple[IntArray, DistArray]:
    """The k smallest distances of each row of ``d`` and their ids (ascending)."""
    order = np.argsort(d, axis=1, kind="stable")[:, :k]
    return np.take_along_axis(i, order, axis=1), np.take_along_axis(d, order, axis=1)


def load_faiss() -> Any:
    """Import faiss (the ``ann`` extra) or raise a ConfigError saying how to get it."""
    try:
        import faiss  # type: ignore[import-not-found,import-untyped,unused-ignore]
    except ImportError as err:
        raise ConfigError(f"map.index: 'hnsw' needs faiss: {install_command('ann')} "
                          "(or set map.index: exact)") from err
    return faiss


def faiss_available() -> bool:
    try:
        load_faiss()
    except ConfigError:
        return False
    return True


class HnswIndex:
    """faiss HNSW over losslessly stored uint8 descriptors (IndexHNSWSQ, QT_8bit_direct)."""

    kind = "hnsw"

    def __init__(self, m: int = 12, ef_search: int = 48, ef_construction: int = 100) -> None:
        faiss = self._faiss = load_faiss()
        self._index = faiss.IndexHNSWSQ(DIM, faiss.ScalarQuantizer.QT_8bit_direct, m)
        self._index.hnsw.efConstruction = ef_construction
        self._index.hnsw.efSearch = ef_search
        if not self._index.is_trained:  # 8bit_direct has nothing to learn; faiss still wants the call
            self._index.train(np.zeros((1, DIM), np.float32))

    def __len__(self) -> int:
        return int(self._index.ntotal)

    @property
    def ef_search(self) -> int:
        return int(self._index.hnsw.efSearch)

    @ef_search.setter
    def ef_search(self, value: int) -> None:
        self._index.hnsw.efSearch = int(value)

    @property
    def nbytes(self) -> int:
        """Codes + HNSW links + per-node offsets and levels (what faiss holds for the index)."""
        h = self._index.hnsw
        codes = self._faiss.downcast_index(self._index.storage).codes.size()
        return int(codes + 4 * h.neighbors.size() + 8 * h.offsets.size() + 4 * h.levels.size()
                   + 8 * h.assign_probas.size() + 4 * h.cum_nneighbor_per_level.size())

    def add(self, descriptors: NDArray[np.uint8]) -> None:
        d = np.ascontiguousarray(np.asarray(descriptors, np.float32).reshape(-1, DIM))
        if len(d):
            self._index.add(d)

    def descriptors_of(self, rows: IntArray) -> NDArray[np.uint8]:
        """The stored codes of ``rows``: the uint8 descriptors themselves (8bit_direct is lossless)."""
        codes = self._faiss.downcast_index(self._index.storage).codes
        view = self._faiss.rev_swig_ptr(codes.data(), codes.size())  # no copy; valid until the next add
        return np.asarray(view, np.uint8).reshape(-1, DIM)[rows]

    def serialize(self) -> bytes:
        return bytes(self._faiss.serialize_index(self._index))

    def restore(self, data: bytes) -> None:
        """Replace the graph by a serialized one (keeps this index's efSearch)."""
        ef = self.ef_search
        index = self._faiss.deserialize_index(np.frombuffer(data, np.uint8))
        if index.d != DIM or not hasattr(index, "hnsw"):
            raise ValueError("not an HNSW index of 128-d descriptors")
        self._index = index
        self.ef_search = ef

    def search(self, query: NDArray[np.uint8], k: int) -> tuple[IntArray, DistArray]:
        q = np.ascontiguousarray(np.asarray(query, np.float32).reshape(-1, DIM))
        if len(q) == 0 or len(self) == 0:
            return np.full((len(q), k), -1, np.intp), np.full((len(q), k), np.inf, np.float32)
        d, i = self._index.search(q, k)
        i = i.astype(np.intp)
        d = np.where(i < 0, np.inf, d).astype(np.float32)
        return i, d


#: faiss's serialization of IndexHNSWSQ (faiss/impl/index_write.cpp): fourcc, index header
#: (d int32, ntotal int64, two int64, is_trained uint8, metric int32), the HNSW vectors (uint64
#: length + items of these sizes), five int32, then the IxSQ storage: fourcc, index header,
#: qtype/rangestat int32, rangestat_arg float32, d and code_size uint64, trained floats, codes bytes
_HEADER = struct.Struct("<iqqqBi")
_HNSW_VECTORS = (("assign_probas", 8), ("cum_nneighbor_per_level", 4), ("levels", 4), ("offsets", 8),
                 ("neighbors", 4))
_SQ_HEADER = struct.Struct("<iifQQ")


def hnsw_cache_problem(data: bytes, features: int) -> str | None:
    """Why a serialized graph must not be handed to faiss, or None: every length field is checked
    against the bytes really there and the feature count, so a damaged or hostile cache (a vector
    length of 2^36) is refused before faiss allocates what it claims."""
    view = memoryview(data)
    at = 0

    def take(n: int) -> memoryview:
        nonlocal at
        if n < 0 or at + n > len(view):
            raise ValueError(f"a field at byte {at} runs past the end ({len(view)} bytes)")
        at += n
        return view[at - n:at]

    def vector(item: int) -> int:
        (n,) = struct.unpack("<Q", take(8))
        if n > (len(view) - at) // item:
            raise ValueError(f"a vector of {n} items at byte {at} is longer than the cache")
        take(n * item)
        return int(n)

    try:
        if bytes(take(4)) != b"IHNs":
            return "not an HNSW-SQ index"
        d, ntotal, *_ = _HEADER.unpack(take(_HEADER.size))
        if d != DIM or ntotal != features:
            return f"{d}-d, {ntotal} features; expected {DIM}-d, {features}"
        sizes = {name: vector(item) for name, item in _HNSW_VECTORS}
        if sizes["levels"] != ntotal or sizes["offsets"] != ntotal + 1:
            return f"{sizes['levels']} levels and {sizes['offsets']} offsets for {ntotal} features"
        take(20)
        if bytes(take(4)) != b"IxSQ":
            return "its storage is not a scalar quantizer"
        sd, sn, *_ = _HEADER.unpack(take(_HEADER.size))
        _, _, _, dim, code_size = _SQ_HEADER.unpack(take(_SQ_HEADER.size))
        vector(4)
        codes = vector(1)
        if (sd, sn, dim, code_size, codes) != (DIM, ntotal, DIM, DIM, DIM * ntotal):
            return f"its storage holds {codes} code bytes of {code_size} for {sn} features"
        if at != len(view):
            return f"{len(view) - at} bytes follow the index"
    except (ValueError, struct.error) as err:
        return str(err)
    return None


class SearchIndex:
    """The DB's k-NN index: exact while small, HNSW from ``map.ann_threshold`` features on.

    ``map.index``: ``exact`` always exact, ``hnsw`` always HNSW (needs faiss), ``auto`` switches
    once (the exact store's descriptors are handed to HNSW, then dropped); without faiss ``auto``
    stays exact and logs why.
    """

    def __init__(self, cfg: MapConfig | None = None) -> None:
        self.cfg = cfg or MapConfig()
        self._backend: Backend = self._hnsw() if self.cfg.index == "hnsw" else ExactIndex()
        self._warned = False

    @property
    def kind(self) -> str:
        return self._backend.kind

    def __len__(self) -> int:
        return len(self._backend)

    @property
    def nbytes(self) -> int:
        return self._backend.nbytes

    def _hnsw(self) -> HnswIndex:
        return HnswIndex(self.cfg.hnsw_m, self.cfg.hnsw_ef_search, self.cfg.hnsw_ef_construction)

    def add(self, descriptors: NDArray[np.uint8]) -> None:
        self._backend.add(descriptors)
        if (self.cfg.index == "auto" and isinstance(self._backend, ExactIndex)
                and len(self._backend) >= self.cfg.ann_threshold):
            self._switch_to_hnsw()

    def _switch_to_hnsw(self) -> None:
        if not faiss_available():
            if not self._warned:
                log.warning("map.index auto: faiss not installed, staying exact at %d features (%s)",
                            len(self._backend), install_command("ann"))
                self._warned = True
            return
        assert isinstance(self._backend, ExactIndex)
        hnsw = self._hnsw()
        hnsw.add(self._backend.descriptors())
        log.info("search index: exact -> hnsw at %d features", len(hnsw))
        self._backend = hnsw

    @property
    def approximate(self) -> bool:
        return self._backend.kind != "exact"

    def search(self, query: NDArray[np.uint8], k: int) -> tuple[IntArray, DistArray]:
        """k nearest DB features of each query row: ``(index, dist2)``, ascending, -1/inf pad."""
        return self._backend.search(query, k)

    def search_among(self, query: NDArray[np.uint8], rows: IntArray, k: int) -> tuple[IntArray, DistArray]:
        """Exact k nearest of each query row among the DB features ``rows`` (ids into the whole DB)."""
        rows = np.asarray(rows, np.intp)
        local = ExactIndex(max(1, len(rows)))
        local.add(self._backend.descriptors_of(rows))
        i, d = local.search(query, k)
        return (np.where(i >= 0, rows[np.maximum(i, 0)], -1) if len(rows) else i), d

    @property
    def cache_params(self) -> str:
        """What a serialized graph must have been built with to be reused."""
        return f"hnsw M={self.cfg.hnsw_m} efConstruction={self.cfg.hnsw_ef_construction}"

    def serialize(self) -> bytes | None:
        """The HNSW graph as bytes (stored in the map file so opening skips the rebuild)."""
        return self._backend.serialize() if isinstance(self._backend, HnswIndex) else None

    def load(self, descriptors: NDArray[np.uint8], cached: bytes | None = None, cached_count: int = 0) -> None:
        """Fill an empty index with the DB's descriptors, reusing a serialized graph of the first
        ``cached_count`` ones when given (then only the rest are added: e.g. after a crash)."""
        if cached is not None and 0 < cached_count <= len(descriptors) and self.cfg.index != "exact" \
                and cached_count >= min(self.cfg.ann_threshold, len(descriptors)) and faiss_available():
            hnsw = self._hnsw()
            problem = hnsw_cache_problem(cached, cached_count)
            try:
                if problem is not None:
                    raise ValueError(problem)
                hnsw.restore(cached)
            except Exception as err:  # MemoryError included: the cache is an accelerator, never data
                log.warning("search index cache unusable (%s): rebuilding the index from the map's descriptors",
                            err)
            else:
                if len(hnsw) == cached_count:
                    self._backend = hnsw
                    self._backend.add(descriptors[cached_count:])
                    return
                log.warning("search index cache holds %d features, not %d: rebuilding", len(hnsw), cached_count)
        self.add(descriptors)
