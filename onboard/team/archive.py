"""The map file as the team's archive: any vertex it holds, read back as a keyframe message.

The network thread (:mod:`onboard.team.link`) reads the map through its *own* read-only SQLite
connection (WAL: readers see every committed keyframe and never block the writer), so the
perception thread stays the map's one writer and owner. A vertex's origin is the ``origins``
row of a team mate's keyframe, else (robot, vertex id) of this robot: the robot's own.
"""

from __future__ import annotations

import sqlite3
import time
from pathlib import Path

import numpy as np

from onboard.team.codec import MAX_EDGES, Keyframe, encode
from onboard.vision.mapcheck import vertex_fields
from onboard.vision.mapstore import MapStore, VertexRecord


class Archive:
    """A read-only view of a map being written, owned by one thread (``close()`` when done)."""

    def __init__(self, path: Path, meta: dict[str, object], robot: str) -> None:
        self.robot = robot
        conn = sqlite3.connect(f"{path.resolve().as_uri()}?mode=ro", uri=True, check_same_thread=False)
        self.store = MapStore(path, conn, True, dict(meta))

    def close(self) -> None:
        self.store.close()

    def origins(self) -> dict[int, tuple[str, int]]:
        """Local vertex -> origin of every vertex of the map (own vertices: this robot, their id)."""
        received = {v: o for o, v in self.store.origins().items()}
        n = int(self.store.conn.execute("SELECT count(*) FROM vertices").fetchone()[0])
        return {v: received.get(v, (self.robot, v)) for v in range(n)}

    def recent(self, seconds: float) -> set[int]:
        """Local vertices inserted less than ``seconds`` ago (by this map's clock)."""
        rows = self.store.conn.execute("SELECT id FROM vertices WHERE created > ?", (time.time() - seconds,))
        return {int(r[0]) for r in rows}

    def held(self) -> dict[str, list[int]]:
        """Robot -> the sorted vertex ids (theirs) this map holds."""
        out: dict[str, list[int]] = {}
        for robot, remote in self.origins().values():
            out.setdefault(robot, []).append(remote)
        return {r: sorted(ids) for r, ids in out.items()}

    def keyframe(self, vertex: int, origins: dict[int, tuple[str, int]], flags: int = 0) -> bytes:
        """The message of local ``vertex`` (its edges' other ends named by origin)."""
        rec = self._record(vertex)
        apps, desc = self.store.vertex_appearances(rec)
        rows = self.store.conn.execute("SELECT a, b, inliers FROM edges WHERE a = ? OR b = ? "
                                       "ORDER BY inliers DESC LIMIT ?", (vertex, vertex, MAX_EDGES)).fetchall()
        edges = tuple((*origins[b if a == vertex else a], int(w)) for a, b, w in rows
                      if (b if a == vertex else a) in origins)
        robot, remote = origins[vertex]
        kf = Keyframe(robot, remote, rec.source, rec.robot, rec.camera, desc, apps.pixel.astype(np.float32),
                      apps.canonical.astype(np.float32), apps.scale.astype(np.float32),
                      apps.orientation.astype(np.float32), edges, self.store.thumbnail(vertex), time.time(), flags)
        return encode(kf)

    def _record(self, vertex: int) -> VertexRecord:
        row = self.store.conn.execute("SELECT id, source, robot, camera, created, app_start, app_count "
                                      "FROM vertices WHERE id = ?", (vertex,)).fetchone()
        if row is None:
            raise KeyError(f"vertex {vertex} is not in {self.store.path}")
        return VertexRecord(*vertex_fields(tuple(row), f"{self.store.path}: vertices row {vertex}"))
