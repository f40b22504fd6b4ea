"""Renderer benchmark: speed on one core, SIFT features per frame, and how distinctive places are.

* speed: frames along the corridor loop (heading along the route, the camera panning), median
  over ``frames`` renders, with and without noise + blur; plus the one-off texture build time.
* features: OpenCV SIFT (the project's settings) on ``frames`` views from random free poses.
* distinctiveness: ``views`` random reference views, each with a nearby view (0.15 m and 8
  degrees away). Ratio-test matches are counted between every reference and every nearby view;
  pairs whose visible surfaces share no 20 cm cell are *different places* (ground truth from
  :func:`onboard.sim.groundtruth.visible_cells`). A distinctive world has many matches for the same place,
  few for different places, and recognises each nearby view's own reference by match count.
  The same pairs are then verified as the map does (essential matrix by RANSAC, the default
  ``vision`` settings): *false verifications* are different-place pairs that would pass.

``world``: ``default`` or ``hard``. In a world with lamps (the hard one) the webcam is the
mission's (:func:`onboard.sim.camera_effects.run_conditions`, mapping lighting): lit radiance,
a :data:`BENCH_SMEAR_PX` sideways motion blur, auto-exposure's settled gain, read + shot noise.
"""

from __future__ import annotations

import math
import time
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from onboard.config import MountConfig
from onboard.sim.camera_effects import expose, motion_blur, run_conditions, steady_gain
from onboard.sim.groundtruth import visible_cells
from onboard.sim.pose import CameraPose, camera_pose
from onboard.sim.render import radiance, render
from onboard.sim.textures import world_atlas
from onboard.sim.world import World, make_world
from onboard.vision.camera import CameraModel
from onboard.vision.features import FeatureExtractor, Features, match_ratio
from onboard.vision.geometry import RansacParams
from onboard.vision.pairs import pair_geometry

#: robot footprint radius used for random poses, m
ROBOT_RADIUS_M = 0.2
#: a plausible webcam: slight optics blur and sensor noise (features and distinctiveness use it)
WEBCAM_NOISE, WEBCAM_BLUR = 2.0, 0.7
#: sideways motion blur of the lit worlds' webcam frames (px: a 0.3 rad/s turn at 1/40 s, fx 300)
BENCH_SMEAR_PX = 2.25


def run(frames: int = 200, views: int = 30, seed: int = 0, camera: CameraModel | None = None,
        mount: MountConfig | None = None, world_name: str = "default") -> dict[str, Any]:
    """Run the benchmark on one core; returns a JSON-ready dict.

    Default camera: 320 x 240, fx = fy = 300, no distortion, 0.3 m high, level (a Create).
    """
    cv2.setNumThreads(1)
    mount = mount or MountConfig(height_m=0.3, tilt_deg=0.0)
    camera = camera or CameraModel(300.0, 300.0, 160.0, 120.0, tilt_rad=math.radians(mount.tilt_deg),
                                   height_m=mount.height_m)
    world = make_world(world_name, seed)
    t0 = time.perf_counter()
    world_atlas(world)
    build_s = time.perf_counter() - t0
    route = _route_poses(world, mount, frames)
    rng = np.random.default_rng(seed)
    plain = _timings(lambda p: render(world, camera, p), route)
    effects = _timings(lambda p: _webcam(world, camera, p, rng), route)
    extractor = FeatureExtractor()
    counts = np.array([len(extractor.extract(_webcam(world, camera, camera_pose(*world.random_free_pose(
        rng, ROBOT_RADIUS_M), mount), rng))) for _ in range(frames)])
    return {
        "world": world.name, "seed": seed,
        "camera": {"width": camera.width, "height": camera.height, "fx": camera.fx, "fy": camera.fy,
                   "distortion": list(camera.distortion), "height_m": mount.height_m, "tilt_deg": mount.tilt_deg},
        "threads": 1, "texture_build_s": round(build_s, 3),
        "frames": frames,
        "fps": round(1000.0 / plain["p50"], 1), "fps_cpu": round(1000.0 / plain["cpu_p50"], 1), "ms": plain,
        "webcam": {"noise": WEBCAM_NOISE, "blur": WEBCAM_BLUR} if not world.lights else
                  {"lit": True, "motion_blur_px": BENCH_SMEAR_PX, "auto_exposure": True, "read_shot_noise": True},
        "fps_webcam": round(1000.0 / effects["p50"], 1), "ms_webcam": effects,
        "sift_features_per_frame": _stats(counts.astype(np.float64)) | {"min": int(counts.min())},
        "distinctiveness": distinctiveness(world, camera, mount, views, rng, extractor),
    }


def distinctiveness(world: World, camera: CameraModel, mount: MountConfig, views: int,
                    rng: np.random.Generator, extractor: FeatureExtractor) -> dict[str, Any]:
    """Ratio-test matches for the same place vs different places (see the module docstring)."""
    refs, nears, cells = [], [], []
    for _ in range(views):
        x, y, th = world.random_free_pose(rng, ROBOT_RADIUS_M + 0.2)
        a = rng.uniform(-math.pi, math.pi)
        near = (x + 0.15 * math.cos(a), y + 0.15 * math.sin(a), th + math.radians(rng.choice([-8.0, 8.0])))
        pose = camera_pose(x, y, th, mount)
        refs.append(extractor.extract(_webcam(world, camera, pose, rng)))
        nears.append(extractor.extract(_webcam(world, camera, camera_pose(*near, mount), rng)))
        cells.append(visible_cells(world, camera, pose))
    matches = np.array([[len(match_ratio(n.descriptors, r.descriptors)[0]) for r in refs] for n in nears])
    params = RansacParams()
    verified = np.array([[_inliers(n, r, camera, params) for r in refs] for n in nears])  # 0 = failed
    shared = np.array([[len(ci & cj) for cj in cells] for ci in cells])
    same = np.diag(matches).astype(np.float64)
    different = matches[(shared == 0)].astype(np.float64)
    same_v = np.diag(verified).astype(np.float64)
    different_v = verified[(shared == 0)]
    return {
        "views": views,
        "same_place_matches": _stats(same),
        "different_place_matches": _stats(different) | {"max": int(different.max()) if len(different) else 0},
        "different_pairs": len(different),
        "different_pairs_with_min_inliers_matches": int((different >= params.min_inliers).sum()),
        "top1_recognition": float(np.mean(np.argmax(matches, axis=1) == np.arange(views))),
        "same_place_verified_inliers": _stats(same_v),
        "false_verifications": int((different_v >= params.min_inliers).sum()),
        "min_inliers": params.min_inliers,
        "top1_recognition_verified": float(np.mean(np.argmax(verified, axis=1) == np.arange(views))),
    }


def _inliers(a: Features, b: Features, camera: CameraModel, params: RansacParams) -> int:
    """Inliers of the essential matrix between two views; 0 unless the estimate is ok (which
    needs ``params.min_inliers``), as when the map verifies a localization."""
    tv = pair_geometry(a, b, params, 0.8, camera, camera).two_view
    return tv.inliers if tv.ok else 0


def _webcam(world: World, camera: CameraModel, pose: CameraPose, rng: np.random.Generator) -> NDArray[np.uint8]:
    lighting, effects = run_conditions(world, navigating=False)
    if lighting is None or effects is None:
        return render(world, camera, pose, noise=WEBCAM_NOISE, blur=WEBCAM_BLUR, rng=rng)
    scene = motion_blur(radiance(world, camera, pose, lighting), camera, BENCH_SMEAR_PX, 0.0)
    return expose(scene, steady_gain(scene, effects), effects, rng)


def _route_poses(world: World, mount: MountConfig, n: int) -> list[CameraPose]:
    route = world.loop_route(spacing=0.1)
    poses = []
    for k in range(n):
        (x0, y0), (x1, y1) = route[k % (len(route) - 1)], route[k % (len(route) - 1) + 1]
        phi = math.radians(60.0) * math.sin(k / 15.0)
        poses.append(camera_pose(x0, y0, math.atan2(y1 - y0, x1 - x0), mount, phi))
    return poses


def _timings(fn: Any, poses: list[CameraPose]) -> dict[str, float]:
    """Wall-clock p50/p95 per frame, and the thread's CPU time p50 (robust when the machine is busy)."""
    fn(poses[0])  # warm the per-camera caches
    wall, cpu = [], []
    for p in poses:
        t, c = time.perf_counter(), time.thread_time()
        fn(p)
        wall.append((time.perf_counter() - t) * 1000.0)
        cpu.append((time.thread_time() - c) * 1000.0)
    a = np.array(wall)
    return {"p50": round(float(np.median(a)), 3), "p95": round(float(np.percentile(a, 95)), 3),
            "cpu_p50": round(float(np.median(cpu)), 3)}


def _stats(a: NDArray[np.float64]) -> dict[str, float]:
    if len(a) == 0:
        return {"median": math.nan, "p10": math.nan, "p90": math.nan}
    return {"median": float(np.median(a)), "p10": float(np.percentile(a, 10)), "p90": float(np.percentile(a, 90))}
