"""A simulated robot in the rendered world, driven by the real drivers on a simulated clock.

One :class:`SimRig` per robot: its protocol simulator (Create OI or ARCOS) registered on
``simwire://NAME`` so the real driver talks to it byte for byte, the simulated pan servo, and a
:class:`SimCamera` that renders what the camera sees from the ground truth (robot pose, mount,
pan angle). Everything shares one :class:`~onboard.clock.SimClock`; before each tick the rig
advances the simulator to the clock's time, stops the robot at walls (and presses its bumper),
and the camera renders at the new pose. The application code is the one that runs on robots.
"""

from __future__ import annotations

import dataclasses
import math
import threading
from collections.abc import Callable

import numpy as np

from onboard.app import Robot, open_robot
from onboard.clock import Clock
from onboard.config import Config
from onboard.drivers.base import Camera, Frame, Pose2D
from onboard.drivers.pan import SimPanServo
from onboard.drivers.sim import SimRobot, make_simulator, register_simulator, unregister_simulator
from onboard.sim.camera_effects import AutoExposure, CameraEffects, camera_motion, expose, motion_blur, motion_smear
from onboard.sim.pose import CameraPose, camera_pose
from onboard.sim.render import radiance, render
from onboard.sim.world import Lighting, World
from onboard.teleop.bindings import Twist
from onboard.teleop.source import TeleopSource
from onboard.vision.camera import CameraModel


class SimCamera(Camera):
    """Renders the world from the robot's true camera pose at the clock's current time.

    With ``lighting`` and ``effects`` (the hard world, :func:`~onboard.sim.camera_effects.run_conditions`)
    it is a webcam under that lighting: motion blur from the camera's motion since the last
    frame, auto-exposure and read + shot noise (:mod:`onboard.sim.camera_effects`); ``noise``
    is then unused. Without them the texture is rendered as it is, with Gaussian ``noise``.

    Fault injection: while the clock is in one of :attr:`occlusions` the lens is covered (a hand,
    a person standing in front of it, a lens cap) and every frame is black, as a real webcam's
    frame is then; the frames outside the windows are the ones an unfaulted run would render.

    With ``grabber_fps`` (a real clock: ``run --real-time``) a grabber thread renders at that
    rate and :meth:`latest` returns the newest frame, as a webcam's grabber does: rendering is
    the simulated camera's work, not the control tick's. Otherwise (a simulated clock) the
    frame is rendered on demand, once per clock time, reproducibly.
    """

    def __init__(self, world: World, model: CameraModel, pose_now: Callable[[], CameraPose], clock: Clock,
                 noise: float = 0.0, seed: int = 0, *, lighting: Lighting | None = None,
                 effects: CameraEffects | None = None, grabber_fps: float | None = None) -> None:
        super().__init__(clock=clock, threaded=grabber_fps is not None)
        self.where = "simulated camera"
        self.world, self.model, self._pose_now = world, model, pose_now
        self.noise = noise
        self._rng = np.random.default_rng(seed)
        self._seq = 0
        self._last: Frame | None = None
        #: the true camera pose of every frame rendered, by sequence number
        self.poses: dict[int, CameraPose] = {}
        self.lighting, self.effects = lighting, effects
        self.exposure = AutoExposure(effects) if effects is not None else None
        self._before: tuple[float, CameraPose] | None = None
        #: clock windows [start, end) (s) in which the lens is covered: the frames are black
        self.occlusions: list[tuple[float, float]] = []
        self._grabber_fps = grabber_fps

    def occluded(self, t: float) -> bool:
        """The lens is covered at clock time ``t`` (one of :attr:`occlusions`)."""
        return any(start <= t < end for start, end in self.occlusions)

    def latest(self) -> Frame:
        self.check()
        if self._last is None or (not self._threaded and self._last.timestamp != self.clock()):
            self._render()
        if self._grabber_fps is not None and self._thread is None:  # the rig is complete: grab from now on
            self._start_thread("SimCamera", period_s=1.0 / self._grabber_fps)
        assert self._last is not None
        return self._last

    def _pump_hook(self) -> None:
        # the robot pumps its unthreaded devices from the loop; the grabber renders on its own thread
        if self._threaded and threading.current_thread() is self._thread:
            self._render()

    def _render(self) -> None:
        now = self.clock()
        pose = self._pose_now()
        if self.effects is None or self.exposure is None:
            image = render(self.world, self.model, pose, noise=self.noise,
                           rng=self._rng if self.noise > 0 else None)
        else:
            image = self._webcam(now, pose, self.effects, self.exposure)
        if self.occluded(now):
            image = np.zeros_like(image)  # rendered all the same: the noise stream stays as unfaulted
        self._seq += 1
        self.poses[self._seq] = pose
        self._last = Frame(image, now, self._seq)

    def _webcam(self, now: float, pose: CameraPose, effects: CameraEffects, exposure: AutoExposure) -> np.ndarray:
        scene = radiance(self.world, self.model, pose, self.lighting or Lighting())
        turn_rate, speed = camera_motion(self._before, now, pose)
        scene = motion_blur(scene, self.model, *motion_smear(self.model, effects, exposure.gain, turn_rate, speed))
        image = expose(scene, exposure.gain, effects, self._rng)
        exposure.update(scene, now - self._before[0] if self._before is not None else 0.0)
        self._before = (now, pose)
        return image

    def _close_hook(self) -> None:
        self._last = None


class SimRig:
    """One simulated robot: protocol simulator + real drivers + rendered camera, on a SimClock."""

    def __init__(self, name: str, cfg: Config, world: World, clock: Clock, start: Pose2D, seed: int = 0, *,
                 lighting: Lighting | None = None, effects: CameraEffects | None = None) -> None:
        self.name, self.world, self.clock = name, world, clock
        self.sim: SimRobot = make_simulator(cfg.robot.kind, seed=seed, start_pose=start, slip_std=cfg.sim.slip_std)
        self.sim.ray_cast = lambda x, y, angles: world.ray_cast(x, y, angles)[0]  # the walls range sensors see
        register_simulator(name, self.sim)
        self.cfg = dataclasses.replace(cfg, robot=dataclasses.replace(cfg.robot, port=f"simwire://{name}"))
        self.radius = cfg.sim.robot_radius_m
        self._t = clock.now()
        self.bumps = 0
        #: scripted bumps (sim times, s): the bumper is pressed for the first step past each one, as
        #: if something had walked into the robot (hardware-in-the-loop tests of the recovery)
        self.scripted_bumps: list[float] = []
        #: scripted stalls (sim time windows, s): the wheels are held where they are and the motors
        #: report a stall, as against an obstacle the bumper does not reach
        self.scripted_stalls: list[tuple[float, float]] = []
        self._stalled = False
        #: (time, true pose) after every advance: the ground-truth trajectory
        self.trajectory: list[tuple[float, Pose2D]] = [(self._t, start)]
        self.camera_model = CameraModel.from_config(cfg.camera)
        camera = SimCamera(world, self.camera_model, self.camera_pose, clock, cfg.sim.image_noise, seed,
                           lighting=lighting, effects=effects,
                           grabber_fps=None if clock.simulated else cfg.camera.fps)
        self.camera = camera
        try:
            self.robot: Robot = open_robot(self.cfg, clock=clock, threaded=False, camera=camera,
                                           before_tick=self.advance)
        except BaseException:
            unregister_simulator(name)
            raise
        if not isinstance(self.robot.pan, SimPanServo):
            raise TypeError(f"{name}: a simulated robot needs pan.kind sim, got {type(self.robot.pan).__name__}")
        self.pan: SimPanServo = self.robot.pan
        self.pan.set_mechanics(math.radians(cfg.sim.pan_offset_deg), cfg.sim.pan_scale)
        camera.latest()  # warm-up: builds the world's texture atlas and this camera's ray tables

    @property
    def pose(self) -> Pose2D:
        """Where the robot really is."""
        return self.sim.true_pose

    def camera_pose(self) -> CameraPose:
        """The true pose of the camera (for rendering and for scoring missions)."""
        p = self.sim.true_pose
        return camera_pose(p.x, p.y, p.theta, self.cfg.camera.mount, self.pan.true_angle)

    def advance(self) -> None:
        """Bring the simulator to the clock's time; a wall stops the robot and presses the bumper."""
        now = self.clock.now()
        dt = now - self._t
        self._t = now
        if dt <= 0:
            return
        before = self.sim.true_pose
        self.sim.advance(dt)
        after = self.sim.true_pose
        scripted = bool(self.scripted_bumps) and now >= self.scripted_bumps[0]
        if scripted:
            self.scripted_bumps.pop(0)
        stalled = any(start <= now < end for start, end in self.scripted_stalls)
        if stalled != self._stalled:  # only at a window's edges: a stall injected otherwise stays
            self._stalled = stalled
            self.sim.set_wheel_stall(left=stalled, right=stalled)
        if stalled:
            self.sim.true_pose = before
        if not self.world.is_free(after.x, after.y, self.radius):
            self.sim.true_pose = before
            if self.world.is_free(before.x, before.y, self.radius):
                self.bumps += 1
            self.sim.set_bump(left=True, right=True)
        else:
            self.sim.set_bump(left=scripted, right=scripted)
        self.trajectory.append((now, self.sim.true_pose))

    def close(self) -> None:
        try:
            self.robot.close()
        finally:
            unregister_simulator(self.name)


class RouteTeleop(TeleopSource):
    """A person driving the robot along a route with a joystick: pure pursuit on the true pose.

    The operator sees the robot, so this uses the ground truth (a person is not localized in
    the map); the commands go through the same driver path as a keyboard or gamepad.
    """

    def __init__(self, rig: SimRig, route: list[tuple[float, float]], speed: float, turn_rate: float,
                 lookahead: float = 0.5, tolerance: float = 0.25) -> None:
        if not route:
            raise ValueError("a route needs at least one waypoint")
        self.rig, self.route = rig, list(route)
        self.speed, self.turn_rate = speed, turn_rate
        self.lookahead, self.tolerance = lookahead, tolerance
        self.index = 0

    def command(self, now: float) -> Twist | None:
        p = self.rig.pose
        while self.index < len(self.route):
            gx, gy = self.route[self.index]
            if math.hypot(gx - p.x, gy - p.y) > self.lookahead or self.index == len(self.route) - 1:
                break
            self.index += 1
        gx, gy = self.route[self.index]
        dist = math.hypot(gx - p.x, gy - p.y)
        if self.index == len(self.route) - 1 and dist < self.tolerance:
            self._finish("route completed")
            return None
        heading = math.atan2(gy - p.y, gx - p.x)
        err = math.atan2(math.sin(heading - p.theta), math.cos(heading - p.theta))
        omega = max(-self.turn_rate, min(self.turn_rate, 2.0 * err))
        v = self.speed * max(0.0, math.cos(err)) ** 2  # slow down in turns, turn in place when facing away
        return Twist(v, omega)
