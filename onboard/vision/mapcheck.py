"""Map contents are untrusted input: the limits and the per-record checks (issue 17).

A map arrives from elsewhere (a file copied from another robot, ``map merge``'s second map, a
team mate's keyframe over the network), so every record is checked before it is used or
stored: types, JSON, lengths against the declared shapes, references to existing rows, and
counts against :data:`LIMITS`, the one table of bounds. A failed check raises
:class:`~onboard.errors.MapDamagedError` naming where (file, table, row) and what is wrong.

:func:`validate_open` is the check a :class:`~onboard.vision.mapstore.MapStore` runs once on
open, mostly as SQL scans that return at the first bad row, so nothing unbounded is read into
memory before it is known to be bounded. The record functions (:func:`camera_record`,
:func:`vertex_fields`, :func:`check_keyframe`, :func:`thumbnail_size`) serve records from any
source.
"""

from __future__ import annotations

import json
import math
import sqlite3
import struct
from dataclasses import dataclass
from typing import Any

import numpy as np
from numpy.typing import NDArray

from onboard.errors import MapDamagedError
from onboard.vision.camera import CameraModel


@dataclass(frozen=True)
class MapLimits:
    """Bounds on what a map may hold; beyond them a map is refused as damaged (or hostile)."""

    vertices: int = 200_000
    features: int = 10_000_000  # 1.3 GB of descriptors: far past a robot computer's map
    appearances: int = 50_000_000
    edges: int = 10_000_000
    appearances_per_vertex: int = 20_000  # SIFT on a 1280x960 frame gives a few thousand
    text_chars: int = 4_096  # a vertex's source, robot, camera JSON
    meta_chars: int = 65_536  # one meta value (JSON)
    image_side: int = 8_192  # a camera's width/height, px
    coordinate_abs: float = 1e9  # |pixel|, |canonical|, |scale|, |orientation| (finite, not absurd)
    inliers: int = 1_000_000
    thumbnail_bytes: int = 262_144
    thumbnail_side: int = 1_024  # px, width and height, read from the PNG/JPEG header
    index_cache_bytes_per_feature: int = 2_048  # HNSW-SQ8 at M=12 is ~250
    index_cache_bytes_fixed: int = 1 << 20


LIMITS = MapLimits()

#: a vertex's odometry pose: the odometry frame's name, x, y (m), theta (rad); all NULL when unknown
POSE_COLUMNS = ("odom_frame", "odom_x", "odom_y", "odom_theta")
#: table -> columns, as the schema (mapstore.SCHEMA) declares them
COLUMNS = {
    "meta": ("key", "value"),
    "vertices": ("id", "source", "robot", "camera", "created", "app_start", "app_count", "thumbnail",
                 *POSE_COLUMNS),
    "features": ("id", "descriptor"),
    "appearances": ("id", "feature", "vertex", "px", "py", "x0", "y0", "scale", "orientation"),
    "edges": ("a", "b", "inliers"),
}
DESCRIPTOR_BYTES = 128
CAMERA_KEYS = ("fx", "fy", "cx", "cy", "width", "height", "distortion", "tilt_rad", "height_m")
#: OpenCV's distortion vector lengths
DISTORTION_LENGTHS = (0, 4, 5, 8, 12, 14)
META_TYPES: dict[str, tuple[type, ...]] = {"schema_version": (int,), "created": (int, float), "robot": (str,),
                                           "camera": (dict,), "settings": (dict,)}


def _number(x: Any) -> bool:
    return isinstance(x, int | float) and not isinstance(x, bool) and math.isfinite(x)


def _integer(x: Any) -> bool:
    return isinstance(x, int) and not isinstance(x, bool)


#: Python types of parsed JSON -> their JSON names, for messages
JSON_NAMES = {type(None): "null", bool: "boolean", int: "integer", float: "number", str: "text", list: "array",
              dict: "object"}


def _type(x: Any) -> str:
    return JSON_NAMES.get(type(x), type(x).__name__)


def parse_json(text: Any, where: str, limit: int) -> Any:
    """A JSON text of at most ``limit`` characters, parsed."""
    if not isinstance(text, str):
        raise MapDamagedError(f"{where}: expected JSON text, got {_type(text)}")
    if len(text) > limit:
        raise MapDamagedError(f"{where}: {len(text)} characters, more than the limit {limit}")
    try:
        return json.loads(text)
    except (ValueError, RecursionError) as err:
        raise MapDamagedError(f"{where}: not JSON ({err})") from err


def camera_record(value: Any, where: str) -> CameraModel:
    """A camera model from its JSON object (``camera_to_dict``'s keys), every field checked."""
    if not isinstance(value, dict):
        raise MapDamagedError(f"{where}: expected a JSON object of camera parameters, got {_type(value)}")
    missing = [k for k in CAMERA_KEYS if k not in value]
    if missing:
        raise MapDamagedError(f"{where}: missing camera parameter {missing[0]!r}")
    for k in ("fx", "fy"):
        if not (_number(value[k]) and value[k] > 0):
            raise MapDamagedError(f"{where}: {k} = {value[k]!r}, expected a positive number")
    for k in ("cx", "cy", "tilt_rad", "height_m"):
        if not _number(value[k]):
            raise MapDamagedError(f"{where}: {k} = {value[k]!r}, expected a number")
    for k in ("width", "height"):
        if not (_integer(value[k]) and 1 <= value[k] <= LIMITS.image_side):
            raise MapDamagedError(f"{where}: {k} = {value[k]!r}, expected an integer 1..{LIMITS.image_side}")
    if abs(value["tilt_rad"]) >= math.pi / 2:
        raise MapDamagedError(f"{where}: tilt_rad = {value['tilt_rad']!r}, expected |tilt| < pi/2")
    dist = value["distortion"]
    if not (isinstance(dist, list) and len(dist) in DISTORTION_LENGTHS and all(_number(d) for d in dist)):
        raise MapDamagedError(f"{where}: distortion = {dist!r}, expected a list of {DISTORTION_LENGTHS} numbers")
    return CameraModel(float(value["fx"]), float(value["fy"]), float(value["cx"]), float(value["cy"]),
                       int(value["width"]), int(value["height"]), tuple(float(d) for d in dist),
                       float(value["tilt_rad"]), float(value["height_m"]))


def check_meta(rows: list[tuple[Any, Any]], where: str) -> dict[str, Any]:
    """The meta table's rows (key, JSON text) parsed, with the keys onboard needs typed and the
    creating camera checked."""
    meta: dict[str, Any] = {}
    for key, text in rows:
        if not isinstance(key, str):
            raise MapDamagedError(f"{where}: meta key {key!r} is not text")
        meta[key] = parse_json(text, f"{where}: meta {key!r}", LIMITS.meta_chars)
    for key, types in META_TYPES.items():
        if key not in meta:
            raise MapDamagedError(f"{where}: meta {key!r} is missing")
        if not isinstance(meta[key], types) or isinstance(meta[key], bool):
            raise MapDamagedError(f"{where}: meta {key!r} is {_type(meta[key])}, expected "
                                  f"{' or '.join(JSON_NAMES[t] for t in types)}")
    camera_record(meta["camera"], f"{where}: meta 'camera'")
    return meta


def vertex_fields(row: tuple[Any, ...], where: str) -> tuple[int, str, str, CameraModel, float, int, int]:
    """(id, source, robot, camera, created, app_start, app_count) of a vertices row, checked."""
    vid, source, robot, camera, created, app_start, app_count = row
    if not _integer(vid):
        raise MapDamagedError(f"{where}: id {vid!r} is not an integer")
    for name, text in (("source", source), ("robot", robot)):
        if not isinstance(text, str) or len(text) > LIMITS.text_chars:
            raise MapDamagedError(f"{where}: {name} must be text of at most {LIMITS.text_chars} characters")
    cam = camera_record(parse_json(camera, f"{where}: camera", LIMITS.text_chars), f"{where}: camera")
    if not _number(created):
        raise MapDamagedError(f"{where}: created {created!r} is not a number")
    if not (_integer(app_start) and _integer(app_count) and app_start >= 0
            and 0 <= app_count <= LIMITS.appearances_per_vertex):
        raise MapDamagedError(f"{where}: appearance range {app_start!r}+{app_count!r} is not two integers "
                              f">= 0 (count at most {LIMITS.appearances_per_vertex})")
    return vid, source, robot, cam, float(created), app_start, app_count


def pose_fields(row: tuple[Any, ...], where: str) -> tuple[str, float, float, float] | None:
    """(odometry frame, x, y, theta) of a vertex's pose columns, checked; None when all are NULL
    (a vertex from an image folder, a goal photo, or a map made before poses were stored)."""
    frame, *xyt = row
    if frame is None and all(v is None for v in xyt):
        return None
    if not (isinstance(frame, str) and 0 < len(frame) <= LIMITS.text_chars):
        raise MapDamagedError(f"{where}: odom_frame {repr(frame)[:40]} must be text of 1..{LIMITS.text_chars} "
                              f"characters when the pose is given (or the four pose columns all NULL)")
    for name, v in zip(POSE_COLUMNS[1:], xyt, strict=True):
        if not (_number(v) and abs(v) <= LIMITS.coordinate_abs):
            raise MapDamagedError(f"{where}: {name} = {v!r}, expected a finite number within "
                                  f"{LIMITS.coordinate_abs:g} (or the four pose columns all NULL)")
    return frame, float(xyt[0]), float(xyt[1]), float(xyt[2])


def check_keyframe(where: str, descriptors: NDArray[Any], pixel: NDArray[Any], canonical: NDArray[Any],
                   scale: NDArray[Any], orientation: NDArray[Any]) -> None:
    """A keyframe's arrays as they will be stored: uint8 (N, 128) descriptors of the new
    features, and per appearance finite coordinates within :data:`LIMITS`."""
    if descriptors.dtype != np.uint8 or descriptors.ndim != 2 or descriptors.shape[1] != DESCRIPTOR_BYTES:
        raise MapDamagedError(f"{where}: descriptors {descriptors.dtype}{descriptors.shape}, expected uint8 (N, 128)")
    n = len(pixel)
    if n > LIMITS.appearances_per_vertex:
        raise MapDamagedError(f"{where}: {n} appearances, more than the limit {LIMITS.appearances_per_vertex}")
    for name, arr, cols in (("pixel", pixel, 2), ("canonical", canonical, 2), ("scale", scale, 0),
                            ("orientation", orientation, 0)):
        shape = (n, cols) if cols else (n,)
        if arr.shape != shape:
            raise MapDamagedError(f"{where}: {name} has shape {arr.shape}, expected {shape}")
        bad = ~(np.isfinite(arr) & (np.abs(arr) <= LIMITS.coordinate_abs))
        if bad.any():
            raise MapDamagedError(f"{where}: {name} of appearance {int(np.argwhere(bad)[0][0])} is "
                                  f"not a finite number within {LIMITS.coordinate_abs:g}")


def thumbnail_size(data: bytes) -> tuple[int, int] | None:
    """(width, height) from a PNG or JPEG header, without decoding; None when it is neither."""
    if data.startswith(b"\x89PNG\r\n\x1a\n") and len(data) >= 24 and data[12:16] == b"IHDR":
        w, h = struct.unpack(">II", data[16:24])
        return int(w), int(h)
    if not data.startswith(b"\xff\xd8"):
        return None
    i = 2
    while i + 4 <= len(data):  # walk the JPEG segments to the first start-of-frame marker
        if data[i] != 0xFF:
            return None
        marker = data[i + 1]
        if marker in (0xD8, 0x01) or 0xD0 <= marker <= 0xD7:  # markers without a length
            i += 2
            continue
        length = struct.unpack(">H", data[i + 2:i + 4])[0]
        if 0xC0 <= marker <= 0xCF and marker not in (0xC4, 0xC8, 0xCC):
            if i + 9 > len(data):
                return None
            h, w = struct.unpack(">HH", data[i + 5:i + 9])
            return int(w), int(h)
        if marker == 0xDA or length < 2:
            return None
        i += 2 + length
    return None


def thumbnail_problem(data: bytes) -> str | None:
    """Why a thumbnail must not be decoded (too many bytes or pixels, not PNG/JPEG), or None."""
    if len(data) > LIMITS.thumbnail_bytes:
        return f"{len(data)} bytes, more than the limit {LIMITS.thumbnail_bytes}"
    size = thumbnail_size(data)
    if size is None:
        return "not a PNG or JPEG image"
    w, h = size
    if not (1 <= w <= LIMITS.thumbnail_side and 1 <= h <= LIMITS.thumbnail_side):
        return f"its header says {w}x{h} px, beyond the limit {LIMITS.thumbnail_side}x{LIMITS.thumbnail_side}"
    return None


def index_cache_limit(features: int) -> int:
    """Most bytes a serialized search graph over ``features`` features may take."""
    return LIMITS.index_cache_bytes_fixed + LIMITS.index_cache_bytes_per_feature * max(0, features)


# the check on open ----------------------------------------------------------------------------


def _first(conn: sqlite3.Connection, sql: str,
           params: tuple[Any, ...] | dict[str, Any] = ()) -> tuple[Any, ...] | None:
    row = conn.execute(sql, params).fetchone()
    return tuple(row) if row is not None else None


def has_pose_columns(conn: sqlite3.Connection) -> bool:
    """Whether the vertices table has the pose columns (a map made before them has not)."""
    return tuple(r[1] for r in conn.execute("PRAGMA table_info(vertices)"))[-len(POSE_COLUMNS):] == POSE_COLUMNS


def _check_columns(conn: sqlite3.Connection, where: str) -> None:
    for table, columns in COLUMNS.items():
        have = tuple(r[1] for r in conn.execute(f"PRAGMA table_info({table})"))
        if table == "vertices" and have == columns[:-len(POSE_COLUMNS)]:
            continue  # a map made before vertices had poses: they are all unknown
        if have != columns:
            raise MapDamagedError(f"{where}: table {table} has columns {', '.join(have) or '(none)'}, "
                                  f"expected {', '.join(columns)}")


def _check_ids(conn: sqlite3.Connection, where: str, table: str, n: int) -> None:
    """Ids 0..n-1 (the rows are ``n`` and the ids unique, so min and max decide)."""
    lo, hi = conn.execute(f"SELECT min(id), max(id) FROM {table}").fetchone()
    if n and (lo != 0 or hi != n - 1):
        raise MapDamagedError(f"{where}: table {table}: ids {lo}..{hi} are not 0..{n - 1}")


def _check_count(where: str, table: str, n: int, limit: int) -> int:
    if n > limit:
        raise MapDamagedError(f"{where}: table {table} has {n} rows, more than the limit {limit}")
    return n


def _check_vertices(conn: sqlite3.Connection, where: str, n_app: int) -> None:
    big = _first(conn, "SELECT id FROM vertices WHERE length(source) > ? OR length(robot) > ? OR length(camera) > ? "
                 "OR length(thumbnail) > ? LIMIT 1", (LIMITS.text_chars, LIMITS.text_chars, LIMITS.text_chars,
                                                      LIMITS.thumbnail_bytes))
    if big is not None:
        raise MapDamagedError(f"{where}: vertices row {big[0]}: a text or the thumbnail is beyond its limit "
                              f"({LIMITS.text_chars} characters, {LIMITS.thumbnail_bytes} bytes)")
    bad = _first(conn, "SELECT id, typeof(thumbnail) FROM vertices WHERE typeof(thumbnail) NOT IN ('blob', 'null') "
                 "LIMIT 1")
    if bad is not None:
        raise MapDamagedError(f"{where}: vertices row {bad[0]}: thumbnail is {bad[1]}, expected an image blob")
    expect = 0
    for row in conn.execute("SELECT id, source, robot, camera, created, app_start, app_count FROM vertices "
                            "ORDER BY id"):
        vid, *_, start, count = vertex_fields(tuple(row), f"{where}: vertices row {row[0]}")
        if start != expect:
            raise MapDamagedError(f"{where}: vertices row {vid}: appearances start at {start}, expected {expect} "
                                  f"(each vertex's appearances follow the previous one's)")
        expect += count
    if has_pose_columns(conn):
        _check_poses(conn, where)
    if expect != n_app:
        raise MapDamagedError(f"{where}: the vertices own {expect} appearances, the appearances table has {n_app}")


def _check_poses(conn: sqlite3.Connection, where: str) -> None:
    """One scan for the first vertex whose pose is neither all NULL nor a frame name and three
    finite numbers (REAL affinity stores every number as real; SQLite stores NaN as NULL)."""
    xyt = POSE_COLUMNS[1:]
    unknown = " AND ".join(f"{c} IS NULL" for c in POSE_COLUMNS)
    known = " AND ".join(["typeof(odom_frame) = 'text'", "length(odom_frame) BETWEEN 1 AND :chars",
                          *(f"typeof({c}) = 'real' AND abs({c}) <= :lim" for c in xyt)])
    row = _first(conn, f"SELECT id, {', '.join(POSE_COLUMNS)} FROM vertices WHERE NOT (({unknown}) OR ({known})) "
                 "LIMIT 1", {"chars": LIMITS.text_chars, "lim": LIMITS.coordinate_abs})
    if row is not None:
        pose_fields(row[1:], f"{where}: vertices row {row[0]}")
        raise MapDamagedError(f"{where}: vertices row {row[0]}: the pose is neither an odometry frame name with "
                              f"three finite numbers nor all NULL")


def _check_features(conn: sqlite3.Connection, where: str) -> int:
    """One scan: the count and the first descriptor that is not a 128-byte blob; the count."""
    n, bad_id = conn.execute("SELECT count(*), min(CASE WHEN typeof(descriptor) != 'blob' OR length(descriptor) != ? "
                             "THEN id END) FROM features", (DESCRIPTOR_BYTES,)).fetchone()
    if bad_id is not None:
        kind, size = conn.execute("SELECT typeof(descriptor), length(descriptor) FROM features WHERE id = ?",
                                  (bad_id,)).fetchone()
        raise MapDamagedError(f"{where}: features row {bad_id}: descriptor is a {size}-byte {kind}, "
                              f"expected a {DESCRIPTOR_BYTES}-byte blob")
    _check_ids(conn, where, "features", n)
    return _check_count(where, "features", int(n), LIMITS.features)


def _check_appearances(conn: sqlite3.Connection, where: str, counts: dict[str, int]) -> int:
    """One scan: the count and the first row with a non-integer or dangling feature/vertex or a
    coordinate that is not a finite number (REAL affinity stores every number as real); the count.
    That each row lies in its vertex's range is checked where the rows are read (MapStore.load)."""
    reals = ("px", "py", "x0", "y0", "scale", "orientation")
    ok = " AND ".join([
        "typeof(feature) = 'integer'", "typeof(vertex) = 'integer'",
        *(f"typeof({c}) = 'real' AND abs({c}) <= :lim" for c in reals),
        "feature >= 0", "feature < :nf", "vertex >= 0", "vertex < :nv"])
    params = {"lim": LIMITS.coordinate_abs, "nf": counts["features"], "nv": counts["vertices"]}
    n, bad_id = conn.execute(f"SELECT count(*), min(CASE WHEN NOT ({ok}) THEN id END) FROM appearances",
                             params).fetchone()
    row = _first(conn, f"SELECT id, feature, vertex, {', '.join(reals)} FROM appearances WHERE id = ?", (bad_id,)) \
        if bad_id is not None else None
    if row is not None:
        aid, feature, vertex, *vals = row
        if not (_integer(feature) and 0 <= feature < counts["features"]):
            what = f"feature {feature!r} is not a feature id (0..{counts['features'] - 1})"
        elif not (_integer(vertex) and 0 <= vertex < counts["vertices"]):
            what = f"vertex {vertex!r} is not a vertex id (0..{counts['vertices'] - 1})"
        else:
            col, val = next((c, v) for c, v in zip(reals, vals, strict=True)
                            if not (_number(v) and abs(v) <= LIMITS.coordinate_abs))
            what = f"{col} = {val!r}, expected a finite number within {LIMITS.coordinate_abs:g}"
        raise MapDamagedError(f"{where}: appearances row {aid}: {what}")
    _check_ids(conn, where, "appearances", n)
    return _check_count(where, "appearances", int(n), LIMITS.appearances)


def _check_edges(conn: sqlite3.Connection, where: str, n_vertices: int) -> None:
    row = _first(conn, "SELECT a, b, inliers FROM edges WHERE NOT (typeof(a) = 'integer' AND typeof(b) = 'integer' "
                 "AND typeof(inliers) = 'integer' AND a >= 0 AND a < b AND b < ? AND inliers >= 0 AND inliers <= ?) "
                 "LIMIT 1", (n_vertices, LIMITS.inliers))
    if row is not None:
        a, b, w = row
        if not (_integer(a) and _integer(b) and 0 <= a < b < n_vertices):
            what = f"refers to a vertex that does not exist (vertex ids 0..{n_vertices - 1}, a < b)"
        else:
            what = f"inliers {w!r}, expected an integer 0..{LIMITS.inliers}"
        raise MapDamagedError(f"{where}: edges row ({a!r}, {b!r}): {what}")


def _check_origins(conn: sqlite3.Connection, where: str, n_vertices: int) -> None:
    """The team's origins table (issue 15; absent in maps from before it): text robot ids within
    the text limit, integer remote ids, local vertices that exist."""
    if _first(conn, "SELECT name FROM sqlite_master WHERE type = 'table' AND name = 'origins'") is None:
        return
    row = _first(conn, "SELECT robot, remote, vertex FROM origins WHERE NOT (typeof(robot) = 'text' "
                 "AND length(robot) <= ? AND typeof(remote) = 'integer' AND remote >= 0 AND typeof(vertex) = 'integer' "
                 "AND vertex >= 0 AND vertex < ?) LIMIT 1", (LIMITS.text_chars, n_vertices))
    if row is not None:
        raise MapDamagedError(f"{where}: origins row ({str(row[0])[:40]!r}, {row[1]!r}): expected a robot id, a "
                              f"remote vertex id >= 0 and a local vertex 0..{n_vertices - 1}, got vertex {row[2]!r}")


def validate_open(conn: sqlite3.Connection, where: str) -> dict[str, Any]:
    """Check a map's tables and records (see the module doc); returns the parsed meta."""
    _check_columns(conn, where)
    big = _first(conn, "SELECT key FROM meta WHERE length(value) > ? OR length(key) > ? LIMIT 1",
                 (LIMITS.meta_chars, LIMITS.text_chars))
    if big is not None:
        raise MapDamagedError(f"{where}: meta {str(big[0])[:40]!r}: value beyond {LIMITS.meta_chars} characters")
    meta = check_meta([tuple(r) for r in conn.execute("SELECT key, value FROM meta")], where)
    counts = {t: _check_count(where, t, int(conn.execute(f"SELECT count(*) FROM {t}").fetchone()[0]), limit)
              for t, limit in (("vertices", LIMITS.vertices), ("edges", LIMITS.edges))}
    _check_ids(conn, where, "vertices", counts["vertices"])
    counts["features"] = _check_features(conn, where)
    counts["appearances"] = _check_appearances(conn, where, counts)
    _check_vertices(conn, where, counts["appearances"])
    _check_edges(conn, where, counts["vertices"])
    _check_origins(conn, where, counts["vertices"])
    return meta
