"""Localization recall on real image sequences with ground truth (issue 12): ``onboard bench recall``.

Protocol, per sequence and degradation (:mod:`onboard.bench.recall_data`):

* **map**: the even frames (0, 2, 4, ...) go through the robot's own localize-or-insert
  (:meth:`Mapper.process`) into a fresh SQLite map, so the keyframe policy decides which become
  vertices; each vertex's camera is the ground-truth pose of the frame it was made from.
* **queries**: the odd frames are localized read-only (:meth:`Mapper.localize`).
* **correct**: the accepted vertex's camera is within ``MAX_DISTANCE_M`` (1 m) and ``MAX_ANGLE_DEG``
  (45 deg, the angle of the relative rotation) of the query's true camera: the rule the missions
  count wrong-place acceptances by.
* **precision** = correct / accepted; **recall** = correct / positives, where a query is
  *positive* when at least one map frame (vertex or not) is within the tolerance of it, so a map
  that drops a needed keyframe costs recall.
* **reference** (exhaustive image to image, the issue's): OpenCV SIFT with default settings on
  the same pixels, 2-NN 0.8 ratio test (cv2.BFMatcher), USAC_MAGSAC fundamental matrix, each
  query against every map frame; the frame with most inliers is accepted at >= ``REF_MIN_INLIERS``.
  Same positives, so ``recall_ratio`` = recall / reference recall compares like with like.
* **pairs**: frame pairs matched image to image with the robot's features and verified like a
  candidate (5-point E, the configured threshold). ``true``: same sequence, within the tolerance;
  ``far``: same sequence beyond it (often the same desk from farther: real overlap, not aliasing);
  ``false_pairs``: frames of different sequences (different buildings), the inliers a wrong place
  gets. ``vision.min_inliers`` is chosen between the false and the true counts.
"""

from __future__ import annotations

import tempfile
from collections.abc import Callable, Iterable
from dataclasses import dataclass, replace
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from onboard.bench.recall_data import DEFAULT_DEGRADATIONS, Sequence, degrade, load_sequences
from onboard.config import Config
from onboard.vision.features import FeatureExtractor, match_ratio
from onboard.vision.geometry import MIN_MATCHES, RansacParams, estimate_essential, rotation_deg
from onboard.vision.localize import Query
from onboard.vision.mapping import Mapper, map_settings
from onboard.vision.mapstore import MapStore

MAX_DISTANCE_M = 1.0
MAX_ANGLE_DEG = 45.0
#: the reference accepts its best frame at this many MAGSAC inliers (the issue's reference)
REF_MIN_INLIERS = 15
#: the reference's MAGSAC threshold, px (the map's own epipolar eps)
REF_THRESHOLD_PX = 1.5
#: default data folder: ../shared/data beside the checkout
DEFAULT_DATA = Path(__file__).resolve().parents[3] / "shared" / "data"


@dataclass(frozen=True)
class Outcome:
    """One query: was a place accepted, was it right, could it have been right."""

    accepted: bool
    correct: bool
    positive: bool


def score(outcomes: Iterable[Outcome]) -> dict[str, Any]:
    """Precision = correct / accepted (None when nothing was accepted); recall = correct / positives."""
    out = list(outcomes)
    accepted = sum(o.accepted for o in out)
    correct = sum(o.correct for o in out)
    positives = sum(o.positive for o in out)
    wrong = accepted - correct
    return {"queries": len(out), "positives": positives, "accepted": accepted, "correct": correct,
            "wrong": wrong, "precision": round(correct / accepted, 3) if accepted else None,
            "recall": round(correct / positives, 3) if positives else None}


def same_place(T_a: np.ndarray, T_b: np.ndarray) -> bool:
    """Cameras (4x4 camera-to-world) within MAX_DISTANCE_M and MAX_ANGLE_DEG of each other."""
    dist = float(np.linalg.norm(T_a[:3, 3] - T_b[:3, 3]))
    return dist <= MAX_DISTANCE_M and rotation_deg(T_a[:3, :3], T_b[:3, :3]) <= MAX_ANGLE_DEG


def features_of(seq: Sequence, cfg: Config) -> list[Query]:
    """The robot's features of every frame (configured SIFT, canonical coordinates)."""
    extractor = FeatureExtractor(cfg.vision.sift)
    return [Query.from_features(extractor.extract(f.image), seq.camera) for f in seq.frames]


def run_set(seq: Sequence, feats: list[Query], cfg: Config, pairs: bool = True) -> dict[str, Any]:
    """Map the even frames, localize the odd ones; the reference and the pair inliers on the same pixels."""
    map_idx = list(range(0, len(seq.frames), 2))
    query_idx = list(range(1, len(seq.frames), 2))
    cam = seq.camera
    poses = [f.T_world_cam for f in seq.frames]
    with tempfile.TemporaryDirectory() as tmp:
        store = MapStore.create(Path(tmp) / "recall.sqlite", robot="bench", camera=cam,
                                settings=map_settings(cfg.vision, cfg.map), synchronous="OFF")
        with Mapper(store, cam, cfg.vision, "bench", cfg.map) as mapper:
            vertex_frame: dict[int, int] = {}
            for i in map_idx:
                res = mapper.process(feats[i], seq.frames[i].name)
                if res.inserted and res.vertex is not None:
                    vertex_frame[res.vertex] = i
            graph = mapper.graph
            mapping = {"frames": len(map_idx), "vertices": mapper.n_vertices, "edges": mapper.n_edges,
                       "isolated": sum(1 for v in range(mapper.n_vertices) if not graph.neighbours(v)),
                       "features": mapper.n_features}
            outcomes, detail = [], []
            for i in query_idx:
                positive = any(same_place(poses[i], poses[j]) for j in map_idx)
                res = mapper.localize(feats[i])
                frame = vertex_frame.get(res.vertex) if res.ok and res.vertex is not None else None
                correct = frame is not None and same_place(poses[i], poses[frame])
                outcomes.append(Outcome(res.ok, correct, positive))
                detail.append({"frame": i, "status": res.status, "map_frame": frame, "correct": correct,
                               "positive": positive, "features": res.n_features, "votes": res.votes,
                               "inliers": res.inliers})
    ours, theirs = score(outcomes), score(reference(seq, map_idx, query_idx))
    ratio = (round(ours["recall"] / theirs["recall"], 3)
             if ours["recall"] is not None and theirs["recall"] else None)
    true: list[int] = []
    far: list[int] = []
    params = RansacParams.from_config(cfg.vision)
    for i in range(len(feats) if pairs else 0):
        for j in range(i + 1, len(feats)):
            n = pair_inliers(feats[i], feats[j], params, cfg.vision.ratio)
            (true if same_place(poses[i], poses[j]) else far).append(n)
    return {"set": seq.name, "resolution": f"{cam.width}x{cam.height}",
            "median_features": int(np.median([len(q) for q in feats])), "map": mapping,
            "localize": ours, "reference": theirs, "recall_ratio": ratio,
            "pairs": {"true": sorted(true), "far": sorted(far)}, "queries": detail}


def reference(seq: Sequence, map_idx: list[int], query_idx: list[int]) -> list[Outcome]:
    """The exhaustive image-to-image reference (module doc): best map frame by MAGSAC-F inliers."""
    sift = cv2.SIFT_create()
    bf = cv2.BFMatcher(cv2.NORM_L2)
    kd = [sift.detectAndCompute(f.image, None) for f in seq.frames]
    poses = [f.T_world_cam for f in seq.frames]
    out = []
    for i in query_idx:
        best, best_inliers = None, 0
        for j in map_idx:
            n = _ref_inliers(bf, kd[i], kd[j])
            if n > best_inliers:
                best, best_inliers = j, n
        accepted = best is not None and best_inliers >= REF_MIN_INLIERS
        correct = accepted and best is not None and same_place(poses[i], poses[best])
        out.append(Outcome(accepted, correct, any(same_place(poses[i], poses[j]) for j in map_idx)))
    return out


def _ref_inliers(bf: cv2.BFMatcher, a: tuple[Any, Any], b: tuple[Any, Any]) -> int:
    (ka, da), (kb, db) = a, b
    if da is None or db is None or len(da) < 2 or len(db) < 2:
        return 0
    good = [m for m, n in (p for p in bf.knnMatch(da, db, k=2) if len(p) == 2) if m.distance < 0.8 * n.distance]
    if len(good) < 8:
        return 0
    pa = np.array([ka[m.queryIdx].pt for m in good], np.float32)
    pb = np.array([kb[m.trainIdx].pt for m in good], np.float32)
    F, mask = cv2.findFundamentalMat(pa, pb, cv2.USAC_MAGSAC, REF_THRESHOLD_PX, 0.999, 2000)
    return int(mask.sum()) if F is not None and mask is not None else 0


def pair_inliers(a: Query, b: Query, params: RansacParams, ratio: float) -> int:
    """Two frames matched image to image and verified like a candidate: E's inliers, whatever their number."""
    ia, ib = match_ratio(a.features.descriptors, b.features.descriptors, ratio)
    loose = replace(params, min_inliers=MIN_MATCHES)  # the count itself is measured, not a verdict
    return estimate_essential(a.canonical[ia], b.canonical[ib], loose, a.focal, b.focal, refine=False).inliers


def run(cfg: Config, data: Path, degradations: tuple[str, ...] = DEFAULT_DEGRADATIONS, seed: int = 0,
        progress: Callable[[str], None] | None = None, pairs: bool = True) -> dict[str, Any]:
    """Every sequence under ``data`` in every degradation: one JSON-ready document.

    ``false_pairs``: every frame of one sequence against every frame of another (different
    buildings) in the same degradation: the inliers a wrong place gets, to choose min_inliers by.
    ``pairs=False`` skips these pair measurements (the slower half of the run).
    """
    sequences = load_sequences(data)
    params = RansacParams.from_config(cfg.vision)
    sets, false_pairs = [], []
    for how in degradations:
        versions = [degrade(seq, how, seed) for seq in sequences]
        feats = [features_of(v, cfg) for v in versions]
        for v, f in zip(versions, feats, strict=True):
            if progress is not None:
                progress(f"bench recall: {v.name}")
            sets.append({"degrade": how, **run_set(v, f, cfg, pairs)})
        for a in range(len(feats) if pairs else 0):
            for b in range(a + 1, len(feats)):
                false_pairs += [pair_inliers(qa, qb, params, cfg.vision.ratio) for qa in feats[a] for qb in feats[b]]
    true_min = min((min(s["pairs"]["true"]) for s in sets if s["pairs"]["true"]), default=None)
    return {"data": str(data), "seed": seed, "rule": {"max_distance_m": MAX_DISTANCE_M, "max_angle_deg": MAX_ANGLE_DEG},
            "min_inliers": cfg.vision.min_inliers, "reference_min_inliers": REF_MIN_INLIERS, "sets": sets,
            "false_pairs": {"count": len(false_pairs), "max_inliers": max(false_pairs, default=0),
                            "inliers": sorted(false_pairs)[-10:]},
            "true_pairs_min_inliers": true_min,
            "precision_min": min((s["localize"]["precision"] for s in sets
                                  if s["localize"]["precision"] is not None), default=None),
            "recall_ratio_min": min((s["recall_ratio"] for s in sets if s["recall_ratio"] is not None),
                                    default=None)}
