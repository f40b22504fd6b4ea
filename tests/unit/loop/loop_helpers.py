"""A tiny real MobileBase backend for the loop tests that records what it was sent."""

from __future__ import annotations

import threading
from collections.abc import Callable

from onboard.drivers.base import BaseLimits, BaseSensors, MobileBase, Pose2D

LIMITS = BaseLimits(max_speed_m_s=0.3, max_turn_rate_rad_s=1.0, max_accel_m_s2=0.5,
                    max_turn_accel_rad_s2=2.0, wheel_base_m=0.235)


class RecordingBase(MobileBase):
    """A MobileBase whose hooks record (what, thread name, wheel speeds) instead of talking to a robot."""

    where = "recording base"

    def __init__(self, clock: Callable[[], float]) -> None:
        super().__init__(LIMITS, clock=clock, threaded=False)
        self.log: list[tuple[str, str, float, float]] = []
        self.stopped = threading.Event()

    def _drive_hook(self, left_m_s: float, right_m_s: float) -> None:
        self.log.append(("drive", threading.current_thread().name, left_m_s, right_m_s))

    def _stop_hook(self) -> None:
        self.log.append(("stop", threading.current_thread().name, 0.0, 0.0))
        self.stopped.set()

    def _close_hook(self) -> None:
        self._stop_hook()
        self.log.append(("close", threading.current_thread().name, 0.0, 0.0))

    def odometry(self) -> Pose2D:
        return Pose2D()

    def sensors(self) -> BaseSensors:
        return BaseSensors(timestamp=self.clock())

    def kinds(self) -> list[str]:
        return [entry[0] for entry in self.log]
