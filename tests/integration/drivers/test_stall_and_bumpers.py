"""Wheel stall and the P3-AT's rear bumper, injected in the simulators and read by the real drivers.

A stall flag (P3-AT stall bits, SIP offset 12, protocol notes 2.4; Create packet 14 wheel
overcurrents, bits 3 and 4, notes 1.3) held for STALL_HAZARD_S while driving stops the wheels and
latches SafetyStop('stall'); a shorter one (hard acceleration) is only reported. A pressed
bumper keeps the driver from driving into it.
"""

from __future__ import annotations

import pytest

from onboard.drivers.base import STALL_HAZARD_S
from onboard.drivers.sim import SimCreate, SimP3AT
from onboard.errors import SafetyStop
from tests.integration.drivers.support import KINDS, Stepped, stepped, stop_commanded


def drive_for(s: Stepped, seconds: float, v: float, w: float = 0.0) -> SafetyStop | None:
    """Tick by tick: simulator, clock, pump, drive; the SafetyStop a drive raised, if any."""
    for _ in range(round(seconds / s.dt)):
        s.sim.advance(s.dt)
        s.clock.advance(s.dt)
        s.base.pump()
        try:
            s.base.drive(v, w)
        except SafetyStop as err:
            return err
    return None


@pytest.mark.parametrize("kind", KINDS)
def test_a_stall_blip_is_reported_but_does_not_stop(kind: str) -> None:
    with stepped(kind) as s:
        assert drive_for(s, 1.0, 0.2) is None
        s.sim.set_wheel_stall(left=True)
        assert drive_for(s, STALL_HAZARD_S - 0.2, 0.2) is None
        assert s.base.sensors().stall and s.base.safety is None
        s.sim.set_wheel_stall(left=False)
        assert drive_for(s, 0.5, 0.2) is None
        assert not s.base.sensors().stall and s.base.safety is None
        assert s.sim.wheel_speeds[0] > 0.1


@pytest.mark.parametrize("kind", KINDS)
def test_a_held_stall_stops_the_wheels_and_latches(kind: str) -> None:
    with stepped(kind) as s:
        assert drive_for(s, 1.0, 0.2) is None
        s.sim.set_wheel_stall(left=True)
        err = drive_for(s, 2 * STALL_HAZARD_S, 0.2)
        assert err is not None and err.cause == "stall"
        assert s.base.safety is not None and stop_commanded(s.sim)
        with pytest.raises(SafetyStop):
            s.base.drive(0.2, 0.0)
        s.base.clear_safety()  # the caller backs away; the stall timer starts again while driving
        assert drive_for(s, 0.2, -0.1) is None
        assert drive_for(s, 2 * STALL_HAZARD_S, -0.1) is not None  # still stalled: stops again
        s.sim.set_wheel_stall(left=False)
        s.base.clear_safety()
        assert drive_for(s, 1.0, -0.1) is None
        assert s.sim.wheel_speeds[0] < 0


def test_create_main_brush_overcurrent_is_not_a_wheel_stall() -> None:
    with stepped("create2") as s:
        sim = s.sim
        assert isinstance(sim, SimCreate)
        sim.set_overcurrent(main_brush=True)
        assert drive_for(s, 2 * STALL_HAZARD_S + 0.5, 0.2) is None
        assert not s.base.sensors().stall and s.base.safety is None


def test_p3at_rear_bumper_latches_and_only_forward_is_allowed() -> None:
    with stepped("p3at") as s:
        sim = s.sim
        assert isinstance(sim, SimP3AT)
        assert drive_for(s, 1.0, -0.1) is None  # backing up
        sim.set_rear_bump(left=True)  # into something behind
        err = drive_for(s, 0.5, -0.1)
        assert err is not None and err.cause == "bump"
        sensors = s.base.sensors()
        assert sensors.bump_rear and not (sensors.bump_left or sensors.bump_right)
        assert sensors.extra["rear_bumpers"] == 0x01 and sensors.extra["front_bumpers"] == 0
        assert stop_commanded(sim)
        s.base.clear_safety()
        assert drive_for(s, 0.5, -0.1) is None and sim.target_v == 0.0  # no further into it
        assert drive_for(s, 0.5, 0.0, 0.5) is None and sim.target_w > 0  # turning in place is allowed
        assert drive_for(s, 1.0, 0.1) is None and sim.target_v > 0  # away from it
        sim.set_rear_bump()
        assert drive_for(s, 0.5, -0.1) is None and sim.target_v < 0  # released: reverse again


@pytest.mark.parametrize("kind", KINDS)
def test_a_pressed_front_bumper_allows_only_backing_away(kind: str) -> None:
    with stepped(kind) as s:
        assert drive_for(s, 0.5, 0.1) is None
        s.sim.set_bump(left=True)
        err = drive_for(s, 0.5, 0.1)
        assert err is not None and err.cause == "bump"
        s.base.clear_safety()
        assert drive_for(s, 0.5, 0.1) is None and stop_commanded(s.sim)  # no further into it
        assert drive_for(s, 0.5, -0.1) is None
        assert s.sim.wheel_speeds[0] < 0
