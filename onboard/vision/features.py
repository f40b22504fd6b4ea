"""SIFT features (paper IV-A) and ratio-test matching (paper IV-B.2).

OpenCV's SIFT descriptors are integers 0..255 stored as float32; we keep them as uint8
(lossless, 4x smaller). Nearest neighbours are exact L2 by BLAS (``|q|^2 + |t|^2 - 2 q.t``):
:func:`knn2` for two-view matching, with the argmin scans of the exact DB index
(:func:`~onboard.vision.index.k_smallest`).
"""

from __future__ import annotations

import math
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray

from onboard.config import SiftConfig
from onboard.errors import InputFileError
from onboard.vision.index import k_smallest

#: frames smaller than this on either side cannot hold a SIFT keypoint and give zero features
MIN_FRAME_SIDE = 16
#: the sparse pass's noise blur, px: none below MIN (noise under 1.4 grey levels: SIFT's own 1.6 px base
#: scale would grow by less than 5 %), at most MAX (that base scale)
MIN_DENOISE_PX, MAX_DENOISE_PX = 0.5, 1.6
#: Immerkaer's noise kernel: the difference of two Laplacians, blind to smooth structure
_NOISE_KERNEL = np.array([[1, -2, 1], [-2, 4, -2], [1, -2, 1]], np.float32)


@dataclass(frozen=True)
class Features:
    """Keypoints of one image: pixel positions, scale, orientation and uint8 descriptors."""

    xy: NDArray[np.float32]  # (N, 2) pixel coordinates
    scale: NDArray[np.float32]  # (N,) keypoint diameter, px
    orientation: NDArray[np.float32]  # (N,) degrees
    descriptors: NDArray[np.uint8]  # (N, 128)

    def __len__(self) -> int:
        return int(self.xy.shape[0])

    @classmethod
    def empty(cls) -> Features:
        return cls(np.zeros((0, 2), np.float32), np.zeros(0, np.float32), np.zeros(0, np.float32),
                   np.zeros((0, 128), np.uint8))

    def subset(self, index: NDArray[np.intp]) -> Features:
        return Features(self.xy[index], self.scale[index], self.orientation[index], self.descriptors[index])


class FeatureExtractor:
    """OpenCV SIFT with the configured settings; one instance per thread.

    Feature budget (sparse imagery, paper IV-A at 320x240): a frame that gives fewer than
    ``feature_budget`` keypoints at the configured contrast threshold is detected again at
    ``min_contrast_threshold`` and keeps its ``feature_budget`` strongest (by DoG response, so
    the first pass's keypoints come first). Frames with enough texture are untouched and pay
    nothing; only sparse frames pay the second pass.

    Sensor noise: at so low a contrast a noisy frame's budget fills with noise, which repeats in
    no other frame. The second pass therefore detects on the frame blurred by ``denoise_per_noise``
    px per grey level of its estimated noise (:func:`noise_sigma`; at most :data:`MAX_DENOISE_PX`);
    a clean frame's estimate is too small to blur it.
    """

    def __init__(self, sift: SiftConfig | None = None) -> None:
        s = sift or SiftConfig()
        self.budget = s.feature_budget
        self.denoise_per_noise = s.denoise_per_noise
        self._sift = self._create(s, s.contrast_threshold)
        # the second pass keeps the strongest before describing them (SIFT's own nfeatures cut)
        self._sparse = (self._create(s, min(s.min_contrast_threshold, s.contrast_threshold), s.feature_budget)
                        if s.feature_budget > 0 else None)

    @staticmethod
    def _create(s: SiftConfig, contrast: float, keep: int | None = None) -> cv2.SIFT:
        return cv2.SIFT_create(nfeatures=s.n_features if keep is None else keep, nOctaveLayers=s.n_octave_layers,
                               contrastThreshold=contrast, edgeThreshold=s.edge_threshold, sigma=s.sigma)

    def extract(self, image: NDArray[np.uint8]) -> Features:
        """Detect and describe; black, blank or tiny frames give zero features, never an exception."""
        if image is None or image.size == 0 or min(image.shape[:2]) < MIN_FRAME_SIDE:
            return Features.empty()
        grey = image if image.ndim == 2 else cv2.cvtColor(image, cv2.COLOR_BGR2GRAY)
        if grey.dtype != np.uint8:
            grey = cv2.normalize(grey, None, 0, 255, cv2.NORM_MINMAX).astype(np.uint8)
        keypoints, desc = self._sift.detectAndCompute(grey, None)
        if self._sparse is not None and len(keypoints) < self.budget:
            keypoints, desc = self._sparse.detectAndCompute(self._denoised(grey), None)
            if len(keypoints) > self.budget:
                keep = np.argsort([-k.response for k in keypoints], kind="stable")[: self.budget]
                keypoints, desc = [keypoints[i] for i in keep], desc[keep]
        if desc is None or len(keypoints) == 0:
            return Features.empty()
        xy = np.array([k.pt for k in keypoints], dtype=np.float32)
        scale = np.array([k.size for k in keypoints], dtype=np.float32)
        angle = np.array([k.angle for k in keypoints], dtype=np.float32)
        return Features(xy, scale, angle, np.clip(np.rint(desc), 0, 255).astype(np.uint8))

    def _denoised(self, grey: NDArray[np.uint8]) -> NDArray[np.uint8]:
        """The frame the sparse pass detects on: blurred in proportion to its sensor noise."""
        sigma = min(self.denoise_per_noise * noise_sigma(grey), MAX_DENOISE_PX)
        return cv2.GaussianBlur(grey, (0, 0), sigma) if sigma >= MIN_DENOISE_PX else grey


def noise_sigma(grey: NDArray[np.uint8]) -> float:
    """The sensor noise of a grey frame, grey levels (Immerkaer 1996, "Fast noise variance estimation").

    The frame convolved with the difference of two Laplacians, which cancels smooth image
    structure: ``sigma = sqrt(pi / 2) / (6 (W - 2) (H - 2)) * sum |I * N|`` over the interior.
    Texture raises the estimate too, so it is an upper bound on a textured frame (the real
    indoor sets at 320x240 read 1.4-2.9; the hard world's webcam 3.1, noise-free 0.3-0.5).
    """
    if min(grey.shape[:2]) < 3:
        return 0.0
    r = cv2.filter2D(grey.astype(np.float32), -1, _NOISE_KERNEL)[1:-1, 1:-1]
    return float(math.sqrt(math.pi / 2) / 6 * np.abs(r).mean())


def read_image(path: str | Path) -> NDArray[np.uint8]:
    """Read an image file as grey uint8; a missing or unreadable file is an InputFileError."""
    p = Path(path)
    if not p.is_file():
        raise InputFileError(f"{p}: no such image file")
    image = cv2.imread(str(p), cv2.IMREAD_GRAYSCALE)
    if image is None:
        raise InputFileError(f"{p}: not an image OpenCV can read")
    return image


def squared_norms(descriptors: NDArray[np.uint8]) -> NDArray[np.float32]:
    """|d|^2 of each row, float32 (cached by indexes that search the same set many times)."""
    d = descriptors.astype(np.float32)
    return np.einsum("ij,ij->i", d, d)


def knn2(query: NDArray[np.uint8], train: NDArray[np.uint8],
         train_sq: NDArray[np.float32] | None = None) -> tuple[NDArray[np.intp], NDArray[np.float32]]:
    """Exact 2 nearest neighbours by L2, via one sgemm.

    Returns ``(index, dist2)`` of shape (Q, 2): nearest and second nearest train rows and their
    squared distances. With fewer than 2 train rows the missing neighbour has index -1 and
    distance +inf, so a ratio test on it passes only on its own merit (see :func:`ratio_test`).
    """
    q = query.astype(np.float32)
    nq = len(q)
    index = np.full((nq, 2), -1, dtype=np.intp)
    dist2 = np.full((nq, 2), np.inf, dtype=np.float32)
    if nq == 0 or len(train) == 0:
        return index, dist2
    t = train.astype(np.float32)
    tsq = squared_norms(train) if train_sq is None else train_sq
    d2 = tsq[None, :] - 2.0 * (q @ t.T)  # + |q|^2 added below, only to the two kept columns
    kept = min(2, len(t))
    index[:, :kept], near = k_smallest(d2, kept)
    dist2[:, :kept] = np.maximum(near + np.einsum("ij,ij->i", q, q)[:, None], 0.0)
    return index, dist2


def ratio_test(dist2: NDArray[np.float32], ratio: float) -> NDArray[np.bool_]:
    """Lowe's test on squared 2-NN distances: d1 < ratio * d2 (paper IV-B.2, ratio 0.8)."""
    return dist2[:, 0] < (ratio * ratio) * dist2[:, 1]


def match_ratio(a: NDArray[np.uint8], b: NDArray[np.uint8],
                ratio: float = 0.8) -> tuple[NDArray[np.intp], NDArray[np.intp]]:
    """Match descriptor sets a -> b with the ratio test; returns index pairs (ia, ib).

    Only mutual matches are kept: when two features of ``a`` pick the same feature of ``b``, the
    closer one wins, so each feature appears in at most one pair (one-to-one correspondences
    are what RANSAC expects).
    """
    if len(b) < 2 or len(a) == 0:
        return np.zeros(0, np.intp), np.zeros(0, np.intp)
    index, dist2 = knn2(a, b)
    ok = ratio_test(dist2, ratio)
    ia = np.flatnonzero(ok)
    ib = index[ia, 0]
    d = dist2[ia, 0]
    order = np.lexsort((d, ib))
    ia, ib = ia[order], ib[order]
    first = np.ones(len(ib), dtype=bool)
    first[1:] = ib[1:] != ib[:-1]
    return ia[first], ib[first]
