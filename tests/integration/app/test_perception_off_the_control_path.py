"""A slow perception worker never delays a control tick or a safety stop (issue 13).

Navigating, everything slow is perception's job: the last test checks the map is read only
from inside one. Mapping, the Create maps through the real mapping loop on a simulated clock, with perception in a real
thread whose job blocks until the test releases it. While it blocks, the loop must tick in
every slot, and a bump must stop the wheels on the tick the driver reads it.
"""

from __future__ import annotations

import dataclasses
import threading
import time
from pathlib import Path
from typing import Any

from onboard.app import LoopSettings, goal_query, run_mapping, run_navigation
from onboard.clock import SimClock
from onboard.drivers.base import Frame, Pose2D
from onboard.perception_worker import ChargedPerception, Job, ThreadedPerception
from onboard.robot import Robot
from onboard.runlog import read_runlog
from onboard.sim.rig import RouteTeleop, SimRig
from onboard.sim.robots import robot_config
from onboard.sim.world import default_world
from onboard.teleop.bindings import Twist
from onboard.vision.mapping import Mapper
from tests.integration.app.test_navigation_recovery import START, build_corridor


class GatedPerception(ThreadedPerception[Any]):
    """The real perception thread, each job held at a gate until the test opens it."""

    def __init__(self, robot: Robot) -> None:
        super().__init__(robot.camera.clock)
        self.gate, self.started = threading.Event(), threading.Event()
        self.finished = 0

    def offer(self, frame: Frame, job: Job[Any]) -> None:
        def gated(f: Frame) -> Any:
            self.started.set()
            if not self.gate.wait(60.0):
                raise TimeoutError("the test never opened the gate")
            result = job(f)
            self.finished += 1
            return result
        super().offer(frame, gated)


class WatchedTeleop(RouteTeleop):
    """The route driver, noting the simulator's wheel speeds when asked for each command
    (i.e. what the previous tick's command stage left on the wheels)."""

    def __init__(self, rig: SimRig, *args: Any) -> None:
        super().__init__(rig, *args)
        self.wheels: list[tuple[float, tuple[float, float]]] = []

    def command(self, now: float) -> Twist | None:
        self.wheels.append((now, self.rig.sim.wheel_speeds))
        return super().command(now)


def test_a_blocked_perception_job_delays_no_tick_and_no_bump_stop(tmp_path: Path) -> None:
    cfg = robot_config("create")
    cfg = dataclasses.replace(cfg, control=dataclasses.replace(cfg.control, loop_hz=5.0))
    clock = SimClock()
    rig = SimRig("gated", cfg, default_world(0), clock, Pose2D(1.0, 0.9, 0.0), seed=0)
    rig.scripted_bumps = [1.1]  # pressed on the simulator's step to 1.2 s
    workers: list[GatedPerception] = []

    def make(robot: Robot) -> GatedPerception:
        workers.append(GatedPerception(robot))
        return workers[-1]

    try:
        with Mapper.open(tmp_path / "map.sqlite", rig.cfg) as mapper:
            teleop = WatchedTeleop(rig, [(5.0, 0.9)], 0.25, 1.0)
            settings = LoopSettings(clock, simulated=True, max_seconds=3.0, runlog_path=tmp_path / "run.jsonl",
                                    perception=make)
            result = run_mapping(rig.robot, mapper, teleop, settings)
            (worker,) = workers
            assert worker.started.is_set() and worker.finished == 0  # the first job is still blocked
            vertices = mapper.n_vertices
            worker.gate.set()
            deadline = time.monotonic() + 60.0
            while worker.alive and time.monotonic() < deadline:  # the job ends before the map closes
                time.sleep(0.01)
            assert not worker.alive
    finally:
        rig.close()
    # every slot of the 3 s at 5 Hz ticked, none late, with no perception result at all
    assert result.report.ticks == 15 and result.report.overruns == 0 and vertices == 0
    ticks = read_runlog(tmp_path / "run.jsonl").ticks
    assert [t.n for t in ticks] == list(range(15))
    assert all(t.record.obs_age is None and t.record.keyframe is None for t in ticks)
    # the bump: the wheels turned until the tick that read it, and were at rest after its
    # command stage (the driver latches the stop when it reads the bumper, the mode stops too)
    bumps = [t for t in ticks if t.record.event == "bump"]
    assert len(bumps) == 1 and bumps[0].record.u1 == 0.0
    before = [w for t, w in teleop.wheels if t < bumps[0].t][-1]
    after = next(w for t, w in teleop.wheels if t > bumps[0].t)
    assert min(before) > 0.0 and after == (0.0, 0.0)


class JobWatch(ChargedPerception[Any]):
    """The simulated worker (jobs run inline when offered, at ``cpu_scale`` 0), noting whether the
    loop has started (offered a frame) and whether a job is running."""

    def __init__(self, robot: Robot) -> None:
        super().__init__(robot.camera.clock, 0.0)
        self.started = self.in_job = False

    def offer(self, frame: Frame, job: Job[Any]) -> None:
        self.started = self.in_job = True
        try:
            super().offer(frame, job)
        finally:
            self.in_job = False


class WatchedMapper(Mapper):
    """The real mapper, noting for every read of a place (localization, a vertex's features for a
    waypoint) whether a perception job made it."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        super().__init__(*args, **kwargs)
        self.worker: JobWatch | None = None
        self.reads: list[tuple[str, bool]] = []

    def _note(self, what: str) -> None:
        if self.worker is not None and self.worker.started:  # not the set-up (the goal's vertex, before the loop)
            self.reads.append((what, self.worker.in_job))

    def localize(self, *args: Any, **kwargs: Any) -> Any:
        self._note("localize")
        return super().localize(*args, **kwargs)

    def features_of(self, vertex: int) -> Any:
        self._note(f"features of {vertex}")
        return super().features_of(vertex)


def test_navigation_localizes_plans_and_reads_waypoints_only_in_perception_jobs(tmp_path: Path) -> None:
    """Planning the route, reading the waypoints' views and the observation that decides passing
    a waypoint are perception's work, not the control tick's: a tick that did them would wait on
    them (issue 13 measured 250-390 ms control stages on the ticks that re-planned or passed)."""
    corridor = build_corridor(tmp_path / "map.sqlite")
    clock = SimClock()
    rig = SimRig("watched", corridor.cfg, corridor.world, clock, START, seed=1)
    try:
        with WatchedMapper.open(corridor.map_path, rig.cfg) as mapper:
            def make(robot: Robot) -> JobWatch:
                mapper.worker = JobWatch(robot)
                return mapper.worker

            goal = goal_query(corridor.goal_image, corridor.camera, corridor.cfg)
            settings = LoopSettings(clock, simulated=True, max_seconds=90.0, runlog_path=tmp_path / "nav.jsonl",
                                    perception=make)
            result = run_navigation(rig.robot, mapper, goal, settings, goal_label="goal")
    finally:
        rig.close()
    assert result.navigation is not None and result.navigation.success, result.navigation
    events = [t.record.event for t in read_runlog(tmp_path / "nav.jsonl").ticks]
    outcome = result.navigation
    assert "localized" in events and outcome.path  # it planned a route...
    assert outcome.skipped + outcome.waypoints >= 1  # ...and passed a waypoint (servoed to it, or seen past it)
    assert any(what.startswith("features of") for what, _ in mapper.reads)  # the route's waypoints were read
    on_the_tick = [what for what, in_job in mapper.reads if not in_job]
    assert on_the_tick == [], on_the_tick
