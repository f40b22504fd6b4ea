"""The navigation mode (paper IV-C and V-B): localize, plan, follow waypoints, recover.

Localize globally, plan (Dijkstra over 1/w), then servo waypoint to waypoint with the
four-stage controller (paper III-B). A waypoint is reached when its stage 3 converges; stage 4
runs only at the goal. Recovery as in the paper: when the view of the waypoint is lost the
camera sweeps to find it again (:mod:`~onboard.navigation.sweep`; found again at the angle it
was lost at, the servo goes on in the stage it was in:
:meth:`~onboard.control.servo.FourStageServo.resume`); if that fails the robot declares itself
lost, localizes globally (sweeping again, then turning: :mod:`~onboard.navigation.motion`) and
re-plans. Past the paper: an intermediate waypoint is passed when the one after it already
verifies; a servo that times out on a view it sees re-plans instead of sweeping; a bump backs
the robot off and re-plans around the vertex it was driving to; at the goal, a stage 1 that
cannot settle (the baseline is noise a few centimetres from the goal) keeps the heading; and a
waypoint whose view the servo cannot find or converge on is driven to by odometry from the last
waypoint reached (:mod:`~onboard.navigation.hop`) before the robot re-plans; and the goal counts
as reached only when the servo's last stage saw its view verify (``control.goal_min_inliers``,
the median inliers of the frames that stage could use), else the robot re-plans; and where it
was taken by a camera at another height, only where the metric baseline of the settled servo's
views puts the goal camera within ``control.goal_offset_m``, else the robot drives the rest by
odometry and servos again (:meth:`NavigationMode._goal_offset`).

Each tick grabs the latest frame and offers it to the perception worker with the job of the
current phase (:meth:`NavigationMode.perceive`: what the frame tells that phase, a
:class:`~onboard.navigation.percept.Percept`), then :meth:`NavigationMode.act` runs the phase
machine on the newest percept that is ready, if any, and commands base and pan (the frames of
the stream's first ``camera.warmup_s`` get no job: the robot stands still while the webcam's
auto-exposure settles, :meth:`~onboard.perception.Perception.warming_up`). A percept
computed for another phase or waypoint than the current one is dropped. While following, a
tick without a new percept keeps the last command; a waypoint observation is brought to now
with odometry and the pan angle (:func:`~onboard.navigation.percept.aged`); and when the newest
observation is older than ``control.max_observation_age_s`` the servo's motion stops (event
"stale") until a fresh one comes. Everything slow runs in the job, never on the tick: SIFT,
localization, choosing the place and planning the route (:mod:`~onboard.navigation.route`),
and the observation of the waypoint after the current one that decides passing it (asked of
the frame after a waypoint is reached, its servo timed out or stage 3 lost its line:
:attr:`NavigationMode.check_next`).
Turning, backing off and hopping run on odometry alone, and the safety stops (bump, stall, cliff, the
loop's watchdog and signals) never wait on perception; a bump or a stall backs the robot away
and re-plans, the others end the run.
"""

from __future__ import annotations

import logging
import math
from collections.abc import Sequence
from typing import Any

import numpy as np
from numpy.typing import NDArray

from onboard.control.observation import ServoObservation, servo_params
from onboard.control.servo import FourStageServo, ServoState, Stage
from onboard.control.unicycle import STOP, Command, UnicycleParams
from onboard.drivers.base import Frame, Pose2D
from onboard.drivers.odometry import compose_pose
from onboard.errors import PlanningError, SafetyStop
from onboard.loop import Tick
from onboard.navigation.hop import Anchor, base_for_camera, camera_in_odometry
from onboard.navigation.motion import BackOff, Hop, Turn
from onboard.navigation.outcome import NavigationOutcome, Phase
from onboard.navigation.percept import Percept, aged, observe_target
from onboard.navigation.route import Destination, Route, choose_place, no_place_reason, plan_route
from onboard.navigation.sweep import Sweep
from onboard.navigation.target import Target
from onboard.perception import FeatureMarks, Perception, View
from onboard.perception_worker import Job, PerceptionWorker
from onboard.robot import Robot, drive, odometry_record
from onboard.runlog import TickRecord
from onboard.vision.localize import Query
from onboard.vision.mapping import Mapper

log = logging.getLogger(__name__)


class NavigationMode:
    """Localize, plan, follow waypoints with the four-stage servo, recover (paper IV-C, V-B)."""

    #: pan angle within this of a sweep target counts as reached (rad)
    SWEEP_TOLERANCE = math.radians(2.0)
    #: frames to wait at a sweep angle before judging it (motion blur, servo settling)
    SWEEP_SETTLE_TICKS = 2
    #: global localization: when a whole camera sweep finds nothing, turn the robot this much and sweep
    #: again, up to TURNS times (a pan servo cannot look behind the robot)
    TURN_RAD = math.pi / 2
    TURNS = 3
    TURN_RATE_RAD_S = 0.5
    #: after a bump or a stall: reverse this far by odometry (or for BACK_OFF_MAX_S), then localize and re-plan
    BACK_OFF_M = 0.2
    #: safety stops navigation backs away from (SafetyStop causes); the others end the run
    RECOVERABLE = ("bump", "stall")
    BACK_OFF_SPEED_M_S = 0.1
    BACK_OFF_MAX_S = 6.0
    #: a hop by odometry to a waypoint (see :mod:`~onboard.navigation.hop`): its speeds and time limit
    HOP_SPEED_M_S = 0.15
    HOP_RATE_RAD_S = 0.5
    HOP_MAX_S = 30.0
    #: the goal's metric check (control.goal_offset_m): over the last GOAL_OFFSET_FRAMES usable
    #: views of the settled servo's last stage, at least GOAL_OFFSET_MIN_METRIC of them metric
    #: (standing still, the median of 10 put goal cameras 0.2-0.5 m away within 1-2 cm in the hard
    #: world); at most GOAL_CORRECTIONS drives per goal
    GOAL_OFFSET_FRAMES = 15
    GOAL_OFFSET_MIN_METRIC = 5
    GOAL_CORRECTIONS = 2

    def __init__(self, robot: Robot, mapper: Mapper, goal_query: Query, *,
                 goal_label: str = "goal",
                 worker: PerceptionWorker[Percept] | None = None, goal_image: NDArray[np.uint8] | None = None) -> None:
        self.robot, self.mapper = robot, mapper
        #: set when the run should end (the loop is asked to stop after this tick)
        self.finished: str | None = None
        cfg = robot.cfg
        self.control = cfg.control
        # the servo keeps working down to control.min_matches inliers (a map link needs vision.min_inliers)
        self.params = servo_params(cfg)
        #: inliers a view needs to count as seen well (as for a map edge): passing and skipping waypoints
        self.link_inliers = cfg.vision.min_inliers
        self.ratio = cfg.vision.ratio
        self.perception: Perception[Percept] = Perception(robot, worker)
        self.servo = FourStageServo(cfg.control, UnicycleParams.from_config(cfg))
        self.goal_query, self.goal_label = goal_query, goal_label
        #: the goal photo, for the thumbnail of its vertex if it must be inserted
        self.goal_image = goal_image
        self.goal_vertex = self._goal_vertex()
        #: counts phase changes: a percept is for the phase (and waypoint) it was computed in
        self.epoch = 0
        self._phase = Phase.LOCALIZE
        #: the command of the last waypoint observation, kept until the next one (or until stale)
        self.held = STOP
        self.stale = False
        #: following: whether the waypoint after the current one verifies from here is asked of the
        #: next frame (after a waypoint was reached, the servo timed out, or stage 3 went back to
        #: stage 1 to realign): passing is decided then
        self.check_next = False
        self.sweep: Sweep | None = None
        self.waypoints: list[Target] = []
        self.state: ServoState = self.servo.initial_state()
        self.vertex: int | None = None
        self.outcome = NavigationOutcome()
        self.last_obs: ServoObservation | None = None
        self.turns = 0
        self.turn: Turn | None = None
        self.passing = 0  # consecutive stage-3 ticks near the current intermediate waypoint
        self.heading_waived = False  # stage 1 gave up once at the goal (see _follow)
        #: the inliers of the goal's usable views in the servo's current stage: the goal is reached
        #: only on views that verify (control.goal_min_inliers, their median)
        self.goal_inliers: list[int] = []
        #: and where those views put the goal camera, in metres (ahead, left), when they could
        self.goal_offsets: list[tuple[float, float] | None] = []
        #: the hop under way is a metric correction at the goal (not a hop to a waypoint); and how
        #: many the current goal had
        self.correcting = False
        self.goal_corrections = 0
        self.back_off: BackOff | None = None
        #: the last waypoint the servo reached on this route, tying the mapping run's odometry to
        #: this robot's; and the hop under way to a waypoint, from it
        self.anchor: Anchor | None = None
        self.hop: Hop | None = None
        #: the waypoints of this route hopped to so far (once each: the goal stays the target after its hop)
        self.hopped: set[str] = set()
        self.last_pose = robot.base.odometry()  # at the end of the previous tick: which way the base moves
        #: vertices a bump showed the servo cannot drive to from where it was: planned around and
        #: passed over in localization (outcome.avoided lists them in order)
        self.avoid: set[int] = set()

    @property
    def phase(self) -> Phase:
        return self._phase

    @phase.setter
    def phase(self, phase: Phase) -> None:
        if phase != self._phase:
            self.epoch += 1
        self._phase = phase

    # set-up ------------------------------------------------------------------------------------

    def _goal_vertex(self) -> int:
        """The goal image's vertex; inserted with its edges when the map does not have it (paper IV-C)."""
        res = self.mapper.localize(self.goal_query)
        if res.ok and res.vertex is not None:
            return res.vertex
        if res.status == "ambiguous":  # inserted, it would link the two places as one
            raise PlanningError(f"the goal image ({self.goal_label}) looks like several places of the map (vertices "
                                f"{', '.join(map(str, res.places))}): show a view with more of the place around it")
        if self.mapper.store.readonly:
            raise PlanningError(f"the goal image ({self.goal_label}) is not in the map ({res.status}) and the "
                                f"map is read-only, so it cannot be inserted")
        ins = self.mapper.insert(self.goal_query, f"goal {self.goal_label}", image=self.goal_image)
        if ins.vertex is None:
            raise PlanningError(f"the goal image ({self.goal_label}) has no usable features ({ins.status})")
        if not ins.edges:
            raise PlanningError(f"the goal image ({self.goal_label}) matches no place in the map: unreachable")
        return ins.vertex

    def request_goal(self, vertex: int) -> str:
        """A new goal while running (the web view's click on a map vertex): its stored view becomes
        the goal, and the robot localizes and re-plans from where it is. Call from the loop's thread."""
        if self.phase in (Phase.DONE, Phase.FAILED):
            return f"the run has ended ({self.outcome.reason}): start a new one for vertex {vertex}"
        if not 0 <= vertex < self.mapper.n_vertices:
            return f"vertex {vertex} is not in the map (0..{self.mapper.n_vertices - 1})"
        self.goal_query, self.goal_label, self.goal_vertex = self.mapper.view_of(vertex), f"vertex {vertex}", vertex
        self.heading_waived, self.goal_corrections = False, 0
        self.waypoints, self.sweep = [], None
        self.phase = Phase.LOCALIZE
        self.epoch += 1  # a route in flight was planned to the old goal
        self.robot.emergency_stop()
        log.info("new goal from the web view: vertex %d", vertex)
        return f"new goal: vertex {vertex}; localizing and re-planning"

    def _destination(self) -> Destination:
        """What the localize job plans to and around (a copy: the job runs while the tick goes on)."""
        return Destination(self.goal_label, self.goal_query, self.goal_vertex, frozenset(self.avoid),
                           self.link_inliers, self.control.plan_min_inliers)

    def _take_route(self, place: int, route: Route) -> None:
        """Follow ``route``, planned by the localize job from ``place`` (:func:`.route.plan_route`)."""
        self.outcome.path = list(route.path)
        self.waypoints = list(route.waypoints)
        self.hopped = set()
        self._restart_servo()
        log.info("plan from vertex %d: %s", place, list(route.path))

    # status ------------------------------------------------------------------------------------

    @property
    def path(self) -> tuple[int, ...]:
        """The planned path (vertices) of the current plan."""
        return tuple(self.outcome.path)

    def status(self) -> str:
        wp = self.waypoints[0].label if self.waypoints else "-"
        return f"{self.phase.value}, stage {int(self.state.stage)}, next {wp}, {len(self.waypoints)} waypoints left"

    def _finish(self, success: bool, reason: str) -> None:
        self.phase = Phase.DONE if success else Phase.FAILED
        self.outcome.success, self.outcome.reason = success, reason
        self.robot.emergency_stop()
        self.finished = reason

    # the tick ----------------------------------------------------------------------------------

    def step(self, tick: Tick) -> TickRecord:
        """One tick: grab the latest frame, offer it with the phase's job, act on what is ready."""
        robot = self.robot
        frame = self.perception.grab(tick)
        phi = robot.pan.angle()
        key = self._key()
        job = None if self.perception.warming_up(frame) else self.perceive(phi, robot.base.odometry(), tick.t)
        obs = self.perception.exchange(tick, frame, job, wanted=lambda percept: percept.key == key)
        return self.act(obs.result if obs is not None else None, tick)

    def _key(self) -> tuple[Any, ...]:
        """What a percept is computed for: the phase (its epoch) and the current waypoint."""
        following = self.phase in (Phase.FOLLOW, Phase.SWEEP) and self.waypoints
        return (self.epoch, self.phase, self.waypoints[0].label if following else None,
                self.check_next and self.phase == Phase.FOLLOW)

    def perceive(self, phi: float, pose: Pose2D, t: float) -> Job[Percept] | None:
        """The perception job for the current phase, for a frame taken at pan angle ``phi`` and
        odometry ``pose`` at time ``t``: SIFT, then while localizing the global localization, the
        place and the route from it (:mod:`~onboard.navigation.route`) and the observation of its
        second waypoint; while following or sweeping the current waypoint's observation (and the
        next one's while sweeping, or when :attr:`check_next` asks for it); None in the open-loop
        phases (turn, back off). Everything slow is here, none of it on the control tick; the job
        reads nothing of the navigation's state that a tick may change while it runs."""
        key = self._key()
        if self.phase == Phase.LOCALIZE:
            dest = self._destination()

            def localize(frame: Frame) -> Percept:
                view = self.perception.see(frame)
                res = self.mapper.localize(view.query)
                self.perception.mark(FeatureMarks.of_localization(view, res))
                place = choose_place(res, dest)
                route = plan_route(self.mapper, place, dest) if place is not None else None
                after = route.waypoints[1] if route is not None and _can_pass(route.waypoints) else None
                return Percept(key, view, phi, pose, localized=res, place=place, route=route,
                               next_observation=self._observe(view, phi, 0.0, after)[0] if after else None)
            return localize
        if self.phase in (Phase.FOLLOW, Phase.SWEEP):
            target, t_obs = self.waypoints[0], t if self.phase == Phase.FOLLOW else 0.0
            asked = self.phase == Phase.SWEEP or self.check_next
            after = self.waypoints[1] if asked and _can_pass(self.waypoints) else None

            def observe(frame: Frame) -> Percept:
                view = self.perception.see(frame)
                obs, marks = self._observe(view, phi, t_obs, target)
                self.perception.mark(marks)
                return Percept(key, view, phi, pose, observation=obs,
                               next_observation=self._observe(view, phi, 0.0, after)[0] if after else None)
            return observe
        return None

    def act(self, percept: Percept | None, tick: Tick) -> TickRecord:
        """The phase machine on ``percept`` (None: no new one this tick), then the command."""
        robot = self.robot
        phi = robot.pan.angle()
        cmd = Command(0.0, 0.0, 0.0)
        event: str | None = None
        matches: int | None = None
        age = self.perception.age(robot.camera.clock())
        if self.phase != Phase.FOLLOW:
            self.held, self.stale = STOP, False
        if self.phase == Phase.LOCALIZE:
            if percept is not None:
                with tick.stage("control"):
                    event = self._localize(percept)
        elif self.phase == Phase.SWEEP:
            if percept is not None:
                with tick.stage("control"):
                    event, matches = self._sweep_step(percept)
        elif self.phase == Phase.FOLLOW:
            with tick.stage("control"):
                if age is not None and age > self.control.max_observation_age_s:
                    # the motion depends on a view this old (also one that just arrived, late):
                    # stop until a fresh one comes
                    event = None if self.stale else "stale"
                    self.held, self.stale, cmd = STOP, True, STOP
                elif percept is not None:
                    cmd, event, matches = self._follow(percept, tick)
                    self.held, self.stale = cmd, False
                else:
                    cmd = self.held
        elif self.phase == Phase.TURN:
            cmd, event = self._turn()
        elif self.phase == Phase.BACK_OFF:
            cmd, event = self._back_off(tick.t)
        elif self.phase == Phase.HOP:
            cmd, event = self._hop(tick.t)
        moving = self.phase in (Phase.FOLLOW, Phase.TURN, Phase.BACK_OFF, Phase.HOP)
        with tick.stage("command"):
            hazard = drive(robot, cmd.u1, cmd.u2) if moving else None
            if not moving:
                robot.base.stop()
            if hazard is not None:
                event = self._hazard(hazard, cmd, tick.t)
            elif self.phase == Phase.FOLLOW:
                robot.pan.set_rate(cmd.u3, tick.period)
        obs = self.last_obs
        self.last_pose = robot.base.odometry()
        return TickRecord(
            stage=str(int(self.state.stage)) if self.phase == Phase.FOLLOW else self.phase.value,
            e_au=_finite(obs.e_au) if obs else None, e_du=_finite(obs.e_du) if obs else None,
            Err_pix=_finite(obs.err_pix) if obs else None, phi=phi, u1=cmd.u1, u2=cmd.u2, u3=cmd.u3,
            vertex=self.vertex, matches=matches, inliers=obs.inliers if obs and matches is not None else None,
            event=event, obs_age=age,
            dropped=self.perception.worker.dropped, **odometry_record(self.last_pose))

    # phases --------------------------------------------------------------------------------------

    def _localize(self, percept: Percept) -> str | None:
        """Global localization (paper IV-B): sweep the camera, then turn the robot, until a vertex verifies."""
        res = percept.localized
        assert res is not None
        view, phi, place = percept.view, percept.phi, percept.place
        if place is not None:
            self.outcome.accepted.append((view.frame.seq, place, "localize"))
            self.vertex = place
            self.sweep = None
            self.anchor = None  # a new route: hops wait for a waypoint reached on it
            self.turns = 0
            self.robot.pan.set_target(phi)
            assert percept.route is not None
            if percept.route.error is not None:
                self._finish(False, f"unreachable: {percept.route.error}")
                return "unreachable"
            self._take_route(place, percept.route)
            self.phase = Phase.FOLLOW
            self._skip_visible(percept)
            return "localized"
        if self.sweep is None:
            self.sweep = Sweep.around(self.robot.pan, 0.0)
        if self._sweep_advance(phi):
            self.sweep = None
            if self.turns >= self.TURNS:
                self._finish(False, f"lost: no place in the map verifies from here ({no_place_reason(res)})")
                return "lost"
            self.turns += 1
            self.turn = Turn(self.robot.base.odometry().theta, self.TURN_RAD, self.TURN_RATE_RAD_S)
            self.robot.pan.set_target(0.0)
            self.phase = Phase.TURN
            return "turn"
        return None

    def _hazard(self, stop: SafetyStop, cmd: Command, t: float) -> str:
        """A safety stop while driving. A bump, or a wheel stall (pushing against something the
        bumper does not reach, or stuck): back away from it, then localize and re-plan (as many
        times as a lost view may be); anything else (a cliff, a wheel drop) ends the run.

        A bump or stall while backing away re-arms and keeps backing away: the base may still be
        coasting into the obstacle at its own deceleration, or touch another one behind; the
        back-off ends by distance or by BACK_OFF_MAX_S either way.
        """
        cause = stop.cause
        recoverable = cause in self.RECOVERABLE
        self.outcome.bumps += int(cause == "bump")
        self.outcome.stalls += int(cause == "stall")
        if recoverable and self.phase == Phase.BACK_OFF:
            self.robot.base.clear_safety()
            return cause
        if not recoverable or self.outcome.replans >= self.control.max_replans:
            self._finish(False, {"bump": "bumped", "stall": "stalled"}.get(cause, f"safety stop: {stop}"))
            return cause
        target = self.waypoints[0] if self.phase in (Phase.FOLLOW, Phase.HOP) else None
        if target is not None and not target.final and target.vertex is not None and target.vertex not in self.avoid:
            self.avoid.add(target.vertex)  # the servo drove into something on its way there
            self.outcome.avoided.append(target.vertex)
        self.robot.base.clear_safety()
        self.outcome.replans += 1
        pose = self.robot.base.odometry()
        self.back_off = BackOff(pose, t, BackOff.direction_away(self.last_pose, pose, cmd), self.BACK_OFF_M,
                                self.BACK_OFF_SPEED_M_S, self.BACK_OFF_MAX_S)
        self.phase = Phase.BACK_OFF
        self.robot.pan.set_target(0.0)
        return cause

    def _back_off(self, t: float) -> tuple[Command, str | None]:
        """Reverse BACK_OFF_M from the bump (or give up after BACK_OFF_MAX_S), then localize again."""
        assert self.back_off is not None
        cmd = self.back_off.command(self.robot.base.odometry(), t)
        if cmd is None:
            self.phase = Phase.LOCALIZE
            return STOP, "backed off"
        return cmd, None

    def _turn(self) -> tuple[Command, str | None]:
        """Turn in place by TURN_RAD (odometry), then look again."""
        assert self.turn is not None
        cmd = self.turn.command(self.robot.base.odometry().theta)
        if cmd is None:
            self.phase = Phase.LOCALIZE
            return Command(0.0, 0.0, 0.0), "look"
        return cmd, None

    def _sweep_advance(self, phi: float) -> bool:
        """Move the sweep on when the current angle was judged; True when it is exhausted."""
        assert self.sweep is not None
        return self.sweep.advance(self.robot.pan, phi, self.SWEEP_TOLERANCE, self.SWEEP_SETTLE_TICKS)

    def _observe(self, view: View, phi: float, t: float, target: Target) -> tuple[ServoObservation, FeatureMarks]:
        return observe_target(view, phi, t, target, self.robot.camera_model, self.params, self.ratio)

    def _seen_well(self, obs: ServoObservation) -> bool:
        """The view verifies as well as a map edge, with a baseline the servo can steer along."""
        return obs.baseline_defined and obs.inliers >= self.link_inliers

    def _skip_visible(self, percept: Percept) -> bool:
        """Pass the next intermediate waypoint when the one after it already verifies from here
        (``percept.next_observation``: the job observed it when the phase asked).

        The vertex the robot localized at may be right where it stands (no baseline to servo
        along), and keyframes are dense: servoing to each one costs a stop and a re-alignment.
        One at a time, so the robot never cuts the map's corners by more than a vertex.
        """
        after = percept.next_observation
        if not _can_pass(self.waypoints) or after is None or not self._seen_well(after):
            return False
        if self.waypoints[1].vertex is not None:
            self.outcome.accepted.append((percept.view.frame.seq, self.waypoints[1].vertex, "skip"))
        self.waypoints.pop(0)
        self.outcome.skipped += 1
        self._restart_servo()
        return True

    def _restart_servo(self) -> None:
        """A new target (or the same one found again): the servo and the passing count start over."""
        self.state = self.servo.initial_state()
        self.passing = 0
        self.check_next = False
        self.goal_inliers, self.goal_offsets = [], []

    def _follow(self, percept: Percept, tick: Tick) -> tuple[Command, str | None, int]:
        target = self.waypoints[0]
        assert percept.observation is not None
        turned = self.robot.base.odometry().theta - percept.pose.theta
        obs = aged(percept.observation, math.atan2(math.sin(turned), math.cos(turned)), self.robot.pan.angle())
        phi = percept.phi
        self.last_obs = obs
        if self.check_next:  # asked after a waypoint was reached or the servo timed out: decided now
            self.check_next = False
            if self._skip_visible(percept):
                return STOP, "skip", obs.matches
            if self.state.stage == Stage.TIMED_OUT:
                return STOP, self._hop_or_replan(f"{target.label} timed out"), obs.matches
        before = self.state.stage
        cmd, self.state = self.servo.step(obs, self.state)
        event = None
        if target.final:  # the usable views of the goal the servo's current stage steered on
            if self.state.stage not in (before, Stage.DONE):
                self.goal_inliers, self.goal_offsets = [], []  # this frame ended the stage before
            elif obs.usable:
                self.goal_inliers.append(obs.inliers)
                self.goal_offsets.append((obs.desired_ahead_m, obs.desired_left_m) if obs.metric else None)
        if before == Stage.TRANSLATE and self.state.stage == Stage.ROTATE_ROBOT and _can_pass(self.waypoints):
            # stage 3 lost the waypoint's line, most often a few centimetres from it, where the line
            # is noise and re-aligning to it cycles: pass it if the next one verifies (the next frame tells)
            self.check_next = True
        # an intermediate waypoint only has to be passed close by: stage 3 within waypoint_err_pix_px
        # for settle_ticks frames that see it well (the goal gets err_pix_threshold_px and stage 4)
        near = (self.state.stage == Stage.TRANSLATE and abs(self.state.error) < self.control.waypoint_err_pix_px
                and obs.inliers >= self.link_inliers)
        self.passing = self.passing + 1 if near else 0
        passed = self.passing >= self.control.settle_ticks
        # stage 1 or 2 timed out on a view seen well: the waypoint is where the robot stands (a
        # keyframe of the mapper turning on the spot) and its baseline points nowhere
        on_the_spot = (self.state.stage == Stage.TIMED_OUT and obs.inliers >= self.link_inliers
                       and self.state.failed_in in (Stage.ROTATE_ROBOT, Stage.ALIGN_CAMERA))
        reached = self.state.done or (not target.final and (passed or on_the_spot
                                                            or self.state.stage == Stage.ALIGN_ROBOT))
        if self.state.done and not self._goal_verified():
            # the servo settled on the goal's view, but that view does not verify: its errors are
            # noise at the centimetre scale (mission 13 of the hard campaign stopped 0.30 m off on
            # a median of 13 inliers); the robot does not claim the goal, it localizes and tries again
            why = (f"{target.label}: the servo's last stage saw its view with a median of "
                   f"{self._goal_median_inliers():g} inliers, fewer than control.goal_min_inliers "
                   f"({self.control.goal_min_inliers})")
            log.info("%s; re-planning", why)
            return STOP, self._replan(why), obs.matches
        offset = self._goal_offset() if self.state.done else None
        if offset is not None:
            return STOP, self._correct(offset), obs.matches
        if reached:
            self.waypoints.pop(0)
            self.outcome.waypoints += 1
            self.vertex = target.vertex
            if target.vertex is not None and target.pose is not None:  # the robot's camera is at its camera
                self.anchor = Anchor(target.vertex, target.pose, camera_in_odometry(
                    self.robot.base.odometry(), self.robot.pan.angle(), self.robot.cfg.camera.mount))
            event = "waypoint"
            if not self.waypoints:
                self._finish(True, "reached the goal view")
                return STOP, "goal", obs.matches
            self._restart_servo()
            self.check_next = _can_pass(self.waypoints)  # pass the next one too? the next frame tells
            cmd = STOP
        elif (self.state.stage == Stage.TIMED_OUT and target.final and not self.heading_waived
              and self.state.failed_in == Stage.ROTATE_ROBOT and obs.inliers >= self.link_inliers):
            # stage 1 cannot settle on the goal's line: close to the goal the baseline is mostly
            # noise, and with the pan axis off the robot's centre each turn moves the camera
            # around the goal (a limit cycle). Keep the heading and go on from stage 2, with no
            # realigning: stage 3 closes the distance along the heading and stage 4 turns the
            # robot (once per goal; next time re-plan)
            log.info("%s: %s; keeping the heading", target.label, self.state.reason)
            self.heading_waived = True
            self.state = ServoState(stage=Stage.ALIGN_CAMERA, hold_heading=True)
            cmd, event = STOP, "keep heading"
        elif self.state.stage == Stage.TIMED_OUT:
            # the servo does not converge on a view it sees: pass the waypoint if the next one
            # verifies (the next frame tells), else relocalize and re-plan (a sweep would only
            # find the same view again)
            log.info("%s: %s", target.label, self.state.reason)
            cmd = STOP
            self.check_next = _can_pass(self.waypoints)
            if not self.check_next:
                event = self._hop_or_replan(f"{target.label} timed out")
        elif self.state.needs_recovery:
            log.info("%s: %s; sweeping the camera", target.label, self.state.reason)
            self.phase = Phase.SWEEP
            self.sweep = Sweep.around(self.robot.pan, phi)
            self.outcome.sweeps += 1
            cmd = STOP
            event = "sweep"
        return cmd, event, obs.matches

    def _goal_verified(self) -> bool:
        """The goal's views over the servo's last stage verify: their median inliers reach
        ``control.goal_min_inliers`` (a median, so one noisy frame neither makes nor breaks it)."""
        return self._goal_median_inliers() >= self.control.goal_min_inliers

    def _goal_median_inliers(self) -> float:
        """The median inliers of the goal's usable views in the servo's current stage (0: none)."""
        return float(np.median(self.goal_inliers)) if self.goal_inliers else 0.0

    def _goal_offset(self) -> tuple[float, float] | None:
        """Where the settled servo's last views put the goal camera (m, ahead and left of this
        one), when it is measured, farther than ``control.goal_offset_m`` and near enough to
        drive blind (``control.hop_max_m``), with corrections left; else None (the goal stands).

        The paper's servo ends on image errors, and near a goal seen down a corridor Err_pix is
        below its noise half a metre away; the metric baseline (two cameras at known, different
        heights, :mod:`~onboard.control.observation`) is not."""
        if self.control.goal_offset_m <= 0.0 or self.goal_corrections >= self.GOAL_CORRECTIONS:
            return None
        metric = [o for o in self.goal_offsets[-self.GOAL_OFFSET_FRAMES:] if o is not None]
        if len(metric) < self.GOAL_OFFSET_MIN_METRIC:
            return None
        ahead, left = float(np.median([o[0] for o in metric])), float(np.median([o[1] for o in metric]))
        off = math.hypot(ahead, left)
        return (ahead, left) if self.control.goal_offset_m < off <= self.control.hop_max_m else None

    def _correct(self, offset: tuple[float, float]) -> str:
        """Drive by odometry to where the metric baseline puts the goal camera (``offset``: ahead,
        left of the camera, m), the camera keeping its heading; there the servo starts over."""
        mount = self.robot.cfg.camera.mount
        camera = camera_in_odometry(self.robot.base.odometry(), self.robot.pan.angle(), mount)
        log.info("%s: the goal camera is %.2f m ahead and %.2f m left of the settled servo's; driving there",
                 self.waypoints[0].label, *offset)
        self.outcome.corrections += 1
        self.goal_corrections += 1
        self._start_hop(base_for_camera(compose_pose(camera, Pose2D(offset[0], offset[1], 0.0)), mount), True)
        return "correct"

    def _start_hop(self, goal: Pose2D, correcting: bool) -> None:
        """Drive the base to odometry pose ``goal`` with the pan centred (a hop, or the goal's correction)."""
        self.hop, self.correcting = Hop(goal, self.HOP_SPEED_M_S, self.HOP_RATE_RAD_S, self.HOP_MAX_S), correcting
        self.robot.pan.set_target(0.0)
        self.sweep = None
        self.phase = Phase.HOP

    def _hop_or_replan(self, why: str) -> str:
        """The current waypoint's view cannot be followed (``why``): drive to it by odometry when
        the last waypoint reached ties its mapping run to this robot's odometry and it lies within
        ``control.hop_max_m`` of that one (:mod:`~onboard.navigation.hop`); else re-plan."""
        target = self.waypoints[0]
        if (self.anchor is None or target.pose is None or target.label in self.hopped
                or not self.anchor.reaches(target.pose, self.control.hop_max_m)):
            return self._replan(why)
        goal = base_for_camera(self.anchor.camera_at(target.pose), self.robot.cfg.camera.mount)
        log.info("%s: %s; driving to it by odometry from vertex %d", target.label, why, self.anchor.vertex)
        self.hopped.add(target.label)
        self._start_hop(goal, False)
        return "hop"

    def _hop(self, t: float) -> tuple[Command, str | None]:
        """Drive to the waypoint by odometry; there an intermediate one counts as passed, and the
        servo goes on to the next (the next frame tells whether the one after that already
        verifies); the goal stays the target, its servo starting over from nearer (the goal's
        view is what to reach, and its vertex's pose is where the map's keyframe was, not the
        photo). A hop that does not get there in HOP_MAX_S re-plans."""
        assert self.hop is not None
        cmd = self.hop.command(self.robot.base.odometry(), t)
        if cmd is not None:
            return cmd, None
        if not self.hop.arrived:
            return STOP, self._replan(f"{self.waypoints[0].label}: the hop timed out after {self.HOP_MAX_S:g} s")
        event = "corrected" if self.correcting else "hopped"
        if not self.correcting:
            self.outcome.hops += 1
        self.hop, self.correcting = None, False
        if not self.waypoints[0].final:
            self.vertex = self.waypoints.pop(0).vertex
        self._restart_servo()
        self.check_next = _can_pass(self.waypoints)
        self.phase = Phase.FOLLOW
        return STOP, event

    def _replan(self, why: str) -> str:
        """Localize globally again and re-plan, up to control.max_replans times; then the run fails."""
        if self.outcome.replans >= self.control.max_replans:
            self._finish(False, f"lost: {why} after {self.outcome.replans} re-plans")
            return "lost"
        self.outcome.replans += 1
        self.phase = Phase.LOCALIZE
        self.sweep = None
        return "replan"

    def _sweep_step(self, percept: Percept) -> tuple[str | None, int]:
        """Look for the current waypoint at the sweep's angles; lost -> relocalize and re-plan."""
        target, sweep = self.waypoints[0], self.sweep
        obs = percept.observation
        assert obs is not None and sweep is not None
        view, phi = percept.view, percept.phi
        self.last_obs = obs
        # found needs more than the servo needs to keep going (hysteresis: no found/lost flapping)
        found = obs.usable and obs.inliers >= self.link_inliers
        if found and target.vertex is not None:
            self.outcome.accepted.append((view.frame.seq, target.vertex, "found"))
        if found and sweep.at_start(phi):
            # found again where it was lost: a few noisy frames, not a lost view; the servo goes
            # on in its stage, the camera back where it left it (starting over from stage 1 near
            # the goal, the hard campaign's mission 3 lost and found its goal 92 times in 470 s
            # and never settled)
            self.robot.pan.set_target(sweep.start)
            self.phase, self.sweep = Phase.FOLLOW, None
            self.state = self.servo.resume(self.state)
            return "found", obs.matches
        if found or self._skip_visible(percept):
            self.phase = Phase.FOLLOW
            self.sweep = None
            self._restart_servo()
            self.robot.pan.set_target(phi)
            return "found", obs.matches
        if self._sweep_advance(phi):
            return self._hop_or_replan(f"{target.label} not found"), obs.matches
        return None, obs.matches


def _can_pass(waypoints: Sequence[Target]) -> bool:
    """The first of ``waypoints`` is an intermediate one, with another after it to pass to."""
    return len(waypoints) >= 2 and not waypoints[0].final


def _finite(x: float) -> float | None:
    return x if math.isfinite(x) else None
