"""Unicycle + pan model (paper III-A): exact integration, saturation, camera pose on the robot."""

from __future__ import annotations

import math

import pytest

from onboard.config import config_from_dict
from onboard.control.unicycle import (
    STOP,
    Command,
    UnicycleParams,
    UnicycleState,
    camera_pose,
    integrate,
    ramp,
    saturate,
    state_for_camera,
    wrap_angle,
)

P = UnicycleParams()


def test_straight_line_follows_the_heading() -> None:
    s = integrate(UnicycleState(1.0, 2.0, math.radians(30), 0.1), Command(0.2, 0.0, 0.0), 2.0, P)
    assert s.x == pytest.approx(1.0 + 0.4 * math.cos(math.radians(30)))
    assert s.y == pytest.approx(2.0 + 0.4 * math.sin(math.radians(30)))
    assert (s.theta, s.phi) == (pytest.approx(math.radians(30)), pytest.approx(0.1))


def test_arc_is_exact_a_full_turn_closes_the_circle() -> None:
    s = UnicycleState()
    w, v, n = 0.5, 0.25, 100
    dt = 2 * math.pi / w / n
    far = 0.0
    for _ in range(n):
        s = integrate(s, Command(v, w, 0.0), dt, P)
        far = max(far, math.hypot(s.x, s.y))
    assert (s.x, s.y) == (pytest.approx(0.0, abs=1e-9), pytest.approx(0.0, abs=1e-9))
    assert far == pytest.approx(2 * v / w, rel=1e-3)  # the diameter
    assert wrap_angle(s.theta) == pytest.approx(0.0, abs=1e-9)


def test_turning_in_place_does_not_move_the_centre_but_moves_an_offset_camera() -> None:
    p = UnicycleParams(offset_x_m=0.08)
    s = integrate(UnicycleState(0.0, 0.0, 0.0, 0.0), Command(0.0, 1.0, 0.0), math.pi / 2, p)
    assert (s.x, s.y, s.theta) == (pytest.approx(0.0), pytest.approx(0.0), pytest.approx(math.pi / 2))
    cam = camera_pose(s, p)
    assert (cam.x, cam.y) == (pytest.approx(0.0, abs=1e-12), pytest.approx(0.08))
    assert cam.yaw == pytest.approx(math.pi / 2)


def test_saturate_clips_every_input_to_the_configured_limits() -> None:
    cfg = config_from_dict({"robot": {"max_speed_m_s": 0.2, "max_turn_rate_rad_s": 0.5},
                            "pan": {"min_deg": -45, "max_deg": 60, "speed_deg_s": 90}})
    p = UnicycleParams.from_config(cfg)
    c = saturate(Command(5.0, -3.0, 9.0), p, 0.0, 0.1)
    assert (c.u1, c.u2, c.u3) == (pytest.approx(0.2), pytest.approx(-0.5), pytest.approx(math.radians(90)))
    # near the pan's end stop u3 may only reach it, not pass it; away from it, anything
    near = saturate(Command(0.0, 0.0, 9.0), p, math.radians(59.0), 0.1)
    assert near.u3 == pytest.approx(math.radians(1.0) / 0.1)
    assert saturate(Command(0.0, 0.0, -9.0), p, math.radians(60.0), 0.1).u3 == pytest.approx(-math.radians(90))
    assert saturate(Command(0.0, 0.0, 1.0), p, math.radians(61.0), 0.1).u3 == 0.0


def test_integrate_holds_phi_in_the_pan_range() -> None:
    s = integrate(UnicycleState(phi=1.5), Command(0.0, 0.0, 2.0), 1.0, P)
    assert s.phi == pytest.approx(P.pan_max_rad)


def test_ramp_moves_towards_the_command_at_the_acceleration_limits() -> None:
    c = ramp(STOP, Command(0.3, 1.0, 0.7), P, 0.1)
    assert (c.u1, c.u2, c.u3) == (pytest.approx(0.05), pytest.approx(0.2), pytest.approx(0.7))
    assert ramp(c, Command(0.06, 0.1, 0.0), P, 0.1) == Command(0.06, 0.1, 0.0)


@pytest.mark.parametrize("offset", [(0.0, 0.0), (0.08, 0.0), (0.05, -0.03)])
def test_state_for_camera_inverts_camera_pose(offset: tuple[float, float]) -> None:
    p = UnicycleParams(offset_x_m=offset[0], offset_y_m=offset[1], height_m=0.4, tilt_rad=0.1)
    s = state_for_camera(1.5, -0.5, 2.0, 0.3, p)
    cam = camera_pose(s, p)
    assert (cam.x, cam.y, cam.yaw, s.phi) == (pytest.approx(1.5), pytest.approx(-0.5), pytest.approx(2.0),
                                              pytest.approx(0.3))
    assert (cam.height_m, cam.tilt_rad) == (0.4, 0.1)


def test_params_from_config_convert_degrees_and_read_the_mount() -> None:
    cfg = config_from_dict({"pan": {"min_deg": -80, "max_deg": 70, "speed_deg_s": 100},
                            "camera": {"mount": {"offset_x_m": 0.08, "tilt_deg": 10, "height_m": 0.5}}})
    p = UnicycleParams.from_config(cfg)
    assert (p.pan_min_rad, p.pan_max_rad) == (pytest.approx(math.radians(-80)), pytest.approx(math.radians(70)))
    assert p.pan_speed_rad_s == pytest.approx(math.radians(100))
    assert (p.offset_x_m, p.height_m, p.tilt_rad) == (0.08, 0.5, pytest.approx(math.radians(10)))
    assert p.has_offset and not UnicycleParams().has_offset
