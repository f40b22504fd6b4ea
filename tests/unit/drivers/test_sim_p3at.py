"""The simulated P3-AT as an ARCOS state machine, driven by raw client bytes (as ARIA sends them)."""

from __future__ import annotations

import math

import pytest

from onboard.drivers import arcos
from onboard.drivers.arcos import Cmd
from onboard.drivers.sim import SimP3AT


def h(text: str) -> bytes:
    return bytes.fromhex(text)


def packets(sim: SimP3AT) -> list[bytes]:
    return arcos.PacketDecoder().feed(sim.read_output())


def run(sim: SimP3AT, seconds: float) -> None:
    """Advance in 0.1-s steps with a PULSE each (the 2-s watchdog stays quiet)."""
    for _ in range(round(seconds / 0.1)):
        sim.advance(0.1)
        sim.feed(arcos.command(Cmd.PULSE))


def opened(**kwargs: object) -> SimP3AT:
    """A simulator after the ARIA handshake (raw bytes from the protocol notes), motors enabled."""
    sim = SimP3AT(**kwargs)  # type: ignore[arg-type]
    for wire in ("FA FB 03 00 00 00", "FA FB 03 01 00 01", "FA FB 03 02 00 02", "FA FB 06 01 3B 01 00 02 3B",
                 "FA FB 06 04 3B 01 00 05 3B"):
        sim.feed(h(wire))
    sim.read_output()
    return sim


def test_aria_handshake_bytes() -> None:
    sim = SimP3AT(name="MockP3AT")
    sim.feed(b"WMS2\r")  # ARIA's radio-modem wake string on serial
    sim.feed(h("FA FB 03 00 00 00"))
    assert sim.read_output() == h("FA FB 03 00 00 00")
    sim.feed(h("FA FB 03 01 00 01"))
    assert sim.read_output() == h("FA FB 03 01 00 01")
    sim.feed(h("FA FB 03 02 00 02"))
    (reply,) = packets(sim)
    assert arcos.decode_sync2(reply) == ("MockP3AT", "Pioneer", "p3at")
    sim.advance(0.5)
    assert sim.read_output() == b""  # no SIPs before OPEN
    sim.feed(h("FA FB 06 01 3B 01 00 02 3B"))  # OPEN 1 as ARIA sends it
    sim.advance(0.5)
    sips = packets(sim)
    assert len(sips) == 5 and all(p[0] == arcos.SIP_STOPPED for p in sips)


def test_p2os_open_without_argument_and_seto_type_byte_only() -> None:
    sim = SimP3AT()
    for wire in ("FA FB 03 00 00 00", "FA FB 03 01 00 01", "FA FB 03 02 00 02", "FA FB 03 01 00 01",
                 "FA FB 04 07 3B 07 3B"):
        sim.feed(h(wire))
    assert sim.state == "open" and sim.command_counts[Cmd.SETO] == 1


def test_config_reply_has_nonzero_velocity_tops() -> None:
    sim = opened(subclass="p3at-sh")
    sim.feed(arcos.command(Cmd.CONFIG, 1))
    (payload,) = packets(sim)
    config = arcos.decode_config(payload)
    assert config["subtype"] == "p3at-sh" and config["trans_vel_top"] == 1200 and config["watchdog_ms"] == 2000


def test_vel_rvel_with_acceleration_and_units() -> None:
    sim = opened(subclass="p3at")
    sim.feed(arcos.command(Cmd.VEL, 200))
    run(sim, 3.0)
    sips = [arcos.decode_sip(p) for p in packets(sim)]
    assert len(sips) == 30 and sips[-1].moving
    # 300 mm/s^2 default: 2/3 s of ramp, then 200 mm/s: 600 - 66.7 mm in 3 s
    travelled = 200 * 3.0 - 200 * (200 / 300) / 2
    assert sim.true_pose.x * 1000 == pytest.approx(travelled, abs=1.0)
    assert sips[-1].x == round(sim.odometry.x / 0.465)  # "p3at" counts 0.465-mm units
    assert sips[-1].x == pytest.approx(travelled / 0.465, abs=3)
    assert sips[-1].left_vel == sips[-1].right_vel == 200
    sim.feed(arcos.command(Cmd.VEL, 0) + arcos.command(Cmd.RVEL, 30))
    run(sim, 2.0)
    sip = arcos.decode_sip(packets(sim)[-1])
    assert sip.rot_vel == 300 and sip.right_vel > 0 > sip.left_vel
    assert sim.true_pose.theta == pytest.approx(math.radians(30 * 2.0 - 30 * 0.3 / 2), abs=1e-3)
    assert sip.th == round(sim.odometry.theta / 0.001534) % 4096


def test_motors_need_enable_and_estop_disables_them() -> None:
    sim = SimP3AT()
    for wire in ("FA FB 03 00 00 00", "FA FB 03 01 00 01", "FA FB 03 02 00 02", "FA FB 06 01 3B 01 00 02 3B"):
        sim.feed(h(wire))
    sim.feed(arcos.command(Cmd.VEL, 200))
    sim.advance(1.0)
    assert sim.true_pose.x == 0.0
    sim.feed(arcos.command(Cmd.ENABLE, 1) + arcos.command(Cmd.VEL, 200))
    sim.advance(1.0)
    assert sim.true_pose.x > 0.1
    sim.set_estop(True)
    sim.read_output()
    sim.advance(0.2)
    sip = arcos.decode_sip(packets(sim)[-1])
    assert sip.estop and not sip.motors_enabled and sim.wheel_speeds == (0.0, 0.0)


def test_watchdog_stops_after_two_seconds_without_commands() -> None:
    sim = opened()
    sim.feed(arcos.command(Cmd.VEL, 100))
    for _ in range(30):  # PULSE every 0.1 s keeps it going
        sim.advance(0.1)
        sim.feed(arcos.command(Cmd.PULSE))
    assert sim.v == 100 and sim.watchdog_stops == 0
    sim.advance(2.5)
    assert sim.target_v == 0 and sim.v == 0 and sim.watchdog_stops == 1


def test_vel2_left_high_byte() -> None:
    sim = opened()
    sim.feed(arcos.encode_vel2(left_mm_s=-100, right_mm_s=100))
    assert sim.target_v == 0 and sim.target_w == pytest.approx(math.degrees(100 * 0.0034))


def test_a_second_client_on_an_open_robot_hears_sips_and_close_resets() -> None:
    sim = opened()
    sim.feed(h("FA FB 03 00 00 00"))  # a new client's SYNC0 is a PULSE to an open robot
    sim.advance(0.1)
    (sip,) = packets(sim)
    assert sip[0] in arcos.SIP_TYPES
    sim.feed(arcos.command(Cmd.CLOSE, 1) + h("FA FB 03 00 00 00"))
    assert sim.read_output() == h("FA FB 03 00 00 00")
    assert not sim.motors_enabled


def test_bumpers_and_stall_in_sips() -> None:
    sim = opened()
    sim.set_bump(left=True)
    sim.set_wheel_stall(right=True)
    sim.advance(0.1)
    sip = arcos.decode_sip(packets(sim)[-1])
    assert sip.front_bumpers == 0x01 and sip.right_stall and not sip.left_stall


def test_bad_checksums_are_dropped() -> None:
    sim = opened()
    vel = arcos.command(Cmd.VEL, 300)
    sim.feed(vel[:-1] + b"\x00" + b"\x00\xfa\x17garbage")
    assert sim.target_v == 0 and sim.corrupt_packets >= 1
    sim.feed(vel)
    assert sim.target_v == 300
