"""What the four-stage servo sees each tick: the paper's error signals from one pair of views.

Input: matched canonical zero-tilt coordinates of the *actual* view ``xa`` (this frame, through
the actual robot's :meth:`~onboard.vision.camera.CameraModel.to_canonical`) and of the *desired*
view ``xb`` (a map vertex, stored canonical, possibly from another robot with other intrinsics,
tilt and height), the pan angle ``phi`` and the two-view geometry of those matches
(:func:`~onboard.vision.geometry.estimate_essential`, computed here unless the caller has it).
Because both sides are canonical, tilts and intrinsics drop out; pixel quantities are *level
pixels of the actual camera* (``CameraModel.level_pixels``: canonical x times the actual fx), so
gains and thresholds keep one unit whichever robot took the map.

Signals (paper III-B), all horizontal, all in the actual camera's level pixels:

* ``e_au``: the actual epipole, the image of the desired camera centre in the actual view,
  ``f c_x / c_z`` with ``c = TwoView.baseline_in_a``. ``e_du``: the desired epipole, the image of
  the actual centre in the desired view, ``f t_x / t_z`` (``x_b = R x_a + t``). A height difference
  only moves the vertical coordinates (see camera.py), so neither depends on it.
* ``bearing``: direction of the desired camera seen from the *robot heading* (radians, + = left),
  ``atan2(-c_x, c_z) + phi``; with ``phi = 0`` stage 1's ``e_au = -f tan(bearing)`` is the paper's.
* ``yaw_error``: the actual camera's yaw minus the desired one's, from the epipoles:
  ``atan(e_au/f) - atan(e_du/f)`` modulo pi. Stage 2's ``e_au - e_du`` is used in this angular
  form, ``f tan(yaw_error)``: same zero and sign as the paper's difference where both epipoles are
  finite, but it stays finite when the baseline is perpendicular to the optical axes and the
  epipoles run off to infinity.
* ``err_rot``: the same yaw error from the features alone, ``f tan(median(atan x_a - atan x_d))``
  over the inliers (a yaw shifts every ray's azimuth ``atan x`` equally, whatever its elevation).
  Exact for a pure rotation, so it is the error of stage 4, and of stage 2 when the baseline is
  undefined (``no_baseline``: the camera is already at the goal position).
* ``err_pix``: stage 3's Err_pix, *signed* so that ``u1 = -k3 Err_pix`` drives toward the goal.
  The paper's Err_pix is the maximum horizontal disparity ``max |u_a - u_d|`` (kept as
  ``err_pix_max``): unsigned, and with 1 px noise its floor is ~3.5 px (the largest of ~100
  noisy differences), more than the disparity left 5 cm from the goal. Ours: translating the
  camera by ``lam`` along the robot heading ``m = (sin phi, 0, cos phi)`` (camera frame) moves a
  point of depth Z by ``du = lam g / Z`` with ``g = u m_z - f m_x`` (its horizontal offset from
  the focus of expansion). So ``u_a - u_d = -lam g / Z`` and, depths being positive, *every*
  inlier votes the same sign. ``Err_pix = sum((u_a - u_d) g) / sum(|g|)`` over E's epipolar
  inliers: negative when the goal is ahead, positive when it is behind, zero at the goal, noise
  averaged over the inliers. A yaw left over from stage 2 would pose as a translation (for a
  sideways motion, 1 degree is ~5 px), so ``err_pix`` removes TwoView.R's yaw, to first order
  (``err_pix0`` and ``err_pix_per_yaw`` let the servo remove a better, averaged one instead:
  without a baseline R is the rotation that best explains the views, and near the goal that
  rotation absorbs a sideways translation).
  This is what tells front from back in stage 3: the epipole cannot (it is the same point for a
  goal ahead or behind) and the calibrated baseline direction becomes noise near the goal,
  whereas the disparity vote stays decisive until the disparities themselves vanish.
* ``scale_vote``: ``median(log(s_d / s_a))`` over the same inliers, ``s`` a keypoint's angular
  size (:meth:`~onboard.vision.camera.CameraModel.angular_size`, free of intrinsics and tilt):
  a patch's angular size goes as one over its range, so the vote is the log range ratio,
  positive when the desired camera is nearer the scene, i.e. ahead along the optical axis.
  Unlike ``err_pix`` it does not depend on any yaw estimate: far from a weakly seen waypoint
  (40 inliers, 1.7 m ahead) the disparity vote, after removing a noisy yaw, flipped sign from
  frame to frame while the scale vote stayed at +0.15 to +0.25. Its floor is a bias of up to
  -0.06 between two robots' cameras at the same place (their images blur differently), so it
  only speaks from about 0.3 m away. ``err_scale``: the Err_pix that vote implies for a scene
  at one depth, ``-(sum g^2 / sum |g|) scale_vote / cos(phi)`` (the flow vote of a translation
  ``lam`` with ``lam cos(phi) / Z = scale_vote``), so stage 3 may use it in Err_pix's place.
* ``desired_ahead_m``, ``desired_left_m``: where the desired camera's centre is, in metres, ahead
  of the actual camera along its level optical axis and to its left (past the paper). E fixes the
  baseline's direction ``c`` only, but two robots' cameras at known, different heights fix its
  length: the desired centre lies ``dh = h_d - h_a`` above the actual one, so ``c`` scaled by
  ``dh / -c_y`` (y points down) is the metric baseline. Both signals above vanish together near a
  goal seen down a corridor (the disparities of far features are below their noise: 0.7 m behind
  a goal in the hard world Err_pix read 0 to -6 px with noise of +-20), while this length does not
  depend on depth. NaN unless the heights differ by ``MIN_HEIGHT_DIFFERENCE_M`` and the baseline
  rises at least ``MIN_VERTICAL_SHARE`` of its length the way ``dh`` says (a flatter one makes
  its length noise; one of the wrong sign is a wrong E).
"""

from __future__ import annotations

import math
from dataclasses import dataclass, field, replace

import numpy as np
from numpy.typing import NDArray

from onboard.config import Config
from onboard.vision.camera import CameraModel
from onboard.vision.geometry import RansacParams, TwoView, estimate_essential, symmetric_epipolar_distance

#: TwoView statuses the servo can act on; anything else is a lost view for that tick
USABLE_STATUS = ("ok", "no_baseline")
#: horizontal share of the unit baseline below which its ground direction is undefined: the
#: cameras are (nearly) one above the other, i.e. at the goal position up to a height difference
MIN_HORIZONTAL_BASELINE = 0.1

#: fewest matches the feature errors are averaged over
MIN_FEATURES = 5
#: the two cameras' heights must differ by this (m) for the metric baseline (see the module docstring)
MIN_HEIGHT_DIFFERENCE_M = 0.05
#: the unit baseline's vertical share that a metric baseline needs: its horizontal length is then at
#: most sqrt(1 - s^2) / s = 4.9 times the height difference
MIN_VERTICAL_SHARE = 0.2

NAN = float("nan")


@dataclass(frozen=True)
class ServoObservation:
    """One tick's error signals (see the module docstring for each definition and sign)."""

    t: float  # time of the frame (s, any monotonic time base)
    phi: float  # pan angle from the pan unit (rad, + = left)
    fx: float  # actual camera focal length: the pixel unit of every error below
    matches: int
    inliers: int
    status: str  # TwoView.status
    e_au: float = NAN  # actual epipole, level px (camera frame); inf at infinity, nan undefined
    e_du: float = NAN  # desired epipole, level px
    bearing: float = NAN  # desired camera seen from the robot heading, rad, + = left
    yaw_error: float = NAN  # yaw_actual - yaw_desired from the epipoles, rad
    horizontal_baseline: float = NAN  # |ground component| of the unit baseline
    err_pix: float = NAN  # stage 3 Err_pix, signed (negative = goal ahead), yaw_R removed, px
    err_pix0: float = NAN  # the same without removing any yaw, px
    err_pix_per_yaw: float = NAN  # d err_pix0 / d(actual yaw), px/rad: Err_pix = err_pix0 - yaw * this
    yaw_R: float = NAN  # yaw_actual - yaw_desired of TwoView.R (E's; the fitted rotation if no_baseline)
    err_pix_max: float = NAN  # the paper's max |u_a - u_d| over the inliers, px
    err_rot: float = NAN  # yaw error from the feature azimuths, px (f tan)
    scale_vote: float = NAN  # median log angular-size ratio desired/actual (+ = desired nearer the scene)
    scale_sigma: float = NAN  # standard error of scale_vote
    err_scale: float = NAN  # Err_pix implied by scale_vote, px (negative = goal ahead)
    desired_ahead_m: float = NAN  # the desired camera's centre ahead of the actual one (level axis), m
    desired_left_m: float = NAN  # ... and to its left, m
    #: rows of the matches given to :func:`observe` that the two-view geometry kept as inliers
    #: (what a live view marks; not a signal, so not compared)
    inlier_index: NDArray[np.intp] = field(default_factory=lambda: np.zeros(0, np.intp), compare=False, repr=False)

    @property
    def usable(self) -> bool:
        return self.status in USABLE_STATUS

    @property
    def baseline_defined(self) -> bool:
        """Epipoles and bearing are meaningful: a calibrated baseline with a ground component."""
        return self.status == "ok" and self.horizontal_baseline >= MIN_HORIZONTAL_BASELINE

    @property
    def full_yaw_error(self) -> float:
        """The yaw error over the whole circle: TwoView.R's, else the epipoles' (modulo pi)."""
        return self.yaw_R if math.isfinite(self.yaw_R) else self.yaw_error

    @property
    def metric(self) -> bool:
        """The desired camera's position is known in metres (``desired_ahead_m``, ``desired_left_m``)."""
        return math.isfinite(self.desired_ahead_m)

    @property
    def e_diff(self) -> float:
        """Stage 2's error e_au - e_du in its angular form f tan(yaw_error) (px)."""
        return self.fx * math.tan(self.yaw_error)


def servo_params(cfg: Config) -> RansacParams:
    """The geometry settings of the servo's observations: the vision section's, with the servo
    working down to ``control.min_matches`` inliers (a map link needs ``vision.min_inliers``)."""
    return replace(RansacParams.from_config(cfg.vision), min_inliers=cfg.control.min_matches)


def observe(xa: NDArray[np.floating], xb: NDArray[np.floating], camera: CameraModel, phi: float, t: float,
            params: RansacParams, *, focal_b: float | None = None, two_view: TwoView | None = None,
            log_scale: NDArray[np.floating] | None = None, height_b: float | None = None) -> ServoObservation:
    """Error signals from matched canonical coordinates (actual ``xa``, desired ``xb``, both (N, 2)).

    ``camera`` is the *actual* robot's camera (its fx is the pixel unit); ``focal_b`` the desired
    camera's focal length for the geometry's pixel thresholds (default: the actual one). Rows
    with NaN (rays behind a level camera) are dropped before the estimate. Pass ``two_view`` when
    it was already estimated on exactly these rows. ``log_scale``: per match, the log of the
    desired over the actual keypoint's angular size (gives ``scale_vote`` and ``err_scale``).
    ``height_b``: the desired camera's height (m; with ``camera.height_m`` it gives the metric
    ``desired_ahead_m`` and ``desired_left_m``).
    """
    xa = np.asarray(xa, np.float64).reshape(-1, 2)
    xb = np.asarray(xb, np.float64).reshape(-1, 2)
    if len(xa) != len(xb) or (log_scale is not None and len(log_scale) != len(xa)):
        raise ValueError(f"observe: {len(xa)} actual vs {len(xb)} desired coordinates"
                         f"{'' if log_scale is None else f' and {len(log_scale)} scale ratios'}; matches come in pairs")
    ls = None if log_scale is None else np.asarray(log_scale, np.float64).reshape(-1)
    rows = np.arange(len(xa))
    if two_view is None:
        keep = np.isfinite(xa).all(axis=1) & np.isfinite(xb).all(axis=1)
        xa, xb, rows = xa[keep], xb[keep], rows[keep]
        ls = None if ls is None else ls[keep]
        two_view = estimate_essential(xa, xb, params, camera.fx, focal_b)
    elif len(two_view.inlier_mask) != len(xa):
        raise ValueError("observe: two_view was estimated on other matches than xa/xb")
    f = camera.fx
    base = dict(t=t, phi=phi, fx=f, matches=two_view.matches, inliers=two_view.inliers, status=two_view.status,
                inlier_index=rows[two_view.inlier_mask])
    if two_view.status not in USABLE_STATUS:
        return ServoObservation(**base)  # type: ignore[arg-type]
    mask = _feature_set(two_view, xa, xb, params, f, focal_b or f)
    if mask.sum() < MIN_FEATURES:
        return ServoObservation(**{**base, "status": "too_few_inliers"})  # type: ignore[arg-type]
    ua = camera.level_pixels(xa[mask])[:, 0]
    ud = camera.level_pixels(xb[mask])[:, 0]
    R, c, tb = two_view.R, two_view.baseline_in_a, two_view.t
    base.update(_feature_errors(ua, ud, f, phi, math.atan2(-R[0, 2], R[2, 2]) if R is not None else NAN))
    if ls is not None:
        base.update(_scale_errors(ls[mask], ua, f, phi))
    if two_view.status == "ok" and c is not None and tb is not None:
        base.update(_epipole_errors(c, tb, f, phi))
        if height_b is not None:
            base.update(_metric_baseline(c, height_b - camera.height_m))
    return ServoObservation(**base)  # type: ignore[arg-type]


def _feature_set(tv: TwoView, xa: NDArray[np.float64], xb: NDArray[np.float64], params: RansacParams,
                 focal_a: float, focal_b: float) -> NDArray[np.bool_]:
    """Matches the feature errors use: E's epipolar inliers, or the rotation's without a baseline.

    With a baseline not ``TwoView.inlier_mask``: that one also drops points failing the cheirality
    test, and near the goal (a short, noisy baseline) which points pass depends on the sign of the
    estimated t, which would bias Err_pix's vote towards it.
    """
    finite = np.asarray(np.isfinite(xa).all(axis=1) & np.isfinite(xb).all(axis=1), dtype=bool)
    if tv.status != "ok" or tv.matrix is None:
        return finite & tv.inlier_mask
    za, zb = np.where(finite[:, None], xa, 0.0), np.where(finite[:, None], xb, 0.0)
    return finite & (symmetric_epipolar_distance(tv.matrix, za, zb, focal_a, focal_b) <= 2.0 * params.threshold_px**2)


def _feature_errors(ua: NDArray[np.float64], ud: NDArray[np.float64], f: float, phi: float,
                    yaw: float) -> dict[str, float]:
    """err_pix0, its yaw slope, err_pix, err_pix_max (the paper's) and err_rot from matched level pixels.

    Err_pix of the views as they are (``err_pix0``) and its first-order change per radian of the
    actual camera's yaw (``err_pix_per_yaw``: a yaw shifts u by ``f (1 + x^2)`` per radian), so a
    yaw the caller knows better can be removed: ``Err_pix = err_pix0 - yaw * err_pix_per_yaw``;
    ``err_pix`` removes ``yaw`` (TwoView.R's; NaN = none).
    """
    az_a, az_d = np.arctan(ua / f), np.arctan(ud / f)
    err0, slope = _flow_vote(ua, ud, f, phi)
    out = {"err_rot": f * math.tan(float(np.median(az_a - az_d))), "err_pix_max": float(np.abs(ua - ud).max()),
           "err_pix0": err0, "err_pix_per_yaw": slope, "err_pix": err0, "yaw_R": yaw}
    if math.isfinite(yaw):  # exactly: the actual view turned to the desired yaw, the heading with it
        out["err_pix"] = _flow_vote(f * np.tan(az_a - yaw), ud, f, phi - yaw)[0]
    return out


def _flow_vote(ua: NDArray[np.float64], ud: NDArray[np.float64], f: float, phi: float) -> tuple[float, float]:
    """``sum((u_a - u_d) g) / sum(|g|)`` and its derivative per radian of actual yaw."""
    g = ua * math.cos(phi) - f * math.sin(phi)  # horizontal offset from the focus of expansion
    wsum = float(np.abs(g).sum())
    if wsum <= 0.0:
        return 0.0, 0.0
    return float(((ua - ud) * g).sum() / wsum), float((f * (1.0 + (ua / f) ** 2) * g).sum() / wsum)


def _scale_errors(log_scale: NDArray[np.float64], ua: NDArray[np.float64], f: float, phi: float) -> dict[str, float]:
    """scale_vote, its standard error and the Err_pix it implies (see the module docstring)."""
    finite = log_scale[np.isfinite(log_scale)]
    if len(finite) < MIN_FEATURES:
        return {}
    vote = float(np.median(finite))
    # median of n samples: 1.2533 sigma / sqrt(n), sigma from the MAD (1.4826 MAD)
    sigma = 1.2533 * 1.4826 * float(np.median(np.abs(finite - vote))) / math.sqrt(len(finite))
    cos_phi = math.cos(phi)
    g = ua * cos_phi - f * math.sin(phi)
    lever = float((g * g).sum() / max(float(np.abs(g).sum()), 1e-300))
    err = -lever * vote / cos_phi if abs(cos_phi) > 1e-6 else NAN
    return {"scale_vote": vote, "scale_sigma": sigma, "err_scale": err}


def _metric_baseline(c: NDArray[np.float64], dh: float) -> dict[str, float]:
    """The desired centre in metres from the unit baseline ``c`` and the height difference ``dh``."""
    if abs(dh) < MIN_HEIGHT_DIFFERENCE_M or -float(c[1]) * math.copysign(1.0, dh) < MIN_VERTICAL_SHARE:
        return {}
    scale = dh / -float(c[1])
    return {"desired_ahead_m": float(c[2]) * scale, "desired_left_m": -float(c[0]) * scale}


def _epipole_errors(c: NDArray[np.float64], tb: NDArray[np.float64], f: float, phi: float) -> dict[str, float]:
    """e_au, e_du, bearing, yaw_error from the cheirality-resolved baseline directions."""
    cx, cz = float(c[0]), float(c[2])
    tx, tz = float(tb[0]), float(tb[2])
    horizontal = math.hypot(cx, cz) / max(float(np.linalg.norm(c)), 1e-300)
    e_au = f * cx / cz if cz != 0.0 else math.copysign(math.inf, cx)
    e_du = f * tx / tz if tz != 0.0 else math.copysign(math.inf, tx)
    bearing = math.atan2(-cx, cz) + phi
    bearing = math.atan2(math.sin(bearing), math.cos(bearing))
    # epipoles are points: their azimuths are defined modulo pi
    yaw = math.atan2(cx, cz) - math.atan2(tx, tz)
    yaw = math.atan(math.tan(yaw)) if abs(math.cos(yaw)) > 1e-12 else math.pi / 2
    return {"e_au": e_au, "e_du": e_du, "bearing": bearing, "yaw_error": yaw, "horizontal_baseline": horizontal}
