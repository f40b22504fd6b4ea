"""The paper's servo simulation (Section V-A, Fig. 6): random 3-D points, two cameras, closed loop.

A scene (:func:`make_scenario`): the desired camera at a random yaw, height, tilt and with its own
intrinsics (a different robot took the map), and random 3-D points in front of it until
``VISIBLE_POINTS`` of them are in its image (the paper's "minimum number of visible features").
The actual robot's camera (the config's intrinsics, a random height and tilt) starts at a random
place 0.5-2.5 m away with a random pan difference, such that at least half of the desired
view's points are seen by both cameras, and such that it would see at least ``GOAL_POINTS`` of
them from the goal (a 30 degree tilt difference leaves only part of the view in common).

Each tick (:func:`run_trial`, ``dt = 1 / control.loop_hz``): project the points into the
actual camera, add pixel noise and replace a share of the matches with random pixels
(outliers), go to canonical coordinates with the actual camera's model, run the project's own
:func:`~onboard.control.observation.observe` (hence ``estimate_essential``) against the desired
view's canonical coordinates (noisy once, as a stored map vertex is), step the real
:class:`~onboard.control.servo.FourStageServo`, and move the unicycle with the base's
acceleration ramp.

Success: the final camera within ``SUCCESS_POSITION_M`` of the desired camera and its heading
within ``SUCCESS_HEADING_DEG``. Positions are compared in the ground plane: a planar robot cannot
change its camera's height, and the heights differ by design.
"""

from __future__ import annotations

import math
from collections import Counter
from collections.abc import Callable
from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import NDArray

from onboard.config import Config
from onboard.control.observation import ServoObservation, observe, servo_params
from onboard.control.servo import FourStageServo, Stage
from onboard.control.unicycle import (
    STOP,
    CameraPose,
    Command,
    UnicycleParams,
    UnicycleState,
    camera_pose,
    integrate,
    ramp,
    state_for_camera,
    wrap_angle,
)
from onboard.vision.camera import CameraModel, tilt_rotation
from onboard.vision.geometry import RansacParams

FloatArray = NDArray[np.float64]

SUCCESS_POSITION_M = 0.05
SUCCESS_HEADING_DEG = 2.0
#: points the desired camera must see
VISIBLE_POINTS = 120
#: points the actual camera must see from the goal pose
GOAL_POINTS = 40
#: share of the desired view's points the actual camera must see at the start (paper: 50 %)
MIN_OVERLAP = 0.5
START_DISTANCE_M = (0.5, 2.5)
POINT_DEPTH_M = (1.5, 8.0)
POINT_HEIGHT_M = (0.0, 3.0)
MAX_SCENE_ATTEMPTS = 200
#: failed trials listed by index in the summary (the rest are only counted)
MAX_LISTED_FAILURES = 50


@dataclass(frozen=True)
class Scenario:
    """One random scene: the points, the desired camera (pose + model), the robot's start."""

    points: FloatArray  # (N, 3) world, z up; all visible to the desired camera
    desired_pose: CameraPose
    desired_camera: CameraModel
    actual_camera: CameraModel  # the robot's camera (its tilt and height are in robot)
    robot: UnicycleParams
    start: UnicycleState


@dataclass(frozen=True)
class TickTrace:
    """What one tick saw and did (for Fig. 6 and the tests)."""

    t: float
    stage: Stage
    obs: ServoObservation
    error: float  # the servo's stage error this tick
    command: Command  # the servo's (saturated) command
    state: UnicycleState  # robot state at the start of the tick
    position_error_m: float
    heading_error_deg: float


@dataclass(frozen=True)
class TrialResult:
    outcome: Stage
    failed_in: Stage | None
    position_error_m: float
    heading_error_deg: float
    steps: int
    trace: tuple[TickTrace, ...] = field(default=(), repr=False)
    scenario: Scenario | None = field(default=None, repr=False)

    @property
    def success(self) -> bool:
        return (self.outcome == Stage.DONE and self.position_error_m <= SUCCESS_POSITION_M
                and self.heading_error_deg <= SUCCESS_HEADING_DEG)

    @property
    def failure(self) -> str | None:
        """None on success, else a reason: lost_stageN, timeout_stageN, position, heading."""
        if self.success:
            return None
        if self.outcome == Stage.LOST:
            return f"lost_stage{int(self.failed_in or 0)}"
        if self.outcome == Stage.TIMED_OUT:
            return f"timeout_stage{int(self.failed_in or 0)}"
        if self.outcome != Stage.DONE:
            return f"unfinished_stage{int(self.outcome)}"
        return "position" if self.position_error_m > SUCCESS_POSITION_M else "heading"


def level_rotation(yaw: float) -> FloatArray:
    """Rows: the level camera's x (right), y (down), z (forward) axes in the world (z up)."""
    c, s = math.cos(yaw), math.sin(yaw)
    return np.array([[s, -c, 0.0], [0.0, 0.0, -1.0], [c, s, 0.0]])


def project(points: FloatArray, pose: CameraPose, camera: CameraModel) -> tuple[FloatArray, NDArray[np.bool_]]:
    """World points -> pixels of a camera at ``pose`` (tilt from ``pose``) and the in-image mask."""
    centre = np.array([pose.x, pose.y, pose.height_m])
    level = (points - centre) @ level_rotation(pose.yaw).T
    return camera.project_camera_points(level @ tilt_rotation(pose.tilt_rad))


def _random_camera(rng: np.random.Generator) -> CameraModel:
    """Another robot's camera: 320x240 or 640x480, 50-70 degrees field of view, off-centre a little."""
    w, h = (320, 240) if rng.random() < 0.5 else (640, 480)
    fx = (w / 2) / math.tan(math.radians(rng.uniform(50.0, 70.0)) / 2)
    return CameraModel(fx, fx * rng.uniform(0.98, 1.02), w / 2 + rng.uniform(-0.04, 0.04) * w,
                       h / 2 + rng.uniform(-0.04, 0.04) * h, w, h)


def make_scenario(rng: np.random.Generator, cfg: Config, *, tilt_deg: float | None = None,
                  pan_deg: float | None = None, start_phi_deg: float | None = None,
                  start_at: tuple[float, float] | None = None) -> Scenario:
    """A random scene as in Section V-A.

    ``tilt_deg``/``pan_deg`` fix the tilt and pan (yaw) difference desired minus actual (default
    random +-25 degrees), ``start_phi_deg`` the robot's initial pan (default random +-30), and
    ``start_at = (distance_m, direction_deg)`` the actual camera's ground position relative to
    the desired camera (direction CCW from its optical axis: 180 = straight behind it); default
    random, 0.5-2.5 m in any direction with enough overlap.
    """
    base = UnicycleParams.from_config(cfg)
    for _ in range(MAX_SCENE_ATTEMPTS):
        tilt_a = math.radians(rng.uniform(-15.0, 15.0))
        tilt_d = tilt_a + math.radians(tilt_deg if tilt_deg is not None else rng.uniform(-25.0, 25.0))
        robot = replace(base, tilt_rad=tilt_a, height_m=rng.uniform(0.2, 0.6))
        actual_camera = replace(CameraModel.from_config(cfg.camera), tilt_rad=tilt_a, height_m=robot.height_m)
        desired = CameraPose(0.0, 0.0, rng.uniform(0.2, 1.2), rng.uniform(-math.pi, math.pi), tilt_d)
        desired_camera = replace(_random_camera(rng), tilt_rad=tilt_d, height_m=desired.height_m)
        points = _points_in_view(rng, desired, desired_camera)
        if points is None:
            continue
        _, at_goal = project(points, replace(desired, height_m=robot.height_m, tilt_rad=tilt_a), actual_camera)
        if at_goal.sum() < GOAL_POINTS:
            continue
        pan = math.radians(pan_deg if pan_deg is not None else rng.uniform(-25.0, 25.0))
        for _ in range(1 if start_at is not None else MAX_SCENE_ATTEMPTS):
            if start_at is not None:
                r, a = start_at[0], desired.yaw + math.radians(start_at[1])
            else:
                r, a = rng.uniform(*START_DISTANCE_M), rng.uniform(-math.pi, math.pi)
            pose = CameraPose(r * math.cos(a), r * math.sin(a), robot.height_m, desired.yaw - pan, tilt_a)
            _, seen = project(points, pose, actual_camera)
            if seen.mean() >= MIN_OVERLAP:
                phi0 = math.radians(start_phi_deg if start_phi_deg is not None else rng.uniform(-30.0, 30.0))
                start = state_for_camera(pose.x, pose.y, pose.yaw, phi0, robot)
                return Scenario(points, desired, desired_camera, actual_camera, robot, start)
    raise ValueError("no random scene gives the two views enough common points for these settings")


def _points_in_view(rng: np.random.Generator, pose: CameraPose, camera: CameraModel) -> FloatArray | None:
    """Random points in front of the desired camera until VISIBLE_POINTS are in its image.

    None when the camera sees too little of the point volume (e.g. tilted steeply at the floor).
    """
    half_fov = math.atan(camera.width / 2 / camera.fx) * 1.3
    kept: list[FloatArray] = []
    for _ in range(20):
        n = 4 * VISIBLE_POINTS
        az = pose.yaw + rng.uniform(-half_fov, half_fov, n)
        d = rng.uniform(*POINT_DEPTH_M, n)
        pts = np.column_stack((pose.x + d * np.cos(az), pose.y + d * np.sin(az), rng.uniform(*POINT_HEIGHT_M, n)))
        _, seen = project(pts, pose, camera)
        kept.append(pts[seen])
        if sum(len(k) for k in kept) >= VISIBLE_POINTS:
            return np.concatenate(kept)[:VISIBLE_POINTS]
    return None


def errors_to_goal(pose: CameraPose, goal: CameraPose) -> tuple[float, float]:
    """Ground-plane position error (m) and absolute heading error (degrees) of the camera."""
    return (math.hypot(pose.x - goal.x, pose.y - goal.y), abs(math.degrees(wrap_angle(pose.yaw - goal.yaw))))


def run_trial(scenario: Scenario, cfg: Config, rng: np.random.Generator, *, noise_px: float = 0.0,
              outliers: float = 0.0, keep_trace: bool = False,
              on_tick: Callable[[TickTrace], None] | None = None) -> TrialResult:
    """Close the loop from the scenario's start until the servo ends (or every stage timed out)."""
    sc = scenario
    servo = FourStageServo(cfg.control, sc.robot)
    params = servo_params(cfg)
    dt = 1.0 / cfg.control.loop_hz
    max_steps = math.ceil(5 * cfg.control.stage_timeout_s / dt)  # four stages + stage-4 legs
    pix_d, _ = project(sc.points, sc.desired_pose, sc.desired_camera)
    xb_all = sc.desired_camera.to_canonical(pix_d + rng.normal(0.0, noise_px, pix_d.shape) if noise_px else pix_d)
    state, sstate, applied = sc.start, servo.initial_state(), STOP
    trace: list[TickTrace] = []
    steps = 0
    for steps in range(1, max_steps + 1):
        t = (steps - 1) * dt
        pose = camera_pose(state, sc.robot)
        obs = _observe_tick(sc, pose, xb_all, state.phi, t, params, rng, noise_px, outliers)
        cmd, sstate = servo.step(obs, sstate)
        pos_err, head_err = errors_to_goal(pose, sc.desired_pose)
        tick = TickTrace(t, sstate.stage, obs, sstate.error, cmd, state, pos_err, head_err)
        if keep_trace:
            trace.append(tick)
        if on_tick is not None:
            on_tick(tick)
        applied = ramp(applied, cmd, sc.robot, dt)
        state = integrate(state, applied, dt, sc.robot)
        if sstate.stage.terminal:
            break
    # let the base come to rest (the ramp), then measure
    while applied.u1 != 0.0 or applied.u2 != 0.0:
        applied = ramp(applied, STOP, sc.robot, dt)
        state = integrate(state, applied, dt, sc.robot)
    pos_err, head_err = errors_to_goal(camera_pose(state, sc.robot), sc.desired_pose)
    return TrialResult(sstate.stage, sstate.failed_in, pos_err, head_err, steps, tuple(trace),
                       sc if keep_trace else None)


def _observe_tick(sc: Scenario, pose: CameraPose, xb_all: FloatArray, phi: float, t: float, params: RansacParams,
                  rng: np.random.Generator, noise_px: float, outliers: float) -> ServoObservation:
    """The actual frame's matches against the desired view, with noise and outliers, observed."""
    pix, seen = project(sc.points, pose, sc.actual_camera)
    pix = pix[seen]
    if noise_px:
        pix = pix + rng.normal(0.0, noise_px, pix.shape)
    if outliers:
        bad = rng.random(len(pix)) < outliers
        cam = sc.actual_camera
        pix[bad] = rng.uniform([0.0, 0.0], [cam.width, cam.height], (int(bad.sum()), 2))
    xa = sc.actual_camera.to_canonical(pix)
    return observe(xa, xb_all[seen], sc.actual_camera, phi, t, params, focal_b=sc.desired_camera.fx)


def trial_rng(seed: int, trial: int) -> np.random.Generator:
    """Independent, reproducible stream per (seed, trial)."""
    return np.random.default_rng([seed, trial])


def run_trials(n: int, seed: int, cfg: Config, *, tilt_deg: float | None = None, pan_deg: float | None = None,
               noise_px: float = 0.0, outliers: float = 0.0,
               progress: Callable[[int, TrialResult], None] | None = None) -> list[TrialResult]:
    """``n`` independent trials, trial i seeded by (seed, i): deterministic by seed."""
    results = []
    for i in range(n):
        rng = trial_rng(seed, i)
        sc = make_scenario(rng, cfg, tilt_deg=tilt_deg, pan_deg=pan_deg)
        res = run_trial(sc, cfg, rng, noise_px=noise_px, outliers=outliers)
        results.append(res)
        if progress is not None:
            progress(i, res)
    return results


def summarize(results: list[TrialResult]) -> dict[str, object]:
    """The ``sim servo --json`` document: success rate, error medians/p95, steps, failures by reason
    and the first failed trials by index (trial i is reproduced by the stream (seed, i))."""
    pos = np.array([r.position_error_m for r in results])
    head = np.array([r.heading_error_deg for r in results])
    steps = np.array([r.steps for r in results])
    failures = Counter(r.failure for r in results if r.failure is not None)
    n = len(results)

    def stats(a: FloatArray) -> dict[str, float]:
        return {"median": float(np.median(a)), "p95": float(np.percentile(a, 95)), "max": float(a.max())}

    return {
        "trials": n,
        "success_rate": sum(r.success for r in results) / n,
        "position_error_m": stats(pos),
        "heading_error_deg": stats(head),
        "steps": {"median": float(np.median(steps)), "p95": float(np.percentile(steps, 95))},
        "failures": dict(sorted(failures.items())),
        "failed_trials": [{"trial": i, "reason": r.failure, "position_error_m": r.position_error_m,
                           "heading_error_deg": r.heading_error_deg} for i, r in enumerate(results)
                          if r.failure is not None][:MAX_LISTED_FAILURES],
    }
