"""A webcam's own effects on the scene's light: motion blur, auto-exposure, sensor noise (issue 12).

The scene's brightness (:func:`onboard.sim.render.radiance`, grey levels before clipping) becomes
the image a cheap webcam delivers:

* **Motion blur**: the image moves during the exposure. A turn at yaw rate omega (robot and pan
  together) smears it sideways by ``omega * T * fx`` pixels; driving forward at speed v zooms it
  about the principal point by ``v * T / depth`` (``depth``: a typical distance to the walls),
  a radial smear of ``v * T / depth * r`` pixels at r pixels from the centre. Both are box
  filters along the motion, the average over the exposure.
* **Auto-exposure**: the gain follows ``target / mean brightness`` with a first-order lag of time
  constant ``tau_s``; the exposure time grows with the gain (darker scene -> longer exposure ->
  more blur) up to ``max_exposure_s``.
* **Noise**: Gaussian with variance ``read_noise**2 + shot_noise * grey level`` after the gain,
  then rounding and clipping to 0..255.
"""

from __future__ import annotations

import math
from collections.abc import Sequence
from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from onboard.sim.pose import CameraPose
from onboard.sim.render import radiance, render
from onboard.sim.world import Lighting, World, navigation_lighting
from onboard.vision.camera import CameraModel

F32 = NDArray[np.float32]
U8 = NDArray[np.uint8]

#: at most this many zoomed copies average a forward smear
MAX_ZOOM_SAMPLES = 6
#: camera motion measured over a longer frame gap than this is not a motion during one exposure (s)
MAX_MOTION_GAP_S = 0.5


@dataclass(frozen=True)
class CameraEffects:
    """A webcam's exposure, blur and noise (see the module docstring)."""

    exposure_s: float = 1 / 40  # at gain 1
    max_exposure_s: float = 1 / 15
    depth_m: float = 2.0
    target: float = 110.0  # grey level auto-exposure aims the mean at
    tau_s: float = 0.5
    min_gain: float = 0.25
    max_gain: float = 8.0
    read_noise: float = 2.0
    shot_noise: float = 0.05


#: the hard world's camera
WEBCAM = CameraEffects()


def motion_smear(camera: CameraModel, effects: CameraEffects, gain: float, turn_rate: float,
                 speed: float) -> tuple[float, float]:
    """(sideways smear in px, forward zoom factor - 1) of one exposure at ``gain``."""
    t = min(effects.exposure_s * gain, effects.max_exposure_s)
    return abs(turn_rate) * t * camera.fx, abs(speed) * t / effects.depth_m


def motion_blur(image: F32, camera: CameraModel, sideways_px: float, zoom: float) -> F32:
    """Average ``image`` over its motion during the exposure (box filters; see the module docstring)."""
    out = image
    if sideways_px > 0.25:
        n = math.ceil(sideways_px)
        kernel = np.ones((1, n + 1), np.float32)
        kernel[0, [0, n]] = (sideways_px - (n - 1)) / 2  # a box exactly sideways_px long
        out = cv2.filter2D(out, -1, kernel / kernel.sum(), borderType=cv2.BORDER_REPLICATE)
    r_max = math.hypot(max(camera.cx, camera.width - camera.cx), max(camera.cy, camera.height - camera.cy))
    if zoom * r_max > 0.25:
        k = min(MAX_ZOOM_SAMPLES, math.ceil(zoom * r_max) + 1)
        acc = np.zeros_like(out)
        for j in range(k):
            z = 1.0 + zoom * j / (k - 1)
            m = np.array([[z, 0.0, (1 - z) * camera.cx], [0.0, z, (1 - z) * camera.cy]])
            acc += cv2.warpAffine(out, m, (camera.width, camera.height), flags=cv2.INTER_LINEAR,
                                  borderMode=cv2.BORDER_REPLICATE)
        out = acc / np.float32(k)
    return out


def steady_gain(image: F32, effects: CameraEffects) -> float:
    """The gain auto-exposure settles at for this scene."""
    mean = max(float(image.mean()), 1e-3)
    return min(max(effects.target / mean, effects.min_gain), effects.max_gain)


def expose(image: F32, gain: float, effects: CameraEffects, rng: np.random.Generator) -> U8:
    """Gain, sensor noise (read + shot), rounding and clipping: the 8-bit image."""
    f = image * np.float32(gain)
    sigma = np.sqrt(np.float32(effects.read_noise**2) + np.float32(effects.shot_noise) * np.maximum(f, 0))
    f += rng.standard_normal(f.shape, dtype=np.float32) * sigma
    return np.clip(np.rint(f), 0, 255).astype(np.uint8)


class AutoExposure:
    """The webcam's gain: it follows :func:`steady_gain` with a first-order lag."""

    def __init__(self, effects: CameraEffects, gain: float = 1.0) -> None:
        self.effects, self.gain = effects, gain

    def update(self, image: F32, dt: float) -> None:
        """After a frame of ``image`` taken ``dt`` s after the last one: move the gain towards the
        scene's steady gain (in log, the share ``1 - exp(-dt / tau)``)."""
        alpha = 1.0 - math.exp(-max(dt, 0.0) / self.effects.tau_s)
        self.gain *= (steady_gain(image, self.effects) / self.gain) ** alpha


def camera_motion(before: tuple[float, CameraPose] | None, now: float, pose: CameraPose) -> tuple[float, float]:
    """(yaw rate rad/s, ground speed m/s) of the camera since the previous frame (0, 0 without one)."""
    if before is None:
        return 0.0, 0.0
    t0, p0 = before
    dt = now - t0
    if not 0 < dt <= MAX_MOTION_GAP_S:
        return 0.0, 0.0
    dyaw = math.atan2(math.sin(pose.yaw - p0.yaw), math.cos(pose.yaw - p0.yaw))
    return dyaw / dt, float(np.hypot(*(pose.position[:2] - p0.position[:2]))) / dt


def run_conditions(world: World, navigating: bool) -> tuple[Lighting | None, CameraEffects | None]:
    """The lighting and camera effects of a run in ``world``: a world with lamps is seen by
    :data:`WEBCAM`, under changed lights when navigating; other worlds as they always were."""
    if not world.lights:
        return None, None
    return (navigation_lighting(world) if navigating else Lighting()), WEBCAM


def still_image(world: World, camera: CameraModel, pose: CameraPose, seed: int | Sequence[int], *,
                navigating: bool = False) -> U8:
    """A photo from ``pose`` by the mapping run's camera (``navigating``: the navigating run's,
    under its lighting): in a world with lamps through :data:`WEBCAM` at its settled exposure,
    standing still; in others the plain render. ``seed``: the sensor noise's."""
    lighting, effects = run_conditions(world, navigating=navigating)
    if effects is None:
        return render(world, camera, pose)
    scene = radiance(world, camera, pose, lighting or Lighting())
    return expose(scene, steady_gain(scene, effects), effects, np.random.default_rng(seed))
