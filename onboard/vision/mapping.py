"""Localize-or-insert, the per-frame mapping step (paper IV-B): the :class:`Mapper`.

"Given a graph and its feature database, the robot captures an image and extracts its SIFT
features. If a vertex with the same image already exists, that vertex is the location of the
robot. Otherwise new features are pushed into the database, and a new vertex is created and
inserted after generating the necessary edges towards similar vertices." Mapping, tracking and
global localization are this one procedure; :meth:`Mapper.localize` is its read-only half.

Keyframe policy (paper IV-B, ``vision.keyframe``): a frame becomes a vertex only when no vertex,
the last inserted one included, shares more than ``max_shared_features`` verified matches
(inliers) with it, and it has at least ``min_features`` features. The "preset number of features
in common" is also relative to the view: the frame's inliers must have fallen to
``shared_fraction`` of the most inliers an earlier frame verified since the last insertion (the
tracked overlap, as a keyframe tracker's rule; for the first frame after an insertion, the
keyframe before's), so a sparse place whose views never share 100 inliers does not become a
vertex at every frame. A frame that verifies against no vertex starts a new place only when it
verifies against the frame before it (``confirm_new_places``): a blank wall's noise features
repeat in no other frame, and without the check every such frame became an isolated vertex
that splits later votes. With ``require_link`` it must also be similar (>= ``min_inliers``) to
the last inserted vertex, the paper's literal rule; without it a frame similar to nothing
starts a new part of the map (a new place, or a kidnap).
Edges go to every verified vertex among the ``max_edge_candidates`` best-voted, weight = inliers,
except to a keyframe of the same mapping run that odometry puts too far away to be this place
(``odometry_gate_m`` plus ``odometry_drift`` times the distance driven since it): identical
fixtures at two places verify as one (issue 12), and odometry tells them apart within its drift.
"""

from __future__ import annotations

import dataclasses
import functools
import logging
import threading
import time
from collections import OrderedDict
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import cv2
import numpy as np
from numpy.typing import NDArray

from onboard.config import Config, MapConfig, VisionConfig
from onboard.errors import MapFileError
from onboard.vision.camera import CameraModel
from onboard.vision.featuredb import FeatureDB
from onboard.vision.features import FeatureExtractor, Features
from onboard.vision.geometry import RansacParams
from onboard.vision.graph import AppearanceGraph
from onboard.vision.localize import Evidence, Localizer, LocalizeResult, Query, result_from, views_agree
from onboard.vision.mapstore import Appearances, MapStore, VertexPose, VertexRecord

log = logging.getLogger(__name__)

#: thumbnail width stored per vertex for ``map draw`` (JPEG, a few kB)
THUMB_WIDTH = 96
#: vertices whose appearances features_of keeps in memory
FEATURES_CACHE = 32

Frame = NDArray[np.uint8] | Features | Query


@dataclass(frozen=True)
class VertexFeatures:
    """A vertex's appearances (for matching the current frame against a waypoint, match_ratio)."""

    vertex: int
    source: str
    robot: str
    camera: CameraModel
    feature: NDArray[np.intp]  # DB feature ids
    descriptors: NDArray[np.uint8]  # (N, 128)
    canonical: NDArray[np.float64]  # (N, 2) zero-tilt normalized
    pixel: NDArray[np.float64]  # (N, 2) in the vertex's own camera
    scale: NDArray[np.float64]
    orientation: NDArray[np.float64]

    def __len__(self) -> int:
        return len(self.feature)

    @functools.cached_property
    def angular_size(self) -> NDArray[np.float64]:
        """Each appearance's angular size in the vertex's camera (rad; the servo's scale vote)."""
        return self.camera.angular_size(self.pixel, self.scale)


def map_settings(vision: VisionConfig, map_cfg: MapConfig) -> dict[str, Any]:
    """Feature settings recorded in a new map's meta."""
    return {"sift": dataclasses.asdict(vision.sift), "ratio": vision.ratio, "db_rule": map_cfg.db_rule,
            "descriptor": "sift-uint8-128"}


class Mapper:
    """The map in memory (DB + graph) over its file, for one robot and camera.

    ``Mapper(store, camera, vision, robot)``; ``process(frame, source)`` per frame while
    mapping, ``localize(frame)`` read-only, ``features_of(vertex)`` for navigation.
    """

    def __init__(self, store: MapStore, camera: CameraModel, vision: VisionConfig | None = None,
                 robot: str = "robot", map_cfg: MapConfig | None = None) -> None:
        self.store = store
        self.camera = camera
        self.vision = vision or VisionConfig()
        self.robot = robot
        cfg = map_cfg or MapConfig()
        rule = store.meta.get("settings", {}).get("db_rule", cfg.db_rule)
        self.map_cfg = dataclasses.replace(cfg, db_rule=rule)  # the map's own rule governs its DB
        self.params = RansacParams.from_config(self.vision)
        self.db = FeatureDB(self.map_cfg, self.vision.ratio)
        self.graph = AppearanceGraph()
        self.vertices: list[VertexRecord] = []
        self._focal: list[float] = []
        self.localizer = Localizer(self.db, self._focal.__getitem__, self.params, self.vision.max_candidates,
                                   self.vision.pool_votes, appearances_of=self.features_of,
                                   direct_candidates=self.vision.direct_candidates,
                                   min_direct_votes=self.vision.min_direct_votes, ratio=self.vision.ratio,
                                   min_spread=self.vision.min_inlier_spread)
        self.last_inserted: int | None = None
        #: the most inliers a frame verified since the last insertion (the keyframe's tracked overlap),
        #: and that of the keyframe before (the reference until a frame has been tracked)
        self.tracked_peak = 0
        self.previous_peak = 0
        #: the frame process() saw last (a new place must verify against it)
        self.previous: Query | None = None
        #: odometry in this session: the last pose process() was given, the distance driven
        #: since the first, and that distance when each keyframe of this session was inserted
        self.last_pose: VertexPose | None = None
        self.odometer = 0.0
        self.driven_at: dict[int, float] = {}
        self._extractor: FeatureExtractor | None = None
        self._cache: OrderedDict[int, VertexFeatures] = OrderedDict()
        self._cache_lock = threading.Lock()
        self._load()

    @classmethod
    def open(cls, path: str | Path, cfg: Config, *, readonly: bool = False, create: bool = True,
             synchronous: str = "FULL") -> Mapper:
        """Open ``path`` (or create it when absent and ``create``) for the robot and camera of ``cfg``."""
        camera = CameraModel.from_config(cfg.camera)
        p = Path(path)
        if not p.exists() and create and not readonly:
            store = MapStore.create(p, robot=cfg.robot.name, camera=camera,
                                    settings=map_settings(cfg.vision, cfg.map), synchronous=synchronous)
        else:
            store = MapStore.open(p, readonly=readonly, synchronous=synchronous)
        try:
            return cls(store, camera, cfg.vision, cfg.robot.name, cfg.map)
        except BaseException:
            store.close()
            raise

    def close(self) -> None:
        """Store the search graph (so the next open skips the rebuild), then close the file."""
        try:
            if not self.store.readonly and self.store.is_open:
                self._save_index()
        except MapFileError as err:  # an accelerator: losing it costs the next open a rebuild, no data
            log.warning("search index cache not stored (%s); the next open rebuilds the index", err)
        finally:
            self.store.close()

    def _save_index(self) -> None:
        if self.store.index_cache_info() == (self.db.index.cache_params, self.n_features):
            return
        data = self.db.index.serialize()
        if data is not None:
            self.store.write_index_cache(self.db.index.cache_params, len(self.db.index), data)

    def __enter__(self) -> Mapper:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()

    def _load(self) -> None:
        t0 = time.perf_counter()
        stored = self.store.load()
        for v in stored.vertices:
            self._add_vertex_record(v)
        self.db.load(stored.descriptors, stored.app_feature, stored.app_vertex, stored.app_canonical,
                     self.store.index_cache(self.db.index.cache_params))
        for a, b, w in stored.edges:
            if not (0 <= a < len(self.vertices) and 0 <= b < len(self.vertices)):
                raise MapFileError(f"{self.store.path}: damaged map file: edge {a}-{b} to a missing vertex")
            self._add_edge(a, b, w)
        if stored.vertices:
            log.info("%s: %d vertices, %d features loaded in %.2f s (%s index)", self.store.path,
                     len(self.vertices), self.db.n_features, time.perf_counter() - t0, self.db.index.kind)

    def _add_vertex_record(self, v: VertexRecord) -> None:
        self.vertices.append(v)
        self._focal.append(float(np.sqrt(v.camera.fx * v.camera.fy)))
        self.graph.add_vertex(v.id, v.source)

    def _add_edge(self, a: int, b: int, w: int) -> None:
        self.graph.add_edge(a, b, w)
        self.db.link(a, b)

    # sizes ------------------------------------------------------------------------------------

    @property
    def n_vertices(self) -> int:
        return len(self.vertices)

    @property
    def n_features(self) -> int:
        return self.db.n_features

    @property
    def n_edges(self) -> int:
        return self.graph.n_edges

    def vertex(self, vertex: int) -> VertexRecord:
        if not 0 <= vertex < len(self.vertices):
            raise KeyError(f"vertex {vertex} is not in the map ({len(self.vertices)} vertices)")
        return self.vertices[vertex]

    # per frame --------------------------------------------------------------------------------

    def query(self, frame: Frame, camera: CameraModel | None = None) -> Query:
        """Features of a frame (grey/BGR image, Features in pixels, or a ready Query)."""
        if isinstance(frame, Query):
            return frame
        cam = camera or self.camera
        if isinstance(frame, Features):
            return Query.from_features(frame, cam)
        if self._extractor is None:
            self._extractor = FeatureExtractor(self.vision.sift)
        return Query.from_features(self._extractor.extract(frame), cam)

    def localize(self, frame: Frame, camera: CameraModel | None = None, *, refine: bool = False) -> LocalizeResult:
        """Where is this frame: the nearest verified view (:meth:`Localizer.nearest`)? Never changes
        the map. ``refine``: LM-polish the chosen view's E/epipoles."""
        return self.localizer.localize(self.query(frame, camera), self.n_vertices, refine, self.graph.neighbours)[0]

    def process(self, frame: Frame, source: str, camera: CameraModel | None = None, *,
                image: NDArray[np.uint8] | None = None, pose: VertexPose | None = None) -> LocalizeResult:
        """Localize, and insert the frame as a keyframe when the policy says so (one transaction).

        ``image``: the camera image the features came from, when ``frame`` is only features (the
        robot's loop hands a Query); a new vertex stores its thumbnail for ``map draw``.
        ``pose``: the robot's odometry when the frame was taken (the robot's loop knows it); a
        new vertex stores it, and ``map draw`` lays the map out by it.
        """
        q = self.query(frame, camera)
        res, ev = self.localizer.localize(q, self.n_vertices)
        previous, self.previous = self.previous, q
        self._drive_to(pose)
        if res.status == "no_features" or len(q) < self.vision.keyframe.min_features:
            return res
        if ev is None:  # empty map: the first keyframe
            return self._insert_keyframe(q, source, None, _picture(frame, image), res.status, pose)
        kf = self.vision.keyframe
        max_shared = self._max_shared()
        self.tracked_peak = max(self.tracked_peak, res.inliers)
        if res.inliers > max_shared:
            return res  # a vertex already shows this view
        if not res.ok and kf.confirm_new_places and (
                previous is None or not views_agree(q, previous, self.params, self.vision.ratio)):
            return res  # verifies against nothing, not even the frame before: noise, not a place
        last = self.last_inserted
        if kf.require_link and last is not None:
            if ev.votes_for(last) < self.params.min_inliers:
                return res
            link = self.localizer.verify(ev, last)
            if not link.accepted:
                return res
            if link.inliers > kf.max_shared_features:
                return result_from(ev, self.params.min_inliers)
        return self._insert_keyframe(q, source, ev, _picture(frame, image), res.status, pose)

    def _insert_keyframe(self, q: Query, source: str, ev: Evidence | None, picture: NDArray[np.uint8] | None,
                         status: str, pose: VertexPose | None) -> LocalizeResult:
        """Insert a frame of this session's mapping run, and note the distance driven when it was taken."""
        res = self._insert(q, source, ev, picture, status, pose=pose)
        if pose is not None and res.vertex is not None:
            self.driven_at[res.vertex] = self.odometer
        return res

    def _drive_to(self, pose: VertexPose | None) -> None:
        """Count the distance odometry says the robot drove since the last pose it gave."""
        if pose is None:
            return
        last, self.last_pose = self.last_pose, pose
        if last is not None and last.frame == pose.frame:
            self.odometer += float(np.hypot(pose.x - last.x, pose.y - last.y))

    def _odometry_allows(self, vertex: int, pose: VertexPose | None) -> bool:
        """Whether an edge from the keyframe at ``pose`` to ``vertex`` fits odometry: always, unless
        both are keyframes of this session's run and lie farther apart than the gate
        (``odometry_gate_m`` + ``odometry_drift`` x the distance driven between them)."""
        kf = self.vision.keyframe
        there = self.vertices[vertex].pose
        if kf.odometry_gate_m <= 0 or pose is None or there is None or there.frame != pose.frame \
                or vertex not in self.driven_at:
            return True
        driven = self.odometer - self.driven_at[vertex]
        return bool(np.hypot(pose.x - there.x, pose.y - there.y) <= kf.odometry_gate_m + kf.odometry_drift * driven)

    def _max_shared(self) -> float:
        """The inliers above which a frame adds nothing: ``max_shared_features``, or less when the
        views tracked so far shared few: ``shared_fraction`` of ``tracked_peak`` (of
        ``previous_peak`` for the first frame after an insertion, which has no reference yet)."""
        kf = self.vision.keyframe
        relative = kf.shared_fraction * (self.tracked_peak or self.previous_peak)
        return min(kf.max_shared_features, relative) if relative > 0 else kf.max_shared_features

    def insert(self, frame: Frame, source: str, camera: CameraModel | None = None,
               robot: str | None = None, thumbnail: bytes | None = None, *,
               image: NDArray[np.uint8] | None = None, pose: VertexPose | None = None,
               origin: tuple[str, int] | None = None) -> LocalizeResult:
        """Insert a frame as a vertex regardless of the keyframe policy (map merge, goals, team).

        The vertex's thumbnail: ``thumbnail`` as given (merge copies it), else made from ``image``
        or from ``frame`` when that is an image. ``pose``: where odometry put the robot when the
        frame was taken, when known (merge copies it; a goal photo has none). ``origin``: a team
        mate's keyframe's (robot id, vertex id there), stored in the same transaction.
        """
        q = self.query(frame, camera)
        res, ev = self.localizer.localize(q, self.n_vertices)
        if res.status == "no_features":
            return res
        return self._insert(q, source, ev, _picture(frame, image), res.status, robot, thumbnail, pose, origin)

    def add_edges(self, edges: list[tuple[int, int, int]]) -> None:
        """Join existing vertices (a, b, inliers) in one transaction (map merge)."""
        for a, b, _ in edges:
            self.vertex(a)
            self.vertex(b)
        stronger = [(a, b, w) for a, b, w in edges if w > (self.graph.weight(a, b) or 0)]
        self.store.write_edges(stronger)  # the file keeps the strongest, like the graph
        for a, b, w in stronger:
            self._add_edge(a, b, w)

    def _insert(self, q: Query, source: str, ev: Evidence | None, picture: NDArray[np.uint8] | None, status: str,
                robot: str | None = None, thumbnail: bytes | None = None,
                pose: VertexPose | None = None, origin: tuple[str, int] | None = None) -> LocalizeResult:
        if self.store.readonly:
            raise MapFileError(f"{self.store.path}: opened read-only, cannot insert a vertex")
        vid = len(self.vertices)
        n = len(q)
        matched_q = ev.matches.query if ev is not None else np.zeros(0, np.intp)
        matched_f = ev.matches.feature if ev is not None else np.zeros(0, np.intp)
        edges: list[tuple[int, int]] = []
        if ev is not None:
            self.localizer.verify_candidates(ev, self.vision.keyframe.max_edge_candidates, exhaustive=True)
            edges = sorted(((v.vertex, v.inliers) for v in ev.verified.values()
                            if v.accepted and self._odometry_allows(v.vertex, pose)), key=lambda e: -e[1])
        new_mask = np.ones(n, bool)
        new_mask[matched_q] = False
        new_q = np.flatnonzero(new_mask)
        rows = np.concatenate((matched_q, new_q))
        first_new = self.db.n_features
        feature = np.concatenate((matched_f, np.arange(first_new, first_new + len(new_q)))).astype(np.intp)
        f = q.features
        apps = Appearances(feature, f.xy[rows].astype(np.float64), q.canonical[rows],
                           f.scale[rows].astype(np.float64), f.orientation[rows].astype(np.float64))
        rec = VertexRecord(vid, source, robot or self.robot, q.camera, time.time(), self.db.n_appearances, n, pose)
        self.store.write_vertex(rec, f.descriptors[new_q], first_new, apps,
                                [(vid, v, w) for v, w in edges], thumbnail or make_thumbnail(picture), origin)
        # committed: now the in-memory map follows
        self._add_vertex_record(rec)
        self.db.add_appearances(vid, matched_f, q.canonical[matched_q])
        self.db.add_features(vid, f.descriptors[new_q], q.canonical[new_q])
        for v, w in edges:
            self._add_edge(vid, v, w)
        self.last_inserted = vid
        self.previous_peak, self.tracked_peak = self.tracked_peak or self.previous_peak, 0
        if ev is None:
            return LocalizeResult(status, vid, inserted=True, n_features=n)
        return result_from(ev, self.params.min_inliers, vertex=vid, inserted=True, edges=tuple(edges))

    # navigation -------------------------------------------------------------------------------

    def features_of(self, vertex: int) -> VertexFeatures:
        """The appearances of ``vertex``: descriptors and canonical coordinates (+ pixels, scale...)."""
        with self._cache_lock:  # localization (the perception thread) reads them too
            if vertex in self._cache:
                self._cache.move_to_end(vertex)
                return self._cache[vertex]
            rec = self.vertex(vertex)
            apps, desc = self.store.vertex_appearances(rec)
            vf = VertexFeatures(rec.id, rec.source, rec.robot, rec.camera, apps.feature, desc, apps.canonical,
                                apps.pixel, apps.scale, apps.orientation)
            self._cache[vertex] = vf
            if len(self._cache) > FEATURES_CACHE:
                self._cache.popitem(last=False)
            return vf

    def view_of(self, vertex: int) -> Query:
        """The view a vertex was taken with, as a query: its stored features, canonical
        coordinates and camera (a navigation goal given as a vertex instead of a photo)."""
        vf = self.features_of(vertex)
        features = Features(vf.pixel.astype(np.float32), vf.scale.astype(np.float32),
                            vf.orientation.astype(np.float32), vf.descriptors)
        return Query(features, vf.canonical, vf.camera)


def _picture(frame: Frame, image: NDArray[np.uint8] | None) -> NDArray[np.uint8] | None:
    """The camera image behind a frame: ``image`` when given, else the frame if it is one."""
    if image is not None:
        return image
    return frame if isinstance(frame, np.ndarray) else None


def make_thumbnail(image: NDArray[np.uint8] | None) -> bytes | None:
    """A vertex's thumbnail: the image scaled to THUMB_WIDTH wide, as JPEG (None without an image)."""
    if image is None or image.size == 0:
        return None
    h, w = image.shape[:2]
    small = cv2.resize(image, (THUMB_WIDTH, max(1, round(h * THUMB_WIDTH / w))), interpolation=cv2.INTER_AREA)
    ok, buf = cv2.imencode(".jpg", small, [cv2.IMWRITE_JPEG_QUALITY, 80])
    return bytes(buf) if ok else None
