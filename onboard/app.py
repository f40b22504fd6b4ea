"""The onboard application: the only module that wires drivers, vision and control into the loop.

Two modes run on :class:`~onboard.loop.Loop`, whatever the hardware behind the drivers (a real
robot, the protocol simulators over a pty/TCP, or the in-process ``simwire://`` robots of a
simulated mission):

* :class:`MappingMode` (paper IV-A/B, teleoperated mapping): every frame goes through
  localize-or-insert (:meth:`~onboard.vision.mapping.Mapper.process`) while a person drives the
  robot (:mod:`onboard.teleop`); the map file grows one transaction per keyframe.
* :class:`~onboard.navigation.NavigationMode` (paper IV-C and V-B): localize globally, plan,
  servo waypoint to waypoint, recover; its phases live in :mod:`onboard.navigation`.

Per tick: ``grab`` (pump the devices, latest frame), ``perceive`` (SIFT, canonical coordinates),
``map`` or ``localize``, ``control`` (servo / teleop), ``command`` (base and pan). Motors stop on
every exit path: the loop's emergency stop, its shutdown callbacks and :meth:`Robot.close`.
"""

from __future__ import annotations

import contextlib
import functools
import logging
from collections.abc import Callable, Iterable, Sequence
from dataclasses import dataclass
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, Protocol

import numpy as np
from numpy.typing import NDArray

from onboard.clock import Clock
from onboard.config import Config
from onboard.drivers import open_base, open_camera, open_pan
from onboard.drivers.base import Camera, Frame, MobileBase, PanUnit, Pose2D
from onboard.loop import Loop, LoopReport, Tick
from onboard.navigation import NavigationMode, NavigationOutcome, Phase
from onboard.perception import FeatureMarks, Perception
from onboard.perception_worker import ChargedPerception, CostMeter, PerceptionWorker, R, ThreadedPerception
from onboard.robot import Robot, drive, odometry_record
from onboard.runlog import KeyframePose, MapRecord, PlanRecord, RunHeader, RunLogWriter, TickRecord
from onboard.service import Notifier, StopOnSignals
from onboard.telemetry import Telemetry
from onboard.teleop.source import TeleopSource
from onboard.vision.camera import CameraModel
from onboard.vision.features import FeatureExtractor
from onboard.vision.localize import LocalizeResult, Query
from onboard.vision.mapping import Mapper
from onboard.vision.mapstore import VertexPose

log = logging.getLogger(__name__)


# --------------------------------------------------------------------------------------------
# the robot's devices (:class:`~onboard.robot.Robot`)


def open_robot(cfg: Config, *, clock: Clock, threaded: bool = True, camera: Camera | None = None,
               before_tick: Callable[[], None] | None = None) -> Robot:
    """Open base, pan and camera from ``cfg`` (``camera`` given: a simulated, rendered one)."""
    opened: list[MobileBase | PanUnit | Camera] = []
    try:
        base = open_base(cfg.robot, clock=clock, threaded=threaded)
        opened.append(base)
        pan = open_pan(cfg.pan, clock=clock, threaded=threaded)
        opened.append(pan)
        cam = camera if camera is not None else open_camera(cfg.camera, clock=clock, threaded=threaded)
        opened.append(cam)
    except BaseException:
        for dev in reversed(opened):
            with contextlib.suppress(Exception):
                dev.close()
        raise
    return Robot(cfg, CameraModel.from_config(cfg.camera), base, pan, cam, threaded, before_tick)


# --------------------------------------------------------------------------------------------
# mapping mode


class MappingMode:
    """Teleoperated mapping: localize-or-insert every frame while a person drives (paper IV-B).

    Localize-or-insert is the perception job (it writes the map, one transaction per keyframe,
    from the worker's thread: the Mapper has one owner thread at a time); the control tick
    drives on the teleop command whatever perception is doing.
    """

    def __init__(self, robot: Robot, mapper: Mapper, teleop: TeleopSource,
                 worker: PerceptionWorker[LocalizeResult] | None = None,
                 after_job: Callable[[LocalizeResult], None] | None = None) -> None:
        self.robot, self.mapper, self.teleop = robot, mapper, teleop
        #: runs at the end of each perception job, on the map's writer (the team: onboard.team.ingest)
        self.after_job = after_job
        #: set when the run should end (the loop is asked to stop after this tick)
        self.finished: str | None = None
        self.perception: Perception[LocalizeResult] = Perception(robot, worker)
        self.vertex: int | None = None
        self.keyframes = 0
        self.hazard: str | None = None
        #: the odometry frame of this run's keyframe poses: the robot, and when its run started
        self.odometry_frame = f"{robot.cfg.robot.name} {datetime.now(UTC).isoformat(timespec='milliseconds')}"

    def status(self) -> str:
        return (f"vertex {self.vertex if self.vertex is not None else '-'}, {self.mapper.n_vertices} vertices, "
                f"{self.mapper.n_features} features")

    @property
    def path(self) -> tuple[int, ...]:
        return ()

    def request_goal(self, vertex: int) -> str:
        """Goals are for navigation: say so (the web view's click on a vertex while mapping)."""
        return (f"mapping: vertex {vertex} can be a goal once this map is done: onboard run --mode navigate "
                f"--map {self.mapper.store.path} --goal-vertex {vertex}")

    def map_frame(self, frame: Frame, pose: Pose2D | None = None) -> LocalizeResult:
        """The perception job: SIFT, then localize-or-insert (:meth:`~onboard.vision.mapping.Mapper.process`);
        a keyframe keeps ``pose``, the odometry when the frame was grabbed."""
        where = None if pose is None else VertexPose(self.odometry_frame, pose.x, pose.y, pose.theta)
        view = self.perception.see(frame)
        res = self.mapper.process(view.query, f"frame {frame.seq}", image=frame.image, pose=where)
        self.perception.mark(FeatureMarks.of_localization(view, res))
        if self.after_job is not None:
            self.after_job(res)
        return res

    def step(self, tick: Tick) -> TickRecord:
        robot = self.robot
        frame = self.perception.grab(tick)
        job = functools.partial(self.map_frame, pose=robot.base.odometry())  # where the robot is as it sees
        obs = self.perception.exchange(tick, frame, job)
        res = obs.result if obs is not None else None
        if res is not None:
            if res.vertex is not None:
                self.vertex = res.vertex
            self.keyframes += int(res.inserted)
        with tick.stage("control"):
            twist = self.teleop.command(tick.t)
            if self.teleop.done:
                self.finished = f"teleop ended: {self.teleop.reason}"
        with tick.stage("command"):
            event = None
            if twist is None:
                robot.base.stop()
                v = w = 0.0
            else:
                v, w = twist.v, twist.omega
                hazard = drive(robot, v, w)
                if hazard is not None:
                    # the driver latched the stop; the operator sees it and may drive away after re-arming
                    self.hazard, event, v, w = str(hazard), "bump", 0.0, 0.0
                    robot.base.clear_safety()
            robot.pan.set_target(0.0)
        return TickRecord(stage="map", vertex=self.vertex, matches=res.matched if res is not None else None,
                          inliers=res.inliers if res is not None and res.ok else None,
                          u1=v, u2=w, u3=0.0, phi=robot.pan.angle(), event=event,
                          keyframe=res.vertex if res is not None and res.inserted else None,
                          obs_age=self.perception.age(robot.camera.clock()), dropped=self.perception.worker.dropped,
                          **odometry_record(robot.base.odometry()))


# --------------------------------------------------------------------------------------------
# running a mode


@dataclass
class RunResult:
    """What a run did: the loop's report and the mode's outcome."""

    report: LoopReport
    vertices: int
    features: int
    navigation: NavigationOutcome | None = None
    runlog: Path | None = None


@dataclass(frozen=True)
class LoopSettings:
    """How a run is clocked, bounded, logged and reported (the same for both modes)."""

    clock: Clock
    simulated: bool
    max_seconds: float | None = None
    runlog_path: Path | None = None
    notifier: Notifier | None = None
    on_status: Callable[[str], None] | None = None
    #: SIGTERM/SIGINT/SIGHUP request a clean stop (a service or a terminal run; not in-process missions)
    handle_signals: bool = False
    #: each tick is published here for a live view (onboard.web)
    telemetry: Telemetry | None = None
    #: simulated clock: perception's compute is charged at this multiple of its measured cost (0 = free;
    #: 4 ~ a Raspberry Pi 4); see onboard.perception_worker. A real clock runs perception in a thread.
    cpu_scale: float = 0.0
    #: the cost measure of the charged perception (default: the thread's CPU time)
    perception_cost: CostMeter | None = None
    #: makes the perception worker (default: charged inline on a simulated clock, a thread on a real one)
    perception: Callable[[Robot], PerceptionWorker[Any]] | None = None

    def perception_worker(self, robot: Robot) -> PerceptionWorker[R]:
        """The perception worker of a run: charged inline on a simulated clock, a thread on a real one."""
        if self.perception is not None:
            return self.perception(robot)
        if self.clock.simulated:
            return ChargedPerception(robot.camera.clock, self.cpu_scale, self.perception_cost)
        return ThreadedPerception(robot.camera.clock)


class _Mode(Protocol):
    finished: str | None
    perception: Perception

    def status(self) -> str: ...

    @property
    def path(self) -> tuple[int, ...]: ...

    def request_goal(self, vertex: int) -> str: ...

    def step(self, tick: Tick) -> TickRecord: ...


def keyframe_poses(mapper: Mapper, vertices: Iterable[int] | None = None) -> dict[int, KeyframePose]:
    """The odometry poses of the map's (or these) keyframes that have one, for the run log."""
    records = mapper.vertices if vertices is None else [mapper.vertex(v) for v in vertices]
    return {v.id: (v.pose.frame, v.pose.x, v.pose.y, v.pose.theta) for v in records if v.pose is not None}


def _run(cfg: Config, robot: Robot, mode: _Mode, name: str, settings: LoopSettings,
         shutdown: Sequence[tuple[str, Callable[[], None]]] = (), mapper: Mapper | None = None) -> LoopReport:
    """Run ``mode`` on the loop; with ``mapper`` (navigation) the run log also gets the map's
    keyframe poses and each plan (the lines ``onboard plot`` draws the map and the plan from)."""
    writer = None
    if settings.runlog_path is not None:
        settings.runlog_path.parent.mkdir(parents=True, exist_ok=True)
        writer = RunLogWriter(settings.runlog_path, RunHeader.create(cfg, mode=name, simulated=settings.simulated))
        if mapper is not None:
            writer.write_map(MapRecord(str(mapper.store.path), mapper.n_vertices, keyframe_poses(mapper)))
    loop = Loop.from_config(cfg.control, clock=settings.clock, emergency_stop=robot.emergency_stop,
                            max_seconds=settings.max_seconds, runlog=writer, notifier=settings.notifier,
                            status=mode.status, on_status=settings.on_status)
    for label, fn in shutdown:
        loop.add_shutdown(fn, label)

    planned: tuple[int, ...] = ()

    def step(tick: Tick) -> TickRecord:
        nonlocal planned
        record = mode.step(tick)
        if writer is not None and mapper is not None and mode.path and mode.path != planned:
            planned = mode.path
            writer.write_plan(PlanRecord(tick.t, planned, keyframe_poses(mapper, planned)))
        if mode.finished is not None:
            loop.stop(mode.finished)
        if settings.telemetry is not None:
            goal = settings.telemetry.take_goal_request()
            if goal is not None:
                settings.telemetry.answer_goal(mode.request_goal(goal))
            settings.telemetry.publish(tick.t, name, mode.status(), record, view=mode.perception.last_view,
                                       marks=mode.perception.last_marks, path=mode.path)
        return record

    if not settings.handle_signals:
        return loop.run(step)
    with StopOnSignals(loop.stop):
        return loop.run(step)


def run_mapping(robot: Robot, mapper: Mapper, teleop: TeleopSource, settings: LoopSettings,
                after_job: Callable[[LocalizeResult], None] | None = None) -> RunResult:
    """Teleoperated mapping until the teleop source ends, max_seconds, or a stop request.

    ``after_job``: called after each localize-or-insert on the map's writer (the team's ingest)."""
    mode = MappingMode(robot, mapper, teleop, settings.perception_worker(robot), after_job)
    report = _run(robot.cfg, robot, mode, "map", settings,
                  [("teleop", teleop.close), ("perception", mode.perception.close)])
    return RunResult(report, mapper.n_vertices, mapper.n_features, runlog=settings.runlog_path)


def run_navigation(robot: Robot, mapper: Mapper, goal: Query, settings: LoopSettings, *,
                   goal_label: str = "goal",
                   goal_image: NDArray[np.uint8] | None = None) -> RunResult:
    """Navigate to the goal view; the outcome says success or the stated failure. ``goal_image``:
    the goal photo, the thumbnail of the goal's vertex when the map does not have it yet."""
    mode = NavigationMode(robot, mapper, goal, goal_label=goal_label,
                          worker=settings.perception_worker(robot), goal_image=goal_image)
    report = _run(robot.cfg, robot, mode, "navigate", settings, [("perception", mode.perception.close)], mapper)
    if mode.phase not in (Phase.DONE, Phase.FAILED):
        mode.outcome.reason = f"timeout: {report.reason}"
    return RunResult(report, mapper.n_vertices, mapper.n_features, mode.outcome, settings.runlog_path)


def goal_query(image: NDArray[np.uint8], camera: CameraModel, cfg: Config) -> Query:
    """The goal photo's features in canonical coordinates of the camera that took it."""
    return Query.from_features(FeatureExtractor(cfg.vision.sift).extract(image), camera)
