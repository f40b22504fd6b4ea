"""The four-stage servo as a pure step function, driven by hand-made observations."""

from __future__ import annotations

import dataclasses
import math

import numpy as np
import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from onboard.config import ControlConfig, config_from_dict
from onboard.control.observation import ServoObservation
from onboard.control.servo import Average, FourStageServo, Leg, Samples, ServoState, Stage
from onboard.control.unicycle import STOP, Command, UnicycleParams, UnicycleState, camera_pose, integrate

F = 300.0
CFG = config_from_dict({"control": {"k1": 0.004, "k2": 0.005, "k3": 0.04, "k4": 0.006, "k5": 0.8,
                                    "settle_ticks": 3, "lost_ticks": 3, "stage_timeout_s": 10.0,
                                    "err_pix_threshold_px": 0.5, "filter_alpha": 1.0}}).control
ROBOT = UnicycleParams()
DT = 1.0 / CFG.loop_hz


def obs(t: float = 0.0, **kw: float | str | int) -> ServoObservation:
    base: dict[str, float | str | int] = dict(t=t, phi=0.0, fx=F, matches=100, inliers=90, status="ok", e_au=0.0,
                                              e_du=0.0, bearing=0.0, yaw_error=0.0, horizontal_baseline=1.0,
                                              err_pix=0.0, err_pix_max=0.0, err_rot=0.0)
    base.update(kw)
    base.setdefault("err_pix0", base["err_pix"])  # no yaw left over: Err_pix is the raw vote
    base.setdefault("err_pix_per_yaw", 0.0)
    return ServoObservation(**base)  # type: ignore[arg-type]


def servo(**control: object) -> FourStageServo:
    return FourStageServo(dataclasses.replace(CFG, **control), ROBOT)


def in_stage(stage: Stage, **kw: object) -> ServoState:
    return dataclasses.replace(ServoState(stage=stage), **kw)  # type: ignore[arg-type]


def test_stage1_turns_towards_the_goal_with_the_paper_law_and_the_pan_holds_the_view() -> None:
    s = servo()
    cmd, state = s.step(obs(bearing=math.radians(1.0)), s.initial_state())
    e_au = -F * math.tan(math.radians(1.0))  # the epipole in the heading frame
    assert cmd.u2 == pytest.approx(-CFG.k1 * e_au) and cmd.u2 > 0  # goal on the left: turn left
    assert cmd.u3 == pytest.approx(-cmd.u2) and cmd.u1 == 0.0
    assert state.stage == Stage.ROTATE_ROBOT and state.error == pytest.approx(e_au)
    assert state.line_end == pytest.approx(math.radians(1.0))  # the goal's end of the line (phi = 0)
    paper = servo(hold_camera_stage1=False)
    cmd, _ = paper.step(obs(bearing=math.radians(-1.0)), paper.initial_state())
    assert cmd.u2 < 0 and cmd.u3 == 0.0


def test_stage1_picks_the_end_of_the_line_that_keeps_the_final_pan_small() -> None:
    s = servo()
    # goal 100 deg to the left, desired camera looking like ours: heading at the goal would need
    # 100 deg of pan, away from it 80: turn right by 80 (stage 3 will then drive backwards)
    cmd, state = s.step(obs(bearing=math.radians(100.0)), s.initial_state())
    assert state.line_end == pytest.approx(math.radians(-80.0)) and cmd.u2 < 0
    # the same goal but the desired camera looks 60 deg further left: towards it needs only 40
    cmd, state = s.step(obs(bearing=math.radians(100.0), yaw_error=math.radians(-60.0)), s.initial_state())
    assert state.line_end == pytest.approx(math.radians(100.0)) and cmd.u2 > 0
    # a desired camera looking back at ours (yaw 146 deg, -34 modulo pi): the goal lies 5 deg
    # left, but heading there would need 146 deg of pan; away from it 34 (the epipoles alone,
    # modulo pi, would head at it and leave the camera facing away from the goal's view)
    cmd, state = s.step(obs(bearing=math.radians(5.0), yaw_error=math.radians(-34.0), yaw_R=math.radians(146.0)),
                        s.initial_state())
    assert state.line_end == pytest.approx(math.radians(-175.0)) and cmd.u2 < 0
    # hysteresis: an end once chosen survives a marginally better other end
    _, state = s.step(obs(bearing=math.radians(86.0)),
                      in_stage(Stage.ROTATE_ROBOT, line_end=math.radians(-94.0)))
    assert state.line_end == pytest.approx(math.radians(-94.0))
    # the line does not care which way the goal lies on it: a baseline flipped by 180 deg
    # (a noisy frame's cheirality) leaves the choice and the command alone
    a = s.step(obs(bearing=math.radians(30.0), yaw_error=0.1), s.initial_state())
    b = s.step(obs(bearing=math.radians(30.0 - 180.0), yaw_error=0.1), s.initial_state())
    assert a[0] == b[0] and a[1].line_end == pytest.approx(b[1].line_end)


def test_stage1_gives_up_when_its_end_of_the_line_keeps_flipping() -> None:
    """Near the goal an offset camera's turn swings the goal's line until the other end needs less
    pan, then back: after MAX_END_FLIPS flips for one waypoint stage 1 times out (the caller passes
    an intermediate waypoint or keeps the heading), where it would otherwise cycle until
    stage_timeout_s. An end kept, or flipped fewer times, goes on turning."""
    s = servo()
    state = s.initial_state()
    flips = []
    # goal 100 deg to the left: with the desired camera like ours the far end needs 80 deg of pan,
    # with it 60 deg further left the near end needs 40: each frame trades the ends (by > hysteresis)
    for k, yaw in enumerate((0.0, -60.0, 0.0, -60.0)):
        cmd, state = s.step(obs(t=k * DT, bearing=math.radians(100.0), yaw_error=math.radians(yaw)), state)
        flips.append(state.end_flips)
        if k < 3:
            assert state.stage == Stage.ROTATE_ROBOT
    assert flips == [0, 1, 2, 3]
    assert state.stage == Stage.TIMED_OUT and state.failed_in == Stage.ROTATE_ROBOT and cmd == STOP
    assert "flipped between the ends" in state.reason
    state = s.initial_state()
    for k in range(10):  # the same goal, its end kept: no flip, still turning
        cmd, state = s.step(obs(t=k * DT, bearing=math.radians(100.0)), state)
    assert state.stage == Stage.ROTATE_ROBOT and state.end_flips == 0 and cmd.u2 < 0


def test_a_stage_ends_after_settle_ticks_below_threshold_and_a_spike_restarts_the_count() -> None:
    s = servo()
    state = s.initial_state()
    small, big = math.radians(0.2), math.radians(3.0)  # e_au 1.05 px and 15.7 px vs threshold 2
    seq = [small, small, big, small, small, small]
    stages = []
    for k, b in enumerate(seq):
        _, state = s.step(obs(t=k * DT, bearing=b), state)
        stages.append(state.stage)
    assert stages[:5] == [Stage.ROTATE_ROBOT] * 5 and stages[5] == Stage.ALIGN_CAMERA
    assert state.ticks_in_stage == 0 and state.stage_t0 == pytest.approx(5 * DT)


def test_stage1_is_skipped_without_a_ground_baseline() -> None:
    s = servo()
    state = s.initial_state()
    for k in range(3):  # the cameras one above the other: no line to align to
        cmd, state = s.step(obs(t=k * DT, horizontal_baseline=0.02, bearing=math.radians(70.0)), state)
        assert cmd == STOP
    assert state.stage == Stage.ALIGN_CAMERA


def test_stage2_pans_by_the_angular_e_au_minus_e_du_or_by_err_rot_without_a_baseline() -> None:
    s = servo()
    cmd, state = s.step(obs(yaw_error=math.radians(0.5), e_au=900.0, e_du=880.0), in_stage(Stage.ALIGN_CAMERA))
    e2 = F * math.tan(math.radians(0.5))
    assert cmd.u3 == pytest.approx(-CFG.k2 * e2) and cmd.u1 == cmd.u2 == 0.0
    assert state.error == pytest.approx(e2)
    cmd, _ = s.step(obs(status="no_baseline", err_rot=-4.0), in_stage(Stage.ALIGN_CAMERA))
    assert cmd.u3 == pytest.approx(-CFG.k2 * -4.0)


@pytest.mark.parametrize("err_pix, forward", [(-0.5, True), (0.5, False)])  # small: ramp not binding
def test_stage3_drives_forward_when_err_pix_is_negative(err_pix: float, forward: bool) -> None:
    s = servo()
    cmd, _ = s.step(obs(err_pix=err_pix, err_pix_max=9.0), in_stage(Stage.TRANSLATE))
    assert cmd.u1 == pytest.approx(-CFG.k3 * err_pix) and (cmd.u1 > 0) == forward
    assert cmd.u2 == 0.0 and cmd.u3 == 0.0
    paper = servo(err_pix="max")  # the paper's max |u_a - u_d|, signed by the flow vote
    cmd, _ = paper.step(obs(err_pix=err_pix, err_pix_max=0.7), in_stage(Stage.TRANSLATE))
    assert cmd.u1 == pytest.approx(-CFG.k3 * math.copysign(0.7, err_pix))


def test_stage3_returns_to_stage1_when_the_goal_leaves_the_heading_line() -> None:
    s = servo(realign_threshold_px=10.0)
    state = in_stage(Stage.TRANSLATE)
    for k in range(3):
        _, state = s.step(obs(t=k * DT, err_pix=-20.0, bearing=math.radians(4.0)), state)  # e_au 21 px
    assert state.stage == Stage.ROTATE_ROBOT
    assert servo().step(obs(err_pix=-20.0, bearing=math.radians(4.0)), in_stage(Stage.TRANSLATE))[1].stage == \
        Stage.TRANSLATE  # off by default (the paper)


@pytest.mark.parametrize("vote, sigma, phi_deg, forward", [
    (0.2, 0.02, 0.0, True),     # the desired view is nearer the scene: ahead, whatever the disparities say
    (0.05, 0.01, 0.0, False),   # within the cameras' bias: the disparity vote keeps the say
    (0.2, 0.1, 0.0, False),     # not clear of its own noise
    (0.2, 0.02, 70.0, False),   # looking sideways: a move along the heading hardly changes the ranges
])
def test_stage3_a_decisive_scale_vote_overrules_the_disparity_votes_sign(vote: float, sigma: float, phi_deg: float,
                                                                         forward: bool) -> None:
    phi = math.radians(phi_deg)
    err_scale = -100.0 * vote / math.cos(phi)
    o = obs(err_pix=0.5, phi=phi, scale_vote=vote, scale_sigma=sigma, err_scale=err_scale)  # disparities: behind
    cmd, state = servo().step(o, in_stage(Stage.TRANSLATE))
    assert (cmd.u1 > 0) == forward
    assert state.error == pytest.approx(err_scale if forward else 0.5)
    agree = obs(err_pix=-0.5, scale_vote=vote, scale_sigma=sigma, err_scale=-100.0 * vote)
    assert servo().step(agree, in_stage(Stage.TRANSLATE))[1].error == pytest.approx(-0.5)  # same sign: kept


def test_stage3_holding_the_heading_never_returns_to_stage1() -> None:
    s = servo(realign_threshold_px=10.0)
    state = in_stage(Stage.TRANSLATE, hold_heading=True)
    for k in range(6):
        _, state = s.step(obs(t=k * DT, err_pix=-20.0, bearing=math.radians(4.0)), state)  # e_au 21 px
    assert state.stage == Stage.TRANSLATE and state.hold_heading


def test_stage3_without_align_robot_ends_the_servo() -> None:
    s = servo(align_robot=False)
    state = in_stage(Stage.TRANSLATE)
    for k in range(3):
        _, state = s.step(obs(t=k * DT, err_pix=0.1), state)
    assert state.stage == Stage.DONE and state.done


def test_stage4_turns_the_robot_under_the_camera_and_the_pan_compensates() -> None:
    s = servo()
    phi = math.radians(5.0)
    moving = Command(0.0, CFG.k5 * phi, 0.0)  # already turning: the ramp does not bind
    cmd, _ = s.step(obs(phi=phi, err_rot=2.0), in_stage(Stage.ALIGN_ROBOT, leg=Leg.ROTATE, last_command=moving))
    assert cmd.u2 == pytest.approx(CFG.k5 * phi)
    # relative to the robot the pan runs at -k5 phi, the camera's world rate is -k4 Err_pix
    assert cmd.u3 == pytest.approx(-CFG.k4 * 2.0 - cmd.u2)
    assert cmd.u2 + cmd.u3 == pytest.approx(-CFG.k4 * 2.0)
    state = in_stage(Stage.ALIGN_ROBOT, leg=Leg.ROTATE)
    for k in range(3):
        _, state = s.step(obs(t=k * DT, phi=math.radians(0.5), err_rot=0.5), state)
    assert state.stage == Stage.DONE


def test_unusable_views_stop_the_robot_and_three_in_a_row_are_lost() -> None:
    s = servo()
    moving = Command(0.25, 0.0, 0.0)
    state = in_stage(Stage.TRANSLATE, last_command=moving)
    cmd, state = s.step(obs(t=0.0, matches=5, status="too_few_matches"), state)
    assert 0.0 <= cmd.u1 < moving.u1 and state.lost_ticks == 1  # braking at the base's limit
    cmd, state = s.step(obs(t=DT, err_pix=-30.0), state)  # a good view again: count reset
    assert state.lost_ticks == 0 and cmd.u1 > 0
    last = cmd
    for k in range(3):
        cmd, state = s.step(obs(t=(2 + k) * DT, status="too_few_inliers", matches=40), state)
        assert abs(cmd.u1) <= abs(last.u1) and cmd.u2 == 0.0  # never speeding up without a view
        last = cmd
    assert state.stage == Stage.LOST and state.failed_in == Stage.TRANSLATE and state.needs_recovery
    assert cmd == STOP and "view lost" in state.reason
    assert s.step(obs(t=1.0, err_pix=-30.0), state) == (STOP, state)  # terminal: stays


def test_a_lost_view_found_again_resumes_its_stage_and_that_stages_time_limit_still_holds() -> None:
    s = servo(stage_timeout_s=1.0)
    state = in_stage(Stage.ALIGN_ROBOT, leg=Leg.RETURN, yaw=Samples((0.01,)))
    t = 0.0
    for _ in range(3):
        _, state = s.step(obs(t=t, status="too_few_inliers", matches=40), state)
        t += DT
    assert state.stage == Stage.LOST and state.failed_in == Stage.ALIGN_ROBOT
    resumed = s.resume(state)
    assert (resumed.stage, resumed.leg, resumed.yaw, resumed.stage_t0) == (Stage.ALIGN_ROBOT, Leg.RETURN,
                                                                         Samples((0.01,)), 0.0)
    assert resumed.lost_ticks == 0 and resumed.failed_in is None and resumed.last_command == STOP
    _, resumed = s.step(obs(t=t, err_pix=5.0), resumed)
    assert resumed.stage == Stage.ALIGN_ROBOT  # steering again
    _, late = s.step(obs(t=1.0 + 2 * DT, err_pix=5.0), resumed)
    assert late.stage == Stage.TIMED_OUT and late.failed_in == Stage.ALIGN_ROBOT  # the clock ran on


def test_too_few_matches_for_the_servo_count_as_lost_even_when_the_geometry_is_ok() -> None:
    s = servo(min_matches=30)
    _, state = s.step(obs(matches=25), s.initial_state())
    assert state.lost_ticks == 1


def test_a_stage_that_takes_too_long_times_out() -> None:
    s = servo(stage_timeout_s=1.0)
    state = s.initial_state()
    t = 0.0
    while not state.stage.terminal:
        cmd, state = s.step(obs(t=t, bearing=math.radians(30.0)), state)
        t += DT
    assert state.stage == Stage.TIMED_OUT and state.failed_in == Stage.ROTATE_ROBOT and cmd == STOP
    assert t == pytest.approx(1.0 + 2 * DT, abs=DT)


def run_to_the_time_limit(state: ServoState, errors: list[float], timeout_s: float) -> ServoState:
    """Step the servo from ``state`` on observations whose Err_pix is ``errors``, one a tick,
    until the stage changes; ``timeout_s``: control.stage_timeout_s."""
    s = servo(stage_timeout_s=timeout_s)
    start = (state.stage, state.leg)
    for k, e in enumerate(errors):
        _, state = s.step(obs(t=k * DT, err_pix=e), state)
        if (state.stage, state.leg) != start:
            return state
    raise AssertionError("the stage neither settled nor timed out")


@pytest.mark.parametrize("stage, leg, after", [(Stage.TRANSLATE, None, Stage.ALIGN_ROBOT),
                                               (Stage.ALIGN_ROBOT, Leg.RETURN, Stage.TIMED_OUT)])
def test_err_pix_dithering_about_zero_at_stage_3s_time_limit_has_converged_one_sign_times_out(
        stage: Stage, leg: Leg | None, after: Stage) -> None:
    """Stage 3 on a weakly seen goal: Err_pix is noise of 8 px from tick to tick (seeded), so
    three ticks in a row below the 0.5 px threshold practically never come. About zero, the
    servo is where the view says the goal is: at the time limit the stage ends as if settled.
    About +20 px (the robot still on its way, or stuck), it times out as before. Stage 4's RETURN
    leg times out either way: dithering there, the robot may stand off the goal sideways (the
    hard campaign's missions 5 and 34 claimed goals 0.41 and 0.24 m off), and a re-plan starts
    the servo again from stage 1."""
    timeout = 5.0
    ticks = int(timeout / DT) + 5
    noise = np.random.default_rng(7).normal(0.0, 8.0, ticks)
    n = CFG.settle_ticks
    assert not any((np.abs(noise[k:k + n]) < CFG.err_pix_threshold_px).all() for k in range(ticks - n + 1))
    dithering = run_to_the_time_limit(in_stage(stage, leg=leg), list(noise), timeout)
    assert dithering.stage == after
    assert dithering.failed_in == (None if after != Stage.TIMED_OUT else stage)
    on_its_way = run_to_the_time_limit(in_stage(stage, leg=leg), list(noise + 20.0), timeout)
    assert on_its_way.stage == Stage.TIMED_OUT and on_its_way.failed_in == stage


def test_step_is_pure() -> None:
    s = servo()
    o, st0 = obs(bearing=0.3, t=2.0), in_stage(Stage.ROTATE_ROBOT, last_command=Command(0.0, 0.2, -0.2))
    a, b = s.step(o, st0), s.step(o, st0)
    assert a == b and st0 == in_stage(Stage.ROTATE_ROBOT, last_command=Command(0.0, 0.2, -0.2))


finite = st.floats(-1e4, 1e4, allow_nan=False)


@settings(max_examples=300, deadline=None)
@given(stage=st.sampled_from([Stage.ROTATE_ROBOT, Stage.ALIGN_CAMERA, Stage.TRANSLATE, Stage.ALIGN_ROBOT]),
       leg=st.sampled_from([Leg.ADVANCE, Leg.ROTATE, Leg.RETURN]), phi=st.floats(-1.6, 1.6),
       bearing=st.floats(-3.2, 3.2), yaw=st.floats(-1.5, 1.5), err=finite, rot=finite,
       last=st.tuples(st.floats(-0.3, 0.3), st.floats(-1.0, 1.0), st.floats(-2.0, 2.0)))
def test_commands_respect_every_limit(stage: Stage, leg: Leg, phi: float, bearing: float, yaw: float, err: float,
                                      rot: float, last: tuple[float, float, float]) -> None:
    robot = dataclasses.replace(ROBOT, offset_x_m=0.08)
    s = FourStageServo(CFG, robot)
    state = in_stage(stage, leg=leg if stage == Stage.ALIGN_ROBOT else None, last_command=Command(*last),
                     advance_m=0.1)
    cmd, _ = s.step(obs(phi=phi, bearing=bearing, yaw_error=yaw, err_pix=err, err_pix_max=abs(err), err_rot=rot),
                    state)
    assert abs(cmd.u1) <= robot.max_speed_m_s + 1e-12
    assert abs(cmd.u2) <= robot.max_turn_rate_rad_s + 1e-12
    assert abs(cmd.u3) <= robot.pan_speed_rad_s + 1e-12
    assert abs(cmd.u1 - last[0]) <= robot.max_accel_m_s2 * DT + 1e-12
    assert abs(cmd.u2 - last[1]) <= robot.max_turn_accel_rad_s2 * DT + 1e-12
    nxt = phi + cmd.u3 * DT
    assert nxt <= max(phi, robot.pan_max_rad) + 1e-9 and nxt >= min(phi, robot.pan_min_rad) - 1e-9


@pytest.mark.parametrize("offset", [(0.08, 0.0), (0.05, -0.03), (-0.06, 0.04)])
@pytest.mark.parametrize("phi_deg", [40.0, -75.0])
def test_offset_mount_stage4_puts_the_camera_back_on_the_goal(offset: tuple[float, float], phi_deg: float) -> None:
    """ADVANCE (dead-reckoned), ROTATE, RETURN (visual) on the exact unicycle: the pan axis ends on the goal.

    The sensor is a consistent toy: Err_pix proportional to the camera's signed distance to the
    goal along the heading (negative = ahead), err_rot to the camera's yaw error.
    """
    robot = dataclasses.replace(ROBOT, offset_x_m=offset[0], offset_y_m=offset[1])
    s = FourStageServo(CFG, robot)
    phi = math.radians(phi_deg)
    yaw = 0.3
    goal = (1.0, 2.0)
    # the end of stage 3: camera on the goal with the desired yaw, robot heading yaw - phi
    theta = yaw - phi
    c, sn = math.cos(theta), math.sin(theta)
    x = goal[0] - (c * offset[0] - sn * offset[1])
    y = goal[1] - (sn * offset[0] + c * offset[1])
    robot_state = UnicycleState(x, y, theta, phi)
    state = in_stage(Stage.TRANSLATE)
    applied = STOP
    legs = []
    for k in range(600):
        cam = camera_pose(robot_state, robot)
        ahead = (goal[0] - cam.x) * math.cos(robot_state.theta) + (goal[1] - cam.y) * math.sin(robot_state.theta)
        o = obs(t=k * DT, phi=robot_state.phi, err_pix=-100.0 * ahead, err_rot=F * math.tan(cam.yaw - yaw))
        cmd, state = s.step(o, state)
        legs.append(state.leg)
        applied = cmd  # the servo already ramps like the base
        robot_state = integrate(robot_state, applied, DT, robot)
        if state.stage.terminal:
            break
    assert state.stage == Stage.DONE
    assert [leg for i, leg in enumerate(legs) if leg is not None and (i == 0 or legs[i - 1] != leg)] == \
        [Leg.ADVANCE, Leg.ROTATE, Leg.RETURN]
    cam = camera_pose(robot_state, robot)
    assert math.hypot(cam.x - goal[0], cam.y - goal[1]) < 0.004  # 0.5 px at 100 px/m, settled
    assert abs(cam.yaw - yaw) < math.radians(0.3) and abs(robot_state.phi) < math.radians(CFG.phi_threshold_deg)


def test_config_defaults_build_a_servo() -> None:
    s = FourStageServo(ControlConfig(), UnicycleParams())
    assert s.initial_state().stage == Stage.ROTATE_ROBOT and not s.initial_state().stage.terminal


def test_stage3_removes_the_yaw_left_over_from_stage2_averaged_over_the_stage() -> None:
    """A 1 degree yaw error poses as 5 px of translation for a sideways motion; the servo takes it out."""
    s = servo()
    yaw = math.radians(1.0)
    slope = -F  # d Err_pix / d yaw for a sideways motion: every point shifts by -f per radian
    raw = yaw * slope  # what the yaw alone makes of Err_pix at the goal (the actual view shifted)
    state = dataclasses.replace(in_stage(Stage.TRANSLATE), yaw=Samples((yaw,)))
    means = []
    for k in range(3):  # noisy calibrated yaws around the true one, then the baseline vanishes
        good = k < 2
        o = obs(t=k * DT, status="ok" if good else "no_baseline", err_pix=raw, err_pix0=raw, err_pix_per_yaw=slope,
                yaw_R=yaw + (0.0005 if k % 2 else -0.0005) if good else 0.0)
        cmd, state = s.step(o, state)
        means.append((state.yaw.median, state.yaw.n))
        assert abs(cmd.u1) < 0.005  # at the goal: (almost) no motion, although err_pix0 says -5 px
    assert means[1] == (pytest.approx(yaw, abs=1e-4), 3)  # two calibrated samples taken in
    assert state.stage == Stage.ALIGN_ROBOT  # the no_baseline tick used the held average


def test_a_realign_skips_stage2_and_resumes_stage3_with_its_yaw_estimate() -> None:
    s = servo(realign_threshold_px=10.0, filter_alpha=1.0)
    state = dataclasses.replace(in_stage(Stage.TRANSLATE), yaw=Samples().add(0.01, 7))
    for k in range(3):  # the goal drifts off the heading line: e_au 21 px
        _, state = s.step(obs(t=k * DT, err_pix=-20.0, bearing=math.radians(4.0), phi=0.3), state)
    assert state.stage == Stage.ROTATE_ROBOT and state.realigning and state.yaw.n == 7
    for k in range(3, 6):  # aligned again: the camera held its view, so stage 2 is skipped
        _, state = s.step(obs(t=k * DT, bearing=math.radians(0.1), phi=0.3), state)
    assert state.stage == Stage.TRANSLATE and not state.realigning
    assert (state.yaw.median, state.yaw.n) == (0.01, 7)


def test_no_realign_when_the_turn_would_drive_the_pan_past_its_end_stop() -> None:
    s = servo(realign_threshold_px=10.0)
    state = in_stage(Stage.TRANSLATE)
    for k in range(5):  # turning right by 4 deg would need phi = 91 deg with the camera held
        _, state = s.step(obs(t=k * DT, err_pix=-20.0, bearing=math.radians(-4.0), phi=math.radians(87.0)), state)
    assert state.stage == Stage.TRANSLATE


def test_noisy_epipoles_settle_once_the_error_is_within_their_noise() -> None:
    """Stage 1 with a bearing jittering +-3 deg around 0.5 deg: strict 4 px (0.76 deg) would wait for luck."""
    s = servo(filter_alpha=0.3)
    state = s.initial_state()
    k = 0
    while state.stage == Stage.ROTATE_ROBOT and k < 100:
        jitter = math.radians(3.0) * (1 if k % 2 else -1)
        _, state = s.step(obs(t=k * DT, bearing=math.radians(0.5) + jitter, phi=0.0), state)
        k += 1
    assert state.stage == Stage.ALIGN_CAMERA and k < 30
    strict = servo(filter_alpha=1.0)  # no filter, no noise estimate: the raw jitter never settles
    state = strict.initial_state()
    for k in range(100):
        jitter = math.radians(3.0) * (1 if k % 2 else -1)
        _, state = strict.step(obs(t=k * DT, bearing=math.radians(0.5) + jitter, phi=0.0), state)
    assert state.stage == Stage.ROTATE_ROBOT


def test_stage2_settles_with_the_pan_near_its_end_stop() -> None:
    """yaw_error - phi passes -pi/2 there: the filtered quantity wraps, the yaw error must not."""
    s = servo(filter_alpha=0.3)
    state = in_stage(Stage.ALIGN_CAMERA)
    for k in range(4):
        _, state = s.step(obs(t=k * DT, phi=math.pi / 2, yaw_error=math.radians(-0.5)), state)
    assert state.stage == Stage.TRANSLATE
    assert state.yaw.median == pytest.approx(math.radians(-0.5))


def test_average_is_a_plain_mean_first_then_fades_and_wraps_angles() -> None:
    avg = Average()
    for x in (1.0, 2.0, 3.0, 6.0):
        avg = avg.add(x, 0.3)
    assert avg.n == 4 and avg.mean == pytest.approx(2.0 + 0.3 * (6.0 - 2.0))  # 1/4 < 0.3: fading now
    plain = Average()
    for x in (1.0, 2.0, 3.0):
        plain = plain.add(x, 0.0)
    assert plain.mean == pytest.approx(2.0) and plain.var == pytest.approx(2.0 / 3)
    assert plain.sigma(0.0) == pytest.approx(math.sqrt(2.0 / 9))
    ang = Average().add(math.radians(179.0), 0.0, math.pi).add(math.radians(-179.0), 0.0, math.pi)
    assert abs(ang.mean) == pytest.approx(math.pi)  # the mean of +-179 deg is 180, not 0
