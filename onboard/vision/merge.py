"""Merging maps built by different robots (the paper's future work, Section VI).

``merge_maps(A, B, OUT)`` copies A, then inserts B's vertices one by one into it with the same
localization procedure the robot uses (paper IV-B): each of B's images is matched against the
growing DB, its matched features become appearances of A's features, the rest new features,
and edges are created to every vertex the RANSAC verification accepts, so places seen by both
robots get joined. B's own edges are kept. Robots, cameras and sources of every vertex stay
as they were recorded (features are stored in canonical zero-tilt coordinates, so the cameras
may differ).
"""

from __future__ import annotations

import logging
import sqlite3
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import numpy as np
from numpy.typing import NDArray

from onboard.config import MapConfig, VisionConfig
from onboard.errors import MapFileError
from onboard.vision.camera import CameraModel
from onboard.vision.features import Features
from onboard.vision.localize import LocalizeResult, Query
from onboard.vision.mapping import Mapper
from onboard.vision.mapstore import MapStore, StoredMap, VertexPose, camera_from_dict

log = logging.getLogger(__name__)


@dataclass(frozen=True)
class MergeResult:
    vertices: int
    features: int
    edges: int
    cross_edges: int  # edges between a vertex of A and a vertex of B
    vertex_map: dict[int, int]  # B's vertex id -> id in the merged map


def merge_maps(a: str | Path, b: str | Path, out: str | Path, vision: VisionConfig | None = None,
               map_cfg: MapConfig | None = None,
               progress: Callable[[int, int], None] | None = None) -> MergeResult:
    """Write OUT = A + B, B's vertices linked into A by localization; A and B are not changed."""
    a, b, out = Path(a), Path(b), Path(out)
    if out.exists():
        raise MapFileError(f"{out}: already exists (choose another -o)")
    with MapStore.open(a, readonly=True) as src_a, MapStore.open(b, readonly=True) as src_b:
        stored_b = src_b.load()  # checks B before anything is written
        dst = sqlite3.connect(str(out))
        try:
            src_a.conn.backup(dst)
        except sqlite3.Error as err:
            raise MapFileError(f"{out}: cannot write ({err})") from err
        finally:
            dst.close()
        try:
            return _link(src_b, stored_b, out, vision, map_cfg, progress, src_a.meta)
        except BaseException:
            for f in (out, out.with_name(out.name + "-wal"), out.with_name(out.name + "-shm")):
                f.unlink(missing_ok=True)
            raise


def insert_other(mapper: Mapper, descriptors: NDArray[np.uint8], pixel: NDArray[np.floating[Any]],
                 canonical: NDArray[np.floating[Any]], scale: NDArray[np.floating[Any]],
                 orientation: NDArray[np.floating[Any]], camera: CameraModel, source: str, robot: str,
                 thumbnail: bytes | None, origin: tuple[str, int] | None = None,
                 pose: VertexPose | None = None) -> LocalizeResult:
    """Insert another robot's vertex (its stored features) into ``mapper`` through localization
    (paper IV-B): its matched features become appearances of the map's features, the rest new
    features, with edges to every vertex the verification accepts. Map merge and the team's
    received keyframes (``origin``: the sender's robot id and vertex id) both come this way;
    ``pose``: the vertex's odometry pose in its own robot's frame, when known."""
    feats = Features(np.asarray(pixel, np.float32), np.asarray(scale, np.float32),
                     np.asarray(orientation, np.float32), descriptors)
    return mapper.insert(Query(feats, np.asarray(canonical, np.float64), camera), source, robot=robot,
                         thumbnail=thumbnail, origin=origin, pose=pose)


def _link(src_b: MapStore, stored_b: StoredMap, out: Path, vision: VisionConfig | None, map_cfg: MapConfig | None,
          progress: Callable[[int, int], None] | None, meta: dict[str, Any]) -> MergeResult:
    mapper = Mapper(MapStore.open(out), camera_from_dict(meta["camera"]), vision, str(meta["robot"]), map_cfg)
    n_a = mapper.n_vertices
    cross = 0
    vertex_map: dict[int, int] = {}
    try:
        for i, rec in enumerate(stored_b.vertices):
            apps, desc = src_b.vertex_appearances(rec)
            res = insert_other(mapper, desc, apps.pixel, apps.canonical, apps.scale, apps.orientation, rec.camera,
                               rec.source, rec.robot, src_b.thumbnail(rec.id), pose=rec.pose)
            if res.vertex is None:
                raise MapFileError(f"{src_b.path}: vertex {rec.id} has no features")
            vertex_map[rec.id] = res.vertex
            cross += sum(1 for v, _ in res.edges if v < n_a)
            if progress is not None:
                progress(i + 1, len(stored_b.vertices))
        mapper.add_edges([(vertex_map[x], vertex_map[y], w) for x, y, w in stored_b.edges])
        log.info("merged %d + %d vertices into %s: %d edges join the two maps", n_a, len(vertex_map), out, cross)
        return MergeResult(mapper.n_vertices, mapper.n_features, mapper.n_edges, cross, vertex_map)
    finally:
        mapper.close()
