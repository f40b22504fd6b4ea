"""The servo's error signals from two views: epipoles, bearing, yaw error, signed Err_pix, err_rot."""

from __future__ import annotations

import math
from dataclasses import replace

import numpy as np
import pytest

from onboard.control.observation import observe
from onboard.control.unicycle import CameraPose
from onboard.sim.servo import level_rotation, project
from onboard.vision.camera import CameraModel
from onboard.vision.geometry import RansacParams

PARAMS = RansacParams()
ACTUAL = CameraModel(300.0, 300.0, 160.0, 120.0, tilt_rad=math.radians(5.0))
DESIRED = CameraModel(520.0, 515.0, 330.0, 236.0, 640, 480, tilt_rad=math.radians(-20.0))  # other robot


def _points(rng: np.random.Generator, n: int = 400) -> np.ndarray:
    """Points 3-9 m ahead of the world origin along +x, 0-2.5 m high."""
    return np.column_stack((rng.uniform(3.0, 9.0, n), rng.uniform(-4.0, 4.0, n), rng.uniform(0.0, 2.5, n)))


def _observe(actual: CameraPose, desired: CameraPose, phi: float, seed: int = 0, noise: float = 0.0,  # type: ignore[no-untyped-def]
             scales: bool = False, heights: bool = False):
    """``scales``: pass each point's log range ratio as its log angular-size ratio (a patch's
    angular size goes as one over its range). ``heights``: tell the cameras' heights."""
    rng = np.random.default_rng(seed)
    P = _points(rng)
    cam_a = replace(ACTUAL, tilt_rad=actual.tilt_rad, height_m=actual.height_m)
    cam_d = replace(DESIRED, tilt_rad=desired.tilt_rad, height_m=desired.height_m)
    pa, sa = project(P, actual, cam_a)
    pd, sd = project(P, desired, cam_d)
    both = sa & sd
    ranges = [np.linalg.norm(P[both] - [c.x, c.y, c.height_m], axis=1) for c in (actual, desired)]
    log_scale = np.log(ranges[0] / ranges[1]) if scales else None
    pa, pd = pa[both] + rng.normal(0, noise, (both.sum(), 2)), pd[both] + rng.normal(0, noise, (both.sum(), 2))
    return observe(cam_a.to_canonical(pa), cam_d.to_canonical(pd), cam_a, phi, 1.25, PARAMS, focal_b=cam_d.fx,
                   log_scale=log_scale, height_b=desired.height_m if heights else None)


def _truth(actual: CameraPose, desired: CameraPose) -> tuple[float, float]:
    """True e_au (px) and bearing from the camera axis, from the 3-D centres."""
    d = np.array([desired.x - actual.x, desired.y - actual.y, desired.height_m - actual.height_m])
    c = level_rotation(actual.yaw) @ d
    return ACTUAL.fx * c[0] / c[2], math.atan2(-c[0], c[2])


@pytest.mark.parametrize("dx, dy, yaw_deg", [(1.5, 0.3, 10.0), (2.0, -0.6, -12.5), (1.0, 0.9, 25.0)])
def test_epipole_bearing_and_yaw_error_match_the_geometry(dx: float, dy: float, yaw_deg: float) -> None:
    desired = CameraPose(dx, dy, 0.9, 0.0, math.radians(-20.0))
    actual = CameraPose(0.0, 0.0, 0.3, math.radians(yaw_deg), math.radians(5.0))
    phi = math.radians(20.0)
    obs = _observe(actual, desired, phi)
    e_au, bearing_cam = _truth(actual, desired)
    assert obs.status == "ok" and obs.baseline_defined
    assert obs.e_au == pytest.approx(e_au, rel=1e-3, abs=0.05)
    # bearing is measured from the robot heading: the camera axis plus phi
    assert obs.bearing == pytest.approx(bearing_cam + phi, abs=1e-4)
    # yaw error = actual yaw - desired yaw (mod pi), from e_au and e_du alone
    assert obs.yaw_error == pytest.approx(math.radians(yaw_deg), abs=1e-4)
    assert obs.e_diff == pytest.approx(obs.fx * math.tan(math.radians(yaw_deg)), rel=1e-3)
    # the raw epipoles agree with the angular form: atan(e_au/f) - atan(e_du/f) = yaw error
    assert math.atan(obs.e_au / obs.fx) - math.atan(obs.e_du / obs.fx) == pytest.approx(math.radians(yaw_deg),
                                                                                       abs=1e-4)


def test_yaw_error_stays_finite_when_both_epipoles_are_at_infinity() -> None:
    # the baseline perpendicular to both optical axes: e_au, e_du huge, their difference meaningless
    desired = CameraPose(0.0, 1.0, 0.5, 0.0, 0.0)
    actual = CameraPose(0.0, 0.0, 0.5, math.radians(3.0), 0.0)
    obs = _observe(actual, desired, 0.0)
    assert abs(obs.e_au) > 3000 and abs(obs.e_du) > 3000
    assert obs.yaw_error == pytest.approx(math.radians(3.0), abs=1e-3)
    assert obs.bearing == pytest.approx(math.radians(87.0), abs=1e-3)


@pytest.mark.parametrize("phi_deg", [0.0, 35.0, -60.0])
def test_err_pix_is_negative_with_the_goal_ahead_positive_behind(phi_deg: float) -> None:
    """Robot heading along the baseline; the camera (same yaw as desired) panned by phi."""
    phi = math.radians(phi_deg)
    yaw = math.radians(10.0)
    heading = yaw - phi
    for dist, sign in ((0.8, -1), (-0.8, 1)):  # goal ahead of the robot, or behind it
        desired = CameraPose(0.0, 0.0, 0.6, yaw, 0.0)
        actual = CameraPose(-dist * math.cos(heading), -dist * math.sin(heading), 0.3, yaw, 0.0)
        obs = _observe(actual, desired, phi)
        assert math.copysign(1.0, obs.err_pix) == sign
        assert abs(obs.err_pix) > 3.0
        assert obs.err_pix_max >= abs(obs.err_pix)


@pytest.mark.parametrize("phi_deg", [0.0, 30.0])
def test_scale_vote_says_ahead_or_behind_and_implies_the_err_pix_of_the_move(phi_deg: float) -> None:
    """The goal 1 m ahead or behind along the heading: the range ratio's vote and its Err_pix."""
    phi = math.radians(phi_deg)
    yaw = 0.1
    heading = yaw - phi
    for dist, sign in ((1.0, -1), (-1.0, 1)):
        desired = CameraPose(0.0, 0.0, 0.6, yaw, 0.0)
        actual = CameraPose(-dist * math.cos(heading), -dist * math.sin(heading), 0.3, yaw, 0.0)
        obs = _observe(actual, desired, phi, scales=True)
        assert math.copysign(1.0, obs.scale_vote) == -sign and abs(obs.scale_vote) > 0.1
        assert obs.scale_sigma < 0.1 * abs(obs.scale_vote)
        # one depth stands for a scene 3-9 m deep: the same sign and size as the disparity vote
        assert math.copysign(1.0, obs.err_scale) == sign
        assert 0.5 < obs.err_scale / obs.err_pix < 2.0
    no_scales = _observe(actual, desired, phi)
    assert math.isnan(no_scales.scale_vote) and math.isnan(no_scales.err_scale)


def test_err_pix_shrinks_to_zero_at_the_goal_despite_height_and_tilt() -> None:
    desired = CameraPose(0.0, 0.0, 0.9, 0.2, math.radians(-20.0))
    errs = []
    for dist in (1.0, 0.5, 0.2, 0.05):
        actual = CameraPose(-dist * math.cos(0.2), -dist * math.sin(0.2), 0.3, 0.2, math.radians(5.0))
        errs.append(_observe(actual, desired, 0.0).err_pix)
    assert all(e < 0 for e in errs)
    assert abs(errs[0]) > abs(errs[1]) > abs(errs[2]) > abs(errs[3])
    assert abs(errs[3]) < 1.0


def test_err_rot_is_the_yaw_for_a_pure_rotation_and_no_baseline_is_reported() -> None:
    desired = CameraPose(0.0, 0.0, 0.4, 0.0, math.radians(-20.0))
    actual = replace(desired, yaw=math.radians(-4.0), tilt_rad=math.radians(5.0))
    obs = _observe(actual, desired, 0.0)
    assert obs.status == "no_baseline" and obs.usable and not obs.baseline_defined
    assert obs.err_rot == pytest.approx(ACTUAL.fx * math.tan(math.radians(-4.0)), abs=1e-6)
    assert math.isnan(obs.e_au) and math.isnan(obs.bearing)
    assert abs(obs.err_pix) < 0.05  # E's R removes the yaw: no translational disparity left


def test_too_few_matches_give_an_unusable_observation() -> None:
    xa = np.zeros((5, 2))
    obs = observe(xa, xa, ACTUAL, 0.0, 0.0, PARAMS)
    assert obs.status == "too_few_matches" and not obs.usable and obs.matches == 5
    with pytest.raises(ValueError, match="pairs"):
        observe(np.zeros((9, 2)), np.zeros((8, 2)), ACTUAL, 0.0, 0.0, PARAMS)


def test_nan_rows_are_dropped_before_the_estimate() -> None:
    desired = CameraPose(1.5, 0.3, 0.9, 0.0, 0.0)
    actual = CameraPose(0.0, 0.0, 0.3, 0.1, 0.0)
    rng = np.random.default_rng(3)
    P = _points(rng)
    pa, sa = project(P, actual, ACTUAL)
    pd, sd = project(P, desired, ACTUAL)
    xa, xb = ACTUAL.to_canonical(pa[sa & sd]), ACTUAL.to_canonical(pd[sa & sd])
    xa[:7] = np.nan
    obs = observe(xa, xb, ACTUAL, 0.0, 0.0, PARAMS)
    assert obs.status == "ok" and obs.matches == len(xa) - 7


@pytest.mark.parametrize("phi_deg", [0.0, 80.0])  # along the optical axis, and sideways
def test_err_pix_does_not_mistake_a_leftover_yaw_for_a_translation(phi_deg: float) -> None:
    phi, yaw = math.radians(phi_deg), 0.2
    heading = yaw - phi
    desired = CameraPose(0.0, 0.0, 0.6, yaw, 0.0)
    at = CameraPose(-0.3 * math.cos(heading), -0.3 * math.sin(heading), 0.3, yaw, 0.0)
    aligned = _observe(at, desired, phi)
    turned = _observe(replace(at, yaw=yaw + math.radians(1.5)), desired, phi + math.radians(1.5))  # pan moved
    assert turned.yaw_R == pytest.approx(math.radians(1.5), abs=1e-4)
    assert turned.err_pix == pytest.approx(aligned.err_pix, rel=0.05)
    # the raw vote is off by the yaw, and the first-order slope takes it back out
    assert abs(turned.err_pix0 - aligned.err_pix0) > 1.0
    assert turned.err_pix0 - turned.yaw_R * turned.err_pix_per_yaw == pytest.approx(aligned.err_pix, rel=0.05)


def test_inlier_index_names_the_rows_the_geometry_kept() -> None:
    """``inlier_index`` (what the live view marks) holds the rows of the given matches that fit
    the two views, not the rows corrupted into wrong matches; rows dropped as NaN keep their
    place in the numbering."""
    rng = np.random.default_rng(3)
    P = _points(rng)
    actual = CameraPose(0.0, 0.0, 0.3, math.radians(8.0), math.radians(5.0))
    desired = CameraPose(1.5, 0.3, 0.9, 0.0, math.radians(-20.0))
    cam_a, cam_d = replace(ACTUAL, tilt_rad=actual.tilt_rad), replace(DESIRED, tilt_rad=desired.tilt_rad)
    pa, sa = project(P, actual, cam_a)
    pd, sd = project(P, desired, cam_d)
    xa, xd = cam_a.to_canonical(pa[sa & sd]), cam_d.to_canonical(pd[sa & sd])
    wrong = rng.choice(len(xa), 30, replace=False)
    xd[wrong] = xd[rng.permutation(wrong)]  # 30 wrong pairs
    xa[5] = np.nan  # a ray behind the camera: dropped before the estimate, row 5 stays unused
    obs = observe(xa, xd, cam_a, 0.0, 0.0, PARAMS, focal_b=cam_d.fx)
    kept = set(obs.inlier_index.tolist())
    assert obs.status == "ok" and len(kept) == obs.inliers
    assert 5 not in kept and len(kept & set(wrong.tolist())) <= 2
    right = set(range(len(xa))) - set(wrong.tolist()) - {5}
    assert len(kept & right) >= 0.9 * len(right)


@pytest.mark.parametrize("dx, dy, h_actual, h_desired, yaw_deg", [
    (0.69, 0.0, 0.30, 0.55, 0.0),  # a Create 0.69 m behind a P3-AT's goal, down the corridor
    (0.4, -0.15, 0.30, 0.55, 20.0),
    (-0.3, 0.2, 0.55, 0.30, -35.0),  # the P3-AT past the Create's goal: the goal camera is below
    (0.05, -0.08, 0.30, 0.55, 10.0),  # nearly there
])
@pytest.mark.parametrize("noise_px, tolerance_m", [(0.0, 1e-3), (0.5, 0.04)])
def test_two_known_camera_heights_give_the_goal_cameras_position_in_metres(
        dx: float, dy: float, h_actual: float, h_desired: float, yaw_deg: float, noise_px: float,
        tolerance_m: float) -> None:
    """The metric baseline: the desired camera's centre ahead of and left of the actual one, in
    the actual camera's level frame, from E's direction and the heights: exact without noise,
    within 4 cm on one frame with 0.5 px (the worst of 4 seeds here: 2.7 cm)."""
    yaw = math.radians(yaw_deg)
    actual = CameraPose(0.0, 0.0, h_actual, yaw, math.radians(5.0))
    desired = CameraPose(dx, dy, h_desired, 0.0, math.radians(-20.0))
    obs = _observe(actual, desired, 0.0, seed=3, noise=noise_px, heights=True)
    assert obs.status == "ok" and obs.metric
    ahead = dx * math.cos(yaw) + dy * math.sin(yaw)
    left = -dx * math.sin(yaw) + dy * math.cos(yaw)
    assert obs.desired_ahead_m == pytest.approx(ahead, abs=tolerance_m)
    assert obs.desired_left_m == pytest.approx(left, abs=tolerance_m)


@pytest.mark.parametrize("dx, h_desired, heights", [
    (0.5, 0.32, True),  # heights 2 cm apart: no scale to speak of
    (3.0, 0.55, True),  # 3 m away, 0.25 m higher: a nearly flat baseline, its length is noise
    (0.5, 0.55, False),  # heights not told
])
def test_no_metric_position_without_a_usable_height_difference(dx: float, h_desired: float, heights: bool) -> None:
    obs = _observe(CameraPose(0.0, 0.0, 0.30, 0.0, 0.0), CameraPose(dx, 0.1, h_desired, 0.0, 0.0), 0.0,
                   heights=heights)
    assert obs.status == "ok" and not obs.metric
    assert math.isnan(obs.desired_ahead_m) and math.isnan(obs.desired_left_m)
