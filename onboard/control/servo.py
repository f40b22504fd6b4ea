"""The four-stage epipolar visual servo (paper III-B) as a pure step function.

``FourStageServo(control, robot).step(obs, state) -> (Command, state)`` is called every tick
with a :class:`~onboard.control.observation.ServoObservation` (the actual frame against the
desired map vertex) and the previous :class:`ServoState`. It reads no clock and no driver: time
comes from ``obs.t``. The stages, with the paper's laws and the error signals of observation.py:

1. ROTATE_ROBOT, ``U = [0, -k1 e_au, 0]``: turn until the desired camera lies on the robot's
   heading line. ``e_au = -f tan(bearing)`` is the actual epipole in the frame of the heading
   (the paper's e_au when the camera looks ahead, ``phi = 0``). The epipole fixes the line, not
   the side, and the heading may take either end of it: we take the end that leaves the final
   pan smallest, so stage 2 always fits a +-90 degree servo; stage 3 then drives forward or
   backward, as its Err_pix says (the calibrated baseline ``TwoView.baseline_in_a`` does say on
   which side the goal is, but its sign flipped on 1.2 % of the noisy frames of 40 runs, nearly
   all within 30 cm of the goal, while the line and the disparity vote do not). If that end is
   more than 90 degrees away the epipole is taken at infinity (a full-rate turn). With
   ``control.hold_camera_stage1`` (default) the pan counter-rotates (``u3 = -u2``) so the camera
   keeps its view while the robot turns; the paper lets it turn with the robot, which loses the
   scene for turns wider than the field of view.
2. ALIGN_CAMERA, ``U = [0, 0, -k2 (e_au - e_du)]``: pan until the actual camera has the desired
   yaw; ``e_au - e_du`` in its angular form ``f tan(yaw_error)``. Without a ground baseline (the
   camera is already at the goal position) the feature azimuth error ``err_rot`` replaces it.
3. TRANSLATE, ``U = [-k3 Err_pix, 0, 0]``: drive along the heading. Err_pix is signed (negative
   = goal ahead, by the disparity vote of observation.py), so u1's sign says forward or
   backward and flips by itself after an overshoot. Far from a weakly seen waypoint that vote
   is noise (it depends on the camera's yaw estimate); there the range ratio of the keypoints'
   sizes (``scale_vote``, no yaw in it) overrules its sign when the two disagree, with the
   Err_pix it implies (``err_scale``). With ``control.realign_threshold_px`` > 0,
   a goal that has left the heading line (stage 1 ended on a noisy epipole) sends the servo back
   to stage 1, once the offset is clear of the epipole's own noise; not with
   ``ServoState.hold_heading``, set by a caller that gave up on stage 1's line.
4. ALIGN_ROBOT, the paper's ``U = [0, -k4 Err_pix, -k5 phi]`` (Err_pix = ``err_rot``, the
   rotational error): the pan moves at ``-k5 phi`` relative to the robot and the camera's world
   yaw at ``-k4 Err_pix``, i.e. the robot turns under a camera that holds the view. As in stage
   1 the turn is commanded to the robot (``u2 = k5 phi``) and the pan takes up the difference
   with the turn the base really makes after its acceleration ramp; written literally, the
   robot lags the pan by ``k5 phi / (k4 f)`` (23 degrees at phi = 35 with k4 = 0.005, k5 = 1) and
   the view is lost. Optional (``control.align_robot``), as in the paper.

   Offset mount: a unicycle turns about its axle midpoint, so a pan axis displaced by
   ``o = (ox, oy)`` moves while stage 4 turns the robot (by ``2 |o| sin(phi/2)``, 6 cm for the
   Create's 8 cm at 45 degrees). No visual law avoids it (the camera point cannot move sideways
   while the heading is prescribed too), but the geometry is known, so stage 4 runs three legs:
   ADVANCE a metric ``a = ox (1 - cos phi) + oy sin phi - b cos phi`` along the heading
   (dead-reckoned from the commanded speed, braking to rest), ROTATE (the law above), RETURN
   along the new heading ``b = oy tan(phi/2) - ox``, closed by vision with stage 3's law: the
   pan axis, hence the camera, ends on the goal.

Ending a stage: its error below its threshold for ``control.settle_ticks`` consecutive ticks
(e_au: ``e_au_threshold_px``; e_au - e_du and err_rot: ``e_diff_threshold_px``; Err_pix:
``err_pix_threshold_px``; phi: ``phi_threshold_deg``). Past the paper, stage 3 also ends at its
time limit when the mean Err_pix of its last ``NOISE_WINDOW`` ticks is within ``NOISE_SIGMAS``
standard errors of zero: on a goal seen with 15-30 inliers Err_pix is noise of several pixels
from tick to tick, the robot dithers about where the view puts the goal, and three ticks in a
row below the threshold may never come (the hard campaign's missions 19, 23 and 45 timed out
this way 3.5-5.4 cm from the goal, three times each, and were lost). Not stage 4's RETURN leg:
its time limit is stage 4's, mostly spent on the other legs, and a RETURN that dithers there
stands off the goal sideways, which Err_pix does not see; timing out re-plans, and the servo
starts again from stage 1 (the hard campaign's missions 5 and 34 claimed goals 0.41 and 0.24 m
off when it ended as converged).

Noisy epipoles (the paper saw them jitter on the real robots): the epipole errors (stages 1, 2
and the realign test) are smoothed by an exponential moving average (``control.filter_alpha``;
1 = raw). It runs on a quantity the stage's own motion leaves unchanged (the bearing from the
camera axis while the camera holds its view, the yaw error minus phi while only the pan moves),
so it adds no lag to the loop, and its running variance then measures the epipole's noise: an
error within ``NOISE_SIGMAS`` standard deviations of zero counts as zero (the epipole cannot say
better; near the goal its noise grows as the baseline shrinks). Err_pix and err_rot are
averages over all the inliers already and are used raw: a lag there overshoots the goal (steering
on the mean of the last ten Err_pix of a noisy goal view, tried in the hard campaign's mission 23,
drove the robot back and forth between 7 and 21 cm behind it).

Failure outcomes, both terminal with a stop command:

* LOST: the view was unusable (fewer than ``control.min_matches`` matches, or the geometry
  failed) for ``control.lost_ticks`` consecutive ticks. Every unusable tick already stops the
  robot (at the base's deceleration limit, the pan holding the view): it never moves blindly.
  The caller sweeps the camera, then relocalizes.
* TIMED_OUT: a stage lasted longer than ``control.stage_timeout_s``, or stage 1 turned back and
  forth between the ends of the goal's line ``MAX_END_FLIPS`` times (it would not settle).

``state.failed_in`` names the stage either happened in.
"""

from __future__ import annotations

import math
import statistics
from collections.abc import Callable
from dataclasses import dataclass, replace
from enum import Enum, IntEnum

from onboard.config import ControlConfig
from onboard.control.observation import ServoObservation
from onboard.control.unicycle import STOP, Command, UnicycleParams, clamp, ramp, saturate, wrap_angle

#: |bearing| beyond which the epipole is treated as at infinity (tan is capped here)
MAX_BEARING = math.radians(89.0)
#: the side chosen in stage 1 changes only when the other needs this much less final pan
SIDE_HYSTERESIS = math.radians(10.0)
#: stage 1 gives up (TIMED_OUT) when its chosen end of the goal's line has flipped this often
#: for one waypoint: a turn moves an offset camera, and near the goal that swings the line so
#: much that the two ends trade places back and forth (a limit cycle; see _rotate_robot)
MAX_END_FLIPS = 3
#: speed of the dead-reckoned ADVANCE leg of stage 4
ADVANCE_SPEED_M_S = 0.1
#: the ADVANCE leg is complete within this distance (m)
ADVANCE_TOLERANCE_M = 1e-3
#: an epipole error within this many standard deviations of its filtered mean counts as zero
NOISE_SIGMAS = 3.0
#: stage 3 at its time limit: the errors of its last this many ticks tell
#: whether the servo dithers about its zero (converged as well as the view can tell) or still
#: has a way to go; fewer than NOISE_MIN_TICKS of them tell nothing
NOISE_WINDOW = 30
NOISE_MIN_TICKS = 10
#: stage 3: the scale vote (log range ratio) overrules the disparity vote's sign beyond this
#: magnitude (above the -0.06 bias between two robots' cameras at one place, see observation.py)
SCALE_VOTE_MIN = 0.1
#: ... and only while the camera looks within 45 degrees of the heading (cos phi >= 0.7): looking
#: sideways, a move along the heading hardly changes the ranges, while the disparities say it well
SCALE_MIN_COS = 0.7


class Stage(IntEnum):
    """The servo's stage; 1-4 are the paper's, the rest are terminal outcomes."""

    ROTATE_ROBOT = 1
    ALIGN_CAMERA = 2
    TRANSLATE = 3
    ALIGN_ROBOT = 4
    DONE = 5
    LOST = 6
    TIMED_OUT = 7

    @property
    def terminal(self) -> bool:
        return self >= Stage.DONE


class Leg(Enum):
    """Sub-steps of stage 4 (ADVANCE and RETURN only for a pan axis off the robot centre)."""

    ADVANCE = "advance"
    ROTATE = "rotate"
    RETURN = "return"


@dataclass(frozen=True)
class Average:
    """A running average with fading memory: sample n weighs ``max(1/n, alpha)``.

    A cumulative mean at first (no bias from the first sample, noise shrinking as 1/sqrt(n)),
    an exponential moving average once ``1/n < alpha``. ``period``: the quantity is an angle
    modulo ``2 * period`` (differences are wrapped). ``var`` estimates the raw samples' variance.
    """

    mean: float = math.nan
    var: float = 0.0
    n: int = 0

    def add(self, raw: float, alpha: float, period: float | None = None) -> Average:
        if self.n == 0 or math.isnan(self.mean):
            return Average(raw, 0.0, 1)
        w = max(1.0 / (self.n + 1), alpha)
        d = raw - self.mean
        if period is not None:
            d = math.remainder(d, 2.0 * period)
        mean = self.mean + w * d
        if period is not None:
            mean = math.remainder(mean, 2.0 * period)
        return Average(mean, (1.0 - w) * (self.var + w * d * d), self.n + 1)

    def sigma(self, alpha: float) -> float:
        """Standard deviation of ``mean`` (as an estimate of a constant under the samples' noise)."""
        if self.n == 0:
            return math.inf
        return math.sqrt(self.var * max(1.0 / self.n, alpha / (2.0 - alpha)))


@dataclass(frozen=True)
class Samples:
    """Estimates of one constant, combined by their median.

    Stage 3's yaw: on the frames where RANSAC returns a wrong model its yaw is off by degrees
    (in three of four failed trials of the servo simulation, 1 px noise, a plain mean sat 0.4-1.1
    degrees from the true yaw, the median within 0.1), and a degree is 5 px of Err_pix for a
    sideways motion.
    """

    values: tuple[float, ...] = ()

    def add(self, raw: float, weight: int = 1) -> Samples:
        return Samples(self.values + (raw,) * weight)

    @property
    def n(self) -> int:
        return len(self.values)

    @property
    def median(self) -> float:
        return statistics.median(self.values) if self.values else math.nan


@dataclass(frozen=True)
class ServoState:
    """Everything the servo carries between ticks; observable by the loop and the logs."""

    stage: Stage = Stage.ROTATE_ROBOT
    leg: Leg | None = None  # stage 4 only
    stage_t0: float | None = None  # obs.t of the stage's first tick
    ticks_in_stage: int = 0
    time_in_stage: float = 0.0
    settled_ticks: int = 0  # consecutive ticks with the stage error below threshold
    lost_ticks: int = 0  # consecutive unusable views
    error: float = math.nan  # the stage's (filtered) error: px, or m left on stage 4's ADVANCE leg
    filtered: Average = Average()  # stages 1-2: the epipole quantity the stage's motion leaves constant
    heading: Average = Average()  # stage 3: e_au of the heading line (px), for realigning
    realign_ticks: int = 0  # stage 3: consecutive ticks with the goal significantly off the line
    yaw: Samples = Samples()  # stage 3 / RETURN: estimates of the camera's (constant) yaw error (rad)
    recent: tuple[float, ...] = ()  # stage 3: the errors of the last NOISE_WINDOW ticks (px)
    realigning: bool = False  # back in stage 1 from stage 3
    hold_heading: bool = False  # stage 3 never realigns: the caller gave up on stage 1's line
    line_end: float = math.nan  # stage 1: the end of the goal's line chosen for the heading (camera frame, rad)
    end_flips: int = 0  # stage 1: how often line_end changed to the other end (for this waypoint)
    advance_m: float = 0.0  # stage 4 ADVANCE leg length
    travelled_m: float = 0.0  # dead-reckoned along the ADVANCE leg
    last_t: float | None = None
    last_command: Command = STOP  # the previous tick's command (ramped: what the base does)
    failed_in: Stage | None = None
    reason: str = ""

    @property
    def done(self) -> bool:
        return self.stage == Stage.DONE

    @property
    def needs_recovery(self) -> bool:
        """LOST or TIMED_OUT: the caller sweeps the camera / relocalizes."""
        return self.stage in (Stage.LOST, Stage.TIMED_OUT)


class FourStageServo:
    """The paper's controller with gains k1..k5 and thresholds from ``control``; pure and stateless."""

    def __init__(self, control: ControlConfig, robot: UnicycleParams) -> None:
        self.cfg = control
        self.robot = robot
        self.dt = 1.0 / control.loop_hz
        self.phi_threshold = math.radians(control.phi_threshold_deg)

    def initial_state(self) -> ServoState:
        return ServoState()

    def resume(self, lost: ServoState) -> ServoState:
        """The view ``lost`` was lost in is found again from where it was lost (the camera did not
        move): go on in the stage it failed in, its clock still running (its time limit holds)."""
        assert lost.stage == Stage.LOST and lost.failed_in is not None
        return replace(lost, stage=lost.failed_in, failed_in=None, reason="", lost_ticks=0, last_command=STOP)

    def step(self, obs: ServoObservation, state: ServoState) -> tuple[Command, ServoState]:
        """One tick: the saturated, ramped command for the coming tick and the next state."""
        if state.stage.terminal:
            return STOP, state
        t0 = obs.t if state.stage_t0 is None else state.stage_t0
        elapsed = 0.0 if state.last_t is None else obs.t - state.last_t
        st = replace(state, stage_t0=t0, ticks_in_stage=state.ticks_in_stage + 1, time_in_stage=obs.t - t0,
                     last_t=obs.t, travelled_m=state.travelled_m + state.last_command.u1 * elapsed)
        if st.time_in_stage > self.cfg.stage_timeout_s:
            if self._within_noise(st):
                return STOP, replace(self._translated(st, obs.phi), last_command=STOP)
            return self._fail(st, Stage.TIMED_OUT, f"stage {int(st.stage)} exceeded {self.cfg.stage_timeout_s:g} s")
        if obs.matches < self.cfg.min_matches or not obs.usable:
            lost = st.lost_ticks + 1
            if lost >= self.cfg.lost_ticks:
                return self._fail(st, Stage.LOST, f"view lost: {obs.matches} matches, geometry {obs.status}")
            # nothing to steer by: stop at the base's deceleration limit, the pan holding the view
            cmd = self._output(st.last_command, STOP, True, obs.phi)
            return cmd, replace(st, lost_ticks=lost, last_command=cmd)
        st = replace(st, lost_ticks=0)
        compensate = True
        if st.stage == Stage.ROTATE_ROBOT:
            cmd, st = self._rotate_robot(obs, st)
            compensate = self.cfg.hold_camera_stage1
        elif st.stage == Stage.ALIGN_CAMERA:
            cmd, st = self._align_camera(obs, st)
        elif st.stage == Stage.TRANSLATE:
            cmd, st = self._translate(obs, st)
        else:
            cmd, st = self._align_robot(obs, st)
        out = self._output(state.last_command, cmd, compensate, obs.phi)
        if st.realigning and abs(out.u3 - (cmd.u3 - out.u2)) > 1e-9:
            st = replace(st, realigning=False)  # the pan hit its limit: the camera turned, redo stage 2
        return out, replace(st, last_command=out)

    def _output(self, last: Command, cmd: Command, compensate: bool, phi: float) -> Command:
        """Saturate, ramp (u1, u2) as the base will, and with ``compensate`` let the pan cancel the turn.

        With ``compensate`` the stages give u3 as the camera's rate in the world; the pan then
        turns at ``u3 - u2_applied``, with u2_applied the turn rate the base really reaches this tick
        after its acceleration ramp (``drivers.base.MobileBase.drive`` ramps the same way).
        """
        out = ramp(last, saturate(cmd, self.robot, phi, self.dt), self.robot, self.dt)
        if compensate:
            out = replace(out, u3=cmd.u3 - out.u2)
        return saturate(out, self.robot, phi, self.dt)

    # stages ----------------------------------------------------------------------------------

    def _rotate_robot(self, obs: ServoObservation, st: ServoState) -> tuple[Command, ServoState]:
        # a realign turned the robot under a camera holding its view: its yaw is untouched, stage 2
        # has nothing to do and stage 3 resumes with the yaw estimate it had
        after = Stage.TRANSLATE if st.realigning and self.cfg.hold_camera_stage1 else Stage.ALIGN_CAMERA
        if not obs.baseline_defined:  # at the goal position (up to height): no line to align to
            return STOP, self._settle(replace(st, error=0.0), True, after)
        a = self.cfg.filter_alpha
        if self.cfg.hold_camera_stage1:
            # the camera holds still: the goal's line, seen from its axis, is constant
            avg = st.filtered.add(math.atan(math.tan(obs.bearing - obs.phi)), a, math.pi / 2)
            end = self._choose_end(avg.mean, obs.full_yaw_error, st.line_end)
            if not math.isnan(st.line_end) and abs(wrap_angle(end - st.line_end)) > math.pi / 2:
                # the other end: with the pan axis off the robot's centre a turn moves the camera,
                # and a goal a few decimetres away then swings its line (0.45 m away and 0.15 m of
                # offset: by 40 degrees in a 55 degree turn) until the other end needs less pan,
                # and back: a limit cycle, so after a few flips stage 1 gives up (the caller
                # passes an intermediate waypoint, or keeps the heading at the goal)
                st = replace(st, end_flips=st.end_flips + 1)
                if st.end_flips >= MAX_END_FLIPS:
                    return STOP, self._fail(st, Stage.TIMED_OUT, f"stage 1 flipped between the ends of the "
                                                                 f"goal's line {st.end_flips} times")[1]
            target = wrap_angle(end + obs.phi)
        else:  # the paper: the nearest zero of e_au, the camera turning with the robot
            avg = st.filtered.add(math.atan(math.tan(obs.bearing)), a, math.pi / 2)
            end, target = math.nan, avg.mean
        e_au = -obs.fx * math.tan(clamp(target, -MAX_BEARING, MAX_BEARING))
        below = abs(target) < max(math.atan(self.cfg.e_au_threshold_px / obs.fx), NOISE_SIGMAS * avg.sigma(a))
        st = replace(st, filtered=avg, error=e_au, line_end=end)
        return Command(0.0, -self.cfg.k1 * e_au, 0.0), self._settle(st, below, after)

    def _choose_end(self, line: float, yaw_error: float, previous: float) -> float:
        """Which end of the goal's line (camera-frame angle ``line`` or ``line + pi``) the heading takes.

        The one that leaves the smaller final pan: heading at camera angle ``e`` leaves the pan
        ``-yaw_error - e`` once stage 2 has turned the camera to the desired yaw. ``yaw_error`` is
        the whole angle (TwoView.R's): the epipoles' one, modulo pi, takes a desired camera that
        looks back at this one for one that looks the same way, and picks the end that leaves
        the camera facing away from the goal's view. Whether the goal
        lies ahead or behind along it is stage 3's business (its disparity vote): the calibrated
        baseline's sign flips on noisy frames, the line does not. Hysteresis keeps the choice.
        """
        ends = (line, wrap_angle(line + math.pi))
        pans = [abs(wrap_angle(-yaw_error - e)) for e in ends]
        best = 0 if pans[0] <= pans[1] else 1
        if not math.isnan(previous):
            kept = 0 if abs(wrap_angle(ends[0] - previous)) <= math.pi / 2 else 1
            if pans[kept] <= pans[1 - kept] + SIDE_HYSTERESIS:
                best = kept
        return ends[best]

    def _align_camera(self, obs: ServoObservation, st: ServoState) -> tuple[Command, ServoState]:
        # only the pan moves: yaw_error - phi is constant, the filter on it adds no lag
        raw = obs.yaw_error if obs.baseline_defined else math.atan(obs.err_rot / obs.fx)
        a = self.cfg.filter_alpha
        avg = st.filtered.add(raw - obs.phi, a, math.pi / 2)
        yaw = math.remainder(avg.mean + obs.phi, math.pi)  # the yaw error, modulo pi like the epipoles
        e_diff = obs.fx * math.tan(yaw)
        below = abs(yaw) < max(math.atan(self.cfg.e_diff_threshold_px / obs.fx), NOISE_SIGMAS * avg.sigma(a))
        st = self._settle(replace(st, filtered=avg, error=e_diff), below, Stage.TRANSLATE)
        if st.stage == Stage.TRANSLATE:  # the yaw left over: stage 3 does not turn, it stays
            st = replace(st, yaw=Samples().add(yaw, min(avg.n, round(1.0 / a))))
        return Command(0.0, 0.0, -self.cfg.k2 * e_diff), st

    def _err_pix(self, obs: ServoObservation, st: ServoState) -> tuple[float, ServoState]:
        """Stage 3's Err_pix with the camera's yaw error removed, estimated over the stage.

        Nothing turns while the robot translates, so the yaw left over from stage 2 is a constant:
        the median of the stage's calibrated estimates (TwoView.R with a baseline; stage 2's own
        counts as ``1 / filter_alpha`` of them) beats any single frame's, shrugs off the frames
        with a wrong model, and is still there when the baseline vanishes near the goal.
        """
        yaw = st.yaw
        if obs.status == "ok" and math.isfinite(obs.yaw_R):
            yaw = yaw.add(obs.yaw_R)
        err = obs.err_pix0 - (yaw.median if yaw.n else 0.0) * obs.err_pix_per_yaw
        if _scale_overrules(obs, err):
            err = obs.err_scale
        if self.cfg.err_pix == "max":  # the paper's statistic, with the flow vote's sign
            err = math.copysign(obs.err_pix_max, err)
        return err, replace(st, yaw=yaw)

    def _translate(self, obs: ServoObservation, st: ServoState) -> tuple[Command, ServoState]:
        err, st = self._err_pix(obs, st)
        st = replace(st, error=err, recent=(*st.recent, err)[-NOISE_WINDOW:])
        cmd = Command(-self.cfg.k3 * st.error, 0.0, 0.0)
        if self.cfg.realign_threshold_px > 0.0 and obs.baseline_defined and not st.hold_heading:
            turn = math.atan(math.tan(obs.bearing))  # what stage 1 would turn; the held pan turns back
            line = -obs.fx * math.tan(clamp(turn, -MAX_BEARING, MAX_BEARING))
            h = st.heading.add(line, self.cfg.filter_alpha)
            off = abs(h.mean) > max(self.cfg.realign_threshold_px, NOISE_SIGMAS * h.sigma(self.cfg.filter_alpha))
            off = off and self.robot.pan_min_rad <= obs.phi - turn <= self.robot.pan_max_rad
            count = st.realign_ticks + 1 if off else 0
            if count >= self.cfg.settle_ticks:
                return STOP, replace(self._enter(st, Stage.ROTATE_ROBOT), realigning=True, yaw=st.yaw)
            st = replace(st, heading=h, realign_ticks=count)
        return cmd, self._settle(st, abs(st.error) < self.cfg.err_pix_threshold_px,
                                 lambda done: self._translated(done, obs.phi))

    def _translated(self, st: ServoState, phi: float) -> ServoState:
        """Stage 3 has brought the camera to the goal: stage 4 (its first leg), or DONE without it."""
        if not self.cfg.align_robot:
            return self._enter(st, Stage.DONE)
        leg = Leg.ADVANCE if self.robot.has_offset else Leg.ROTATE
        return replace(self._enter(st, Stage.ALIGN_ROBOT), leg=leg, advance_m=self._advance_length(phi),
                       travelled_m=0.0)

    def _within_noise(self, st: ServoState) -> bool:
        """At stage 3's time limit: the mean of the last ticks' errors is within NOISE_SIGMAS
        standard errors of zero (or within the threshold). On a view seen with few inliers Err_pix
        is noise of several pixels from tick to tick, and three ticks in a row below
        ``err_pix_threshold_px`` may never come, while the robot dithers about the goal; a servo
        still on its way has errors of one sign, and times out as before (module doc: not RETURN)."""
        if st.stage != Stage.TRANSLATE or len(st.recent) < NOISE_MIN_TICKS:
            return False
        mean = statistics.fmean(st.recent)
        sem = statistics.pstdev(st.recent) / math.sqrt(len(st.recent))
        return abs(mean) <= max(self.cfg.err_pix_threshold_px, NOISE_SIGMAS * sem)

    def _advance_length(self, phi: float) -> float:
        """Stage 4 ADVANCE leg a (m): with it, ROTATE and RETURN the pan axis lands back on the goal."""
        ox, oy = self.robot.offset_x_m, self.robot.offset_y_m
        b = oy * math.tan(phi / 2.0) - ox
        return ox * (1.0 - math.cos(phi)) + oy * math.sin(phi) - b * math.cos(phi)

    def _align_robot(self, obs: ServoObservation, st: ServoState) -> tuple[Command, ServoState]:
        if st.leg == Leg.ADVANCE:
            remaining = st.advance_m - st.travelled_m
            stopped = abs(st.last_command.u1) <= self.robot.max_accel_m_s2 * self.dt
            if abs(remaining) < ADVANCE_TOLERANCE_M and stopped:
                return STOP, self._next_leg(st, Leg.ROTATE)
            # the braking curve: arrive at rest, so ROTATE starts with the wheels still
            speed = min(ADVANCE_SPEED_M_S, self.robot.max_speed_m_s, abs(remaining) / self.dt,
                        math.sqrt(2.0 * self.robot.max_accel_m_s2 * abs(remaining)))
            return Command(math.copysign(speed, remaining), 0.0, 0.0), replace(st, error=remaining)
        if st.leg == Leg.RETURN:
            err, st = self._err_pix(obs, st)
            st = replace(st, error=err)
            return Command(-self.cfg.k3 * st.error, 0.0, 0.0), self._settle(
                st, abs(st.error) < self.cfg.err_pix_threshold_px, Stage.DONE)
        st = replace(st, error=obs.err_rot)
        # phi' = -k5 phi relative to the robot, camera' = -k4 Err_pix in the world (see _output)
        cmd = Command(0.0, self.cfg.k5 * obs.phi, -self.cfg.k4 * st.error)
        below = abs(obs.phi) < self.phi_threshold and abs(st.error) < self.cfg.e_diff_threshold_px
        if not self.robot.has_offset:
            return cmd, self._settle(st, below, Stage.DONE)
        return cmd, self._settle(st, below, lambda done: replace(self._next_leg(done, Leg.RETURN),
                                                                  yaw=Samples((math.atan(done.error / obs.fx),))))

    # bookkeeping -----------------------------------------------------------------------------

    def _settle(self, st: ServoState, below: bool, then: Stage | Callable[[ServoState], ServoState]) -> ServoState:
        """Count the ticks in a row with the error ``below`` its threshold; at ``settle_ticks`` of
        them, enter the stage ``then`` (or return what ``then`` makes of the state: a leg, stage 3's end)."""
        settled = st.settled_ticks + 1 if below else 0
        if settled < self.cfg.settle_ticks:
            return replace(st, settled_ticks=settled)
        return then(st) if callable(then) else self._enter(st, then)

    def _next_leg(self, st: ServoState, leg: Leg) -> ServoState:
        return replace(st, leg=leg, settled_ticks=0, error=math.nan, filtered=Average())

    def _enter(self, st: ServoState, stage: Stage) -> ServoState:
        resume = stage == Stage.TRANSLATE and st.realigning  # keeps the yaw estimate (see _rotate_robot)
        return replace(st, stage=stage, leg=None, stage_t0=st.last_t, ticks_in_stage=0, time_in_stage=0.0,
                       settled_ticks=0, error=math.nan, filtered=Average(), heading=Average(), realign_ticks=0,
                       realigning=False, yaw=st.yaw if resume else Samples(), recent=())

    def _fail(self, st: ServoState, outcome: Stage, reason: str) -> tuple[Command, ServoState]:
        return STOP, replace(st, stage=outcome, failed_in=st.stage, reason=reason, last_command=STOP)


def _scale_overrules(obs: ServoObservation, err: float) -> bool:
    """The scale vote is decisive and says the other way than the disparity vote's ``err``."""
    if not math.isfinite(obs.err_scale) or math.cos(obs.phi) < SCALE_MIN_COS:
        return False
    decisive = abs(obs.scale_vote) > max(SCALE_VOTE_MIN, NOISE_SIGMAS * obs.scale_sigma)
    return decisive and err * obs.err_scale <= 0.0
