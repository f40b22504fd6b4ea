"""The four-stage epipolar visual servo (paper III-B) as a pure step function.

``FourStageServo(control, robot).step(obs, state) -> (Command, state)`` is called every tick
with a :class:`~onboard.control.observation.ServoObservation` (the actual frame against the
desired map vertex) and the previous :class:`ServoState`. It reads no clock and no driver: time
comes from ``obs.t``. The stages, with the paper's laws and our error signals (defined in
observation.py):

1. ROTATE_ROBOT, ``U = [0, -k1 e_au, 0]``: turn until the desired camera lies on the robot's
   heading line. ``e_au = -f tan(bearing)`` is the actual epipole in the frame of the heading
   (the paper's e_au when the camera looks ahead, ``phi = 0``). The epipole fixes the line, not
   the side: we pick the side (goal ahead and drive forward, or behind and drive backward) that
   leaves the final pan ``phi`` smallest, so stage 2 is always within a +-90 degree servo. If
   that side is more than 90 degrees away the epipole is taken at infinity (full-rate turn).
   With ``control.hold_camera_stage1`` (default) the pan counter-rotates, ``u3 = -u2``, so the
   camera keeps its view while the robot turns (the paper lets it turn with the robot, which
   loses the scene for turns larger than the field of view; measured in the report).
2. ALIGN_CAMERA, ``U = [0, 0, -k2 (e_au - e_du)]``: pan until the actual camera has the desired
   yaw; ``e_au - e_du`` in its angular form ``f tan(yaw_error)``. With no usable baseline the
   camera is already at the goal position and the feature azimuth error ``err_rot`` is used.
3. TRANSLATE, ``U = [-k3 Err_pix, 0, 0]``: drive along the heading; Err_pix is signed (negative
   = goal ahead), so the sign of u1 says forward or backward and flips by itself on an overshoot.
4. ALIGN_ROBOT, ``U = [0, -k4 Err_pix, -k5 phi]``: turn the robot to the camera heading while
   the camera compensates; Err_pix is here the rotational error ``err_rot``. Optional
   (``control.align_robot``), as in the paper.

   Offset mount: a unicycle turns about its axle midpoint, so a pan axis displaced by
   ``o = (ox, oy)`` moves while stage 4 turns the robot (by ``2 |o| sin(phi/2)``, 6 cm for the
   Create's 8 cm at 45 degrees). No visual law can avoid it (the camera point cannot move
   sideways while the heading is also prescribed) but the geometry is known: stage 4 then runs
   three legs: ADVANCE a metric ``a = ox (1 - cos phi) + oy sin phi - b cos phi`` along the
   heading (dead-reckoned from the commanded speed), ROTATE (the paper's law), RETURN along the
   new heading ``b = oy tan(phi/2) - ox``, closed by vision with stage 3's law, which ends with
   the pan axis, hence the camera, exactly on the goal.

Ending a stage: its error below its threshold for ``control.settle_ticks`` consecutive ticks
(e_au: ``e_au_threshold_px``; e_au - e_du and err_rot: ``e_diff_threshold_px``; Err_pix:
``err_pix_threshold_px``; phi: ``phi_threshold_deg``). Errors may be smoothed by an EMA
(``control.filter_alpha``; 1 = raw) against the epipole jitter the paper saw on real robots.

Failure outcomes, both terminal with a stop command:

* LOST: the view was unusable (fewer than ``control.min_matches`` matches, or the geometry
  failed) for ``control.lost_ticks`` consecutive ticks. Every unusable tick already commands a
  stop: the robot never moves blindly. The caller sweeps the camera, then relocalizes.
* TIMED_OUT: a stage lasted longer than ``control.stage_timeout_s``.

``state.failed_in`` names the stage either happened in.
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from enum import Enum, IntEnum

from onboard.config import ControlConfig
from onboard.control.observation import ServoObservation
from onboard.control.unicycle import STOP, Command, UnicycleParams, clamp, ramp, saturate, wrap_angle

#: |bearing| beyond which the epipole is treated as at infinity (tan is capped here)
MAX_BEARING = math.radians(89.0)
#: the side chosen in stage 1 changes only when the other needs this much less final pan
SIDE_HYSTERESIS = math.radians(10.0)
#: speed of the dead-reckoned ADVANCE leg of stage 4 (slow, so the base's ramp stays symmetric)
ADVANCE_SPEED_M_S = 0.1
#: the ADVANCE leg is complete within this distance (m)
ADVANCE_TOLERANCE_M = 1e-3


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
class ServoState:
    """Everything the servo carries between ticks; observable by the loop and the logs."""

    stage: Stage = Stage.ROTATE_ROBOT
    leg: Leg | None = None  # stage 4 only
    stage_t0: float | None = None  # obs.t of the stage's first tick
    ticks_in_stage: int = 0
    time_in_stage: float = 0.0
    settled_ticks: int = 0  # consecutive ticks with the stage error below threshold
    lost_ticks: int = 0  # consecutive unusable views
    error: float = math.nan  # the stage's (filtered) error: px, or rad for phi in stage 4
    drive_sign: int = 0  # stage 1's side: +1 goal ahead of the heading, -1 behind, 0 undecided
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

    def step(self, obs: ServoObservation, state: ServoState) -> tuple[Command, ServoState]:
        """One tick: the saturated command for the coming tick and the next state."""
        if state.stage.terminal:
            return STOP, state
        t0 = obs.t if state.stage_t0 is None else state.stage_t0
        elapsed = 0.0 if state.last_t is None else obs.t - state.last_t
        st = replace(state, stage_t0=t0, ticks_in_stage=state.ticks_in_stage + 1, time_in_stage=obs.t - t0,
                     last_t=obs.t, travelled_m=state.travelled_m + state.last_command.u1 * elapsed)
        if st.time_in_stage > self.cfg.stage_timeout_s:
            return self._fail(st, Stage.TIMED_OUT, f"stage {int(st.stage)} exceeded {self.cfg.stage_timeout_s:g} s")
        if obs.matches < self.cfg.min_matches or not obs.usable:
            lost = st.lost_ticks + 1
            if lost >= self.cfg.lost_ticks:
                return self._fail(st, Stage.LOST, f"view lost: {obs.matches} matches, geometry {obs.status}")
            return STOP, replace(st, lost_ticks=lost, last_command=STOP)
        st = replace(st, lost_ticks=0)
        if st.stage == Stage.ROTATE_ROBOT:
            cmd, st = self._rotate_robot(obs, st)
        elif st.stage == Stage.ALIGN_CAMERA:
            cmd, st = self._align_camera(obs, st)
        elif st.stage == Stage.TRANSLATE:
            cmd, st = self._translate(obs, st)
        else:
            cmd, st = self._align_robot(obs, st)
        cmd = ramp(state.last_command, saturate(cmd, self.robot, obs.phi, self.dt), self.robot, self.dt)
        if state.stage == Stage.ROTATE_ROBOT and self.cfg.hold_camera_stage1:
            # counter-rotate the pan at the rate the base really turns (after its ramp)
            cmd = saturate(replace(cmd, u3=-cmd.u2), self.robot, obs.phi, self.dt)
        return cmd, replace(st, last_command=cmd)

    # stages ----------------------------------------------------------------------------------

    def _rotate_robot(self, obs: ServoObservation, st: ServoState) -> tuple[Command, ServoState]:
        if not obs.baseline_defined:  # at the goal position (up to height): no line to align to
            return STOP, self._settle(st, 0.0, True, Stage.ALIGN_CAMERA)
        side = self._choose_side(obs, st.drive_sign)
        target = obs.bearing if side > 0 else wrap_angle(obs.bearing + math.pi)
        e_au = -obs.fx * math.tan(clamp(target, -MAX_BEARING, MAX_BEARING))
        e = self._filter(st, e_au)
        st = replace(st, drive_sign=side)
        below = abs(e) < self.cfg.e_au_threshold_px
        return Command(0.0, -self.cfg.k1 * e, 0.0), self._settle(st, e, below, Stage.ALIGN_CAMERA)

    def _choose_side(self, obs: ServoObservation, current: int) -> int:
        """+1: goal ahead after stage 1 (drive forward), -1: behind; whichever needs less final pan.

        Turning the heading by ``a`` leaves the final pan ``phi - yaw_error - a``.
        """
        ahead = abs(wrap_angle(obs.phi - obs.yaw_error - obs.bearing))
        behind = abs(wrap_angle(obs.phi - obs.yaw_error - obs.bearing - math.pi))
        if current > 0 and ahead <= behind + SIDE_HYSTERESIS:
            return 1
        if current < 0 and behind <= ahead + SIDE_HYSTERESIS:
            return -1
        return 1 if ahead <= behind else -1

    def _align_camera(self, obs: ServoObservation, st: ServoState) -> tuple[Command, ServoState]:
        raw = obs.e_diff if obs.baseline_defined else obs.err_rot
        e = self._filter(st, raw)
        cmd = Command(0.0, 0.0, -self.cfg.k2 * e)
        return cmd, self._settle(st, e, abs(e) < self.cfg.e_diff_threshold_px, Stage.TRANSLATE)

    def _err_pix(self, obs: ServoObservation) -> float:
        if self.cfg.err_pix == "max":  # the paper's statistic, with the flow vote's sign
            return math.copysign(obs.err_pix_max, obs.err_pix)
        return obs.err_pix

    def _translate(self, obs: ServoObservation, st: ServoState) -> tuple[Command, ServoState]:
        e = self._filter(st, self._err_pix(obs))
        cmd = Command(-self.cfg.k3 * e, 0.0, 0.0)
        below = abs(e) < self.cfg.err_pix_threshold_px
        if not self.cfg.align_robot:
            return cmd, self._settle(st, e, below, Stage.DONE)
        st = self._settle(st, e, below, Stage.ALIGN_ROBOT)
        if st.stage == Stage.ALIGN_ROBOT:
            leg = Leg.ADVANCE if self.robot.has_offset else Leg.ROTATE
            st = replace(st, leg=leg, advance_m=self._advance_length(obs.phi), travelled_m=0.0)
        return cmd, st

    def _advance_length(self, phi: float) -> float:
        """Stage 4 ADVANCE leg a (m): with it, ROTATE and RETURN the pan axis lands back on the goal."""
        ox, oy = self.robot.offset_x_m, self.robot.offset_y_m
        b = oy * math.tan(phi / 2.0) - ox
        return ox * (1.0 - math.cos(phi)) + oy * math.sin(phi) - b * math.cos(phi)

    def _align_robot(self, obs: ServoObservation, st: ServoState) -> tuple[Command, ServoState]:
        if st.leg == Leg.ADVANCE:
            remaining = st.advance_m - st.travelled_m
            if abs(remaining) < ADVANCE_TOLERANCE_M:
                return STOP, replace(st, leg=Leg.ROTATE, settled_ticks=0, error=math.nan)
            speed = min(ADVANCE_SPEED_M_S, self.robot.max_speed_m_s, abs(remaining) / self.dt)
            return Command(math.copysign(speed, remaining), 0.0, 0.0), replace(st, error=remaining)
        if st.leg == Leg.RETURN:
            e = self._filter(st, self._err_pix(obs))
            return Command(-self.cfg.k3 * e, 0.0, 0.0), self._settle(
                st, e, abs(e) < self.cfg.err_pix_threshold_px, Stage.DONE)
        e = self._filter(st, obs.err_rot)
        turn = self.robot.max_turn_rate_rad_s  # the pan may not outrun the robot's compensation
        cmd = Command(0.0, -self.cfg.k4 * e, clamp(-self.cfg.k5 * obs.phi, -turn, turn))
        below = abs(obs.phi) < self.phi_threshold and abs(e) < self.cfg.e_diff_threshold_px
        if not self.robot.has_offset:
            return cmd, self._settle(st, e, below, Stage.DONE)
        settled = st.settled_ticks + 1 if below else 0
        if settled >= self.cfg.settle_ticks:
            return cmd, replace(st, leg=Leg.RETURN, settled_ticks=0, error=math.nan)
        return cmd, replace(st, settled_ticks=settled, error=e)

    # bookkeeping -----------------------------------------------------------------------------

    def _filter(self, st: ServoState, raw: float) -> float:
        if math.isnan(st.error) or self.cfg.filter_alpha >= 1.0:
            return raw
        return st.error + self.cfg.filter_alpha * (raw - st.error)

    def _settle(self, st: ServoState, e: float, below: bool, next_stage: Stage) -> ServoState:
        settled = st.settled_ticks + 1 if below else 0
        if settled < self.cfg.settle_ticks:
            return replace(st, settled_ticks=settled, error=e)
        return replace(st, stage=next_stage, leg=None, stage_t0=st.last_t, ticks_in_stage=0, time_in_stage=0.0,
                       settled_ticks=0, error=math.nan)

    def _fail(self, st: ServoState, outcome: Stage, reason: str) -> tuple[Command, ServoState]:
        return STOP, replace(st, stage=outcome, failed_in=st.stage, reason=reason, last_command=STOP)
