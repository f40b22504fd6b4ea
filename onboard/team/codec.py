"""One keyframe as bytes on the team's wire: compact, versioned, bounded (issue 15).

A message is a fixed little-endian header, then the texts, the arrays and the thumbnail, in
that order, each of a length the header declares::

    magic "OBKF", version u8, flags u8, remote vertex id u32, sent (Unix time) f64,
    lengths of origin robot / source / robot / camera JSON (u16 each), features u32,
    edges u16, thumbnail bytes u32
    texts (UTF-8), descriptors N x 128 uint8, pixel N x 2, canonical N x 2, scale N,
    orientation N (float32), edges E x (robot-length u16, robot, remote u32, inliers u32),
    thumbnail (JPEG)

The features are the paper's canonical zero-tilt coordinates (Section III-A), so a robot with
another camera height or tilt matches them as they are. A keyframe costs 152 bytes per feature
plus about 2.5 kB (header, texts, edges, a 96 px JPEG thumbnail of ~2 kB): about 115 kB for the
~760 features of a simulated 320x240 keyframe. Decoding checks every length against
:data:`LIMITS` and against the message's size *before* it slices or allocates, then the records
with the map's own checks (:mod:`onboard.vision.mapcheck`, the checks a hostile map file gets):
anything else is a :class:`~onboard.errors.TeamMessageError`, counted and dropped by the caller.
"""

from __future__ import annotations

import json
import struct
from dataclasses import dataclass

import numpy as np
from numpy.typing import NDArray

from onboard.errors import MapDamagedError, TeamMessageError
from onboard.vision.camera import CameraModel
from onboard.vision.mapcheck import LIMITS, camera_record, check_keyframe, parse_json, thumbnail_problem
from onboard.vision.mapstore import camera_to_dict

MAGIC = b"OBKF"
VERSION = 1
#: flags: the message answers a catch-up query (it was not published live)
FLAG_CATCHUP = 1
HEADER = struct.Struct("<4sBBIdHHHHIHI")
EDGE = struct.Struct("<II")
#: bytes per feature: descriptor, pixel, canonical, scale, orientation
FEATURE_BYTES = 128 + 4 * (2 + 2 + 1 + 1)
#: bounds of one message's parts
MAX_TEXT = 1024
MAX_ROBOT = 64
MAX_EDGES = 1024


@dataclass(frozen=True)
class Keyframe:
    """A vertex as a team mate sends it: its origin (robot, vertex id there) and its contents."""

    origin: str
    remote: int
    source: str
    robot: str
    camera: CameraModel
    descriptors: NDArray[np.uint8]  # (N, 128)
    pixel: NDArray[np.float32]  # (N, 2) in the vertex's camera
    canonical: NDArray[np.float32]  # (N, 2) zero-tilt normalized
    scale: NDArray[np.float32]
    orientation: NDArray[np.float32]
    #: (robot, remote vertex id, inliers) of the vertex's edges, the other end named by its origin
    edges: tuple[tuple[str, int, int], ...]
    thumbnail: bytes | None
    sent: float
    flags: int = 0

    def __len__(self) -> int:
        return len(self.descriptors)


def message_bound(n_features: int, n_edges: int = MAX_EDGES) -> int:
    """The largest message a keyframe of ``n_features`` features and ``n_edges`` edges can make."""
    return (HEADER.size + 3 * MAX_TEXT + MAX_ROBOT + n_features * FEATURE_BYTES
            + n_edges * (2 + MAX_ROBOT + EDGE.size) + LIMITS.thumbnail_bytes)


def encode(kf: Keyframe) -> bytes:
    """The message of ``kf`` (its parts within the bounds, else ValueError: a bug, not input)."""
    texts = [kf.origin.encode(), kf.source.encode()[:MAX_TEXT], kf.robot.encode()[:MAX_TEXT],
             _camera_json(kf.camera).encode()]
    if len(texts[0]) > MAX_ROBOT or len(texts[3]) > MAX_TEXT or len(kf.edges) > MAX_EDGES:
        raise ValueError(f"keyframe {kf.origin}/{kf.remote}: beyond the message bounds")
    thumb = kf.thumbnail or b""
    n = len(kf.descriptors)
    head = HEADER.pack(MAGIC, VERSION, kf.flags, kf.remote, kf.sent, *(len(t) for t in texts), n, len(kf.edges),
                       len(thumb))
    arrays = [np.ascontiguousarray(kf.descriptors, np.uint8).reshape(n, 128),
              *(np.ascontiguousarray(a, "<f4") for a in (kf.pixel, kf.canonical, kf.scale, kf.orientation))]
    edges = b"".join(struct.pack("<H", len(r := robot.encode())) + r + EDGE.pack(remote, w)
                     for robot, remote, w in kf.edges)
    return b"".join([head, *texts, *(a.tobytes() for a in arrays), edges, thumb])


def decode(data: bytes, max_bytes: int) -> Keyframe:
    """The keyframe in ``data``; a :class:`TeamMessageError` says what is wrong with it."""
    if len(data) > max_bytes:
        raise TeamMessageError(f"{len(data)} bytes, more than the limit {max_bytes}")
    if len(data) < HEADER.size:
        raise TeamMessageError(f"{len(data)} bytes, shorter than the {HEADER.size}-byte header")
    magic, version, flags, remote, sent, *lens, n, n_edges, n_thumb = HEADER.unpack_from(data)
    if magic != MAGIC:
        raise TeamMessageError(f"not a keyframe message (magic {magic!r})")
    if version != VERSION:
        raise TeamMessageError(f"keyframe message version {version}, this onboard reads version {VERSION}")
    if lens[0] > MAX_ROBOT or max(lens[1:]) > MAX_TEXT:
        raise TeamMessageError(f"a text is longer than its bound ({MAX_ROBOT} / {MAX_TEXT} bytes)")
    if n > LIMITS.appearances_per_vertex or n_edges > MAX_EDGES or n_thumb > LIMITS.thumbnail_bytes:
        raise TeamMessageError(f"{n} features, {n_edges} edges, {n_thumb} thumbnail bytes: beyond the bounds "
                               f"({LIMITS.appearances_per_vertex}, {MAX_EDGES}, {LIMITS.thumbnail_bytes})")
    fixed = HEADER.size + sum(lens) + n * FEATURE_BYTES + n_thumb
    if fixed + n_edges * (2 + EDGE.size) > len(data):
        raise TeamMessageError(f"{len(data)} bytes, shorter than its header declares")
    reader = _Reader(data, HEADER.size)
    try:
        origin, source, robot, camera_text = (reader.take(k).decode() for k in lens)
    except UnicodeDecodeError as err:
        raise TeamMessageError(f"a text is not UTF-8 ({err.reason})") from None
    try:
        camera = camera_record(parse_json(camera_text, "camera", MAX_TEXT), "camera")
    except MapDamagedError as err:
        raise TeamMessageError(str(err)) from None
    desc = np.frombuffer(reader.take(n * 128), np.uint8).reshape(n, 128)
    pixel, canonical = (np.frombuffer(reader.take(n * 8), "<f4").reshape(n, 2) for _ in range(2))
    scale, orientation = (np.frombuffer(reader.take(n * 4), "<f4") for _ in range(2))
    edges = []
    for _ in range(n_edges):
        (k,) = struct.unpack("<H", reader.take(2))
        if k > MAX_ROBOT:
            raise TeamMessageError(f"an edge's robot id of {k} bytes, beyond {MAX_ROBOT}")
        try:
            end = reader.take(k).decode()
        except UnicodeDecodeError:
            raise TeamMessageError("an edge's robot id is not UTF-8") from None
        other, w = EDGE.unpack(reader.take(EDGE.size))
        if w > LIMITS.inliers:
            raise TeamMessageError(f"an edge of {w} inliers, beyond {LIMITS.inliers}")
        edges.append((end, other, w))
    thumb = reader.take(n_thumb)
    if reader.pos != len(data):
        raise TeamMessageError(f"{len(data) - reader.pos} bytes after the keyframe")
    if not origin or not np.isfinite(sent):
        raise TeamMessageError("no origin robot, or a send time that is not a number")
    try:
        check_keyframe(f"keyframe {origin}/{remote}", desc, pixel, canonical, scale, orientation)
    except MapDamagedError as err:
        raise TeamMessageError(str(err)) from None
    if thumb and (problem := thumbnail_problem(thumb)) is not None:
        raise TeamMessageError(f"thumbnail: {problem}")
    return Keyframe(origin, remote, source, robot, camera, desc, pixel, canonical, scale, orientation,
                    tuple(edges), thumb or None, sent, flags)


class _Reader:
    """Consecutive slices of a message, each checked against what is left."""

    def __init__(self, data: bytes, pos: int) -> None:
        self.data, self.pos = data, pos

    def take(self, k: int) -> bytes:
        if self.pos + k > len(self.data):
            raise TeamMessageError(f"{len(self.data)} bytes, shorter than its parts declare")
        out = self.data[self.pos:self.pos + k]
        self.pos += k
        return out


def _camera_json(cam: CameraModel) -> str:
    return json.dumps(camera_to_dict(cam))
