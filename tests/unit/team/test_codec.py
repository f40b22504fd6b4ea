"""The keyframe message (onboard.team.codec): exact round trip, its size, hostile bytes refused."""

from __future__ import annotations

import math
import struct

import cv2
import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from onboard.errors import TeamMessageError
from onboard.team.codec import HEADER, Keyframe, decode, encode
from onboard.vision.camera import CameraModel

CAM = CameraModel(250.0, 252.0, 165.0, 118.0, 320, 240, (0.01, -0.02, 0.0, 0.0), math.radians(12.0), 0.5)
LIMIT = 512 * 1024


def keyframe(n: int = 300, seed: int = 1, thumbnail: bool = True) -> Keyframe:
    rng = np.random.default_rng(seed)
    thumb = None
    if thumbnail:
        ok, buf = cv2.imencode(".jpg", rng.integers(0, 255, (72, 96, 3), dtype=np.uint8))
        assert ok
        thumb = bytes(buf)
    return Keyframe("p3at", 17, "frame 42", "p3at", CAM, rng.integers(0, 256, (n, 128), dtype=np.uint8),
                    rng.uniform(0, 320, (n, 2)).astype(np.float32), rng.normal(0, 0.5, (n, 2)).astype(np.float32),
                    rng.uniform(1, 9, n).astype(np.float32), rng.uniform(-3, 3, n).astype(np.float32),
                    (("p3at", 16, 120), ("create", 3, 44)), thumb, 1_760_000_000.25)


def test_a_keyframe_comes_back_exactly() -> None:
    kf = keyframe()
    back = decode(encode(kf), LIMIT)
    for name in ("descriptors", "pixel", "canonical", "scale", "orientation"):
        np.testing.assert_array_equal(getattr(back, name), getattr(kf, name))
    assert (back.origin, back.remote, back.source, back.robot, back.sent) == ("p3at", 17, "frame 42", "p3at",
                                                                              1_760_000_000.25)
    assert back.camera == CAM and back.edges == kf.edges and back.thumbnail == kf.thumbnail


def test_a_feature_costs_152_bytes_and_the_header_is_fixed() -> None:
    one_more = len(encode(keyframe(301))) - len(encode(keyframe(300)))
    assert one_more == 128 + 6 * 4  # descriptor + pixel, canonical (2 x 2 float32), scale, orientation
    assert HEADER.size == 36


def _with_header(data: bytes, **fields: int) -> bytes:
    names = ["magic", "version", "flags", "remote", "sent", "l_origin", "l_source", "l_robot", "l_camera",
             "n", "n_edges", "n_thumb"]
    values = dict(zip(names, HEADER.unpack_from(data), strict=True))
    values.update(fields)
    return HEADER.pack(*values.values()) + data[HEADER.size:]


@pytest.mark.parametrize(("change", "needle"), [
    (lambda d: d[:20], "shorter than the 36-byte header"),
    (lambda d: b"XXXX" + d[4:], "not a keyframe message"),
    (lambda d: _with_header(d, version=2), "version 2"),
    (lambda d: _with_header(d, n=2**32 - 1), "beyond the bounds"),  # refused before any allocation
    (lambda d: _with_header(d, n=5000), "shorter than its header declares"),
    (lambda d: _with_header(d, l_origin=60000), "longer than its bound"),
    (lambda d: d + b"\0", "1 bytes after the keyframe"),
    (lambda d: d[:-10], "shorter than"),
    (lambda d: b"\0" * (LIMIT + 1), "more than the limit"),
])
def test_malformed_messages_are_refused_with_the_reason(change, needle: str) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(TeamMessageError, match=needle):
        decode(change(encode(keyframe())), LIMIT)


def test_non_finite_coordinates_and_bad_cameras_are_refused() -> None:
    kf = keyframe(10, thumbnail=False)
    bad = kf.canonical.copy()
    bad[3, 1] = np.nan
    with pytest.raises(TeamMessageError, match="canonical of appearance 3"):
        decode(encode(Keyframe(**{**vars(kf), "canonical": bad})), LIMIT)
    data = encode(kf)
    at = data.index(b'"fx": 250.0')
    with pytest.raises(TeamMessageError, match="fx"):
        decode(data[:at] + b'"fx": -50.0' + data[at + 11:], LIMIT)


@settings(max_examples=200, deadline=None)
@given(st.data())
def test_any_damaged_message_is_a_team_message_error_or_decodes(data: st.DataObject) -> None:
    msg = bytearray(encode(keyframe(12, thumbnail=False)))
    for _ in range(data.draw(st.integers(1, 8))):
        msg[data.draw(st.integers(0, len(msg) - 1))] = data.draw(st.integers(0, 255))
    cut = data.draw(st.integers(0, len(msg)))
    try:
        back = decode(bytes(msg[:cut]), LIMIT)
    except TeamMessageError:
        return  # refused, with a reason: nothing else may escape
    for arr in (back.pixel, back.canonical, back.scale, back.orientation):  # what decodes is storable
        assert np.isfinite(arr).all()
    assert back.descriptors.shape == (len(back), 128) and back.camera.fx > 0


def test_the_header_layout_is_little_endian_and_versioned() -> None:
    data = encode(keyframe(3, thumbnail=False))
    assert data[:5] == b"OBKF\x01"
    assert struct.unpack_from("<I", data, 6)[0] == 17  # the remote vertex id
