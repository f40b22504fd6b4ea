"""Clocks for the real-time loop: the robot's monotonic clock, or a simulated one.

A clock tells the time in seconds (monotonic, arbitrary origin) and sleeps. Calling a clock object
returns the time, so a clock is also the ``clock: Callable[[], float]`` that every
:class:`onboard.drivers.base.Device` takes: drivers, the loop and the teleop sources then share one
time base.

* :class:`RealClock` is ``time.monotonic`` and ``time.sleep``.
* :class:`SimClock` only moves when told to: :meth:`SimClock.sleep` and
  :meth:`SimClock.sleep_until` advance it instead of sleeping, so a loop on a simulated clock runs
  as fast as the computer allows and is reproducible tick for tick.
"""

from __future__ import annotations

import math
import threading
import time
from typing import Protocol, runtime_checkable


@runtime_checkable
class Clock(Protocol):
    """The one clock interface: ``now``, ``sleep``, ``sleep_until``; calling it returns ``now()``."""

    #: True for a simulated clock (time moves only when advanced)
    simulated: bool

    def now(self) -> float:
        """Seconds on a monotonic time base."""
        ...

    def sleep(self, dt: float) -> None:
        """Let ``dt`` seconds pass (no-op for dt <= 0)."""
        ...

    def sleep_until(self, t: float) -> None:
        """Let time pass until ``now() >= t`` (no-op if already there)."""
        ...

    def __call__(self) -> float:
        """Same as :meth:`now`, so a clock is a ``drivers.base.Clock`` callable."""
        ...


class RealClock:
    """``time.monotonic`` and ``time.sleep``."""

    simulated = False

    def now(self) -> float:
        return time.monotonic()

    def sleep(self, dt: float) -> None:
        if dt > 0:
            time.sleep(dt)

    def sleep_until(self, t: float) -> None:
        self.sleep(t - time.monotonic())

    def __call__(self) -> float:
        return time.monotonic()

    def __repr__(self) -> str:
        return "RealClock()"


class SimClock:
    """A simulated clock that moves only by :meth:`advance`, :meth:`sleep` or :meth:`sleep_until`.

    Thread-safe: simulator threads may read it while the loop advances it. Time never goes back.
    """

    simulated = True

    def __init__(self, start: float = 0.0) -> None:
        if not math.isfinite(start):
            raise ValueError(f"SimClock start must be finite, got {start!r}")
        self._now = float(start)
        self._lock = threading.Lock()

    def now(self) -> float:
        return self._now

    def advance(self, dt: float) -> float:
        """Move the clock forward by ``dt`` >= 0 seconds; returns the new time."""
        if not dt >= 0 or not math.isfinite(dt):
            raise ValueError(f"SimClock.advance needs a finite dt >= 0, got {dt!r}")
        with self._lock:
            self._now += dt
            return self._now

    def sleep(self, dt: float) -> None:
        if dt > 0:
            self.advance(dt)

    def sleep_until(self, t: float) -> None:
        with self._lock:
            if t > self._now:
                self._now = float(t)

    def __call__(self) -> float:
        return self._now

    def __repr__(self) -> str:
        return f"SimClock(now={self._now!r})"
