"""The map file: one SQLite database (stdlib sqlite3, WAL), schema of DESIGN.md section 4.

Tables: ``meta`` (schema version, feature settings, creating robot and camera), ``vertices``
(source, robot, camera model, the contiguous range of its appearances, a small JPEG thumbnail,
and the robot's odometry pose where it took the keyframe: the name of that odometry frame, x, y,
theta; NULL when unknown),
``features`` (descriptor BLOB of 128 uint8), ``appearances`` (feature, vertex, pixel x/y, canonical
zero-tilt normalized x/y, scale, orientation), ``edges`` (a < b, inliers). ``index_cache`` is
not map data: the serialized HNSW graph written on a clean close, so opening a 1M-feature map
does not rebuild it (minutes); a missing, stale or damaged cache only costs that rebuild.

Crash safety: each keyframe (vertex + its new features + appearances + edges) is written by
:meth:`MapStore.write_vertex` in ONE transaction with ``synchronous=FULL``, so killing the process
or cutting power loses at most the keyframe in progress and the file opens again (SQLite rolls
the WAL forward on the next open). Ids are dense and 0-based, equal to the in-memory rows.

Opening checks that the file is SQLite, carries onboard's ``application_id``, has our schema
version and passes ``PRAGMA quick_check``, then validates every record
(:func:`~onboard.vision.mapcheck.validate_open`: a map is untrusted input); anything else is a
:class:`MapFileError` naming the file (:class:`MapDamagedError` naming the table and row too).
A clean close checkpoints the WAL into the main file and SQLite removes ``-wal``/``-shm``, so
sharing a map = copying one file.

Read-only opens use SQLite's ``immutable=1`` URI when the map has no ``-wal`` beside it (no
writer is running and none crashed): nothing is locked, created or written, so a map in a
read-only directory or a read-only file reads, and no ``-shm`` is left behind (``mode=ro``
would create ``-wal``/``-shm`` and, being unable to checkpoint, leave them). With a ``-wal``
present they use ``mode=ro``, which reads the log's committed keyframes through ``-shm``.
A map made before vertices had poses opens as it is (every pose unknown); a writable open adds
the (NULL) pose columns, so the keyframes it adds keep theirs.
A writable open proves it can write (a rolled-back update) before the robot drives, and a full
disk or read-only place is a :class:`MapWriteError`, never a bare ``sqlite3`` error.
"""

from __future__ import annotations

import json
import logging
import os
import sqlite3
import time
from collections.abc import Iterator, Sequence
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from onboard.errors import MapDamagedError, MapFileError, MapWriteError
from onboard.vision.camera import CameraModel
from onboard.vision.mapcheck import (
    COLUMNS,
    POSE_COLUMNS,
    camera_record,
    check_keyframe,
    has_pose_columns,
    index_cache_limit,
    pose_fields,
    thumbnail_problem,
    validate_open,
    vertex_fields,
)

log = logging.getLogger(__name__)

SCHEMA_VERSION = 1
#: PRAGMA application_id of onboard map files: "ONMP"
APPLICATION_ID = 0x4F4E4D50
SQLITE_MAGIC = b"SQLite format 3\x00"

SCHEMA = """
CREATE TABLE meta (key TEXT PRIMARY KEY, value TEXT NOT NULL);
CREATE TABLE vertices (
  id INTEGER PRIMARY KEY, source TEXT NOT NULL, robot TEXT NOT NULL, camera TEXT NOT NULL,
  created REAL NOT NULL, app_start INTEGER NOT NULL, app_count INTEGER NOT NULL, thumbnail BLOB,
  odom_frame TEXT, odom_x REAL, odom_y REAL, odom_theta REAL);
CREATE TABLE features (id INTEGER PRIMARY KEY, descriptor BLOB NOT NULL CHECK (length(descriptor) = 128));
CREATE TABLE appearances (
  id INTEGER PRIMARY KEY, feature INTEGER NOT NULL REFERENCES features(id),
  vertex INTEGER NOT NULL REFERENCES vertices(id), px REAL NOT NULL, py REAL NOT NULL,
  x0 REAL NOT NULL, y0 REAL NOT NULL, scale REAL NOT NULL, orientation REAL NOT NULL);
CREATE TABLE edges (
  a INTEGER NOT NULL REFERENCES vertices(id), b INTEGER NOT NULL REFERENCES vertices(id),
  inliers INTEGER NOT NULL, PRIMARY KEY (a, b), CHECK (a < b)) WITHOUT ROWID;
"""
#: an accelerator, not map data: the serialized search graph of the first ``features`` features
INDEX_CACHE = """CREATE TABLE IF NOT EXISTS index_cache (
  id INTEGER PRIMARY KEY CHECK (id = 0), params TEXT NOT NULL, features INTEGER NOT NULL, data BLOB NOT NULL)"""
#: team mapping (issue 15): a vertex received from a team mate, keyed by its origin (that robot's
#: team id, its vertex id there); an optional table (older maps get it on a writable open)
ORIGINS = """CREATE TABLE IF NOT EXISTS origins (
  robot TEXT NOT NULL, remote INTEGER NOT NULL, vertex INTEGER NOT NULL UNIQUE REFERENCES vertices(id),
  PRIMARY KEY (robot, remote)) WITHOUT ROWID"""
TABLES = ("meta", "vertices", "features", "appearances", "edges")
#: integrity problems SQLite is asked for (and a message quotes) on a corrupt file
INTEGRITY_PROBLEMS = 3


def camera_to_dict(cam: CameraModel) -> dict[str, Any]:
    return {"fx": cam.fx, "fy": cam.fy, "cx": cam.cx, "cy": cam.cy, "width": cam.width, "height": cam.height,
            "distortion": list(cam.distortion), "tilt_rad": cam.tilt_rad, "height_m": cam.height_m}


def camera_from_dict(d: dict[str, Any]) -> CameraModel:
    """A camera from a map's JSON record (meta's, already validated on open)."""
    return camera_record(d, "camera record")


@dataclass(frozen=True)
class VertexPose:
    """Where the robot was, by its own odometry, when it took a keyframe.

    ``frame`` names the odometry frame (one robot's mapping run: the robot and when the run
    started): poses in the same frame are comparable, poses in different frames are not.
    """

    frame: str
    x: float  # m
    y: float  # m
    theta: float  # rad, CCW from the frame's x axis


@dataclass(frozen=True)
class VertexRecord:
    """A vertex as stored: where its image came from, who took it, with which camera, and where
    the robot's odometry put it (None: unknown)."""

    id: int
    source: str
    robot: str
    camera: CameraModel
    created: float
    app_start: int
    app_count: int
    pose: VertexPose | None = None


@dataclass(frozen=True)
class Appearances:
    """Appearance rows (one vertex's, or new ones to write): feature id + the keypoint there."""

    feature: NDArray[np.intp]
    pixel: NDArray[np.float64]  # (N, 2)
    canonical: NDArray[np.float64]  # (N, 2) zero-tilt normalized
    scale: NDArray[np.float64]
    orientation: NDArray[np.float64]

    def __len__(self) -> int:
        return len(self.feature)


@dataclass(frozen=True)
class StoredMap:
    """Everything needed to rebuild the in-memory DB and graph on open."""

    vertices: list[VertexRecord]
    descriptors: NDArray[np.uint8]  # (F, 128), row = feature id
    app_feature: NDArray[np.intp]
    app_vertex: NDArray[np.intp]
    app_canonical: NDArray[np.float64]
    edges: list[tuple[int, int, int]]


class MapStore:
    """One open map file. Use :meth:`create` or :meth:`open`; ``close()`` is safe twice."""

    def __init__(self, path: Path, conn: sqlite3.Connection, readonly: bool, meta: dict[str, Any]) -> None:
        self.path = path
        self.readonly = readonly
        self._conn: sqlite3.Connection | None = conn
        self.meta = meta
        #: whether the file has the vertices' pose columns (a map made before them has not)
        self.has_poses = has_pose_columns(conn)

    # life cycle -------------------------------------------------------------------------------

    @classmethod
    def create(cls, path: str | Path, *, robot: str, camera: CameraModel,
               settings: dict[str, Any], synchronous: str = "FULL") -> MapStore:
        """A new, empty map file (an existing file is an error: open it instead)."""
        p = Path(path)
        if p.is_dir():
            raise MapFileError(f"{p}: is a directory, not a map file")
        if p.exists():
            raise MapFileError(f"{p}: already exists (open it, or choose another --out)")
        conn: sqlite3.Connection | None = None
        try:
            # one owner thread at a time, not always the opener's: mapping writes from the
            # perception worker's thread (onboard.perception_worker) while the loop runs
            conn = sqlite3.connect(str(p), isolation_level=None, check_same_thread=False)
            _configure(conn, synchronous)
            conn.execute(f"PRAGMA application_id = {APPLICATION_ID}")
            conn.execute(f"PRAGMA user_version = {SCHEMA_VERSION}")
            with _transaction(conn):
                for stmt in [*SCHEMA.split(";"), INDEX_CACHE, ORIGINS]:
                    if stmt.strip():
                        conn.execute(stmt)
                meta = {"schema_version": SCHEMA_VERSION, "created": time.time(), "robot": robot,
                        "camera": camera_to_dict(camera), "settings": settings}
                conn.executemany("INSERT INTO meta VALUES (?, ?)", [(k, json.dumps(v)) for k, v in meta.items()])
        except sqlite3.Error as err:
            if conn is not None:
                conn.close()
            for f in (p, *_sidecars(p)):  # a map that could not be made is not left behind
                f.unlink(missing_ok=True)
            raise _sqlite_error(p, err, "cannot create the map file") from err
        return cls(p, conn, False, meta)

    @classmethod
    def open(cls, path: str | Path, *, readonly: bool = False, check: bool = True,
             synchronous: str = "FULL") -> MapStore:
        """Open an existing map; foreign, corrupt, truncated, damaged or other-version files raise
        MapFileError (a writable open of a place it cannot write: MapWriteError)."""
        p = Path(path)
        if p.is_dir():
            raise MapFileError(f"{p}: is a directory, not a map file")
        if not p.is_file():
            raise MapFileError(f"{p}: no such map file")
        with p.open("rb") as f:
            head = f.read(100)
        if len(head) < 100 or not head.startswith(SQLITE_MAGIC):
            raise MapFileError(f"{p}: not an onboard map file (not SQLite, or truncated)")
        conn: sqlite3.Connection | None = None
        try:
            conn = _connect(p, readonly)
            if not readonly:
                _configure(conn, synchronous)
            meta = _check(conn, p, check)
            if not readonly:
                _probe_write(conn)
                _add_pose_columns(conn)
            return cls(p, conn, readonly, meta)
        except BaseException as err:
            if conn is not None:
                conn.close()
            if isinstance(err, sqlite3.Error):
                raise _sqlite_error(p, err, "cannot open the map file") from err
            raise

    def close(self) -> None:
        """Checkpoint the WAL into the file and close; never raises over an error in flight.

        A failed checkpoint (disk full, I/O error) loses nothing: the committed keyframes stay in
        ``-wal`` and the next open rolls them forward. So it is a warning, not an exception that
        would replace the error that brought the program here.
        """
        if self._conn is None:
            return
        conn, self._conn = self._conn, None
        try:
            if not self.readonly:
                conn.execute("PRAGMA wal_checkpoint(TRUNCATE)")
        except sqlite3.Error as err:
            log.warning("%s: could not checkpoint the write-ahead log (%s); the committed keyframes are kept "
                        "in %s-wal and the next open recovers them", self.path, err, self.path.name)
        finally:
            try:
                conn.close()
            except sqlite3.Error as err:
                log.warning("%s: closing: %s", self.path, err)

    def __enter__(self) -> MapStore:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    @property
    def is_open(self) -> bool:
        return self._conn is not None

    @property
    def conn(self) -> sqlite3.Connection:
        if self._conn is None:
            raise MapFileError(f"{self.path}: map file is closed")
        return self._conn

    # reading ----------------------------------------------------------------------------------

    def counts(self) -> dict[str, int]:
        return {t: int(self._query(f"SELECT count(*) FROM {t}")[0][0]) for t in ("vertices", "features",
                                                                                   "appearances", "edges")}

    def load(self) -> StoredMap:
        """Read the whole map (descriptors, appearance lists, vertices, edges), checking consistency."""
        vertices = self.vertex_records()
        blobs = self._query("SELECT id, descriptor FROM features ORDER BY id")
        n_feat = len(blobs)
        if blobs and (blobs[0][0] != 0 or blobs[-1][0] != n_feat - 1):
            raise MapFileError(f"{self.path}: damaged map file: feature ids are not dense")
        desc = np.frombuffer(b"".join(b[1] for b in blobs), np.uint8).reshape(-1, 128) if blobs \
            else np.zeros((0, 128), np.uint8)
        apps = self._query("SELECT feature, vertex, x0, y0 FROM appearances ORDER BY id")
        arr = np.array(apps, np.float64).reshape(-1, 4)
        app_feature = arr[:, 0].astype(np.intp)
        app_vertex = arr[:, 1].astype(np.intp)
        if len(vertices) and [v.id for v in vertices] != list(range(len(vertices))):
            raise MapFileError(f"{self.path}: damaged map file: vertex ids are not dense")
        owner = np.repeat(np.arange(len(vertices)), [v.app_count for v in vertices])
        if len(owner) != len(app_vertex) or (wrong := np.flatnonzero(owner != app_vertex)).size:
            row = int(wrong[0]) if len(owner) == len(app_vertex) else len(owner)
            raise MapDamagedError(f"{self.path}: appearances row {row}: its vertex does not own this row "
                                  f"(each vertex owns app_count rows from app_start)")
        if n_feat and len(np.unique(app_feature)) != n_feat:
            raise MapDamagedError(f"{self.path}: table features: a feature has no appearance")
        edges = self.edges()
        return StoredMap(vertices, desc, app_feature, app_vertex, arr[:, 2:4].copy(), edges)

    def edges(self) -> list[tuple[int, int, int]]:
        """Every edge (a, b, inliers), a < b."""
        return [(int(a), int(b), int(w)) for a, b, w in self._query("SELECT a, b, inliers FROM edges")]

    def vertex_records(self) -> list[VertexRecord]:
        """Every vertex (id, source, robot, camera, appearance range), checked."""
        pose = f", {', '.join(POSE_COLUMNS)}" if self.has_poses else ""
        rows = self._query(f"SELECT id, source, robot, camera, created, app_start, app_count{pose} FROM vertices "
                           "ORDER BY id")
        return [_vertex_record(tuple(r), f"{self.path}: vertices row {r[0]}") for r in rows]

    def vertex_appearances(self, vertex: VertexRecord) -> tuple[Appearances, NDArray[np.uint8]]:
        """The appearances of one vertex and their features' descriptors."""
        rows = self._query(
            "SELECT a.feature, a.px, a.py, a.x0, a.y0, a.scale, a.orientation, f.descriptor FROM appearances a "
            "JOIN features f ON f.id = a.feature WHERE a.id >= ? AND a.id < ? ORDER BY a.id",
            (vertex.app_start, vertex.app_start + vertex.app_count))
        num = np.array([r[:7] for r in rows], np.float64).reshape(-1, 7)
        desc = np.frombuffer(b"".join(r[7] for r in rows), np.uint8).reshape(-1, 128) if rows \
            else np.zeros((0, 128), np.uint8)
        return Appearances(num[:, 0].astype(np.intp), num[:, 1:3], num[:, 3:5], num[:, 5], num[:, 6]), desc

    def index_cache(self, params: str) -> tuple[bytes, int] | None:
        """The stored search graph when it was built with ``params``, and its feature count."""
        info = self.index_cache_info()
        if info is None or info[0] != params:
            return None
        features = info[1]
        try:
            size = self.conn.execute("SELECT length(data) FROM index_cache").fetchone()[0]
            if not isinstance(size, int) or size > index_cache_limit(features):
                log.warning("%s: search index cache of %s bytes for %d features is beyond the bound (%d): "
                            "rebuilding the index instead", self.path, size, features, index_cache_limit(features))
                return None
            data = self.conn.execute("SELECT data FROM index_cache").fetchone()[0]
        except sqlite3.Error as err:
            log.warning("%s: search index cache unreadable (%s): rebuilding the index instead", self.path, err)
            return None
        return (bytes(data), features) if isinstance(data, bytes) else None

    def index_cache_info(self) -> tuple[str, int] | None:
        """(params, features) of the stored search graph, without reading it."""
        try:
            rows = self.conn.execute("SELECT params, features FROM index_cache").fetchall()
        except sqlite3.Error:  # no cache table (read-only open of a file without one), or damaged
            return None
        if not rows or not isinstance(rows[0][0], str) or not isinstance(rows[0][1], int) or rows[0][1] < 0:
            return None
        return rows[0][0], rows[0][1]

    def write_index_cache(self, params: str, features: int, data: bytes) -> None:
        try:
            with _transaction(self.conn):
                self.conn.execute("INSERT OR REPLACE INTO index_cache VALUES (0, ?, ?, ?)", (params, features, data))
        except sqlite3.Error as err:
            raise _sqlite_error(self.path, err, "cannot write the search index cache") from err

    def graph_listing(self) -> tuple[list[tuple[int, str, str]], list[tuple[int, int, int]]]:
        """(id, source, robot) of every vertex and (a, b, inliers) of every edge, without features."""
        vertices = [(int(i), str(s), str(r)) for i, s, r in self._query("SELECT id, source, robot FROM vertices "
                                                                        "ORDER BY id")]
        edges = [(int(a), int(b), int(w)) for a, b, w in self._query("SELECT a, b, inliers FROM edges")]
        return vertices, edges

    def origins(self) -> dict[tuple[str, int], int]:
        """(robot, remote id) -> local vertex of every keyframe received from a team mate."""
        try:
            rows = self.conn.execute("SELECT robot, remote, vertex FROM origins").fetchall()
        except sqlite3.OperationalError:  # a map from before team mapping, opened read-only
            return {}
        return {(str(r), int(i)): int(v) for r, i, v in rows}

    def thumbnail(self, vertex: int) -> bytes | None:
        """The vertex's thumbnail, or None (none stored, or one that must not be decoded: warned)."""
        rows = self._query("SELECT thumbnail FROM vertices WHERE id = ?", (vertex,))
        if not rows or rows[0][0] is None:
            return None
        data = bytes(rows[0][0])
        problem = thumbnail_problem(data)
        if problem is not None:
            log.warning("%s: vertices row %d: thumbnail skipped: %s", self.path, vertex, problem)
            return None
        return data

    def _query(self, sql: str, params: Sequence[Any] = ()) -> list[Any]:
        try:
            return self.conn.execute(sql, params).fetchall()
        except sqlite3.Error as err:
            raise _sqlite_error(self.path, err, "cannot read the map file") from err

    # writing ----------------------------------------------------------------------------------

    def write_vertex(self, vertex: VertexRecord, new_descriptors: NDArray[np.uint8], first_new_feature: int,
                     appearances: Appearances, edges: Sequence[tuple[int, int, int]],
                     thumbnail: bytes | None = None, origin: tuple[str, int] | None = None) -> None:
        """One keyframe = one transaction: the vertex, its new features, appearances and edges
        (and, for a team mate's keyframe, its ``origin``: that robot's id and vertex id)."""
        if self.readonly:
            raise MapFileError(f"{self.path}: opened read-only")
        check_keyframe(f"keyframe {vertex.id} for {self.path}", new_descriptors, appearances.pixel,
                       appearances.canonical, appearances.scale, appearances.orientation)
        pose = vertex.pose
        pose_row = (None, None, None, None) if pose is None else (pose.frame, pose.x, pose.y, pose.theta)
        if pose is not None:
            pose_fields(pose_row, f"keyframe {vertex.id} for {self.path}")
        if thumbnail is not None and (problem := thumbnail_problem(thumbnail)) is not None:
            log.warning("keyframe %d for %s: thumbnail dropped: %s", vertex.id, self.path, problem)
            thumbnail = None
        conn = self.conn
        a0 = vertex.app_start
        app_rows = [(a0 + i, int(appearances.feature[i]), vertex.id, float(appearances.pixel[i, 0]),
                     float(appearances.pixel[i, 1]), float(appearances.canonical[i, 0]),
                     float(appearances.canonical[i, 1]), float(appearances.scale[i]),
                     float(appearances.orientation[i])) for i in range(len(appearances))]
        try:
            with _transaction(conn):
                conn.execute(f"INSERT INTO vertices ({', '.join(COLUMNS['vertices'])}) VALUES "
                             f"({', '.join('?' * len(COLUMNS['vertices']))})",
                             (vertex.id, vertex.source, vertex.robot, json.dumps(camera_to_dict(vertex.camera)),
                              vertex.created, vertex.app_start, vertex.app_count, thumbnail, *pose_row))
                conn.executemany("INSERT INTO features VALUES (?, ?)",
                                 [(first_new_feature + i, d.tobytes()) for i, d in enumerate(new_descriptors)])
                conn.executemany("INSERT INTO appearances VALUES (?, ?, ?, ?, ?, ?, ?, ?, ?)", app_rows)
                conn.executemany("INSERT OR REPLACE INTO edges VALUES (?, ?, ?)",
                                 [(min(a, b), max(a, b), w) for a, b, w in edges])
                if origin is not None:
                    conn.execute("INSERT INTO origins VALUES (?, ?, ?)", (origin[0], origin[1], vertex.id))
        except sqlite3.Error as err:
            raise _sqlite_error(self.path, err, f"cannot write keyframe {vertex.id}") from err

    def write_edges(self, edges: Sequence[tuple[int, int, int]]) -> None:
        """Edges alone (map merge), one transaction."""
        try:
            with _transaction(self.conn):
                self.conn.executemany("INSERT OR REPLACE INTO edges VALUES (?, ?, ?)",
                                      [(min(a, b), max(a, b), w) for a, b, w in edges])
        except sqlite3.Error as err:
            raise _sqlite_error(self.path, err, "cannot write edges") from err


def _sidecars(p: Path) -> tuple[Path, Path]:
    return p.with_name(p.name + "-wal"), p.with_name(p.name + "-shm")


def _connect(p: Path, readonly: bool) -> sqlite3.Connection:
    """A connection to ``p``; read-only: ``immutable=1`` unless a ``-wal`` is there (module doc)."""
    # check_same_thread=False: one owner thread at a time, not always the opener's (see create())
    if not readonly:
        return sqlite3.connect(str(p), isolation_level=None, check_same_thread=False)
    mode = "mode=ro" if _sidecars(p)[0].exists() else "immutable=1"
    return sqlite3.connect(f"{p.resolve().as_uri()}?{mode}", uri=True, isolation_level=None, check_same_thread=False)


def _check(conn: sqlite3.Connection, p: Path, integrity: bool) -> dict[str, Any]:
    """Application id, schema version, tables, page integrity, then every record; the meta."""
    app_id = conn.execute("PRAGMA application_id").fetchone()[0]
    if app_id != APPLICATION_ID:
        raise MapFileError(f"{p}: not an onboard map file (foreign SQLite database)")
    version = conn.execute("PRAGMA user_version").fetchone()[0]
    if version != SCHEMA_VERSION:
        raise MapFileError(f"{p}: map schema version {version}, this onboard reads version {SCHEMA_VERSION}")
    names = {r[0] for r in conn.execute("SELECT name FROM sqlite_master WHERE type = 'table'")}
    missing = [t for t in TABLES if t not in names]
    if missing:
        raise MapDamagedError(f"{p}: damaged map file: missing table {missing[0]}")
    if integrity:
        problems = [str(r[0]) for r in conn.execute(f"PRAGMA quick_check({INTEGRITY_PROBLEMS})")]
        if problems != ["ok"]:
            first = "; ".join(q[:100] for q in problems[:INTEGRITY_PROBLEMS])
            raise MapDamagedError(f"{p}: corrupt map file: SQLite's integrity check found damaged pages "
                                  f"(first: {first}); restore the file from a copy")
    meta = validate_open(conn, str(p))
    if meta["schema_version"] != SCHEMA_VERSION:
        raise MapDamagedError(f"{p}: meta 'schema_version' is {meta['schema_version']}, the file says "
                              f"{SCHEMA_VERSION}")
    return meta


def _probe_write(conn: sqlite3.Connection) -> None:
    """Prove the map can be written (an update rolled back), so a read-only file or place fails at
    open, before the robot drives, not at the first new vertex; also adds the cache table."""
    conn.execute(INDEX_CACHE)
    conn.execute(ORIGINS)
    conn.execute("BEGIN IMMEDIATE")
    try:
        conn.execute("UPDATE meta SET value = value WHERE key = 'schema_version'")
    finally:
        conn.execute("ROLLBACK")


def _add_pose_columns(conn: sqlite3.Connection) -> None:
    """A map made before vertices had poses gets the (NULL) pose columns, so new keyframes keep theirs."""
    if has_pose_columns(conn):
        return
    with _transaction(conn):
        for column, kind in zip(POSE_COLUMNS, ("TEXT", "REAL", "REAL", "REAL"), strict=True):
            conn.execute(f"ALTER TABLE vertices ADD COLUMN {column} {kind}")


def _vertex_record(row: tuple[Any, ...], where: str) -> VertexRecord:
    """A vertices row (id .. app_count, then the pose columns when the file has them), checked."""
    pose = pose_fields(row[7:], where) if len(row) > 7 else None
    return VertexRecord(*vertex_fields(row[:7], where), pose=None if pose is None else VertexPose(*pose))


def _sqlite_error(p: Path, err: sqlite3.Error, doing: str) -> MapFileError:
    """The MapFileError for a sqlite3 error: disk full and read-only places get their own words."""
    name = str(getattr(err, "sqlite_errorname", ""))
    if name.startswith("SQLITE_FULL"):
        return MapWriteError(f"{p}: {doing}: the disk is full (free space on {p.resolve().parent}); "
                             f"every keyframe committed before stays in the map")
    if name.startswith("SQLITE_READONLY") or (name.startswith("SQLITE_CANTOPEN") and not _writable(p)):
        return MapWriteError(f"{p}: {doing}: the map file or its directory is read-only ({err}); open it "
                             f"read-only, or give write permission")
    if name.startswith(("SQLITE_CORRUPT", "SQLITE_NOTADB")):
        return MapDamagedError(f"{p}: corrupt or truncated map file ({doing}: {err})")
    return MapFileError(f"{p}: {doing} ({err})")


def _writable(p: Path) -> bool:
    return os.access(p.resolve().parent, os.W_OK) and (not p.exists() or os.access(p, os.W_OK))


def _configure(conn: sqlite3.Connection, synchronous: str) -> None:
    if synchronous not in ("FULL", "NORMAL", "OFF"):
        raise ValueError(f"synchronous={synchronous!r}: expected FULL, NORMAL or OFF")
    conn.execute("PRAGMA journal_mode = WAL")
    conn.execute(f"PRAGMA synchronous = {synchronous}")
    conn.execute("PRAGMA foreign_keys = ON")


@contextmanager
def _transaction(conn: sqlite3.Connection) -> Iterator[None]:
    conn.execute("BEGIN IMMEDIATE")
    try:
        yield
        conn.execute("COMMIT")  # in WAL mode the pages are written here: a full disk fails here
    except BaseException:
        if conn.in_transaction:  # SQLite rolls back by itself on some errors (SQLITE_FULL)
            conn.execute("ROLLBACK")
        raise
