"""The seam between perception and control in navigation: what one frame tells each phase.

Perception (SIFT, matching, two-view geometry, global localization with verification) is the
slow part of a tick and runs as a job of the perception worker; control (the servo law, the
phase machine, the commands) runs on every tick. A :class:`Percept` is everything perception
computed from one frame for the phase it was taken in, with the pan angle and the odometry pose
at capture, so the control tick can act on it when it arrives, a few ticks later.

:func:`aged` brings a waypoint observation from its capture to now with what the robot knows
without vision: the base's rotation since capture (odometry) and the pan angle now. A rotation
of the actual camera by ``d = d_theta + d_phi`` (base plus pan) moves the paper's signals as:

* stage 1, ``e_au = -f tan(bearing - phi)`` with ``bearing`` seen from the robot heading: the
  bearing drops by ``d_theta`` (the pan does not change the heading's view of the goal);
* stage 2, ``e_au - e_du`` in its angular form ``f tan(yaw_error)``, and ``err_rot`` (stages 2
  and 4): the actual camera's yaw error grows by ``d``; ``e_du`` (the actual centre seen from
  the desired camera) does not change;
* stage 3, ``Err_pix``: the yaw is already removed from it (``err_pix0 - yaw err_pix_per_yaw``),
  so a rotation leaves it; the translation since capture would need the scene's depth and is not
  corrected: the age bound (``control.max_observation_age_s``) stops the motion instead;
* stage 4, ``phi``: the pan angle now;
* the desired camera's metric position (``desired_ahead_m``, ``desired_left_m``): it turns by
  ``-d`` in the camera's frame (the pan axis's own motion, a few centimetres with an offset
  mount, is not corrected).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, replace
from typing import Any

import numpy as np

from onboard.control.observation import ServoObservation, observe
from onboard.drivers.base import Pose2D
from onboard.navigation.route import Route
from onboard.navigation.target import Target
from onboard.perception import FeatureMarks, View
from onboard.vision.camera import CameraModel
from onboard.vision.features import match_ratio
from onboard.vision.geometry import RansacParams
from onboard.vision.localize import LocalizeResult


@dataclass(frozen=True)
class Percept:
    """One frame's perception for one phase: what it was computed for (``key``: the phase and
    waypoint of the navigation when the frame was offered), the view, the pan angle and the
    odometry pose at capture, and either the global localization (phase localize: with the
    place chosen and the route planned from it) or the observation of the current waypoint
    (phases follow and sweep). ``next_observation`` is the observation of the waypoint after the
    current one (of the route's second waypoint while localizing), when the phase asked for it:
    whether that one already verifies from here decides passing the current one."""

    key: tuple[Any, ...]
    view: View
    phi: float
    pose: Pose2D
    localized: LocalizeResult | None = None
    observation: ServoObservation | None = None
    place: int | None = None
    route: Route | None = None
    next_observation: ServoObservation | None = None


def aged(obs: ServoObservation, d_theta: float, phi_now: float) -> ServoObservation:
    """``obs`` (taken at pan ``obs.phi``) after the base turned ``d_theta`` (rad, odometry) and
    the pan moved to ``phi_now`` (see the module docstring); ``obs.t`` stays the frame's time
    (the servo's stage clocks run on frames). Unchanged when nothing turned (a result used on
    the tick that took its frame)."""
    d = d_theta + (phi_now - obs.phi)
    if d_theta == 0.0 and d == 0.0:
        return obs
    f = obs.fx
    bearing = obs.bearing - d_theta
    e_au = -f * math.tan(bearing - phi_now) if math.isfinite(bearing) else obs.e_au
    cos_d, sin_d = math.cos(d), math.sin(d)  # the camera turned left by d: what was ahead is now to the right
    return replace(obs, phi=phi_now, bearing=bearing, e_au=e_au, yaw_error=obs.yaw_error + d,
                   yaw_R=obs.yaw_R + d, err_pix0=obs.err_pix0 + d * obs.err_pix_per_yaw,
                   err_rot=f * math.tan(math.atan(obs.err_rot / f) + d),
                   desired_ahead_m=obs.desired_ahead_m * cos_d + obs.desired_left_m * sin_d,
                   desired_left_m=obs.desired_left_m * cos_d - obs.desired_ahead_m * sin_d)


def observe_target(view: View, phi: float, t: float, target: Target, camera: CameraModel, params: RansacParams,
                   ratio: float) -> tuple[ServoObservation, FeatureMarks]:
    """The servo's error signals (paper III-B: e_au, e_du, Err_pix) of ``view`` against ``target``:
    ratio-test matches, then :func:`~onboard.control.observation.observe` with the scale vote;
    and which of the view's features were matched and kept as inliers."""
    ia, ib = match_ratio(view.features.descriptors, target.descriptors, ratio)
    f = view.features
    size = camera.angular_size(f.xy[ia], f.scale[ia])
    obs = observe(view.query.canonical[ia], target.canonical[ib], camera, phi, t, params,
                  focal_b=target.focal, log_scale=np.log(target.angular_size[ib] / size), height_b=target.height_m)
    return obs, FeatureMarks(view, ia, ia[obs.inlier_index])
