"""``onboard bench localize``: the paper's Fig. 5 and the DB's behaviour at scale.

Everything runs on a :class:`~onboard.bench.featureworld.CorridorWorld` (exact geometry,
SIFT-like descriptors) through the real Mapper: keyframes every ``spacing`` metres are inserted
with :meth:`Mapper.insert` (localize, verify edges, write the keyframe to a real SQLite file),
and query frames between them, half of them from a second camera with other intrinsics and a
10 deg tilt, are localized read-only.

* ``fig5``: at growing vertex counts, 500 localizations by majority voting (DB k-NN + votes) vs
  the image-to-image baseline of the paper ([18]: a kd-tree per vertex image, cv2.flann, 2-NN
  ratio matches counted per image), with the kd-trees rebuilt for every query or built in
  advance. Retrieval only, for all three (the RANSAC check of the winner costs the same for
  each). The baselines are timed on fewer queries and scaled to 500 (``baseline_queries``).
* ``scaling``: at 10k / 100k / 1M DB features (place rule, the default), localization latency
  excluding SIFT (p50/p95; wall, and the process's CPU time, which a busy machine inflates less;
  the map's own index also with faiss on two threads), the match recall of the index vs exact search, memory per feature
  (index + appearance lists), the share of query frames localized at a correct vertex.
* ``rules``: the paper's DB rule vs the place rule at the same DB sizes: share of query
  features that pass the ratio test, share of frames verified (also for low-texture views of
  only ``SPARSE_FEATURES`` features), DB features per keyframe.
* ``ann_threshold``: exact vs HNSW search time for one frame's queries at small DB sizes.
"""

from __future__ import annotations

import math
import os
import tempfile
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from onboard.bench.featureworld import CorridorWorld, descriptor_pool, procedural_texture
from onboard.config import MapConfig, VisionConfig
from onboard.vision.camera import CameraModel
from onboard.vision.featuredb import FeatureMatches
from onboard.vision.features import FeatureExtractor
from onboard.vision.index import SearchIndex, faiss_available
from onboard.vision.localize import Query
from onboard.vision.mapping import Mapper
from onboard.vision.mapstore import MapStore

Progress = Callable[[str], None]

CAM_MAP = CameraModel(300.0, 300.0, 160.0, 120.0)
CAM_OTHER = CameraModel(260.0, 262.0, 158.0, 124.0, tilt_rad=math.radians(10.0), height_m=0.45)
FLANN_KDTREE = 1
#: query frames timed with exact search at a checkpoint (it takes seconds per frame at 1M)
EXACT_QUERIES = 10
#: features kept of each query frame for the low-texture variant of the DB-rule comparison
SPARSE_FEATURES = 80


@dataclass(frozen=True)
class BenchSettings:
    checkpoints: tuple[int, ...] = (10_000, 100_000, 1_000_000)
    fig5_sizes: tuple[int, ...] = (50, 100, 200, 500, 1000)
    fig5_queries: int = 500
    baseline_budget: int = 2000  # vertex-images matched per size by each baseline (queries = budget / V)
    queries: int = 40  # query frames per scaling checkpoint
    spacing: float = 1.5  # metres between keyframes (a landmark is seen by ~4)
    revisit_every: int = 10  # every n-th keyframe revisits an earlier place (loop closures)
    seed: int = 0
    descriptors: str = "auto"
    rules: tuple[str, ...] = ("place", "paper")
    threshold_sizes: tuple[int, ...] = (250, 500, 1000, 2000, 4000, 8000)


@dataclass
class _Run:
    """One DB grown along the corridor with one rule."""

    rule: str
    mapper: Mapper
    exact: SearchIndex | None
    vertex_z: list[float] = field(default_factory=list)
    insert_s: list[float] = field(default_factory=list)
    insert_features: list[int] = field(default_factory=list)


def _faiss_threads(n: int) -> None:
    """faiss's OpenMP threads (HNSW search parallelizes over a frame's query features)."""
    if faiss_available():
        import faiss  # type: ignore[import-not-found,import-untyped,unused-ignore]

        faiss.omp_set_num_threads(n)


def run(settings: BenchSettings, progress: Progress) -> dict[str, Any]:
    _faiss_threads(1)  # one core, like the robot's perception step
    cv2.setNumThreads(1)
    pool, source = descriptor_pool(settings.descriptors, settings.seed)
    progress(f"descriptors: {len(pool)} from {source}")
    out: dict[str, Any] = {"fig5": [], "scaling": [], "rules": [], "ann_threshold": [], "build_42": {},
                           "setup": {"descriptors": source, "spacing_m": settings.spacing,
                                     "queries_per_checkpoint": settings.queries,
                                     "index": "hnsw" if faiss_available() else "exact",
                                     "openblas_threads": os.environ.get("OPENBLAS_NUM_THREADS", "default")}}
    out["ann_threshold"] = ann_threshold(pool, settings, progress)
    out["build_42"] = build_42(pool, settings, progress)
    with tempfile.TemporaryDirectory(prefix="onboard-bench-") as tmp:
        for rule in settings.rules:
            world = CorridorWorld(seed=settings.seed, pool=pool)
            _grow(rule, world, settings, Path(tmp) / f"{rule}.map", out, progress)
    return out


def ann_threshold(pool: np.ndarray, settings: BenchSettings, progress: Progress) -> list[dict[str, Any]]:
    """Search time of one frame (450 queries, k=4) for exact and HNSW at small DB sizes."""
    rng = np.random.default_rng(settings.seed)
    world = CorridorWorld(seed=settings.seed + 99, pool=pool)
    rows = []
    q = world.view(0.0, CAM_MAP, rng).features.descriptors[:450]
    for n in settings.threshold_sizes:
        descs: list[np.ndarray] = []
        z = 10.0
        while sum(map(len, descs)) < n:
            descs.append(world.view(z, CAM_MAP, rng).features.descriptors)
            z += settings.spacing
        d = np.concatenate(descs)[:n]
        row: dict[str, Any] = {"features": n}
        for kind in ("exact", "hnsw") if faiss_available() else ("exact",):
            idx = SearchIndex(MapConfig(index=kind))  # type: ignore[arg-type]
            idx.add(d)
            idx.search(q, 4)
            t = time.perf_counter()
            for _ in range(5):
                idx.search(q, 4)
            row[f"{kind}_ms"] = round((time.perf_counter() - t) / 5 * 1e3, 3)
        rows.append(row)
        progress(f"ann threshold: {row}")
    return rows


def build_42(pool: np.ndarray, settings: BenchSettings, progress: Progress) -> dict[str, Any]:
    """The paper's map size (42 images, 7735 features, 13 s): keyframes 1.2 m apart, real SQLite.

    ``seconds`` excludes SIFT; ``sift_seconds`` is 42 x OpenCV SIFT on a 320x240 frame.
    """
    world = CorridorWorld(seed=settings.seed + 42, pool=pool)
    rng = np.random.default_rng(settings.seed)
    views = [world.view(1.2 * k, CAM_MAP, rng).features for k in range(42)]
    frame = cv2.resize(procedural_texture(settings.seed), (320, 240), interpolation=cv2.INTER_AREA)
    extractor = FeatureExtractor()
    t = time.perf_counter()
    for _ in range(42):
        extractor.extract(frame)
    sift = time.perf_counter() - t
    with tempfile.TemporaryDirectory(prefix="onboard-bench-") as tmp:
        t = time.perf_counter()
        with Mapper(MapStore.create(Path(tmp) / "b42.map", robot="bench", camera=CAM_MAP, settings={}),
                    CAM_MAP, VisionConfig(), "bench") as m:
            for k, v in enumerate(views):
                m.insert(v, f"image {k}")
            row = {"images": m.n_vertices, "features": m.n_features, "edges": m.n_edges,
                   "seconds": round(time.perf_counter() - t, 3), "sift_seconds": round(sift, 3)}
    progress(f"42-image map: {row}")
    return row


def _grow(rule: str, world: CorridorWorld, settings: BenchSettings, path: Path, out: dict[str, Any],
          progress: Progress) -> None:
    map_cfg = MapConfig(db_rule=rule)  # type: ignore[arg-type]
    store = MapStore.create(path, robot="bench", camera=CAM_MAP, settings={"db_rule": rule}, synchronous="OFF")
    mapper = Mapper(store, CAM_MAP, VisionConfig(), "bench", map_cfg)
    exact = SearchIndex(MapConfig(index="exact")) if rule == "place" else None
    r = _Run(rule, mapper, exact)
    rng = np.random.default_rng((settings.seed, 1))
    checkpoints = list(settings.checkpoints)
    sizes = list(settings.fig5_sizes) if rule == "place" else []
    t_start = time.perf_counter()
    front = 0.0
    try:
        while checkpoints or sizes:
            k = len(r.vertex_z)
            if k % settings.revisit_every == settings.revisit_every - 1:
                z = float(rng.uniform(0.0, front))
            else:
                z = front
                front += settings.spacing
            view = world.view(z, CAM_MAP, rng, yaw=float(rng.normal(0.0, 0.03)))
            before = mapper.n_features
            t = time.perf_counter()
            mapper.insert(view.features, f"z={z:.1f}")
            r.insert_s.append(time.perf_counter() - t)
            r.insert_features.append(len(view.features))
            r.vertex_z.append(z)
            if exact is not None:
                exact.add(_new_descriptors(mapper, before))
            if sizes and mapper.n_vertices >= sizes[0]:
                sizes.pop(0)
                out["fig5"].append(fig5_point(r, world, settings, progress))
            if checkpoints and mapper.n_features >= checkpoints[0]:
                checkpoints.pop(0)
                progress(f"{rule}: {mapper.n_vertices} vertices, {mapper.n_features} features after "
                         f"{time.perf_counter() - t_start:.0f} s; evaluating")
                _evaluate(r, world, settings, out, progress)
    finally:
        mapper.close()


def _new_descriptors(mapper: Mapper, first: int) -> np.ndarray:
    rows = mapper.store.conn.execute("SELECT descriptor FROM features WHERE id >= ? ORDER BY id", (first,)).fetchall()
    return np.frombuffer(b"".join(x[0] for x in rows), np.uint8).reshape(-1, 128)


def _queries(r: _Run, world: CorridorWorld, n: int, rng: np.random.Generator,
             both_cameras: bool = True) -> list[tuple[Query, float]]:
    out = []
    for i in range(n):
        zq = float(rng.uniform(0.0, max(r.vertex_z)))
        cam = CAM_OTHER if both_cameras and i % 2 else CAM_MAP
        view = world.view(zq, cam, rng, yaw=float(rng.normal(0.0, 0.05)))
        out.append((Query.from_features(view.features, cam), zq))
    return out


def _pairs(m: FeatureMatches) -> set[tuple[int, int]]:
    return set(zip(m.query.tolist(), m.feature.tolist(), strict=True))


def _evaluate(r: _Run, world: CorridorWorld, settings: BenchSettings, out: dict[str, Any],
              progress: Progress) -> None:
    mapper, db = r.mapper, r.mapper.db
    rng = np.random.default_rng((settings.seed, 2, mapper.n_features))
    queries = _queries(r, world, settings.queries, rng)
    n = mapper.n_features
    base = {"features": n, "vertices": mapper.n_vertices, "rule": r.rule}
    ins_ms = 1e3 * float(np.mean(r.insert_s[-50:]))
    indexes: list[tuple[str, SearchIndex]] = [(db.index.kind, db.index)]
    if r.exact is not None and r.exact is not db.index and db.index.kind != "exact":
        indexes.insert(0, ("exact", r.exact))  # the map's own index last: the rule row reports it
    recall = _recall(r, queries)
    hnsw_index = db.index
    for kind, index in indexes:
        db.index = index
        try:
            lat, cpu, search, passed, verified, accepted = [], [], [], [], 0, 0
            timed = queries if kind != "exact" else queries[:EXACT_QUERIES]
            for q, zq in timed:
                t, c = time.perf_counter(), time.process_time()
                res = mapper.localize(q)
                lat.append(time.perf_counter() - t)
                cpu.append(time.process_time() - c)
                t = time.perf_counter()
                db.match(q.features.descriptors)
                search.append(time.perf_counter() - t)
                passed.append(res.matched / max(1, res.n_features))
                if res.ok and res.vertex is not None:
                    accepted += 1
                    verified += abs(r.vertex_z[res.vertex] - zq) <= settings.spacing
        finally:
            db.index = hnsw_index
        mem = db.nbytes - hnsw_index.nbytes + index.nbytes
        sizes = [len(q) for q, _ in timed]
        row = {"features": n, "index": kind, "p50_ms": _ms(np.percentile(lat, 50)),
               "p95_ms": _ms(np.percentile(lat, 95)), "cpu_p50_ms": _ms(np.percentile(cpu, 50)),
               "cpu_p95_ms": _ms(np.percentile(cpu, 95)), "recall": 1.0 if kind == "exact" else recall,
               "bytes_per_feature": round(mem / n, 1), "verified_share": round(verified / len(timed), 3),
               "match_p50_ms": _ms(np.percentile(search, 50)), "precision": round(verified / max(1, accepted), 3),
               "insert_ms_per_keyframe": round(ins_ms, 2), "vertices": mapper.n_vertices,
               "query_features_p50": float(np.median(sizes)),
               "match_us_per_query_feature": round(1e6 * float(np.median(search)) / max(1.0, float(np.median(sizes))),
                                                   2)}
        if kind != "exact":
            row.update(_two_threads(mapper, timed))
        if r.rule == "place":
            out["scaling"].append(row)
        progress(f"scaling {r.rule}: {row}")
    passed_share = float(np.mean(passed))
    sparse_pass, sparse_ok = [], 0
    for q, zq in queries:  # a low-texture view: SPARSE_FEATURES of the frame's features
        keep = np.sort(rng.choice(len(q), min(len(q), SPARSE_FEATURES), replace=False))
        res = mapper.localize(Query(q.features.subset(keep), q.canonical[keep], q.camera))
        sparse_pass.append(res.matched / max(1, res.n_features))
        sparse_ok += bool(res.ok and res.vertex is not None and abs(r.vertex_z[res.vertex] - zq) <= settings.spacing)
    rule_row = {**base, "passing_share": round(passed_share, 3), "verified_share": round(verified / len(timed), 3),
                "sparse_passing_share": round(float(np.mean(sparse_pass)), 3),
                "sparse_verified_share": round(sparse_ok / len(queries), 3),
                "features_per_keyframe": round(n / mapper.n_vertices, 1), "insert_ms_per_keyframe": round(ins_ms, 2)}
    out["rules"].append(rule_row)
    progress(f"rules: {rule_row}")


def _two_threads(mapper: Mapper, queries: list[tuple[Query, float]]) -> dict[str, float]:
    """Localization latency with faiss on two OpenMP threads (the bench's other numbers: one)."""
    _faiss_threads(2)
    try:
        lat = []
        for q, _ in queries:
            t = time.perf_counter()
            mapper.localize(q)
            lat.append(time.perf_counter() - t)
    finally:
        _faiss_threads(1)
    return {"p50_ms_2_threads": _ms(np.percentile(lat, 50)), "p95_ms_2_threads": _ms(np.percentile(lat, 95))}


def _recall(r: _Run, queries: list[tuple[Query, float]]) -> float | None:
    """Share of the matches found with exact search that the index also finds (same rule)."""
    db = r.mapper.db
    if r.exact is None or db.index.kind == "exact":
        return 1.0 if db.index.kind == "exact" else None
    found = total = 0
    index = db.index
    for q, _ in queries:
        approx = _pairs(db.match(q.features.descriptors))
        db.index = r.exact
        try:
            truth = _pairs(db.match(q.features.descriptors))
        finally:
            db.index = index
        found += len(approx & truth)
        total += len(truth)
    return round(found / max(1, total), 4)


def fig5_point(r: _Run, world: CorridorWorld, settings: BenchSettings, progress: Progress) -> dict[str, Any]:
    """Paper Fig. 5 at the current graph size: 500 localizations by each method (total ms)."""
    mapper = r.mapper
    v = mapper.n_vertices
    rng = np.random.default_rng((settings.seed, 3, v))
    queries = _queries(r, world, settings.fig5_queries, rng, both_cameras=False)
    images = [mapper.features_of(i).descriptors.astype(np.float32) for i in range(v)]
    nb = max(2, min(20, settings.baseline_budget // v))
    ratio2 = mapper.vision.ratio**2
    tree = {"algorithm": FLANN_KDTREE, "trees": 4}
    check = {"checks": 32}
    trees = [cv2.flann_Index(im, tree) for im in images]  # "computed in advance" (not timed)

    def best_image(desc: np.ndarray, trees: list[Any]) -> int:
        scores = []
        for tr in trees:
            _, d2 = tr.knnSearch(desc, 2, params=check)
            scores.append(int(np.count_nonzero(d2[:, 0] < ratio2 * d2[:, 1])))
        return int(np.argmax(scores))

    # interleaved, so that a changing machine load hits the three methods alike
    majority = rebuild = pre = 0.0
    for i, (q, _) in enumerate(queries):
        t = time.perf_counter()
        ev = mapper.localizer.evidence(q, v)
        _ = int(ev.order[0]) if len(ev.order) else None
        majority += time.perf_counter() - t
        if i < nb:
            desc = q.features.descriptors.astype(np.float32)
            t = time.perf_counter()
            best_image(desc, [cv2.flann_Index(im, tree) for im in images])
            rebuild += time.perf_counter() - t
            t = time.perf_counter()
            best_image(desc, trees)
            pre += time.perf_counter() - t
    rebuild *= len(queries) / nb
    pre *= len(queries) / nb
    row = {"vertices": v, "features": mapper.n_features, "majority_ms": _ms(majority),
           "image_rebuild_ms": _ms(rebuild), "image_precomputed_ms": _ms(pre)}
    progress(f"fig5: {row} (baselines timed on {nb} queries, scaled to {len(queries)}); "
             f"speed-up vs precomputed {pre / majority:.0f}x")
    return row


def _ms(seconds: float) -> float:
    return round(float(seconds) * 1e3, 3)


def plot(doc: dict[str, Any], path: str) -> None:
    """Fig. 5 and the scaling curves (matplotlib, the ``plot`` extra)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    fig, (a, b, c) = plt.subplots(1, 3, figsize=(16, 4.8))
    f5 = doc["fig5"]
    xs = [p["vertices"] for p in f5]
    for key, label in (("majority_ms", "majority voting (DB)"), ("image_rebuild_ms", "image-image, kd-trees rebuilt"),
                       ("image_precomputed_ms", "image-image, kd-trees precomputed")):
        a.plot(xs, [p[key] / 1e3 for p in f5], "o-", label=label)
    a.set(yscale="log", xlabel="vertices", ylabel="seconds for 500 localizations", title="Fig. 5")
    a.legend()
    for kind in sorted({s["index"] for s in doc["scaling"]}):
        rows = [s for s in doc["scaling"] if s["index"] == kind]
        b.plot([s["features"] for s in rows], [s["p50_ms"] for s in rows], "o-", label=f"{kind} p50")
        b.plot([s["features"] for s in rows], [s["p95_ms"] for s in rows], "x--", label=f"{kind} p95")
    b.set(xscale="log", yscale="log", xlabel="DB features", ylabel="ms (excl. SIFT)", title="localization latency")
    b.legend()
    for rule in sorted({r["rule"] for r in doc["rules"]}):
        rows = [r for r in doc["rules"] if r["rule"] == rule]
        fx = [r["features"] for r in rows]
        c.plot(fx, [r["passing_share"] for r in rows], "o-", label=f"{rule}: features pass")
        c.plot(fx, [r["verified_share"] for r in rows], "s--", label=f"{rule}: frames verified")
        c.plot(fx, [r["sparse_verified_share"] for r in rows], "d:", label=f"{rule}: low-texture frames verified")
    c.set(xscale="log", ylim=(0, 1.05), xlabel="DB features", title="DB rule")
    c.legend()
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)

