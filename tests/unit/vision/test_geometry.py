"""Two-view geometry on synthetic scenes with known K, R, T (paper III-B, IV-B.1)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from onboard.vision.camera import CameraModel, rot_y, tilt_rotation
from onboard.vision.geometry import (
    RansacParams,
    epipole_point,
    epipoles,
    estimate_essential,
    estimate_fundamental,
    fundamental_from_essential,
    rotation_deg,
    symmetric_epipolar_distance,
    vertical_tilt_deg,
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
    # the calibrated 5-point solver is not degenerate on a plane (two-fold ambiguous: see below)
    tv_e = estimate_essential(cam.to_canonical(pa[ok]), cam.to_canonical(pb[ok]), RansacParams(), cam.fx)
    assert tv_e.ok


def _wall_views(seed: int, cam_a: CameraModel, cam_b: CameraModel, centre: np.ndarray,
                yaw: float) -> tuple[np.ndarray, np.ndarray]:
    """Canonical matches of points on one oblique wall (the only plane in view), 0.5 px noise."""
    rng = np.random.default_rng(seed)
    normal = rot_y(math.radians(35.0)) @ np.array([0.0, 0.0, -1.0])  # a vertical wall, seen obliquely
    rays = np.column_stack((cam_a.normalize(rng.uniform([0, 0], [cam_a.width, cam_a.height], (2000, 2))),
                            np.ones(2000))) @ tilt_rotation(cam_a.tilt_rad).T
    P = rays * (-3.0 / (rays @ normal))[:, None]  # the wall: normal . P = -3 (3 m away)
    pa, oka = cam_a.project_camera_points(to_camera(P, np.zeros(3), np.eye(3), cam_a))
    pb, okb = cam_b.project_camera_points(to_camera(P, centre, rot_y(yaw), cam_b))
    ok = oka & okb
    pa, pb = pa[ok][:300], pb[ok][:300]
    pa, pb = pa + rng.normal(0.0, 0.5, pa.shape), pb + rng.normal(0.0, 0.5, pb.shape)
    return cam_a.to_canonical(pa), cam_b.to_canonical(pb)


def test_one_wall_in_view_resolved_by_the_floor_bound_motion() -> None:
    """A single plane leaves E two-fold ambiguous; robots on one floor pick the right motion.

    A level Create-like camera and a P3-AT-like one (other intrinsics, 10 degree tilt, 0.25 m
    higher) see only one wall. The wrong decomposition of the wall's homography explains every
    point too, but it tilts the vertical; with ``planar_motion_deg`` the yaw and the baseline
    direction come out right on every seed (RANSAC alone returns the wrong one, about 10 degrees off in
    yaw and tilting the vertical 7 degrees, on 5 of these 10 seeds; the right one is within 5
    degrees, the noise of a 300-point wall at 0.5 px).
    """
    cam_b = CameraModel(250, 260, 150, 110, tilt_rad=math.radians(10))
    cam_a = CameraModel(290, 290, 160, 120)
    centre, yaw = np.array([1.2, -0.25, 1.0]), math.radians(25.0)
    params = RansacParams(planar_motion_deg=5.0)
    for seed in range(10):
        xa, xb = _wall_views(seed, cam_a, cam_b, centre, yaw)
        tv = estimate_essential(xa, xb, params, cam_a.fx, cam_b.fx)
        assert tv.ok and tv.R is not None and tv.baseline_in_a is not None
        # x_b = R x_a + t: R is level-a -> level-b, the inverse of the scene's b -> a yaw
        assert abs(math.degrees(math.atan2(-tv.R[0, 2], tv.R[2, 2]) - yaw)) < 5.0, seed
        assert vertical_tilt_deg(tv.R) < 3.0
        assert float(tv.baseline_in_a @ (centre / np.linalg.norm(centre))) > 0.99, seed


def test_a_wall_seen_from_one_height_keeps_the_motion_that_lost_as_a_rival() -> None:
    """Two level cameras at one height, 10 degrees apart, see one wall: both decompositions of
    its homography are level and explain every point, and RANSAC returns either (the wrong one
    turns about 21 degrees). Whichever wins, the other is its rival, so the true turn is always
    among the motions reported; a claim on the turn can then ask all of them."""
    cam = CameraModel(290, 290, 160, 120)
    wrong_winner = 0
    for seed in range(10):
        xa, xb = _wall_views(seed, cam, cam, np.array([1.2, 0.0, 1.0]), math.radians(10.0))
        tv = estimate_essential(xa, xb, RansacParams(planar_motion_deg=5.0), cam.fx, cam.fx)
        assert tv.ok and tv.R is not None
        turns = [rotation_deg(np.eye(3), r) for r in (tv.R, *tv.rivals)]
        assert tv.rivals, seed
        assert min(abs(t - 10.0) for t in turns) < 3.0, (seed, turns)
        wrong_winner += abs(turns[0] - 10.0) >= 3.0
    assert wrong_winner > 0  # the ambiguity is real on these seeds, not only possible


@pytest.mark.parametrize("n", [30, 400])
def test_a_scene_in_depth_has_no_rival_motion(n: int) -> None:
    # points off any one plane decide the motion, down to 20 inliers
    for seed in range(5):
        sc = make_scene(seed, CAM_A, CAM_B, n=n, noise_px=0.5, outliers=0.3, C_b=(0.3, 0.1, 2.0))
        tv = estimate_essential(CAM_A.to_canonical(sc.pix_a), CAM_B.to_canonical(sc.pix_b), RansacParams(),
                                CAM_A.fx, CAM_B.fx)
        assert tv.ok and tv.rivals == (), seed


def test_epipole_at_infinity() -> None:
    assert epipole_point(np.array([1.0, 0.0, 0.0])) is None
    assert epipole_point(np.array([1.0, 2.0, 1.0])) == (1.0, 2.0)


@pytest.mark.parametrize("garbage", [np.full((20, 2), np.nan), np.zeros((20, 2))])
def test_garbage_input_never_raises(garbage: np.ndarray) -> None:
    tv = estimate_essential(garbage, garbage, RansacParams(), 300.0)
    assert not tv.ok
