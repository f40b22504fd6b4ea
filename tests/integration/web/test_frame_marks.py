"""The live view's camera image marks which features matched the map and which were inliers.

The simulated Create maps about 1 m of the bottom corridor through the real mapping loop with a
:class:`~onboard.telemetry.Telemetry` attached, as ``run --web`` does. Every frame that
localized (or linked a new keyframe) must come with its matched features and, among them,
exactly the inliers the tick's verification counted; the server's JPEG draws them in the colours
the page's legend names.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np

from onboard.app import LoopSettings, run_mapping
from onboard.clock import SimClock
from onboard.drivers.base import Pose2D
from onboard.runlog import TickRecord
from onboard.sim.rig import RouteTeleop, SimRig
from onboard.sim.robots import robot_config
from onboard.sim.world import default_world
from onboard.telemetry import Snapshot, Telemetry
from onboard.vision.mapping import Mapper
from onboard.web.server import MARKS, WebView


class KeptTelemetry(Telemetry):
    """The run's telemetry, keeping every snapshot whose frame had verified inliers."""

    def __init__(self) -> None:
        super().__init__()
        self.verified: list[Snapshot] = []

    def publish(self, t: float, mode: str, status: str, record: TickRecord, **kw) -> None:  # type: ignore[no-untyped-def]
        super().publish(t, mode, status, record, **kw)
        snap = self.latest()
        assert snap is not None
        if snap.inliers is not None and len(snap.inliers) and record.inliers:
            self.verified.append(snap)


def _rows(points: np.ndarray) -> set[tuple[float, float]]:
    return {(float(x), float(y)) for x, y in points}


def test_mapping_frames_carry_their_matches_and_inliers(tmp_path: Path) -> None:
    cfg = robot_config("create")
    clock = SimClock()
    rig = SimRig("marks", cfg, default_world(0), clock, Pose2D(1.0, 0.9, 0.0), seed=0)
    telemetry = KeptTelemetry()
    try:
        with Mapper.open(tmp_path / "map.sqlite", rig.cfg) as mapper:
            settings = LoopSettings(clock, simulated=True, max_seconds=5.0, telemetry=telemetry)
            run_mapping(rig.robot, mapper, RouteTeleop(rig, [(3.0, 0.9)], 0.25, 1.0), settings)
    finally:
        rig.close()
    assert len(telemetry.verified) >= 10
    for snap in telemetry.verified:
        assert snap.keypoints is not None and snap.matched is not None and snap.inliers is not None
        features, matched, inliers = _rows(snap.keypoints), _rows(snap.matched), _rows(snap.inliers)
        assert inliers <= matched <= features
        assert len(snap.inliers) == snap.record.inliers  # the same verification the run log counts
        assert len(matched) < len(features)  # not every feature is claimed as a match

    snap = telemetry.verified[-1]
    assert snap.keypoints is not None and snap.matched is not None and snap.inliers is not None
    view = WebView("127.0.0.1:0", telemetry=telemetry)
    image = cv2.imdecode(np.frombuffer(view._jpeg(snap), np.uint8), cv2.IMREAD_COLOR)
    (feature_bgr, _, _), (match_bgr, _, _), (inlier_bgr, _, _) = MARKS

    def near(points: np.ndarray, bgr: tuple[int, int, int]) -> float:
        """Share of ``points`` whose pixel has ``bgr`` (JPEG: within 60 per channel)."""
        px = np.rint(points).astype(int)
        got = image[px[:, 1], px[:, 0]].astype(int)
        return float(np.mean(np.all(np.abs(got - bgr) < 60, axis=1)))

    assert near(snap.inliers, inlier_bgr) > 0.8  # filled discs at the inliers
    outliers = np.array([p for p in snap.matched if tuple(map(float, p)) not in _rows(snap.inliers)])
    others = np.array([p for p in snap.keypoints if tuple(map(float, p)) not in _rows(snap.matched)])
    assert near(others, inlier_bgr) < 0.2 and near(others, match_bgr) < 0.2
    if len(outliers):  # rings, not discs: the centre pixel keeps the image
        assert near(outliers, inlier_bgr) < 0.2
    assert feature_bgr != match_bgr != inlier_bgr
