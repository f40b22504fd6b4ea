"""Unicycle with a pan camera (paper III-A): state, inputs, saturation, integration, camera pose.

State ``[x, y, theta, phi]``: the robot centre (the wheel-axle midpoint, the point a
differential drive turns about) in the world plane, its heading ``theta`` (CCW from the world x
axis) and the camera pan ``phi`` relative to the heading (+ = left). Inputs
``U = [u1, u2, u3]``: forward speed, turn rate, pan rate. Kinematics (paper III-A)::

    x' = u1 cos(theta)    y' = u1 sin(theta)    theta' = u2    phi' = u3

The camera sits on the pan axis, displaced from the robot centre by ``offset = (offset_x_m,
offset_y_m)`` in the robot frame (ahead, left), at ``height_m`` above the floor, tilted down by
``tilt_rad``; its optical centre is taken to lie on the pan axis. Its yaw is ``theta + phi``.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

from onboard.config import Config


@dataclass(frozen=True)
class Command:
    """U = [u1, u2, u3]: forward speed (m/s), robot turn rate (rad/s, + = left), pan rate (rad/s)."""

    u1: float = 0.0
    u2: float = 0.0
    u3: float = 0.0

    @property
    def is_stop(self) -> bool:
        return self.u1 == 0.0 and self.u2 == 0.0 and self.u3 == 0.0


STOP = Command()


@dataclass(frozen=True)
class UnicycleState:
    """The paper's state [x, y, theta, phi] (metres, radians)."""

    x: float = 0.0
    y: float = 0.0
    theta: float = 0.0
    phi: float = 0.0


@dataclass(frozen=True)
class CameraPose:
    """Where the camera is: ground position of the pan axis, height, yaw (theta + phi), tilt."""

    x: float
    y: float
    height_m: float
    yaw: float
    tilt_rad: float


@dataclass(frozen=True)
class UnicycleParams:
    """The robot's limits and camera mount (from the ``robot``, ``pan`` and ``camera.mount`` config)."""

    max_speed_m_s: float = 0.3
    max_turn_rate_rad_s: float = 1.0
    max_accel_m_s2: float = 0.5
    max_turn_accel_rad_s2: float = 2.0
    pan_min_rad: float = -math.pi / 2
    pan_max_rad: float = math.pi / 2
    pan_speed_rad_s: float = math.radians(120.0)
    offset_x_m: float = 0.0
    offset_y_m: float = 0.0
    height_m: float = 0.3
    tilt_rad: float = 0.0

    @classmethod
    def from_config(cls, cfg: Config) -> UnicycleParams:
        r, p, m = cfg.robot, cfg.pan, cfg.camera.mount
        return cls(r.max_speed_m_s, r.max_turn_rate_rad_s, r.max_accel_m_s2, r.max_turn_accel_rad_s2,
                   math.radians(p.min_deg), math.radians(p.max_deg), math.radians(p.speed_deg_s),
                   m.offset_x_m, m.offset_y_m, m.height_m, math.radians(m.tilt_deg))

    @property
    def has_offset(self) -> bool:
        return self.offset_x_m != 0.0 or self.offset_y_m != 0.0


def clamp(value: float, lo: float, hi: float) -> float:
    return lo if value < lo else hi if value > hi else value


def saturate(cmd: Command, params: UnicycleParams, phi: float, dt: float) -> Command:
    """Clip U to the speed, turn-rate and pan-rate limits, and u3 so phi stays in the pan range over dt."""
    u1 = clamp(cmd.u1, -params.max_speed_m_s, params.max_speed_m_s)
    u2 = clamp(cmd.u2, -params.max_turn_rate_rad_s, params.max_turn_rate_rad_s)
    u3 = clamp(cmd.u3, -params.pan_speed_rad_s, params.pan_speed_rad_s)
    u3 = clamp(u3, min(0.0, (params.pan_min_rad - phi) / dt), max(0.0, (params.pan_max_rad - phi) / dt))
    return Command(u1, u2, u3)


def ramp(previous: Command, cmd: Command, params: UnicycleParams, dt: float) -> Command:
    """What the base actually does in dt: (u1, u2) move towards the command at the acceleration limits.

    The same ramp ``drivers.base.MobileBase.drive`` applies on the robot; the pan servo is
    taken to follow its rate command at once.
    """
    du1 = params.max_accel_m_s2 * dt
    du2 = params.max_turn_accel_rad_s2 * dt
    return Command(previous.u1 + clamp(cmd.u1 - previous.u1, -du1, du1),
                   previous.u2 + clamp(cmd.u2 - previous.u2, -du2, du2), cmd.u3)


def integrate(state: UnicycleState, cmd: Command, dt: float, params: UnicycleParams) -> UnicycleState:
    """Exact solution of the kinematics over dt for a constant U (an arc, or a line when u2 = 0).

    ``phi`` is held inside the pan range (the servo's end stops).
    """
    th0, w = state.theta, cmd.u2
    th1 = th0 + w * dt
    if abs(w * dt) < 1e-9:
        dx, dy = cmd.u1 * dt * math.cos(th0), cmd.u1 * dt * math.sin(th0)
    else:
        r = cmd.u1 / w
        dx, dy = r * (math.sin(th1) - math.sin(th0)), -r * (math.cos(th1) - math.cos(th0))
    phi = clamp(state.phi + cmd.u3 * dt, params.pan_min_rad, params.pan_max_rad)
    return UnicycleState(state.x + dx, state.y + dy, th1, phi)


def pan_axis_offset(theta: float, offset_x_m: float, offset_y_m: float) -> tuple[float, float]:
    """World-frame (dx, dy) from the robot centre to the pan axis, for heading ``theta``."""
    c, s = math.cos(theta), math.sin(theta)
    return c * offset_x_m - s * offset_y_m, s * offset_x_m + c * offset_y_m


def camera_pose(state: UnicycleState, params: UnicycleParams) -> CameraPose:
    """The camera's pose in the world for a robot state (pan axis offset rotated by theta)."""
    dx, dy = pan_axis_offset(state.theta, params.offset_x_m, params.offset_y_m)
    return CameraPose(state.x + dx, state.y + dy, params.height_m, state.theta + state.phi, params.tilt_rad)


def state_for_camera(x: float, y: float, yaw: float, phi: float, params: UnicycleParams) -> UnicycleState:
    """The robot state that puts the camera at ground position (x, y) with yaw ``yaw`` and pan ``phi``."""
    theta = yaw - phi
    dx, dy = pan_axis_offset(theta, params.offset_x_m, params.offset_y_m)
    return UnicycleState(x - dx, y - dy, theta, phi)


def wrap_angle(a: float) -> float:
    """Angle wrapped to (-pi, pi]."""
    w = math.fmod(a + math.pi, 2.0 * math.pi)
    if w <= 0.0:
        w += 2.0 * math.pi
    return w - math.pi
