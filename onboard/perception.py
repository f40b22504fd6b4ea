"""Perception shared by both modes: grab the latest frame, SIFT it, tilt-correct it (paper IV-A).

The SIFT and whatever a mode computes from it (localize, insert, observe a waypoint) run as a
job of a :mod:`~onboard.perception_worker`; :class:`Perception` grabs the frame on the control
tick, offers it with the job, and hands back the newest finished :class:`~onboard.perception_worker.Observation`.
"""

from __future__ import annotations

from collections.abc import Callable
from dataclasses import dataclass, field
from typing import Generic

import numpy as np
from numpy.typing import NDArray

from onboard.drivers.base import Frame
from onboard.loop import Tick
from onboard.perception_worker import ChargedPerception, Job, Observation, PerceptionWorker, R
from onboard.robot import Robot
from onboard.vision.features import FeatureExtractor, Features
from onboard.vision.localize import LocalizeResult, Query

IntArray = NDArray[np.intp]


def _rows() -> IntArray:
    return np.zeros(0, np.intp)


@dataclass(frozen=True)
class View:
    """One perceived frame: its features and their canonical (zero-tilt) coordinates."""

    frame: Frame
    query: Query

    @property
    def features(self) -> Features:
        return self.query.features


@dataclass(frozen=True)
class FeatureMarks:
    """Which of a view's features the perception of that view used, for a person to see: the rows
    of ``view.features`` that were matched to the map vertex or waypoint it was compared with, and
    the rows of those that the two-view geometry kept as inliers (paper IV-B's verification)."""

    view: View
    matched: IntArray = field(default_factory=_rows)
    inliers: IntArray = field(default_factory=_rows)

    @classmethod
    def of_localization(cls, view: View, res: LocalizeResult) -> FeatureMarks:
        """The pairs of the verified vertex (none when no vertex was verified)."""
        if res.verified_vertex is None:
            return cls(view)
        return cls(view, res.query_index, res.query_index[res.inlier_mask])

    def xy(self, rows: IntArray) -> NDArray[np.float32]:
        """Pixel positions of ``rows`` of the view's features."""
        return self.view.features.xy[rows]


class Perception(Generic[R]):
    """The first two stages of every tick: ``grab`` the latest frame, ``perceive`` (offer it to
    the worker with the mode's job, take the newest result).

    Without a ``worker`` the job runs inline, free (:class:`~onboard.perception_worker.ChargedPerception`
    at ``cpu_scale`` 0): the result is ready on the tick that took the frame.
    """

    def __init__(self, robot: Robot, worker: PerceptionWorker[R] | None = None) -> None:
        self.robot = robot
        self.extractor = FeatureExtractor(robot.cfg.vision.sift)
        self.worker: PerceptionWorker[R] = worker if worker is not None else ChargedPerception(robot.camera.clock, 0.0)
        self._offered: int | None = None
        #: the capture time of the first frame grabbed (the stream's start, for :meth:`warming_up`)
        self._first_frame_t: float | None = None
        #: the newest observation so far (None before the first)
        self.latest: Observation[R] | None = None
        #: the newest view SIFT made (set from the worker's thread; what a live view shows)
        self.last_view: View | None = None
        #: the features the newest result used (set from the worker's thread; what a live view marks)
        self.last_marks: FeatureMarks | None = None

    def see(self, frame: Frame) -> View:
        """SIFT features of ``frame`` in canonical coordinates of the robot's camera."""
        view = View(frame, Query.from_features(self.extractor.extract(frame.image), self.robot.camera_model))
        self.last_view = view
        return view

    def mark(self, marks: FeatureMarks) -> None:
        """Record which features a job used (called by the job, on the worker's thread)."""
        self.last_marks = marks

    def grab(self, tick: Tick) -> Frame:
        """Stage ``grab``: pump the devices, take the camera's latest frame."""
        with tick.stage("grab"):
            self.robot.pump()
            frame = self.robot.camera.latest()
        if self._first_frame_t is None:
            self._first_frame_t = frame.timestamp
        return frame

    def warming_up(self, frame: Frame) -> bool:
        """``frame`` is from the stream's first ``camera.warmup_s``: the webcam's auto-exposure is
        still moving its gain, and its view would not match the map's settled ones."""
        start = self._first_frame_t
        return start is not None and frame.timestamp - start < self.robot.cfg.camera.warmup_s

    def exchange(self, tick: Tick, frame: Frame, job: Job[R] | None,
                 wanted: Callable[[R], bool] | None = None) -> Observation[R] | None:
        """Stage ``perceive``: offer ``frame`` (once per frame) with ``job`` (None: nothing to
        compute in this phase), then the newest result ready now, if any and ``wanted`` (a
        result the mode no longer wants is dropped and does not count as the latest)."""
        with tick.stage("perceive"):
            if job is not None and frame.seq != self._offered:
                self._offered = frame.seq
                self.worker.offer(frame, job)
            obs = self.worker.poll()
        if obs is None or (wanted is not None and not wanted(obs.result)):
            return None
        self.latest = obs
        return obs

    def age(self, now: float) -> float | None:
        """Seconds since the newest observation's frame was captured (None before the first)."""
        return None if self.latest is None else self.latest.age(now)

    def close(self) -> None:
        """Stop the worker."""
        self.worker.close()
