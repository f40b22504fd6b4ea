"""Create Open Interface codec: byte-exact against the spec's examples, framing and resync."""

from __future__ import annotations

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from onboard.drivers import create_oi as oi
from onboard.drivers.create_oi import CREATE1, CREATE2, Op


def test_drive_example_from_spec() -> None:
    # spec p.13: -200 mm/s at radius 500 mm
    assert list(oi.encode_drive(-200, 500)) == [137, 255, 56, 1, 244]


def test_drive_special_radii_and_clamping() -> None:
    assert oi.encode_drive(100, oi.RADIUS_STRAIGHT) == bytes([137, 0, 100, 0x80, 0x00])
    assert oi.encode_drive(100, oi.RADIUS_SPIN_CW) == bytes([137, 0, 100, 0xFF, 0xFF])
    assert oi.encode_drive(900, 5000) == oi.encode_drive(500, 2000)


def test_drive_direct_is_right_wheel_first_and_clamped() -> None:
    assert oi.encode_drive_direct(right_mm_s=100, left_mm_s=-100) == bytes([145, 0, 100, 0xFF, 0x9C])
    assert oi.encode_drive_direct(800, -800) == bytes([145, 0x01, 0xF4, 0xFE, 0x0C])


def test_stream_query_pause_commands() -> None:
    assert oi.encode_stream([29, 13]) == bytes([148, 2, 29, 13])
    assert oi.encode_query_list([35, 22]) == bytes([149, 2, 35, 22])
    assert oi.encode_pause_stream(False) == bytes([150, 0])
    assert oi.encode_pause_stream(True) == bytes([150, 1])


def test_stream_frame_example_from_spec() -> None:
    # spec p.22: ask [148][2][29][13], receive 19 5 29 2 25 13 0 163 (sum 256)
    frame = bytes([19, 5, 29, 2, 25, 13, 0, 163])
    decoder = oi.StreamDecoder(CREATE2, [29, 13])
    assert decoder.feed(frame) == [{29: 2 * 256 + 25, 13: 0}]
    assert oi.encode_stream_frame(CREATE2, [29, 13], {29: 537, 13: 0}) == frame


def test_resync_after_garbage_and_false_headers() -> None:
    frame = bytes([19, 5, 29, 2, 25, 13, 0, 163])
    # a 19 with the right N inside the garbage, a truncated frame, a bad checksum, then good frames
    garbage = bytes([0, 19, 5, 1, 2, 3, 19, 19, 7]) + frame[:5] + bytes([19, 5, 29, 2, 25, 13, 0, 164])
    decoder = oi.StreamDecoder(CREATE2, [29, 13])
    frames = decoder.feed(garbage + frame + frame)
    assert frames == [{29: 537, 13: 0}] * 2
    assert decoder.corrupt_packets >= 3
    assert decoder.total_packets == 2


def test_frame_split_across_reads_is_kept() -> None:
    frame = bytes([19, 5, 29, 2, 25, 13, 0, 163])
    decoder = oi.StreamDecoder(CREATE2, [29, 13])
    out = []
    for b in frame + frame:
        out += decoder.feed(bytes([b]))
    assert len(out) == 2 and decoder.corrupt_packets == 0


def test_wrong_packet_id_in_frame_is_rejected() -> None:
    body = bytes([19, 5, 30, 2, 25, 13, 0])  # id 30 where 29 was asked
    frame = body + bytes([(-sum(body)) & 0xFF])
    decoder = oi.StreamDecoder(CREATE2, [29, 13])
    assert decoder.feed(frame) == []
    assert decoder.corrupt_packets == 1


def test_group_sizes_match_the_spec() -> None:
    sizes = {0: 26, 1: 10, 2: 6, 3: 10, 4: 14, 5: 12, 6: 52}
    for group, size in sizes.items():
        assert CREATE1.packet_size(group) == size
        assert CREATE2.packet_size(group) == size
    assert {g: CREATE2.packet_size(g) for g in (100, 101, 106, 107)} == {100: 80, 101: 28, 106: 12, 107: 9}
    with pytest.raises(KeyError):
        CREATE1.packet_size(100)  # Create 2 only
    with pytest.raises(KeyError):
        CREATE1.members(43)


def test_signedness_of_packets() -> None:
    values = oi.decode_packets(CREATE2, [19, 20, 22, 23, 24], bytes([0xFF, 0xFF, 0x00, 0x5A, 0x3E, 0x80, 0xFC, 0x18,
                                                                     0xF6]))
    assert values == {19: -1, 20: 90, 22: 16000, 23: -1000, 24: -10}
    with pytest.raises(ValueError):
        oi.decode_packets(CREATE2, [19], b"\x00")
    with pytest.raises(ValueError):
        oi.encode_packet_value(CREATE2.packets[22], -1)


def test_command_lengths_per_model() -> None:
    assert oi.command_data_length(CREATE2, Op.DRIVE_DIRECT, b"") == 4
    assert oi.command_data_length(CREATE2, Op.STREAM, b"") is None
    assert oi.command_data_length(CREATE2, Op.STREAM, bytes([3])) == 4
    assert oi.command_data_length(CREATE2, Op.SONG, bytes([0])) is None
    assert oi.command_data_length(CREATE2, Op.SONG, bytes([0, 3])) == 8
    assert oi.command_data_length(CREATE1, Op.MAX_OR_DEMO, b"") == 1  # Demo takes a byte on Create 1
    assert oi.command_data_length(CREATE2, Op.MAX_OR_DEMO, b"") == 0
    assert oi.command_data_length(CREATE2, Op.SCHEDULE, b"") == 15
    assert oi.command_data_length(CREATE1, Op.WAIT_DISTANCE, b"") == 2
    for missing_on_create1 in (Op.STOP, Op.POWER, Op.RESET, Op.DIGIT_LEDS_ASCII):
        with pytest.raises(KeyError):
            oi.command_data_length(CREATE1, missing_on_create1, b"")
    with pytest.raises(KeyError):
        oi.command_data_length(CREATE2, Op.SCRIPT, b"")  # removed on Create 2


def test_stream_budget() -> None:
    assert oi.stream_budget_bytes(115200) == 172
    assert oi.stream_budget_bytes(57600) == 86
    ids = list(range(7, 43))
    oi.check_stream_budget(CREATE2, ids, 115200)  # 3 + 36 + 52 = 91 bytes
    with pytest.raises(ValueError, match="more than 57600 baud"):
        oi.check_stream_budget(CREATE1, ids, 57600)


def test_drive_wheel_speeds() -> None:
    assert oi.wheel_speeds_from_drive(200, oi.RADIUS_STRAIGHT, 235) == (200, 200)
    assert oi.wheel_speeds_from_drive(100, oi.RADIUS_SPIN_CCW, 235) == (100, -100)
    right, left = oi.wheel_speeds_from_drive(100, 500, 235)
    assert right > 100 > left and (right + left) / 2 == pytest.approx(100)


STREAM_IDS = (7, 19, 20, 22, 23, 35, 41, 42, 43, 44)


@settings(max_examples=60, deadline=None)
@given(values=st.fixed_dictionaries({
    7: st.integers(0, 15), 19: st.integers(-32768, 32767), 20: st.integers(-32768, 32767),
    22: st.integers(0, 65535), 23: st.integers(-32768, 32767), 35: st.integers(0, 3),
    41: st.integers(-500, 500), 42: st.integers(-500, 500), 43: st.integers(-32768, 32767),
    44: st.integers(-32768, 32767)}),
    garbage=st.binary(max_size=40), split=st.integers(1, 30))
def test_stream_round_trip_through_garbage(values: dict[int, int], garbage: bytes, split: int) -> None:
    frame = oi.encode_stream_frame(CREATE2, STREAM_IDS, values)
    wire = garbage + frame + frame
    decoder = oi.StreamDecoder(CREATE2, STREAM_IDS)
    out = []
    for i in range(0, len(wire), split):
        out += decoder.feed(wire[i:i + split])
    assert out[-2:] == [values, values]  # rescanning after a false header loses no real frame
