"""Clients we did not write drive our simulators: pycreate2 (PyPI) over a pty, and ARIA's wire
sequence (bytes captured from ARIA in the protocol notes) over TCP as ARIA reaches AMRISim, read
back with an ARIA-side parser written from the notes (aria_client), not with our own codec."""

from __future__ import annotations

import contextlib
import gc
import math
import socket
import time

import pytest

from onboard.drivers.sim import PtyServer, SimCreate, SimP3AT, TcpServer
from tests.integration.drivers import aria_client
from tests.integration.drivers.support import wait_until


def test_pycreate2_drives_the_simulated_create2(capsys: pytest.CaptureFixture[str]) -> None:
    pycreate2 = pytest.importorskip("pycreate2")  # this test alone: the ARIA one needs nothing installed
    sim = SimCreate("create2")
    with PtyServer(sim) as server:
        bot = pycreate2.Create2(server.path)
        bot.sleep_timer = 0.05  # its mode changes sleep 0.5 s each by default
        bot.start()
        bot.safe()  # also sends clearSongMemory: 4 x [140 n 1 70 0][141 n]
        assert sim.mode == 2
        bot.drive_direct(150, 100)  # right, left mm/s
        assert wait_until(lambda: sim.true_pose.theta > 0.05)  # a left turn, driven as long as it takes
        bot.drive_direct(0, 0)
        sensors = bot.get_sensors()  # Sensors 142 of group 100, 80 unframed bytes
        assert sensors.open_interface_mode == 2
        assert sensors.voltage == sim.voltage_mv
        assert (sensors.velocity_right, sensors.velocity_left) == (0, 0)
        ticks_left, ticks_right = sensors.encoder_counts_left, sensors.encoder_counts_right
        assert ticks_right > ticks_left > 0
        assert (ticks_right - ticks_left) * sim.model.mm_per_tick / 235.0 == pytest.approx(sim.true_pose.theta,
                                                                                           abs=0.02)
        sim.set_bump(right=True)
        bumps = bot.get_sensors().bumps_wheeldrops
        # pycreate2 0.8.0 swaps the bump bits (its namedtuple is filled right-first): a known bug
        assert (bumps.bump_left, bumps.bump_right) == (True, False)
        del bot  # its __del__: drive stop, LEDs off, digit LEDs, songs, Stop (173)
        gc.collect()
        assert sim.mode == 0 and sim.opcode_counts[173] == 1 and sim.opcode_counts[164] == 1
        assert sim.unknown_bytes == 0
    capsys.readouterr()  # pycreate2 prints its port banner


def _exchange(sock: socket.socket, packet: str | bytes, decoder: aria_client.Receiver,
              collect_s: float | None = None) -> list[bytes]:
    """Send a packet; return the first reply (within 1 s), or all replies within ``collect_s``."""
    sock.sendall(bytes.fromhex(packet) if isinstance(packet, str) else packet)
    deadline = time.monotonic() + (collect_s if collect_s is not None else 1.0)
    out: list[bytes] = []
    while time.monotonic() < deadline and not (out and collect_s is None):
        with contextlib.suppress(TimeoutError):
            out += decoder.feed(sock.recv(4096))
    return out


def test_aria_wire_sequence_over_tcp() -> None:
    sim = SimP3AT(name="AMRISim-like", subclass="p3at")
    with TcpServer(sim) as server, socket.create_connection(server.address, timeout=0.05) as sock:
        dec = aria_client.Receiver()
        assert _exchange(sock, b"WMS2\r" + bytes.fromhex("FA FB 03 00 00 00"), dec) == [b"\x00"]
        assert _exchange(sock, "FA FB 03 01 00 01", dec) == [b"\x01"]
        (sync2,) = _exchange(sock, "FA FB 03 02 00 02", dec)
        assert sync2[0] == 2
        (name, robot_class, subclass), _ = aria_client.c_strings(sync2[1:], 3)
        assert name == "AMRISim-like"
        assert (robot_class, subclass.lower()) == ("Pioneer", "p3at")  # ARIA picks ArRobotP3AT + p3at.p
        sock.sendall(bytes.fromhex("FA FB 06 01 3B 01 00 02 3B"))  # OPEN 1
        replies = _exchange(sock, "FA FB 06 12 3B 01 00 13 3B", dec, collect_s=0.35)  # CONFIG 1
        config = next(aria_client.config(p) for p in replies if p[0] == 0x20)
        assert isinstance(config["trans_vel_top"], int) and config["trans_vel_top"] > 0
        assert config["sip_cycle_ms"] == 100
        # as seen on the wire after CONFIG: BATTERYINFO, SETV, SETA +-, SETRV, SETRA +-, ENABLE 1
        for cmd, arg in ((62, 1), (6, 1200), (5, 300), (5, -300), (10, 300), (23, 100), (23, -100)):
            sock.sendall(aria_client.packet(cmd, arg))
        sock.sendall(bytes.fromhex("FA FB 06 04 3B 01 00 05 3B"))  # ENABLE 1
        sock.sendall(bytes.fromhex("FA FB 06 0B 3B C8 00 D3 3B"))  # VEL 200
        sips = []
        for _ in range(6):  # ARIA's state reflector: PULSE (or the motion command) every <= 500 ms
            sips += [aria_client.sip(p) for p in _exchange(sock, aria_client.packet(0), dec, collect_s=0.3)
                     if p[0] in (0x32, 0x33)]
        assert len(sips) >= 12  # a SIP every 100 ms
        assert sips[-1]["type"] == 0x33 and sips[-1]["left_vel"] == sips[-1]["right_vel"] == 200  # moving
        # in 0.465-mm units ("p3at", rounded to the nearest: up to half a unit ahead), at most one
        # SIP cycle (20 mm at 200 mm/s) behind the robot
        assert -0.465 / 2 <= sim.odometry.x - sips[-1]["x"] * 0.465 <= 20 + 15
        assert math.isclose(sim.v, 200.0)
        sock.sendall(bytes.fromhex("FA FB 06 04 3B 00 00 04 3B") + bytes.fromhex("FA FB 06 02 3B 01 00 03 3B"))
        assert wait_until(lambda: sim.state == "idle" and not sim.motors_enabled and sim.v == 0)
