"""Camera model and the paper's tilt correction (III-C, eqs. 2-5)."""

from __future__ import annotations

import math

import numpy as np
import pytest

from onboard.vision.camera import CameraModel, tilt_rotation
from tests.synthetic import to_camera


def _points(rng: np.random.Generator, n: int = 200) -> np.ndarray:
    """Random points in front of a level camera at the origin (its level frame)."""
    return rng.uniform([-2.0, -1.0, 2.0], [2.0, 1.0, 8.0], (n, 3))


@pytest.mark.parametrize("tilt_deg", [-20.0, 0.0, 12.5, 30.0])
def test_tilt_correction_equals_reprojection_into_untilted_camera(tilt_deg: float) -> None:
    rng = np.random.default_rng(1)
    tilted = CameraModel(300, 310, 160, 120, tilt_rad=math.radians(tilt_deg))
    level = CameraModel(300, 310, 160, 120)
    P = _points(rng)
    pix_tilted, ok = tilted.project_camera_points(to_camera(P, np.zeros(3), np.eye(3), tilted))
    pix_level, _ = level.project_camera_points(P)
    # canonical coordinates of the tilted view, drawn with the level camera's K, are what the
    # level camera sees (paper eq. 5: p'_pix = Ks Kf p_rot)
    corrected = level.to_pixels(tilted.to_canonical(pix_tilted[ok]))
    np.testing.assert_allclose(corrected, pix_level[ok], atol=1e-6)


def test_positive_tilt_looks_down() -> None:
    # the optical axis of a camera tilted down by psi points below the horizon (+y is down)
    axis = tilt_rotation(math.radians(20)) @ np.array([0.0, 0.0, 1.0])
    assert axis[1] == pytest.approx(math.sin(math.radians(20)))
    assert axis[2] == pytest.approx(math.cos(math.radians(20)))
    # so the image centre of the tilted camera is below the horizon in canonical coordinates
    cam = CameraModel(300, 300, 160, 120, tilt_rad=math.radians(20))
    assert cam.to_canonical(np.array([[160.0, 120.0]]))[0, 1] == pytest.approx(math.tan(math.radians(20)))


def test_heterogeneous_intrinsics_share_canonical_coordinates() -> None:
    """Two robots with different K and tilt see the same point at the same canonical coords."""
    rng = np.random.default_rng(2)
    create = CameraModel(340, 340, 158, 121, tilt_rad=math.radians(5))
    p3at = CameraModel(260, 262, 165, 118, width=320, height=240, tilt_rad=math.radians(-10),
                       distortion=(-0.12, 0.03, 0.0, 0.0, 0.0))
    P = _points(rng)
    pa, oka = create.project_camera_points(to_camera(P, np.zeros(3), np.eye(3), create))
    pb, okb = p3at.project_camera_points(to_camera(P, np.zeros(3), np.eye(3), p3at))
    ok = oka & okb
    assert ok.sum() > 50
    np.testing.assert_allclose(create.to_canonical(pa[ok]), p3at.to_canonical(pb[ok]), atol=1e-6)


def test_canonical_round_trip_with_distortion() -> None:
    cam = CameraModel(280, 285, 161, 119, tilt_rad=math.radians(25), distortion=(-0.2, 0.05, 0.001, -0.001, 0.0))
    rng = np.random.default_rng(3)
    pix = rng.uniform([20, 20], [300, 220], (100, 2))
    np.testing.assert_allclose(cam.from_canonical(cam.to_canonical(pix)), pix, atol=1e-3)


def test_camera_height_does_not_move_horizontal_coordinates() -> None:
    """A level camera raised by h sees the same u for every point (why height needs no correction)."""
    rng = np.random.default_rng(4)
    cam = CameraModel(300, 300, 160, 120)
    P = _points(rng)
    low, _ = cam.project_camera_points(P)
    high, _ = cam.project_camera_points(P - np.array([0.0, -0.4, 0.0]))  # camera 0.4 m higher (y is down)
    np.testing.assert_allclose(low[:, 0], high[:, 0], atol=1e-9)
    assert np.abs(low[:, 1] - high[:, 1]).min() > 1.0


def test_rays_behind_the_level_camera_are_nan() -> None:
    cam = CameraModel(300, 300, 160, 120, tilt_rad=math.radians(60))
    # a ray 89 degrees below the tilted axis points backwards once levelled
    out = cam.tilted_to_canonical(np.array([[0.0, 60.0], [0.0, 0.0]]))
    assert np.isnan(out[0]).all() and np.isfinite(out[1]).all()


def test_intrinsics_string() -> None:
    cam = CameraModel.from_string("535.4,539.2,320.1,247.6", 640, 480)
    assert (cam.fx, cam.fy, cam.cx, cam.cy, cam.width) == (535.4, 539.2, 320.1, 247.6, 640)
    with pytest.raises(ValueError, match="FX,FY,CX,CY"):
        CameraModel.from_string("1,2,3")


@pytest.mark.parametrize("camera", [
    CameraModel(300.0, 300.0, 160.0, 120.0),
    CameraModel(255.0, 256.0, 157.5, 123.0, tilt_rad=math.radians(10.0), distortion=(-0.12, 0.04, 0.0, 0.0, 0.0)),
])
def test_angular_size_is_the_angle_a_keypoint_subtends(camera: CameraModel) -> None:
    """A small square patch 0.5 degree on a side, anywhere in view: with its image's size (the
    square root of its pixel area, as for a round keypoint) the angular size is 0.5 degree,
    distortion and tilt included."""
    rng = np.random.default_rng(4)
    angle = math.radians(0.5)
    for _ in range(20):
        az, el = rng.uniform(-0.4, 0.4), rng.uniform(-0.3, 0.3)
        d = np.array([math.sin(az) * math.cos(el), -math.sin(el), math.cos(az) * math.cos(el)])
        e1 = np.cross(d, [0.0, 1.0, 0.0])
        e1 /= np.linalg.norm(e1)
        e2 = np.cross(d, e1)
        half = math.tan(angle / 2.0)
        corners = np.array([d + half * (a * e1 + b * e2) for a, b in ((-1, -1), (1, -1), (1, 1), (-1, 1))])
        px, front = camera.project_camera_points(corners * 3.0)
        assert front.all()
        x, y = px[:, 0], px[:, 1]
        area = 0.5 * abs(float(np.dot(x, np.roll(y, 1)) - np.dot(y, np.roll(x, 1))))
        centre = camera.project_camera_points(d[None, :] * 3.0)[0]
        assert camera.angular_size(centre, np.array([math.sqrt(area)]))[0] == pytest.approx(angle, rel=0.01)
