"""The camera sweep of recovery (paper V-B): pan angles visited in order, judged one by one."""

from __future__ import annotations

import math
from dataclasses import dataclass

from onboard.drivers.base import PanUnit


@dataclass
class Sweep:
    """Camera sweep for recovery (paper V-B): visit pan angles, try to see the target at each."""

    angles: list[float]
    index: int = 0
    settle_ticks: int = 0

    @classmethod
    def around(cls, pan: PanUnit, start: float, step_deg: float = 25.0) -> Sweep:
        """From ``start`` to the nearer pan limit, then across to the other one, in steps."""
        step = math.radians(step_deg)
        lo, hi = pan.min_rad, pan.max_rad
        first, second = (lo, hi) if start - lo < hi - start else (hi, lo)
        angles = [start]
        for end in (first, second):
            a = angles[-1]
            n = max(1, math.ceil(abs(end - a) / step))
            angles += [a + (end - a) * k / n for k in range(1, n + 1)]
        return cls(angles)

    @property
    def exhausted(self) -> bool:
        return self.index >= len(self.angles)

    @property
    def start(self) -> float:
        """The first angle: where the camera was when the sweep began."""
        return self.angles[0]

    def at_start(self, phi: float) -> bool:
        """Pan angle ``phi`` is within half a step of the first angle (a frame taken on the way
        to the second, or at the first and in after the sweep moved on; the sweep crosses the
        first angle again on its way across, and frames there count too)."""
        return len(self.angles) == 1 or abs(phi - self.start) < abs(self.angles[1] - self.start) / 2

    @property
    def target(self) -> float:
        return self.angles[self.index]

    def advance(self, pan: PanUnit, phi: float, tolerance: float, settle_ticks: int) -> bool:
        """One tick of the sweep at pan angle ``phi``; True when every angle was judged.

        The pan is sent to the current angle until it is within ``tolerance`` (rad); the angle
        is judged after ``settle_ticks`` more frames there (motion blur, servo settling), then
        the sweep moves on to the next one.
        """
        if abs(phi - self.target) > tolerance and self.settle_ticks == 0:
            pan.set_target(self.target)
            return False
        self.settle_ticks += 1
        if self.settle_ticks <= settle_ticks:
            return False
        self.index += 1
        self.settle_ticks = 0
        if self.exhausted:
            return True
        pan.set_target(self.target)
        return False
