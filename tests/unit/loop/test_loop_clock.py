"""Clocks: the simulated clock moves only when told, and both work as a drivers.base clock."""

from __future__ import annotations

import math

import pytest
from loop_helpers import RecordingBase

from onboard.clock import Clock, RealClock, SimClock


def test_sim_clock_moves_only_when_advanced() -> None:
    clock = SimClock(5.0)
    assert clock.now() == clock() == 5.0
    clock.sleep(0.25)
    assert clock() == 5.25
    clock.sleep_until(6.0)
    assert clock() == 6.0
    clock.sleep_until(1.0)  # never back
    clock.sleep(-1.0)
    assert clock() == 6.0
    assert clock.advance(0.5) == 6.5


@pytest.mark.parametrize("dt", [-0.1, math.nan, math.inf])
def test_sim_clock_rejects_bad_steps(dt: float) -> None:
    with pytest.raises(ValueError, match="dt"):
        SimClock().advance(dt)


def test_both_clocks_satisfy_the_interface() -> None:
    assert isinstance(SimClock(), Clock) and isinstance(RealClock(), Clock)
    assert SimClock.simulated and not RealClock.simulated
    real = RealClock()
    a = real()
    real.sleep_until(a - 1.0)  # in the past: returns at once
    assert real.now() >= a


def test_a_sim_clock_drives_the_base_acceleration_ramp() -> None:
    clock = SimClock()
    base = RecordingBase(clock)
    try:
        clock.advance(0.1)
        v, _ = base.drive(0.3, 0.0)  # max_accel 0.5 m/s^2 for 0.1 s of simulated time
        assert v == pytest.approx(0.05)
        clock.advance(0.1)
        v, _ = base.drive(0.3, 0.0)
        assert v == pytest.approx(0.10)
    finally:
        base.close()
