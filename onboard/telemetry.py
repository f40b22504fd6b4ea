"""What a running robot shows a person: the latest tick, frame and map growth, for a live view.

The control loop calls :meth:`Telemetry.publish` once a tick. Publishing only stores references
under a lock (no image copy, no encoding, no I/O; the marked features are index lookups), so it
costs the loop microseconds whatever is watching; readers (the web view's thread) take
:meth:`Telemetry.latest` and do the encoding on their own time. The trajectory and keyframe lists are bounded.
"""

from __future__ import annotations

import threading
from collections import deque
from dataclasses import dataclass, field

import numpy as np
from numpy.typing import NDArray

from onboard.perception import FeatureMarks, View
from onboard.runlog import TickRecord

#: odometry poses kept for the top-down view (a 15 Hz run: about 9 minutes)
TRAJECTORY_POINTS = 8192
#: keyframes kept for the top-down view
KEYFRAMES = 20000


@dataclass(frozen=True)
class Snapshot:
    """One tick as a person sees it."""

    seq: int
    t: float
    mode: str
    status: str
    record: TickRecord
    image: NDArray[np.uint8] | None = None  # the newest perceived frame (not a copy: never written)
    keypoints: NDArray[np.floating] | None = None  # (N, 2) px of the frame's features
    path: tuple[int, ...] = ()
    matched: NDArray[np.floating] | None = None  # (M, 2) px of those matched to the vertex or waypoint
    inliers: NDArray[np.floating] | None = None  # (I, 2) px of the matches the geometry kept


@dataclass
class Telemetry:
    """The latest snapshot, the odometry trajectory and the keyframes, shared across threads."""

    _lock: threading.Lock = field(default_factory=threading.Lock, repr=False)
    _latest: Snapshot | None = None
    _trajectory: deque[tuple[float, float]] = field(default_factory=lambda: deque(maxlen=TRAJECTORY_POINTS))
    _keyframes: deque[tuple[int, float, float]] = field(default_factory=lambda: deque(maxlen=KEYFRAMES))
    _seq: int = 0
    #: clock time of the first tick published (a run's times are shown from here)
    started: float = 0.0
    #: what the run made of the last goal chosen on the page
    goal_answer: str = ""
    _goal_request: int | None = None

    def publish(self, t: float, mode: str, status: str, record: TickRecord, *, view: View | None = None,
                marks: FeatureMarks | None = None, path: tuple[int, ...] = ()) -> None:
        """Called by the loop each tick: store, never block on a reader for longer than a swap.

        The frame shown is the one whose features perception last ``marks``-ed as matched and
        inliers (at most one frame older than the newest ``view``, which has none yet), or the
        newest view with its features alone."""
        shown = marks.view if marks is not None else view
        image = keypoints = matched = inliers = None
        if shown is not None:
            image, keypoints = shown.frame.image, shown.features.xy
        if marks is not None:
            matched, inliers = marks.xy(marks.matched), marks.xy(marks.inliers)
        with self._lock:
            if self._seq == 0:
                self.started = t
            self._seq += 1
            self._latest = Snapshot(self._seq, t, mode, status, record, image, keypoints, path, matched, inliers)
            if record.x is not None and record.y is not None:
                self._trajectory.append((record.x, record.y))
                if record.keyframe is not None:
                    self._keyframes.append((record.keyframe, record.x, record.y))

    def request_goal(self, vertex: int) -> None:
        """A goal chosen on the page (the web view's thread); the loop takes it on its next tick."""
        with self._lock:
            self._goal_request = vertex

    def take_goal_request(self) -> int | None:
        with self._lock:
            vertex, self._goal_request = self._goal_request, None
            return vertex

    def answer_goal(self, message: str) -> None:
        """What the run made of the last goal request (shown on the page)."""
        with self._lock:
            self.goal_answer = message

    def latest(self) -> Snapshot | None:
        with self._lock:
            return self._latest

    def trajectory(self) -> list[tuple[float, float]]:
        with self._lock:
            return list(self._trajectory)

    def keyframes(self) -> list[tuple[int, float, float]]:
        """(vertex, x, y) of the keyframes inserted during this run, at the odometry of their tick."""
        with self._lock:
            return list(self._keyframes)
