"""The drivers and simulators against hand-laid bytes (``shared/protocols/robot-protocols.md``).

What each driver puts on the wire is recorded and compared with literal packets; literal sensor
packets are put on the wire and the driver must report the named values; a simulator in a known
state must send a literal packet. None of the expected bytes come from the project's encoders,
so a field moved in an encoder and its decoder together still fails here.
"""

from __future__ import annotations

import math

import pytest

from onboard.drivers.base import Pose2D
from onboard.drivers.sim import SimCreate, SimP3AT
from tests.integration.drivers.wiring import wired
from tests.unit.drivers.test_arcos_wire import SIP_WIRE
from tests.unit.drivers.test_create_wire import CREATE1_FRAME, CREATE2_FRAME


class RecordingP3AT(SimP3AT):
    """The P3-AT simulator, keeping every byte the host sent."""

    def __init__(self, **kwargs: object) -> None:
        super().__init__(**kwargs)  # type: ignore[arg-type]
        self.received = bytearray()

    def feed(self, data: bytes) -> None:
        self.received += data
        super().feed(data)


class RecordingCreate(SimCreate):
    """The Create simulator, keeping every byte the host sent."""

    def __init__(self, model: str) -> None:
        super().__init__(model)
        self.received = bytearray()

    def feed(self, data: bytes) -> None:
        self.received += data
        super().feed(data)


def h(text: str) -> bytes:
    return bytes.fromhex(text)


# P3-AT: what the driver sends (sections 2.2, 2.3; checksums as in tests/unit/drivers/test_arcos_wire.py)

P3AT_CONNECT = h(
    "FA FB 03 00 00 00"             # SYNC0
    "FA FB 03 01 00 01"             # SYNC1
    "FA FB 03 02 00 02"             # SYNC2
    "FA FB 06 01 3B 01 00 02 3B"    # OPEN 1
    "FA FB 06 12 3B 01 00 13 3B"    # CONFIG 1
    "FA FB 06 06 3B 90 01 96 3C"    # SETV 400 mm/s (limits 0.4 m/s)
    "FA FB 06 05 3B F4 01 F9 3C"    # SETA +500 mm/s^2 (accel)
    "FA FB 06 05 1B F4 01 F9 1C"    # SETA -500 (decel)
    "FA FB 06 0A 3B 56 00 60 3B"    # SETRV 86 deg/s (1.5 rad/s)
    "FA FB 06 17 3B AC 00 C3 3B"    # SETRA +172 deg/s^2 (3 rad/s^2)
    "FA FB 06 17 1B AC 00 C3 1B"    # SETRA -172
    "FA FB 06 04 3B 01 00 05 3B"    # ENABLE 1
)


def test_p3at_driver_sends_the_hand_laid_connect_drive_and_close_packets() -> None:
    sim = RecordingP3AT(subclass="p3at-sh")
    with wired(sim, "p3at") as s:
        assert bytes(sim.received) == P3AT_CONNECT
        s.step(1.0, v=0.1, w=-0.1)  # past the host's acceleration ramp
        mark = len(sim.received)
        s.base.drive(0.1, -0.1)
        # VEL 100 mm/s, RVEL -6 deg/s (-0.1 rad/s = -5.7 deg/s, rounded)
        assert bytes(sim.received[mark:]) == h("FA FB 06 0B 3B 64 00 6F 3B" "FA FB 06 15 1B 06 00 1B 1B")
        s.base.stop()
        s.step(1.0)  # nothing to send for 1 s but keep-alives
        assert h("FA FB 03 00 00 00") in bytes(sim.received[mark:])  # PULSE
        mark = len(sim.received)
        s.base.close()
        assert bytes(sim.received[mark:]) == h(
            "FA FB 06 0B 3B 00 00 0B 3B"    # VEL 0
            "FA FB 06 15 3B 00 00 15 3B"    # RVEL 0
            "FA FB 06 04 3B 00 00 04 3B"    # ENABLE 0
            "FA FB 06 02 3B 01 00 03 3B")   # CLOSE 1


def test_p3at_driver_reads_named_values_from_a_hand_laid_sip() -> None:
    with wired(SimP3AT(subclass="p3at-sh"), "p3at") as s:  # p3at-sh: 1 mm per position unit
        s.step(0.3)
        s.sim.inject_garbage(SIP_WIRE)  # x 291, y 1110, th 512, L +100, R -50, left stall, bumpers, 2 sonars
        s.base.pump()
        sensors = s.base.sensors()
        assert (sensors.left_speed_m_s, sensors.right_speed_m_s) == (0.1, -0.05)
        assert sensors.battery_v == pytest.approx(12.9)
        assert sensors.mode == "enabled" and sensors.stall
        assert sensors.extra["front_bumpers"] == 0x02 and sensors.extra["rear_bumpers"] == 0x01
        assert sensors.extra["sonar_1_m"] == 0.5 and sensors.extra["sonar_9_m"] == 4.0
        odom = s.base.odometry()
        assert (odom.x, odom.y) == pytest.approx((0.291, 1.110), abs=1e-9)
        assert odom.theta == pytest.approx(512 * 2 * math.pi / 4096, abs=1e-3)  # 45 deg (AngleConvFactor 0.001534)


def test_p3at_simulator_sends_the_hand_laid_sip_for_a_known_state() -> None:
    sim = SimP3AT(subclass="p3at-sh")
    for wire in ("FA FB 03 00 00 00", "FA FB 03 01 00 01", "FA FB 03 02 00 02", "FA FB 06 01 3B 01 00 02 3B",
                 "FA FB 06 04 3B 01 00 05 3B",  # ENABLE 1
                 "FA FB 06 1C 3B 00 00 1C 3B"):  # SONAR 0: no sonar list, flags without the array bits
        sim.feed(h(wire))
    sim.read_output()
    sim.odometry = Pose2D(291.0, 1110.0, math.radians(45))  # mm, mm, rad
    sim.set_wheel_stall(left=True)
    sim.set_bump(left=True)  # front segment 1
    sim.rear_bumpers = 0x01
    sim.advance(0.1)
    assert sim.read_output() == h(
        "FA FB 22"  # 32 payload bytes + 2
        "32"        # type: stopped
        "23 01"     # XPOS 291 mm
        "56 04"     # YPOS 1110 mm
        "00 02"     # THPOS 512 (45 deg)
        "00 00"     # L VEL 0
        "00 00"     # R VEL 0
        "81"        # BATTERY 12.9 V
        "03 02"     # low: left stall + rear segment (bit1); high: front segment (bit1)
        "00 02"     # CONTROL = heading
        "01 00"     # FLAGS: motors enabled, sonar off
        "00"        # COMPASS
        "00"        # SONAR COUNT 0
        "00 00 00 00 00"  # GRIP_STATE, ANPORT, ANALOG, DIGIN, DIGOUT
        "81 00"     # BATTERYX10 129
        "00"        # CHARGESTATE
        "00 00"     # ROTVEL
        "00 00"     # FAULTFLAGS
        # 3223+0156+0400+0200+0000+0000+0081+0302+0002+0100+0000+0000+0000+0081+0000+0000 = 0x3E7F
        "3E 7F")


def test_p3at_wheel_speeds_reach_the_driver_on_the_right_sides() -> None:
    with wired(SimP3AT(subclass="p3at-sh"), "p3at") as s:
        s.step(2.0, v=0.1, w=0.3)  # turning left: the right wheel is the faster one
        sensors = s.base.sensors()
        left, right = s.sim.wheel_speeds
        assert right > left
        assert (sensors.left_speed_m_s, sensors.right_speed_m_s) == pytest.approx((left, right), abs=0.002)


# Create: what the driver sends (sections 1.2 and 1.4)

def test_create2_driver_sends_the_hand_laid_connect_drive_and_close_bytes() -> None:
    sim = RecordingCreate("create2")
    with wired(sim, "create2") as s:
        assert bytes(sim.received) == bytes([
            128,                 # Start
            150, 0,              # Pause Stream (an old client's stream)
            131,                 # Safe
            149, 4, 35, 22, 19, 20,  # Query List: mode, voltage, and distance and angle to drop
            148, 12, 7, 9, 10, 11, 12, 14, 22, 35, 41, 42, 43, 44,  # Stream of the 12 packets
        ])
        s.step(1.0, v=0.1, w=0.5)
        mark = len(sim.received)
        s.base.drive(0.1, 0.5)
        # Drive Direct, right first: 0.1 + 0.5 x 0.1175 = 0.15875 -> 159 mm/s; 0.1 - 0.05875 -> 41 mm/s
        assert bytes(sim.received[mark:]) == bytes([145, 0x00, 0x9F, 0x00, 0x29])
        mark = len(sim.received)
        s.base.close()
        assert bytes(sim.received[mark:]) == bytes([145, 0, 0, 0, 0, 150, 0, 128])  # stop, pause, Passive


def test_create2_driver_reads_named_values_from_a_hand_laid_frame() -> None:
    with wired(SimCreate("create2"), "create2") as s:
        s.step(0.2)
        s.sim.inject_garbage(CREATE2_FRAME)
        s.base.pump()
        sensors = s.base.sensors()
        assert sensors.bump_left and not sensors.bump_right and sensors.cliff and sensors.stall
        assert not sensors.wheel_drop and sensors.mode == "safe" and sensors.battery_v == 15.0
        assert (sensors.left_speed_m_s, sensors.right_speed_m_s) == (-0.1, 0.2)
        assert (sensors.extra["left_encoder"], sensors.extra["right_encoder"]) == (1000.0, -2.0)
        # encoders from 0: left +1000 ticks, right -2 ticks, 0.44456 mm a tick (section 1.5)
        mm_per_tick = math.pi * 72.0 / 508.8
        assert s.base.odometry().theta == pytest.approx((-2 - 1000) * mm_per_tick / 235.0, abs=1e-6)


def test_create1_driver_reads_named_values_from_a_hand_laid_frame() -> None:
    with wired(SimCreate("create1"), "create1") as s:
        s.step(0.2)
        before = s.base.odometry()
        s.sim.inject_garbage(CREATE1_FRAME)
        s.base.pump()
        sensors = s.base.sensors()
        assert sensors.bump_left and not sensors.bump_right and sensors.cliff and sensors.stall
        assert (sensors.left_speed_m_s, sensors.right_speed_m_s) == (-0.1, 0.2)
        assert sensors.extra["angle_packet_total_deg"] == -3.0
        odom = s.base.odometry()
        assert odom.x - before.x == pytest.approx(0.025, abs=1e-3)  # distance packet: 25 mm
        # heading from the requested wheel speeds over one 15-ms frame: (0.2 + 0.1) / 0.258 x 0.015
        assert odom.theta - before.theta == pytest.approx(0.3 / 0.258 * 0.015, abs=1e-6)


def test_create_wheel_speeds_reach_the_driver_on_the_right_sides() -> None:
    with wired(SimCreate("create2"), "create2") as s:
        s.step(1.0, v=0.1, w=0.5)
        sensors = s.base.sensors()
        left, right = s.sim.wheel_speeds
        assert right > left > 0
        assert (sensors.left_speed_m_s, sensors.right_speed_m_s) == (left, right)
