"""Verification beats chance: RANSAC's best E over pairs that are not two views of one scene
(onboard/vision/localize.py, needed_inliers)."""

from __future__ import annotations

import math

import numpy as np

from onboard.vision.camera import CameraModel
from onboard.vision.geometry import RansacParams, estimate_essential
from onboard.vision.localize import needed_inliers
from tests.synthetic import make_scene

CAM = CameraModel(290, 290, 160, 120)
MIN_INLIERS = 15  # vision.min_inliers' default


def test_random_pairs_never_verify_however_many() -> None:
    above_min = 0
    for n in (400, 800, 1200):
        for seed in range(8):
            rng = np.random.default_rng(seed)
            pa = rng.uniform((0, 0), (CAM.width, CAM.height), (n, 2))
            pb = rng.uniform((0, 0), (CAM.width, CAM.height), (n, 2))
            tv = estimate_essential(CAM.to_canonical(pa), CAM.to_canonical(pb), RansacParams(), CAM.fx, refine=False)
            assert tv.inliers < needed_inliers(MIN_INLIERS, n), (n, seed, tv.inliers)
            above_min += tv.inliers >= MIN_INLIERS
    assert above_min >= 3  # min_inliers alone would have verified these


def test_two_views_of_one_scene_verify_among_many_outliers() -> None:
    cam_b = CameraModel(250, 260, 150, 110, tilt_rad=math.radians(5))
    sc = make_scene(3, CAM, cam_b, n=1200, noise_px=0.5, outliers=0.6)
    tv = estimate_essential(CAM.to_canonical(sc.pix_a), cam_b.to_canonical(sc.pix_b), RansacParams(), CAM.fx,
                            cam_b.fx, refine=False)
    assert tv.ok and tv.inliers >= needed_inliers(MIN_INLIERS, 1200) * 5


def test_few_pairs_need_min_inliers() -> None:
    assert needed_inliers(MIN_INLIERS, 38) == MIN_INLIERS
    assert needed_inliers(MIN_INLIERS, 532) == 35
