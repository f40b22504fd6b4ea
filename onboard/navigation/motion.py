"""The open-loop phases of navigation, driven by odometry alone: turn in place, back off, hop to a pose."""

from __future__ import annotations

import math
from dataclasses import dataclass
from enum import Enum

from onboard.control.unicycle import Command
from onboard.drivers.base import Pose2D
from onboard.drivers.odometry import relative_pose, wrap_angle


@dataclass(frozen=True)
class Turn:
    """Turn in place by ``angle`` (rad, odometry) at ``rate`` (rad/s), from heading ``start``."""

    start: float
    angle: float
    rate: float

    def command(self, theta: float) -> Command | None:
        """The command at odometry heading ``theta``; None once the turn is complete."""
        turned = abs(math.atan2(math.sin(theta - self.start), math.cos(theta - self.start)))
        if turned >= self.angle:
            return None
        return Command(0.0, self.rate, 0.0)


@dataclass(frozen=True)
class BackOff:
    """Reverse ``distance`` (m, odometry) away from a bump at ``speed``, or give up after ``max_s``.

    ``direction`` is -1 to back away from an obstacle ahead, +1 from one behind. Distance counts
    along that direction only: the base coasting on towards the obstacle (at its deceleration
    limit, its wheels turning against it) is not backing off.
    """

    start: Pose2D
    t0: float
    direction: float
    distance: float
    speed: float
    max_s: float

    @staticmethod
    def direction_away(last_pose: Pose2D, pose: Pose2D, command: Command) -> float:
        """-1 or +1: away from what the robot drove into.

        That is against the way the base was moving (``last_pose`` to ``pose``), which after a
        reversed command is still the old way for a while (its acceleration ramp); against the
        command's when it stood.
        """
        along = relative_pose(last_pose, pose).x
        moving_forward = along > 1e-3 or (abs(along) <= 1e-3 and command.u1 >= 0.0)
        return -1.0 if moving_forward else 1.0

    def command(self, pose: Pose2D, t: float) -> Command | None:
        """The command at odometry ``pose`` and time ``t``; None once backed off (or timed out)."""
        away = self.direction * relative_pose(self.start, pose).x
        if away >= self.distance or t - self.t0 >= self.max_s:
            return None
        return Command(self.direction * self.speed, 0.0, 0.0)


class HopLeg(Enum):
    """The legs of a :class:`Hop`, in order."""

    FACE = 1  # turn in place onto the line to the goal (forwards or backwards along it)
    DRIVE = 2  # drive along the line
    TURN = 3  # turn in place to the goal's heading


@dataclass
class Hop:
    """Drive the base to the odometry pose ``goal``: turn onto the line to it, drive along it
    forwards or backwards (whichever needs the smaller turn: a waypoint's view may face the way
    the robot came), then turn to its heading. Speeds slow down in proportion near each leg's
    end, so the base's ramps do not overshoot; gives up after ``max_s`` (a wheel held, a base
    that does not turn)."""

    goal: Pose2D
    speed: float
    rate: float
    max_s: float
    leg: HopLeg = HopLeg.FACE
    #: when the first command was asked (the hop's clock starts then)
    t0: float = math.nan
    #: set when the base stands at the goal (a hop that timed out ends with it False)
    arrived: bool = False

    #: a leg ends within these of its goal (m, rad)
    TOLERANCE_M = 0.01
    TOLERANCE_RAD = math.radians(1.0)
    #: proportional gains near a leg's end (1/s), and the slowest speeds (m/s, rad/s) they may ask
    GAIN = 1.5
    MIN_SPEED_M_S = 0.02
    MIN_RATE_RAD_S = 0.05

    def command(self, pose: Pose2D, t: float) -> Command | None:
        """The command at odometry ``pose`` and time ``t``; None once at the goal (or timed out)."""
        if math.isnan(self.t0):
            self.t0 = t
        if t - self.t0 >= self.max_s:
            return None
        rel = relative_pose(pose, self.goal)
        if self.leg == HopLeg.FACE:
            if math.hypot(rel.x, rel.y) < self.TOLERANCE_M:
                self.leg = HopLeg.TURN
            else:
                bearing = math.atan2(rel.y, rel.x)
                error = wrap_angle(bearing - math.pi) if abs(bearing) > math.pi / 2 else bearing
                if abs(error) > self.TOLERANCE_RAD:
                    return Command(0.0, self._rate(error), 0.0)
                self.leg = HopLeg.DRIVE
        if self.leg == HopLeg.DRIVE:
            if abs(rel.x) > self.TOLERANCE_M:
                v = max(self.MIN_SPEED_M_S, min(self.speed, self.GAIN * abs(rel.x)))
                return Command(math.copysign(v, rel.x), 0.0, 0.0)
            self.leg = HopLeg.TURN
        if abs(rel.theta) > self.TOLERANCE_RAD:
            return Command(0.0, self._rate(rel.theta), 0.0)
        self.arrived = True
        return None

    def _rate(self, error: float) -> float:
        return math.copysign(max(self.MIN_RATE_RAD_S, min(self.rate, self.GAIN * abs(error))), error)
