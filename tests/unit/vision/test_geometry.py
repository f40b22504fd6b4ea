"""Two-view geometry on synthetic scenes with known K, R, T (paper III-B, IV-B.1)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from onboard.vision.camera import CameraModel, rot_y
from onboard.vision.geometry import (
    RansacParams,
    epipole_point,
    epipoles,
    estimate_essential,
    estimate_fundamental,
    fundamental_from_essential,
    symmetric_epipolar_distance,
)
from tests.synthetic import make_scene, to_camera

CAM_A = CameraModel(300, 300, 160, 120, tilt_rad=math.radians(30))
CAM_B = CameraModel(250, 260, 150, 110, tilt_rad=math.radians(5))


def _epipole_errors(seed: int) -> tuple[float, float, object]:
    sc = make_scene(seed, CAM_A, CAM_B, n=800, noise_px=0.5, outliers=0.3, C_b=(0.3, 0.1, 2.0))
    tv = estimate_essential(CAM_A.to_canonical(sc.pix_a), CAM_B.to_canonical(sc.pix_b), RansacParams(),
                            CAM_A.fx, CAM_B.fx)
    ea, eb = epipole_point(tv.e_a), epipole_point(tv.e_b)
    assert ea is not None and eb is not None
    err_a = float(np.linalg.norm(CAM_A.level_pixels(np.array([ea]) - sc.true_epipole_a_canonical())))
    err_b = float(np.linalg.norm(CAM_B.level_pixels(np.array([eb]) - sc.true_epipole_b_canonical())))
    return err_a, err_b, (tv, sc)


def test_epipoles_within_half_a_pixel_at_half_pixel_noise_and_30_percent_outliers() -> None:
    """Median over 20 seeded scenes <= 0.5 px (measured 0.29 / 0.36 px), none above 1.5 px.

    Both cameras differ in intrinsics and tilt (30 vs 5 degrees); errors are in the level pixels
    the controller uses. A maximum-likelihood fit started at the true pose gives errors of the
    same size, so the bound is set by the data, not by the estimator.
    """
    errors = np.array([_epipole_errors(seed)[:2] for seed in range(20)])
    assert np.median(errors[:, 0]) <= 0.5 and np.median(errors[:, 1]) <= 0.5
    assert errors.max() <= 1.5


def test_inliers_reject_the_outliers_and_keep_the_true_matches() -> None:
    _, _, (tv, sc) = _epipole_errors(0)
    mask = tv.inlier_mask
    assert tv.ok
    assert mask[: sc.n_outliers].mean() < 0.03  # outliers are uniform: a few land on their epipolar line
    assert mask[sc.n_outliers:].mean() > 0.9


def test_baseline_direction_tells_front_from_back() -> None:
    for centre in [(0.2, 0.0, 1.5), (0.2, 0.0, -1.5)]:
        sc = make_scene(5, CAM_B, CAM_B, n=300, noise_px=0.3, outliers=0.1, C_b=centre, yaw_b_deg=3.0)
        tv = estimate_essential(CAM_B.to_canonical(sc.pix_a), CAM_B.to_canonical(sc.pix_b), RansacParams(),
                                CAM_B.fx)
        assert tv.ok
        truth = np.asarray(centre) / np.linalg.norm(centre)
        assert float(tv.baseline_in_a @ truth) > 0.99


def test_pixel_F_from_E_satisfies_the_epipolar_constraint() -> None:
    sc = make_scene(1, CAM_A, CAM_B, n=300, noise_px=0.0, outliers=0.0)
    tv = estimate_essential(CAM_A.to_canonical(sc.pix_a), CAM_B.to_canonical(sc.pix_b), RansacParams(),
                            CAM_A.fx, CAM_B.fx)
    F = fundamental_from_essential(tv.matrix, CAM_A.canonical_matrix(), CAM_B.canonical_matrix())
    assert np.sqrt(symmetric_epipolar_distance(F, sc.pix_a, sc.pix_b)).max() < 1e-3
    ea, eb = epipoles(F)
    np.testing.assert_allclose(F @ ea, 0.0, atol=1e-9)
    np.testing.assert_allclose(eb @ F, 0.0, atol=1e-9)


def test_uncalibrated_F_epipoles() -> None:
    cam = CameraModel(300, 300, 160, 120)
    sc = make_scene(2, cam, cam, n=400, noise_px=0.5, outliers=0.3, C_b=(0.3, 0.1, 2.0))
    tv = estimate_fundamental(sc.pix_a, sc.pix_b, RansacParams(method="magsac"))
    assert tv.ok
    ea = epipole_point(tv.e_a)
    truth = cam.K @ np.array([*sc.true_epipole_a_canonical(), 1.0])
    assert ea is not None and np.linalg.norm(np.array(ea) - truth[:2]) < 5.0


def test_too_few_matches_is_reported() -> None:
    tv = estimate_essential(np.zeros((7, 2)), np.zeros((7, 2)), RansacParams(), 300.0)
    assert tv.status == "too_few_matches" and tv.matrix is None
    assert estimate_fundamental(np.zeros((3, 2)), np.zeros((3, 2)), RansacParams()).status == "too_few_matches"


def test_pure_rotation_is_no_baseline() -> None:
    rng = np.random.default_rng(7)
    cam = CameraModel(300, 300, 160, 120)
    P = rng.uniform([-3, -1, 3], [3, 1, 9], (300, 3))
    pa, oka = cam.project_camera_points(P)
    pb, okb = cam.project_camera_points(to_camera(P, np.zeros(3), rot_y(math.radians(6)), cam))
    ok = oka & okb
    pa = pa[ok] + rng.normal(0, 0.3, (ok.sum(), 2))
    pb = pb[ok] + rng.normal(0, 0.3, (ok.sum(), 2))
    tv = estimate_essential(cam.to_canonical(pa), cam.to_canonical(pb), RansacParams(), cam.fx)
    assert tv.status == "no_baseline"


def test_planar_scene_is_reported_for_uncalibrated_F() -> None:
    rng = np.random.default_rng(8)
    cam = CameraModel(300, 300, 160, 120)
    P = np.column_stack((rng.uniform(-2, 2, 300), rng.uniform(-1, 1, 300), np.full(300, 5.0)))  # a wall
    pa, oka = cam.project_camera_points(P)
    pb, okb = cam.project_camera_points(to_camera(P, np.array([0.5, 0.0, 1.0]), rot_y(0.1), cam))
    ok = oka & okb
    tv = estimate_fundamental(pa[ok], pb[ok], RansacParams())
    assert tv.status == "planar"
    # the calibrated 5-point solver is not degenerate on a plane
    tv_e = estimate_essential(cam.to_canonical(pa[ok]), cam.to_canonical(pb[ok]), RansacParams(), cam.fx)
    assert tv_e.ok


def test_epipole_at_infinity() -> None:
    assert epipole_point(np.array([1.0, 0.0, 0.0])) is None
    assert epipole_point(np.array([1.0, 2.0, 1.0])) == (1.0, 2.0)


@pytest.mark.parametrize("garbage", [np.full((20, 2), np.nan), np.zeros((20, 2))])
def test_garbage_input_never_raises(garbage: np.ndarray) -> None:
    tv = estimate_essential(garbage, garbage, RansacParams(), 300.0)
    assert not tv.ok
