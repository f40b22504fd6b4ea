"""ARCOS codec: byte-exact against bytes captured from ARIA and p2os, SIPs, CONFIG, resync."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from onboard.drivers import arcos
from onboard.drivers.arcos import Cmd


def h(text: str) -> bytes:
    return bytes.fromhex(text)


@pytest.mark.parametrize(("packet", "wire"), [
    (arcos.command(0), "FA FB 03 00 00 00"),
    (arcos.command(1), "FA FB 03 01 00 01"),  # SYNC1, and OPEN as p2os sends it
    (arcos.command(2), "FA FB 03 02 00 02"),
    (arcos.command(Cmd.OPEN, 1), "FA FB 06 01 3B 01 00 02 3B"),
    (arcos.command(Cmd.CONFIG, 1), "FA FB 06 12 3B 01 00 13 3B"),
    (arcos.command(Cmd.ENABLE, 1), "FA FB 06 04 3B 01 00 05 3B"),
    (arcos.command(Cmd.ENABLE, 0), "FA FB 06 04 3B 00 00 04 3B"),
    (arcos.command(Cmd.VEL, 250), "FA FB 06 0B 3B FA 00 05 3B"),
    (arcos.command(Cmd.VEL, 200), "FA FB 06 0B 3B C8 00 D3 3B"),
    (arcos.command(Cmd.RVEL, 10), "FA FB 06 15 3B 0A 00 1F 3B"),
    (arcos.command(Cmd.RVEL, -10), "FA FB 06 15 1B 0A 00 1F 1B"),
    (arcos.command(Cmd.SETA, -300), "FA FB 06 05 1B 2C 01 31 1C"),
    (arcos.command(Cmd.CLOSE, 1), "FA FB 06 02 3B 01 00 03 3B"),
    (arcos.encode_sync2("AMRISim", "Pioneer", "p3at"),
     "FA FB 18 02" + b"AMRISim\0Pioneer\0p3at\0".hex() + "E7 BA"),
])
def test_verified_bytes(packet: bytes, wire: str) -> None:
    assert packet == h(wire)


def test_negative_int_argument_is_magnitude() -> None:
    assert arcos.encode_arg(-300) == h("1B 2C 01")
    assert bytes([5]) + arcos.encode_arg(-300) == h("05 1B 2C 01")
    with pytest.raises(ValueError):
        arcos.encode_arg(40000)


def test_checksum_odd_length_xors_last_byte() -> None:
    assert arcos.checksum(b"\x02AMRISim\x00Pioneer\x00p3at\x00") == 0xE7BA
    assert arcos.checksum(bytes([0x12, 0x34, 0x56])) == 0x1234 ^ 0x56


def test_parse_commands_as_clients_send_them() -> None:
    # p2os SETO: the type byte with no value
    (payload,) = arcos.PacketDecoder().feed(h("FA FB 04 07 3B 07 3B"))
    assert arcos.parse_command(payload) == (Cmd.SETO, 0)
    assert arcos.parse_command(bytes([Cmd.RVEL]) + arcos.encode_arg(-10)) == (Cmd.RVEL, -10)
    assert arcos.parse_command(bytes([Cmd.SAY]) + arcos.encode_arg("hi")) == (Cmd.SAY, b"hi")
    assert arcos.parse_command(bytes([Cmd.PULSE])) == (Cmd.PULSE, None)


def test_vel2_high_byte_is_left() -> None:
    packet = arcos.encode_vel2(left_mm_s=-100, right_mm_s=200)
    (payload,) = arcos.PacketDecoder().feed(packet)
    cmd, value = arcos.parse_command(payload)
    assert cmd == Cmd.VEL2 and isinstance(value, int) and value < 0  # negative left byte: sent as 0x1B
    assert payload[1] == arcos.ARG_NINT
    assert arcos.decode_vel2(value) == (-100.0, 200.0)
    (payload,) = arcos.PacketDecoder().feed(arcos.encode_vel2(60, -40))
    assert arcos.decode_vel2(arcos.parse_command(payload)[1]) == (60.0, -40.0)  # type: ignore[arg-type]


def test_decoder_skips_garbage_and_rejects_bad_checksums() -> None:
    vel = arcos.command(Cmd.VEL, 200)
    bad = vel[:-1] + bytes([vel[-1] ^ 1])
    decoder = arcos.PacketDecoder()
    out = decoder.feed(b"WMS2\r" + b"\xfa\xfa\xfb\x01" + bad + vel)
    out += decoder.feed(vel[:4])
    out += decoder.feed(vel[4:])
    assert out == [vel[3:-2], vel[3:-2]]
    assert decoder.corrupt_packets >= 2  # the false header's count, the bad checksum


def test_sync2_decode() -> None:
    (payload,) = arcos.PacketDecoder().feed(arcos.encode_sync2("MockP3AT", "Pioneer", "p3at-sh"))
    assert arcos.decode_sync2(payload) == ("MockP3AT", "Pioneer", "p3at-sh")
    with pytest.raises(ValueError):
        arcos.decode_sync2(bytes([0x32]))


sips = st.builds(
    arcos.Sip, moving=st.booleans(), x=st.integers(0, 0x7FFF), y=st.integers(0, 0x7FFF), th=st.integers(-2048, 4095),
    left_vel=st.integers(-1200, 1200), right_vel=st.integers(-1200, 1200), battery_dv=st.integers(0, 255),
    stall_bumpers=st.integers(0, 0xFFFF), control=st.integers(-2048, 4095), flags=st.integers(0, 0xFFFF),
    compass=st.integers(0, 180), sonars=st.lists(st.tuples(st.integers(0, 15), st.integers(0, 5000)),
                                                 max_size=16).map(tuple),
    battery_x10=st.integers(0, 300), charge_state=st.integers(0, 4), rot_vel=st.integers(-3000, 3000),
    fault_flags=st.integers(0, 0xFFFF))


@settings(max_examples=60, deadline=None)
@given(sip=sips)
def test_sip_round_trip(sip: arcos.Sip) -> None:
    (payload,) = arcos.PacketDecoder().feed(arcos.frame(arcos.encode_sip(sip)))
    assert arcos.decode_sip(payload) == sip


def test_sip_bits_and_short_tail() -> None:
    sip = arcos.Sip(stall_bumpers=0x0001 | 0x0100 | (0x05 << 9) | (0x03 << 1), flags=0x21)
    assert sip.left_stall and sip.right_stall and sip.front_bumpers == 5 and sip.rear_bumpers == 3
    assert sip.motors_enabled and sip.estop
    payload = arcos.encode_sip(sip)
    short = arcos.decode_sip(payload[:-7])  # an old firmware without BATTERYX10 and later fields
    assert short.battery_x10 is None and short.rot_vel is None and short.flags == 0x21
    with pytest.raises(ValueError):
        arcos.decode_sip(payload[:10])


def test_config_round_trip_and_short_packet() -> None:
    values = {"type": "Pioneer", "subtype": "p3at", "serial": "SIM", "trans_vel_top": 1200, "watchdog_ms": 2000,
              "drift": -5, "firmware_version": "x"}
    decoded = arcos.decode_config(arcos.encode_config(values))
    assert {k: decoded[k] for k in values} == values
    assert decoded["rot_vel_top"] == 0
    short = arcos.decode_config(bytes([0x20]) + b"Pioneer\0p3at\0")
    assert short == {"type": "Pioneer", "subtype": "p3at"}


def test_unwrap15() -> None:
    assert arcos.unwrap15(0x7FF0, 0x0010) == 0x20
    assert arcos.unwrap15(0x0010, 0x7FF0) == -0x20
    assert arcos.unwrap15(100, 250) == 150


def test_unit_factors_by_subclass() -> None:
    assert arcos.factors_for_subclass("P3AT").dist_mm == 0.465
    assert arcos.factors_for_subclass("p3at-sh").dist_mm == 1.0
    assert arcos.factors_for_subclass("unknown-bot").dist_mm == 1.0
