"""Two-view epipolar geometry (paper III-B and IV-B.1): F or E by RANSAC, inliers, epipoles.

Convention: image *a* is the actual view, *b* the desired one, and every matrix relates them
as ``x_b^T M x_a = 0``. Then the epipoles are the null spaces the paper writes as
``F e_a = 0`` (the image of b's camera centre in a) and ``e_b^T F = 0`` (the image of a's centre
in b).

Two estimators:

* :func:`estimate_essential` (calibrated; what onboard uses on its robots): canonical zero-tilt
  normalized coordinates in, the 5-point solver inside OpenCV's RANSAC/MAGSAC, the essential
  matrix E, its decomposition (R, t) with cheirality, hence the *direction* of the desired
  camera, which the epipole alone cannot give (stage 3 needs front vs back).
  A scene that one plane dominates (a single wall in view) leaves E two-fold ambiguous: the
  plane's homography decomposes into two motions that explain the plane's points equally well,
  and RANSAC returns either from frame to frame. Both decompositions are therefore scored
  (:func:`_planar_alternatives`). Points off the plane then decide; where there are none, robots
  on one floor still do: the canonical views of two of them differ by a yaw about the vertical
  (and a translation), so with ``RansacParams.planar_motion_deg`` a candidate whose rotation
  tilts the vertical by more than that ranks below one that does not (the wrong decomposition
  tilted it 6-9 degrees for the Create on the P3-AT's map and in the tests, the right one under
  1 degree).
  Where the points off the plane are too few to decide (a weak E of 15-20 inliers), the motion
  that lost is no less likely than the one that won: every other motion that explains at least
  :data:`RIVAL_SHARE` of the winner's inliers is kept in ``TwoView.rivals``, so that a claim
  resting on the rotation (a place faces the robot's way) can ask whether all of them agree.
* :func:`estimate_fundamental` (uncalibrated): pixels in, the 7/8-point solver inside RANSAC,
  F. On the real TUM pairs E was several times more accurate (see the geometry tests and the
  issue note), so it is only used when the intrinsics are unknown.

Either way the inlier set is re-decided with the paper's criterion, the symmetric epipolar
distance ``dist(x_b, F x_a)^2 + dist(x_a, F^T x_b)^2 <= 2 eps^2`` (both distances measured in
pixels of the respective camera), and degenerate input is reported in ``status``, never raised:
``too_few_matches``, ``ransac_failed``, ``too_few_inliers``, ``no_baseline`` (pure rotation or
a vanishing baseline: the epipoles are undefined), ``planar`` (uncalibrated F from a plane).
"""

from __future__ import annotations

from dataclasses import dataclass, field, replace

import cv2
import numpy as np
from numpy.typing import NDArray

from onboard.config import VisionConfig

FloatArray = NDArray[np.float64]
BoolArray = NDArray[np.bool_]

#: minimal correspondences for a fundamental matrix by the eight-point algorithm (paper III-B)
MIN_MATCHES = 8
#: minimal samples (two matches each) tried by robust_rotation
ROTATION_SAMPLES = 200
#: |w| of a unit homogeneous epipole below this = at infinity (beyond ~10^6 focal lengths)
INFINITY_EPS = 1e-6
#: rounds of (Levenberg-Marquardt polish on the inliers, re-decide the inliers)
REFINE_ROUNDS = 2
#: one homography explaining this share of E's inliers makes the scene planar (E ambiguous)
PLANAR_SHARE = 0.9
#: RANSAC rounds of that homography test: a share >= PLANAR_SHARE needs 17 for 99.9 %
PLANAR_MAX_ITERS = 50
#: a homography decomposition this close (deg) to the RANSAC candidate's rotation is that motion
SAME_MOTION_DEG = 2.0
#: another motion explaining this share of the best one's inliers is a rival (module doc).
#: Measured (default world, P3-AT frames at 300 random poses localized in the Create's map): the
#: four places whose estimated rotation was 25-113 deg off the truth had a rival turned like the
#: truth explaining 0.62-0.95 of the winner's inliers (15-20 of them); of 114 right rotations, 2
#: had a rival beyond 45 deg at this share
RIVAL_SHARE = 0.6


@dataclass(frozen=True)
class RansacParams:
    """Robust estimation settings (from the ``vision`` config section)."""

    method: str = "accurate"
    threshold_px: float = 1.5
    confidence: float = 0.999
    max_iters: int = 2000
    min_inliers: int = 20
    planar_motion_deg: float = 0.0  # > 0: rotations tilting the vertical by more rank lower (see module doc)

    @classmethod
    def from_config(cls, vision: VisionConfig) -> RansacParams:
        return cls(vision.ransac_method, vision.ransac_threshold_px, vision.ransac_confidence,
                   vision.ransac_max_iters, vision.min_inliers, vision.planar_motion_deg)

    @property
    def cv_method(self) -> int:
        return {"accurate": cv2.USAC_ACCURATE, "magsac": cv2.USAC_MAGSAC}.get(self.method, cv2.RANSAC)


@dataclass(frozen=True)
class TwoView:
    """Result of a two-view estimate. ``status == "ok"`` only when everything below is usable.

    Coordinates are those given to the estimator: canonical normalized for
    :func:`estimate_essential`, pixels for :func:`estimate_fundamental`.
    """

    status: str
    matches: int
    inliers: int = 0
    inlier_mask: BoolArray = field(default_factory=lambda: np.zeros(0, bool))
    matrix: FloatArray | None = None  # E or F, x_b^T M x_a = 0
    e_a: FloatArray | None = None  # unit homogeneous epipole in a: M e_a = 0
    e_b: FloatArray | None = None  # unit homogeneous epipole in b: e_b^T M = 0
    R: FloatArray | None = None  # calibrated only: x_b = R x_a + t (camera frames); no_baseline: the rotation
    t: FloatArray | None = None  # unit translation
    parallax_px: float = float("nan")  # median residual of the inliers under the best pure rotation, px
    rivals: tuple[FloatArray, ...] = ()  # calibrated only: rotations of the other motions that fit (RIVAL_SHARE)

    @property
    def ok(self) -> bool:
        return self.status == "ok"

    @property
    def baseline_in_a(self) -> FloatArray | None:
        """Unit direction of the desired camera's centre in the actual camera frame (-R^T t)."""
        if self.R is None or self.t is None:
            return None
        c = -self.R.T @ self.t
        return c / np.linalg.norm(c)


def epipole_point(e: FloatArray | None) -> tuple[float, float] | None:
    """Inhomogeneous (u, v) of a homogeneous epipole, or None when it lies at infinity."""
    if e is None or abs(e[2]) < INFINITY_EPS * max(1e-300, float(np.linalg.norm(e[:2]))):
        return None
    return float(e[0] / e[2]), float(e[1] / e[2])


def epipoles(m: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Right and left null vectors of a rank-2 matrix: M e_a = 0 and e_b^T M = 0 (unit length)."""
    u, _, vt = np.linalg.svd(m)
    e_a, e_b = vt[-1], u[:, -1]
    return _orient(e_a), _orient(e_b)


def _orient(e: FloatArray) -> FloatArray:
    """Fix the sign ambiguity of a null vector: w >= 0 (or, at infinity, the first nonzero > 0)."""
    s = e[2] if abs(e[2]) > 1e-12 else (e[0] if abs(e[0]) > 1e-12 else e[1])
    return e if s >= 0 else -e


def symmetric_epipolar_distance(m: FloatArray, xa: FloatArray, xb: FloatArray,
                                scale_a: float = 1.0, scale_b: float = 1.0) -> FloatArray:
    """The paper's inlier criterion: dist^2(x_b, M x_a) + dist^2(x_a, M^T x_b), per match.

    Points are (N, 2) inhomogeneous; ``scale_a``/``scale_b`` convert the distances in image a/b
    into pixels (the focal length when the points are normalized).
    """
    ha = np.column_stack((xa, np.ones(len(xa))))
    hb = np.column_stack((xb, np.ones(len(xb))))
    lb = ha @ m.T  # epipolar lines in b: M x_a
    la = hb @ m  # epipolar lines in a: M^T x_b
    num = np.einsum("ij,ij->i", hb, lb) ** 2
    db = num / np.maximum(lb[:, 0] ** 2 + lb[:, 1] ** 2, 1e-300) * scale_b**2
    da = num / np.maximum(la[:, 0] ** 2 + la[:, 1] ** 2, 1e-300) * scale_a**2
    return np.asarray(da + db, dtype=np.float64)


def estimate_essential(xa: NDArray[np.floating], xb: NDArray[np.floating], params: RansacParams,
                       focal_a: float, focal_b: float | None = None, *, refine: bool = True) -> TwoView:
    """E from canonical normalized matches (5-point in RANSAC/MAGSAC), inliers, epipoles, R, t.

    ``focal_a``/``focal_b`` (px) turn the pixel threshold into normalized units and the
    symmetric distances back into pixels, so the paper's eps stays a pixel quantity for any
    camera.
    """
    xa = np.asarray(xa, np.float64).reshape(-1, 2)
    xb = np.asarray(xb, np.float64).reshape(-1, 2)
    finite = np.asarray(np.isfinite(xa).all(axis=1) & np.isfinite(xb).all(axis=1), dtype=bool)
    if not finite.all():  # e.g. rays behind a level camera: never inliers
        return _expand(estimate_essential(xa[finite], xb[finite], params, focal_a, focal_b, refine=refine), finite)
    n = len(xa)
    focal_b = focal_a if focal_b is None else focal_b
    if n < MIN_MATCHES:
        return TwoView("too_few_matches", n, inlier_mask=np.zeros(n, bool))
    thr = params.threshold_px / np.sqrt(focal_a * focal_b)
    try:
        E, _ = cv2.findEssentialMat(xa, xb, np.eye(3), method=params.cv_method, prob=params.confidence,
                                    threshold=thr, maxIters=params.max_iters)
    except cv2.error:
        E = None
    if E is None or E.shape[0] < 3 or not np.all(np.isfinite(E)):
        return _with_baseline_check(TwoView("ransac_failed", n, inlier_mask=np.zeros(n, bool)), xa, xb, params,
                                    np.sqrt(focal_a * focal_b))
    # the 5-point solver can return several candidates
    cands = [_essential_candidate(E[3 * k:3 * k + 3], xa, xb, params, focal_a, focal_b, refine)
             for k in range(E.shape[0] // 3)]
    best = max(cands, key=lambda tv: _rank(tv, params))
    planar, others = _planar_alternatives(best, xa, xb, params, focal_a, focal_b, refine)
    cands += planar
    best = max(cands, key=lambda tv: _rank(tv, params))
    best = replace(best, rivals=_rivals(best, cands + others))
    return _with_baseline_check(best, xa, xb, params, np.sqrt(focal_a * focal_b))


def _rivals(best: TwoView, cands: list[TwoView]) -> tuple[FloatArray, ...]:
    """The rotations of the candidates other than ``best`` that explain :data:`RIVAL_SHARE` of its inliers."""
    if best.R is None:
        return ()
    return tuple(c.R for c in cands if c.R is not None and c.inliers >= RIVAL_SHARE * best.inliers
                 and rotation_deg(c.R, best.R) >= SAME_MOTION_DEG)


def vertical_tilt_deg(R: FloatArray) -> float:
    """Angle (deg) by which R tilts the vertical axis (camera y): 0 for a pure yaw."""
    return float(np.degrees(np.arccos(np.clip(R[1, 1], -1.0, 1.0))))


def _rank(tv: TwoView, params: RansacParams) -> tuple[bool, int]:
    """Candidates order by (a floor-bound motion when ``planar_motion_deg`` is set, inliers)."""
    tol = params.planar_motion_deg
    return tol <= 0.0 or (tv.R is not None and vertical_tilt_deg(tv.R) <= tol), tv.inliers


def _planar_alternatives(best: TwoView, xa: FloatArray, xb: FloatArray, params: RansacParams,
                         focal_a: float, focal_b: float, refine: bool) -> tuple[list[TwoView], list[TwoView]]:
    """The motions of the decompositions of the homography that explains most of E's inliers
    (module doc): candidates when it explains :data:`PLANAR_SHARE` of them (the scene is planar),
    else only possible rivals (scored unpolished: they never replace ``best``)."""
    if best.matrix is None:
        return [], []
    use = symmetric_epipolar_distance(best.matrix, xa, xb, focal_a, focal_b) <= 2.0 * params.threshold_px**2
    if use.sum() < MIN_MATCHES:
        return [], []
    H, hmask = cv2.findHomography(xa[use], xb[use], cv2.RANSAC, 2.0 * params.threshold_px / focal_b,
                                  maxIters=PLANAR_MAX_ITERS)
    if H is None or hmask is None:
        return [], []
    planar = hmask.sum() >= PLANAR_SHARE * use.sum()
    refine = refine and planar
    _, rotations, translations, _ = cv2.decomposeHomographyMat(H, np.eye(3))
    best_level = _rank(best, params)[0] and params.planar_motion_deg > 0.0
    out: list[TwoView] = []
    seen = [best.R] if best.R is not None else []
    for R, t in zip(rotations, translations, strict=True):
        t = np.asarray(t, np.float64).ravel()
        # each motion comes twice (t and -t: cheirality settles the sign), one of them is best's;
        # a tilted one can neither outrank a level best nor rival it (robots on one floor), so it is skipped
        if (np.linalg.norm(t) < 1e-9 or any(rotation_deg(R, r) < SAME_MOTION_DEG for r in seen)
                or (best_level and vertical_tilt_deg(R) > params.planar_motion_deg)):
            continue
        seen.append(R)
        out.append(_essential_candidate(skew(t / np.linalg.norm(t)) @ R, xa, xb, params, focal_a, focal_b, refine))
    return (out, []) if planar else ([], out)


def rotation_deg(a: FloatArray, b: FloatArray) -> float:
    """Angle (deg) of the rotation between ``a`` and ``b``."""
    return float(np.degrees(np.arccos(np.clip((np.trace(a.T @ b) - 1.0) / 2.0, -1.0, 1.0))))


def _essential_candidate(E: FloatArray, xa: FloatArray, xb: FloatArray, params: RansacParams,
                         focal_a: float, focal_b: float, refine: bool) -> TwoView:
    n = len(xa)
    d2 = symmetric_epipolar_distance(E, xa, xb, focal_a, focal_b)
    mask = d2 <= 2.0 * params.threshold_px**2
    if mask.sum() < 5:
        return TwoView("too_few_inliers", n, int(mask.sum()), mask, E)
    _, R, t, _ = cv2.recoverPose(E, xa[mask], xb[mask], np.eye(3))
    for _ in range(REFINE_ROUNDS if refine else 0):  # polish on the inliers, then re-decide them
        R, t = refine_pose(R, t.ravel(), xa[mask], xb[mask], np.sqrt(focal_a * focal_b))
        E = skew(t) @ R
        mask = symmetric_epipolar_distance(E, xa, xb, focal_a, focal_b) <= 2.0 * params.threshold_px**2
        if mask.sum() < 5:
            return TwoView("too_few_inliers", n, int(mask.sum()), mask, E)
    _, R, t, pose_mask = cv2.recoverPose(E, xa[mask], xb[mask], np.eye(3))
    front = np.zeros(n, bool)
    front[np.flatnonzero(mask)] = pose_mask.ravel() > 0
    mask = front
    inliers = int(mask.sum())
    e_a, e_b = epipoles(E)
    t = t.ravel() / max(np.linalg.norm(t), 1e-300)
    status = "ok" if inliers >= params.min_inliers else "too_few_inliers"
    return TwoView(status, n, inliers, mask, E, e_a, e_b, R, t)


def _expand(tv: TwoView, kept: BoolArray) -> TwoView:
    """Map a result computed on the ``kept`` subset back onto all matches."""
    mask = np.zeros(len(kept), bool)
    if len(tv.inlier_mask):
        mask[np.flatnonzero(kept)] = tv.inlier_mask
    return replace(tv, matches=len(kept), inlier_mask=mask)


def fit_rotation(xa: FloatArray, xb: FloatArray) -> FloatArray:
    """Least-squares rotation R with rays x_b ~ R x_a (Kabsch on unit rays)."""
    ra = np.column_stack((xa, np.ones(len(xa))))
    rb = np.column_stack((xb, np.ones(len(xb))))
    ra /= np.linalg.norm(ra, axis=1, keepdims=True)
    rb /= np.linalg.norm(rb, axis=1, keepdims=True)
    u, _, vt = np.linalg.svd(rb.T @ ra)
    d = np.sign(np.linalg.det(u @ vt))
    return np.asarray(u @ np.diag([1.0, 1.0, d]) @ vt, dtype=np.float64)


def rotation_residuals_px(R: FloatArray, xa: FloatArray, xb: FloatArray, focal: float) -> FloatArray:
    """Image distance between x_b and x_a rotated by R (rotation-compensated flow), in px."""
    ra = np.column_stack((xa, np.ones(len(xa)))) @ R.T
    out = np.full(len(xa), np.inf)
    ok = ra[:, 2] > 1e-9
    out[ok] = np.linalg.norm(ra[ok, :2] / ra[ok, 2:3] - xb[ok], axis=1) * focal
    return out


def robust_rotation(xa: FloatArray, xb: FloatArray, focal: float, tol_px: float,
                    samples: int = ROTATION_SAMPLES) -> FloatArray:
    """The rotation through two matches (a minimal sample, seeded) that explains the most matches
    within ``tol_px``: RANSAC for a pure rotation, when outliers pull a least-squares fit away."""
    n = len(xa)
    rng = np.random.default_rng(0)
    i = rng.integers(0, n, samples)
    j = (i + 1 + rng.integers(0, n - 1, samples)) % n
    ra = np.column_stack((xa, np.ones(n)))
    rb = np.column_stack((xb, np.ones(n)))
    ra /= np.linalg.norm(ra, axis=1, keepdims=True)
    rb /= np.linalg.norm(rb, axis=1, keepdims=True)
    u, _, vt = np.linalg.svd(rb[i][:, :, None] * ra[i][:, None, :] + rb[j][:, :, None] * ra[j][:, None, :])
    flip = np.ones((samples, 3))
    flip[:, 2] = np.sign(np.linalg.det(u @ vt))
    rots = (u * flip[:, None, :]) @ vt  # (samples, 3, 3), each R with rb ~ R ra on its two matches
    moved = np.einsum("kij,nj->kni", rots, ra)
    z = np.where(moved[..., 2] > 1e-9, moved[..., 2], np.nan)
    err = np.linalg.norm(moved[..., :2] / z[..., None] - xb[None], axis=2) * focal
    explained = np.sum(err <= tol_px, axis=1)  # NaN (behind the camera) never counts
    return np.asarray(rots[int(np.argmax(explained))], dtype=np.float64)


def _with_baseline_check(tv: TwoView, xa: FloatArray, xb: FloatArray, params: RansacParams,
                         focal: float) -> TwoView:
    """Mark ``no_baseline`` when a pure rotation explains the matches as well as E does.

    Without translation E = [t]x R is undefined (any t fits), and so are the epipoles. The test
    fits a rotation to E's epipolar inliers (or to all matches when E failed; by
    :func:`robust_rotation` when that fit explains too few), refits on the points it explains, and
    reports the median residual as ``parallax_px``.
    """
    if tv.matrix is not None:  # E's epipolar inliers before cheirality, which a pure rotation defeats
        use = symmetric_epipolar_distance(tv.matrix, xa, xb, focal, focal) <= 2.0 * params.threshold_px**2
    else:
        use = np.ones(len(xa), bool)
    if use.sum() < 3:
        return tv
    R = fit_rotation(xa[use], xb[use])
    tol = 2.0 * params.threshold_px
    if (rotation_residuals_px(R, xa, xb, focal) <= tol).sum() < params.min_inliers <= len(xa):
        R = robust_rotation(xa, xb, focal, tol)  # E's inliers missed it: a few outliers' least squares
    for _ in range(2):  # refit on what the rotation explains (robust to a few outliers)
        near = rotation_residuals_px(R, xa, xb, focal) <= 2.0 * params.threshold_px
        if near.sum() < 3:
            break
        R = fit_rotation(xa[near], xb[near])
    res = rotation_residuals_px(R, xa, xb, focal)
    explained = int((res <= 2.0 * params.threshold_px).sum())
    parallax = float(np.median(res[use]))
    if explained >= max(params.min_inliers, int(0.9 * tv.inliers)) and tv.status != "too_few_matches":
        # E's R and cheirality inliers mean nothing without a baseline: report the rotation and its inliers
        return replace(tv, status="no_baseline", parallax_px=parallax, R=R, inliers=explained,
                       inlier_mask=res <= 2.0 * params.threshold_px, rivals=())
    return replace(tv, parallax_px=parallax)


def estimate_fundamental(pa: NDArray[np.floating], pb: NDArray[np.floating], params: RansacParams) -> TwoView:
    """F from pixel matches (uncalibrated), inliers by symmetric epipolar distance, epipoles.

    A scene explained by one homography (a plane, or a pure rotation) makes F ambiguous; that is
    reported as ``planar``.
    """
    pa = np.asarray(pa, np.float64).reshape(-1, 2)
    pb = np.asarray(pb, np.float64).reshape(-1, 2)
    finite = np.asarray(np.isfinite(pa).all(axis=1) & np.isfinite(pb).all(axis=1), dtype=bool)
    if not finite.all():
        return _expand(estimate_fundamental(pa[finite], pb[finite], params), finite)
    n = len(pa)
    if n < MIN_MATCHES:
        return TwoView("too_few_matches", n, inlier_mask=np.zeros(n, bool))
    try:
        F, _ = cv2.findFundamentalMat(pa, pb, params.cv_method, params.threshold_px, params.confidence,
                                      params.max_iters)
    except cv2.error:
        F = None
    if F is None or F.shape != (3, 3) or not np.all(np.isfinite(F)):
        return TwoView("ransac_failed", n, inlier_mask=np.zeros(n, bool))
    F = F / np.linalg.norm(F)
    mask = symmetric_epipolar_distance(F, pa, pb) <= 2.0 * params.threshold_px**2
    inliers = int(mask.sum())
    e_a, e_b = epipoles(F)
    status = "ok"
    if inliers < params.min_inliers:
        status = "too_few_inliers"
    else:
        H, hmask = cv2.findHomography(pa[mask], pb[mask], cv2.RANSAC, params.threshold_px)
        if H is not None and hmask is not None and hmask.sum() >= 0.9 * inliers:
            status = "planar"
    return TwoView(status, n, inliers, mask, F, e_a, e_b)


def fundamental_from_essential(E: FloatArray, m_a: FloatArray, m_b: FloatArray) -> FloatArray:
    """Pixel F = M_b^-T E M_a^-1 for cameras whose canonical ray x maps to pixel M x.

    For an untilted, undistorted camera M = K, giving the textbook F = K_b^-T E K_a^-1; with a
    tilt M = K R_tilt^T (see :meth:`CameraModel.canonical_matrix`).
    """
    F = np.linalg.inv(m_b).T @ E @ np.linalg.inv(m_a)
    return np.asarray(F / np.linalg.norm(F), dtype=np.float64)


def skew(t: FloatArray) -> FloatArray:
    """The skew-symmetric matrix [t]x of the paper's F = K^-T [T]x R K^-1."""
    return np.array([[0.0, -t[2], t[1]], [t[2], 0.0, -t[0]], [-t[1], t[0], 0.0]])


def sampson_residuals(E: FloatArray, xa: FloatArray, xb: FloatArray) -> FloatArray:
    """First-order geometric error of each match under ``x_b^T E x_a = 0`` (signed).

    ``E`` may be a stack (K, 3, 3); the result is then (K, N).
    """
    return _sampson(E, _homogeneous(xa), _homogeneous(xb))


def _homogeneous(x: FloatArray) -> FloatArray:
    """Rows (x, y, 1) of the points ``x`` (N, 2)."""
    h = np.ones((len(x), 3))
    h[:, :2] = x
    return h


def _sampson(E: FloatArray, ha: FloatArray, hb: FloatArray) -> FloatArray:
    """:func:`sampson_residuals` on homogeneous points (made once by a caller that evaluates many E)."""
    ex = ha @ np.swapaxes(E, -1, -2)  # rows: E x_a
    etx = hb @ E  # rows: E^T x_b
    den = ex[..., 0] ** 2 + ex[..., 1] ** 2 + etx[..., 0] ** 2 + etx[..., 1] ** 2
    num = (ex * hb).sum(axis=-1)
    return np.asarray(num / np.sqrt(np.maximum(den, 1e-300)), dtype=np.float64)


#: the forward-difference step of refine_pose's Jacobian, and the rotations of its three
#: rotation-vector probes (the two translation probes do not rotate: Rodrigues(0) = I)
_PROBE_STEP = 1e-7
_PROBE_ROTATIONS = np.stack([cv2.Rodrigues(np.eye(3)[k] * _PROBE_STEP)[0] for k in range(3)])


def _tangent_basis(t: FloatArray) -> tuple[FloatArray, FloatArray]:
    """Two unit vectors spanning the tangent plane of the unit sphere at ``t``."""
    helper = np.array([1.0, 0.0, 0.0]) if abs(t[0]) < 0.9 else np.array([0.0, 1.0, 0.0])
    b1 = skew(t) @ helper
    b1 /= np.linalg.norm(b1)
    return b1, skew(t) @ b1


def refine_pose(R: FloatArray, t: FloatArray, xa: FloatArray, xb: FloatArray, focal: float,
                iterations: int = 10) -> tuple[FloatArray, FloatArray]:
    """Levenberg-Marquardt on the Sampson error over the 5 degrees of freedom of E = [t]x R.

    RANSAC's minimal-sample model fits 5 points exactly and the others only roughly; polishing
    on all inliers is what brings the epipoles to sub-pixel accuracy (measured in the tests).
    R is updated by a rotation vector, t on its unit sphere by a 2-D tangent step; the Jacobian
    is taken by forward differences, all five columns in one stacked evaluation (the probes'
    rotations and the tangent basis are computed once, not per column).
    """
    t = t / np.linalg.norm(t)
    h = _PROBE_STEP
    ha, hb = _homogeneous(xa), _homogeneous(xb)

    def update(R: FloatArray, t: FloatArray, p: FloatArray, b1: FloatArray,
               b2: FloatArray) -> tuple[FloatArray, FloatArray]:
        tn = t + p[3] * b1 + p[4] * b2
        return cv2.Rodrigues(p[:3])[0] @ R, tn / np.linalg.norm(tn)

    def essentials(R: FloatArray, t: FloatArray, b1: FloatArray, b2: FloatArray) -> FloatArray:
        """E at each of the five probes: R turned by a small rotation vector, or t moved along
        one tangent direction (b1, b2: the tangent basis at t)."""
        st = skew(t / np.linalg.norm(t))
        out = np.empty((5, 3, 3))
        out[:3] = st @ (_PROBE_ROTATIONS @ R)
        for k, b in ((3, b1), (4, b2)):
            tn = t + h * b
            out[k] = skew(tn / np.linalg.norm(tn)) @ R
        return out

    r = _sampson(skew(t) @ R, ha, hb) * focal
    cost, lam = float(r @ r), 1e-3
    for _ in range(iterations):
        b1, b2 = _tangent_basis(t)
        J = ((_sampson(essentials(R, t, b1, b2), ha, hb) * focal - r) / h).T
        A, g = J.T @ J, J.T @ r
        damping = np.diag(A) + 1e-12
        while lam < 1e6:
            M = A.copy()
            M[np.diag_indices(5)] += lam * damping
            dp = np.asarray(-np.linalg.solve(M, g), dtype=np.float64)
            Rn, tn = update(R, t, dp, b1, b2)
            rn = _sampson(skew(tn) @ Rn, ha, hb) * focal
            if float(rn @ rn) < cost:
                R, t, r, cost, lam = Rn, tn, rn, float(rn @ rn), max(lam / 10.0, 1e-9)
                break
            lam *= 10.0
        else:
            break
    return R, t
