"""Perception-step benchmark: SIFT + localization of 320x240 frames against a ~10k-feature map.

Frames are rendered from the simulated world along the corridor loop (real OpenCV SIFT on real
pixels); the map is built from every other frame through the robot's own localize-or-insert, and
the frames in between are the queries (only those between two map frames: a frame past the
map's end would time the lost robot's fallbacks, not the step). One core (cv2 and BLAS threads
limited by the caller's environment; set OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 for a strict
one-core figure).
Target (DESIGN.md section 6): >= 60 Hz for SIFT + localization.

Each stage is timed twice: wall time (``*_ms``: what a quiet machine's core gives) and this
thread's CPU time (``*_cpu_ms``, ``time.thread_time``: what the step costs whatever else runs
on the machine; on a shared machine the wall times are inflated by waiting for a core, the CPU
times much less). ``bare_sift_cpu_ms`` is OpenCV's SIFT with its default settings on the same
frames, on one thread: the floor any setting of ours starts from.

While following a route the step is SIFT and the servo's observation of the current waypoint
instead of a localization: ``waypoint_cpu_ms`` times
:func:`~onboard.navigation.percept.observe_target` of each held-out frame against the map vertex
the frame before it was placed at (ratio-test matches, E by RANSAC, the error signals), and
``follow_step_cpu_ms`` adds the frame's SIFT; ``waypoint_inliers`` is the median of its inliers.
A figure with nothing to time (no map frame was placed) is null.
"""

from __future__ import annotations

import math
import tempfile
import time
from pathlib import Path
from typing import Any

import cv2
import numpy as np

from onboard.config import Config
from onboard.control.observation import servo_params
from onboard.drivers.base import Frame
from onboard.navigation.percept import observe_target
from onboard.navigation.target import Target
from onboard.perception import View
from onboard.sim.pose import camera_pose
from onboard.sim.render import render
from onboard.sim.world import default_world
from onboard.vision.camera import CameraModel
from onboard.vision.features import FeatureExtractor
from onboard.vision.localize import Query
from onboard.vision.mapping import Mapper


def _frames(cfg: Config, n: int, seed: int) -> list[np.ndarray]:
    world = default_world(seed)
    camera = CameraModel.from_config(cfg.camera)
    route = world.loop_route(spacing=0.1)
    step = max(1, len(route) // n)
    frames = []
    for k in range(0, len(route) - 1, step):
        (x, y), (x2, y2) = route[k], route[k + 1]
        frames.append(render(world, camera, camera_pose(x, y, math.atan2(y2 - y, x2 - x), cfg.camera.mount)))
    return frames[:n]


def run(cfg: Config, *, target_features: int = 10_000, queries: int = 100, seed: int = 0) -> dict[str, Any]:
    """Build a map up to ``target_features`` and time SIFT and localization on held-out frames."""
    cv2.setNumThreads(1)
    frames = _frames(cfg, 2 * queries + 400, seed)
    camera = CameraModel.from_config(cfg.camera)
    extractor = FeatureExtractor(cfg.vision.sift)
    with tempfile.TemporaryDirectory() as tmp, Mapper.open(Path(tmp) / "bench.sqlite", cfg,
                                                           synchronous="OFF") as mapper:
        build = frames[0::2]
        t0 = time.perf_counter()
        used = 0
        placed: list[int | None] = []  # the vertex each map frame was localized at or inserted as
        for k, img in enumerate(build):
            placed.append(mapper.process(Query.from_features(extractor.extract(img), camera), f"frame {k}").vertex)
            used += 1
            if mapper.n_features >= target_features:
                break
        build_s = time.perf_counter() - t0
        held_out = frames[1:2 * used - 1:2][:queries]  # between map frames 2j and 2j + 2
        sift_ms, loc_ms, sift_cpu, loc_cpu, bare_cpu, ok = [], [], [], [], [], 0
        follow_cpu, waypoint_cpu, waypoint_inliers = [], [], []
        params = servo_params(cfg)
        bare = cv2.SIFT_create()
        for j, img in enumerate(held_out):
            c0 = time.thread_time()
            bare.detectAndCompute(img, None)
            bare_cpu.append(1000 * (time.thread_time() - c0))
            t1, c1 = time.perf_counter(), time.thread_time()
            q = Query.from_features(extractor.extract(img), camera)
            t2, c2 = time.perf_counter(), time.thread_time()
            res = mapper.localize(q)
            t3, c3 = time.perf_counter(), time.thread_time()
            sift_ms.append(1000 * (t2 - t1))
            loc_ms.append(1000 * (t3 - t2))
            sift_cpu.append(1000 * (c2 - c1))
            loc_cpu.append(1000 * (c3 - c2))
            ok += int(res.ok)
            vertex = placed[j]  # held-out frame 2j + 1 lies between map frames 2j and 2j + 2
            if vertex is not None:
                target = Target.of_vertex(mapper, vertex)
                c4 = time.thread_time()
                obs, _ = observe_target(View(Frame(img, 0.0, j), q), 0.0, 0.0, target, camera, params, cfg.vision.ratio)
                waypoint_cpu.append(1000 * (time.thread_time() - c4))
                follow_cpu.append(sift_cpu[-1] + waypoint_cpu[-1])
                waypoint_inliers.append(obs.inliers)
        step_ms = np.array(sift_ms) + np.array(loc_ms)
        step_cpu = np.array(sift_cpu) + np.array(loc_cpu)
        return {
            "map": {"vertices": mapper.n_vertices, "features": mapper.n_features, "frames_used": used,
                    "build_seconds": round(build_s, 3)},
            "queries": len(held_out),
            "localized_share": round(ok / max(1, len(held_out)), 3),
            "sift_ms": _pct(sift_ms), "localize_ms": _pct(loc_ms), "step_ms": _pct(list(step_ms)),
            "step_hz": round(1000.0 / float(np.median(step_ms)), 1),
            "sift_cpu_ms": _pct(sift_cpu), "localize_cpu_ms": _pct(loc_cpu), "step_cpu_ms": _pct(list(step_cpu)),
            "step_cpu_hz": round(1000.0 / float(np.median(step_cpu)), 1),
            "bare_sift_cpu_ms": _pct(bare_cpu),
            "waypoint_cpu_ms": _pct(waypoint_cpu), "follow_step_cpu_ms": _pct(follow_cpu),
            "waypoint_inliers": float(np.median(waypoint_inliers)) if waypoint_inliers else None,
            "target_hz": 60,
        }


def _pct(values: list[float]) -> dict[str, float] | None:
    """Median, 95th percentile and maximum (None when nothing was timed)."""
    if not values:
        return None
    a = np.asarray(values, float)
    return {"p50": round(float(np.median(a)), 2), "p95": round(float(np.percentile(a, 95)), 2),
            "max": round(float(a.max()), 2)}
