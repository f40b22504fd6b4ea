"""Two images -> matches -> epipolar geometry, in pixels: what ``onboard geometry`` reports.

With both cameras known (the robots' case) the matches go to canonical coordinates and E is
estimated (:func:`~onboard.vision.geometry.estimate_essential`); F and the pixel epipoles are then
derived through each camera's canonical matrix M = K R_tilt^T (paper F = K^-T [T]x R K^-1).
Without intrinsics F is estimated directly from pixels.
"""

from __future__ import annotations

from dataclasses import dataclass

import cv2
import numpy as np
from numpy.typing import NDArray

from onboard.vision.camera import CameraModel
from onboard.vision.features import Features, match_ratio
from onboard.vision.geometry import (
    RansacParams,
    TwoView,
    epipole_point,
    epipoles,
    estimate_essential,
    estimate_fundamental,
    fundamental_from_essential,
)


@dataclass(frozen=True)
class PairGeometry:
    """Matches between two images and their epipolar geometry in pixel coordinates."""

    two_view: TwoView
    index_a: NDArray[np.intp]  # matched feature indices in a
    index_b: NDArray[np.intp]  # ... and in b
    F: NDArray[np.float64] | None  # x_b^T F x_a = 0, pixels
    epipole_a: tuple[float, float] | None  # image of b's centre in a, pixels (None = infinity)
    epipole_b: tuple[float, float] | None  # image of a's centre in b, pixels
    calibrated: bool

    @property
    def status(self) -> str:
        return self.two_view.status


def pair_geometry(fa: Features, fb: Features, params: RansacParams, ratio: float = 0.8,
                  cam_a: CameraModel | None = None, cam_b: CameraModel | None = None) -> PairGeometry:
    """Ratio-test match ``fa`` -> ``fb`` and estimate their geometry (E if both cameras are known)."""
    ia, ib = match_ratio(fa.descriptors, fb.descriptors, ratio)
    pa, pb = fa.xy[ia].astype(np.float64), fb.xy[ib].astype(np.float64)
    if cam_a is not None and cam_b is not None:
        tv = estimate_essential(cam_a.to_canonical(pa), cam_b.to_canonical(pb), params, cam_a.fx, cam_b.fx)
        F = None
        ea = eb = None
        if tv.matrix is not None:
            ma, mb = cam_a.canonical_matrix(), cam_b.canonical_matrix()
            F = fundamental_from_essential(tv.matrix, ma, mb)
            ha, hb = epipoles(F)
            ea, eb = epipole_point(ha), epipole_point(hb)
        return PairGeometry(tv, ia, ib, F, ea, eb, True)
    tv = estimate_fundamental(pa, pb, params)
    return PairGeometry(tv, ia, ib, tv.matrix, epipole_point(tv.e_a), epipole_point(tv.e_b), False)


def draw_pair(image_a: NDArray[np.uint8], image_b: NDArray[np.uint8], fa: Features, fb: Features,
              pg: PairGeometry, max_lines: int = 30) -> NDArray[np.uint8]:
    """Both images side by side with inlier matches (green), outliers (red), epipolar lines (blue)."""
    a = cv2.cvtColor(image_a, cv2.COLOR_GRAY2BGR) if image_a.ndim == 2 else image_a.copy()
    b = cv2.cvtColor(image_b, cv2.COLOR_GRAY2BGR) if image_b.ndim == 2 else image_b.copy()
    h = max(a.shape[0], b.shape[0])
    canvas = np.zeros((h, a.shape[1] + b.shape[1], 3), np.uint8)
    canvas[: a.shape[0], : a.shape[1]] = a
    canvas[: b.shape[0], a.shape[1]:] = b
    off = np.array([a.shape[1], 0.0])
    mask = pg.two_view.inlier_mask
    pa, pb = fa.xy[pg.index_a], fb.xy[pg.index_b] + off
    for k in range(len(pa)):
        inlier = bool(mask[k]) if k < len(mask) else False
        colour = (0, 200, 0) if inlier else (0, 0, 220)
        cv2.line(canvas, _pt(pa[k]), _pt(pb[k]), colour, 1, cv2.LINE_AA)
    if pg.F is not None:
        inl = np.flatnonzero(mask)[:max_lines]
        for k in inl:  # epipolar line in b of a's point, and in a of b's point
            lb = pg.F @ np.array([*pa[k], 1.0])
            la = pg.F.T @ np.array([*(pb[k] - off), 1.0])
            _line(canvas, lb, b.shape[1], off)
            _line(canvas, la, a.shape[1], np.zeros(2))
    for e, o in ((pg.epipole_a, np.zeros(2)), (pg.epipole_b, off)):
        if e is not None:
            cv2.drawMarker(canvas, _pt(np.array(e) + o), (0, 255, 255), cv2.MARKER_CROSS, 16, 2)
    return canvas


def _pt(p: NDArray[np.floating]) -> tuple[int, int]:
    return round(float(p[0])), round(float(p[1]))


def _line(canvas: NDArray[np.uint8], line: NDArray[np.float64], width: int, off: NDArray[np.floating]) -> None:
    a, b, c = line
    if abs(b) < 1e-12:
        return
    x0, x1 = 0.0, float(width - 1)
    y0, y1 = -(a * x0 + c) / b, -(a * x1 + c) / b
    cv2.line(canvas, _pt(np.array([x0, y0]) + off), _pt(np.array([x1, y1]) + off), (220, 120, 0), 1, cv2.LINE_AA)
