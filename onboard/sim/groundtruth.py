"""Scoring against the simulation's ground truth: camera pose errors and wrong-place acceptances.

What a wrong place is depends on what an acceptance claims (issue 12):

* A *localization* (``localize``; and ``goal``, the goal image placed at a vertex) claims "the
  robot's camera is at this vertex's camera". It is wrong when that camera (the true pose of the
  keyframe the vertex was made from) is more than :data:`WRONG_PLACE_M` or
  :data:`WRONG_PLACE_DEG` from the robot's true camera: the issue's rule.
* An *edge* between keyframes (``link``), a sweep that *found* its waypoint, and a *skip* to the
  next-but-one waypoint claim "these two views see the same scene" (paper IV-A: edges join
  "sufficiently similar images"; the servo then drives from one view to the other). Two
  keyframes 2 m apart looking down one corridor see the same walls and are rightly linked, so
  distance is not the test: the claim is wrong when the two cameras do not see the same part of
  the world. The renderer knows what every pixel sees (:func:`onboard.sim.render.surface`): the
  visible surface points fall into :data:`CELL_M` cells of the world, and two views are
  *covisible* when at least :data:`COVISIBLE_SHARE` of the smaller view's cells are also in the
  other's. A poster seen at two places lies in different cells, so aliasing is caught.

Distances are on the ground plane (:func:`pose_error`).
"""

from __future__ import annotations

import math
from collections.abc import Iterable, Mapping
from dataclasses import dataclass, field

import numpy as np

from onboard.sim.pose import CameraPose
from onboard.sim.render import surface
from onboard.sim.world import World
from onboard.vision.camera import CameraModel

WRONG_PLACE_M = 1.0
WRONG_PLACE_DEG = 45.0
#: acceptances that claim the robot is at the vertex (scored by distance and heading)
AT_VERTEX = ("localize", "goal")
#: size of the world cells that decide whether two views see the same place, m
CELL_M = 0.2
#: covisible: this share of the smaller view's cells seen by both. Measured (issue 12): the
#: default world's mapping edges, all between views of one corridor, share 0.32 or more; two views
#: of the same poster at two places share none
COVISIBLE_SHARE = 0.1
#: pixels sampled per row and column for the cells (every 4th: 80 x 60 rays at 320 x 240)
CELL_STRIDE = 4
#: wrong acceptances listed in a summary (the count is always complete)
LISTED = 10


def pose_error(a: CameraPose, b: CameraPose) -> tuple[float, float]:
    """Ground-plane distance (m) and heading difference (deg) between two cameras.

    A planar robot cannot change its camera's height, so the height difference of two robots'
    cameras is not an error.
    """
    d = float(np.hypot(*(a.position[:2] - b.position[:2])))
    yaw = math.degrees(math.atan2(math.sin(a.yaw - b.yaw), math.cos(a.yaw - b.yaw)))
    return d, abs(yaw)


def is_wrong_place(a: CameraPose, b: CameraPose) -> bool:
    """More than 1 m or 45 deg apart: accepting one camera's place for the other's is wrong."""
    d, yaw = pose_error(a, b)
    return d > WRONG_PLACE_M or yaw > WRONG_PLACE_DEG


def visible_cells(world: World, camera: CameraModel, pose: CameraPose) -> frozenset[tuple[int, int, int]]:
    """The :data:`CELL_M` world cells of the surfaces (walls, floor, ceiling) the camera sees."""
    s = surface(world, camera, pose)
    pts = s.points[::CELL_STRIDE, ::CELL_STRIDE][np.isfinite(s.distance[::CELL_STRIDE, ::CELL_STRIDE])]
    return frozenset(map(tuple, np.floor(pts / CELL_M).astype(int).tolist()))


class Covisibility:
    """Which cells of ``world`` a camera sees, cached per pose, and the share two views have in common."""

    def __init__(self, world: World) -> None:
        self.world = world
        self._cells: dict[tuple[CameraModel, bytes], frozenset[tuple[int, int, int]]] = {}

    def cells(self, camera: CameraModel, pose: CameraPose) -> frozenset[tuple[int, int, int]]:
        key = (camera, pose.position.tobytes() + pose.R_world_from_camera.tobytes())
        if key not in self._cells:
            self._cells[key] = visible_cells(self.world, camera, pose)
        return self._cells[key]

    def share(self, camera_a: CameraModel, a: CameraPose, camera_b: CameraModel, b: CameraPose) -> float:
        """Cells both views see, over the smaller view's cells (0 when either sees nothing)."""
        ca, cb = self.cells(camera_a, a), self.cells(camera_b, b)
        smaller = min(len(ca), len(cb))
        return len(ca & cb) / smaller if smaller else 0.0


@dataclass
class WrongPlaces:
    """Acceptances checked against ground truth, and the wrong ones (kind -> count, a few listed)."""

    checked: int = 0
    unchecked: int = 0  # no ground truth for the frame or the vertex
    wrong: dict[str, int] = field(default_factory=dict)
    #: the first LISTED wrong ones: (kind, frame or vertex, vertex, metres, degrees, covisible share)
    listed: list[tuple[str, int, int, float, float, float]] = field(default_factory=list)
    #: the farthest wrong one: metres and degrees (a link 1.1 m down a corridor is not one to another floor)
    worst_m: float = 0.0
    worst_deg: float = 0.0

    @property
    def total(self) -> int:
        return sum(self.wrong.values())

    def check(self, kind: str, where: int, vertex: int, truth: CameraPose | None, place: CameraPose | None,
              share: float | None = None) -> None:
        """Score one acceptance of ``vertex`` (its camera ``place``) seen from ``truth``.

        ``share``: the views' covisible share, which decides every kind but :data:`AT_VERTEX`.
        """
        if truth is None or place is None or (share is None and kind not in AT_VERTEX):
            self.unchecked += 1
            return
        self.checked += 1
        wrong = is_wrong_place(truth, place) if kind in AT_VERTEX else share is not None and share < COVISIBLE_SHARE
        if wrong:
            self.wrong[kind] = self.wrong.get(kind, 0) + 1
            d, yaw = pose_error(truth, place)
            self.worst_m, self.worst_deg = max(self.worst_m, d), max(self.worst_deg, yaw)
            if len(self.listed) < LISTED:
                self.listed.append((kind, where, vertex, round(d, 2), round(yaw, 1),
                                    round(share, 2) if share is not None else math.nan))

    def summary(self) -> dict[str, object]:
        return {"wrong": self.total, "checked": self.checked, "unchecked": self.unchecked,
                "by_kind": dict(self.wrong), "worst_m": round(self.worst_m, 2), "worst_deg": round(self.worst_deg, 1),
                "listed": [list(x) for x in self.listed]}


def navigation_wrong_places(accepted: Iterable[tuple[int, int, str]], frame_poses: Mapping[int, CameraPose],
                            vertex_poses: Mapping[int, CameraPose], covisibility: Covisibility,
                            frame_camera: CameraModel, vertex_camera: CameraModel) -> WrongPlaces:
    """Score every (frame seq, vertex, kind) the navigation accepted (frames seen by
    ``frame_camera``, the vertices' keyframes by ``vertex_camera``)."""
    out = WrongPlaces()
    for seq, vertex, kind in accepted:
        truth, place = frame_poses.get(seq), vertex_poses.get(vertex)
        share = None
        if truth is not None and place is not None and kind not in AT_VERTEX:
            share = covisibility.share(frame_camera, truth, vertex_camera, place)
        out.check(kind, seq, vertex, truth, place, share)
    return out


def mapping_wrong_links(edges: Iterable[tuple[int, int]], vertex_poses: Mapping[int, CameraPose],
                        covisibility: Covisibility, camera: CameraModel) -> WrongPlaces:
    """Score every verified edge (a, b) the mapper made between two keyframes (taken by ``camera``)."""
    out = WrongPlaces()
    for a, b in edges:
        pa, pb = vertex_poses.get(a), vertex_poses.get(b)
        share = covisibility.share(camera, pa, camera, pb) if pa is not None and pb is not None else None
        out.check("link", a, b, pa, pb, share)
    return out
