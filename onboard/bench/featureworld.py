"""A synthetic feature world for the map's tests and benchmarks: a long corridor of landmarks.

Geometry is exact (3-D landmarks on the two walls, a pinhole camera with tilt and intrinsics of
its own, pixel noise), so RANSAC verification behaves as on real frames. Descriptors resemble
SIFT statistics: each landmark's base descriptor is a real OpenCV SIFT descriptor (from the
images of ../shared/data when present, else from a seeded procedural texture) perturbed and
re-normalized the way SIFT normalizes (unit length, clip at 0.2, renormalize, x512, uint8), and
every observation adds fresh noise. Calibrated on the TUM frames at 320x240: verified
matches differ by a median L2 of ~148 (10-90 %: 72-259) and the nearest unrelated descriptor
among 19k lies at ~285; ``OBS_SIGMA``/``BASE_SIGMA`` reproduce those.
"""

from __future__ import annotations

import math
from collections import OrderedDict
from dataclasses import dataclass
from functools import lru_cache
from pathlib import Path

import cv2
import numpy as np
from numpy.typing import NDArray

from onboard.vision.camera import CameraModel
from onboard.vision.features import FeatureExtractor, Features

#: per-element noise that makes a landmark's base descriptor from a real one
BASE_SIGMA = 20.0
#: median per-element noise of one observation (lognormal spread LOG_SPREAD across observations)
OBS_SIGMA = 14.0
LOG_SPREAD = 0.4
PIXEL_NOISE = 0.5
#: a landmark's physical size (m, uniform in this range): a keypoint's diameter is the camera's
#: angle per pixel into size / range, as SIFT's scale follows a patch's range, with lognormal
#: noise of SIZE_SPREAD per observation
SIZE_M = (0.03, 0.12)
SIZE_SPREAD = 0.1
DATA_DIR = Path(__file__).resolve().parents[2].parent / "shared" / "data"


def sift_normalize(v: NDArray[np.floating]) -> NDArray[np.uint8]:
    """OpenCV SIFT's descriptor normalization: unit L2, clip at 0.2, renormalize, x512, saturate."""
    v = np.maximum(np.asarray(v, np.float32), 0.0)
    v = v / np.maximum(np.linalg.norm(v, axis=1, keepdims=True), 1e-9)
    v = np.minimum(v, 0.2)
    v = v / np.maximum(np.linalg.norm(v, axis=1, keepdims=True), 1e-9)
    return np.clip(np.rint(v * 512.0), 0, 255).astype(np.uint8)


def procedural_texture(seed: int, size: int = 768) -> NDArray[np.uint8]:
    """A seeded grey texture of blobs, bars and lines that gives a few thousand SIFT keypoints."""
    rng = np.random.default_rng(seed)
    img = np.full((size, size), 128, np.uint8)
    for _ in range(900):
        c = tuple(int(x) for x in rng.integers(0, size, 2))
        g = int(rng.integers(0, 256))
        kind = rng.integers(0, 3)
        if kind == 0:
            axes = tuple(int(x) for x in rng.integers(2, 22, 2))
            cv2.ellipse(img, c, axes, float(rng.uniform(0, 180)), 0, 360, g, -1)
        elif kind == 1:
            d = tuple(int(x) for x in rng.integers(3, 30, 2))
            cv2.rectangle(img, c, (c[0] + d[0], c[1] + d[1]), g, -1)
        else:
            e = tuple(int(x) for x in rng.integers(0, size, 2))
            cv2.line(img, c, e, g, int(rng.integers(1, 4)))
    return cv2.GaussianBlur(img, (0, 0), 1.2)


@lru_cache(maxsize=4)
def descriptor_pool(source: str = "auto", seed: int = 0) -> tuple[NDArray[np.uint8], str]:
    """Real SIFT descriptors to build landmarks from, and where they came from.

    ``auto``: the images of ../shared/data when present (real scenes), else procedural textures;
    ``procedural``: always the textures (tests: no dependency on ../shared).
    """
    fe = FeatureExtractor()
    if source == "auto" and DATA_DIR.is_dir():
        files = sorted(p for p in DATA_DIR.rglob("*") if p.suffix.lower() in (".png", ".jpg"))
        descs = [fe.extract(img).descriptors for p in files
                 if (img := cv2.imread(str(p), cv2.IMREAD_GRAYSCALE)) is not None]
        pool = np.concatenate(descs)
        if len(pool) > 1000:
            return pool, f"real SIFT, {len(files)} images of {DATA_DIR}"
    pool = np.concatenate([fe.extract(procedural_texture(seed + i)).descriptors for i in range(3)])
    return pool, "SIFT on procedural textures"


@dataclass(frozen=True)
class View:
    """One synthetic frame: its features (pixels, as the camera delivers them) and ground truth."""

    features: Features
    landmark: NDArray[np.intp]  # landmark id of each feature, -1 for clutter
    z: float
    yaw: float


class CorridorWorld:
    """Landmarks on the walls x = +-half_width of a corridor along z, generated lazily by metre.

    ``density`` landmarks per metre (both walls), heights in [-1, 1.2] m around the camera.
    """

    def __init__(self, seed: int = 0, density: float = 90.0, half_width: float = 1.5,
                 pool: NDArray[np.uint8] | None = None, max_range: float = 9.0, clutter: float = 0.15) -> None:
        self.seed = seed
        self.density = density
        self.half_width = half_width
        self.max_range = max_range
        self.clutter = clutter
        self.pool = pool if pool is not None else descriptor_pool("procedural")[0]
        self._metres: OrderedDict[int, tuple[NDArray[np.float64], NDArray[np.float32], int, NDArray[np.float64]]] = (
            OrderedDict())

    def _metre(self, m: int) -> tuple[NDArray[np.float64], NDArray[np.float32], int, NDArray[np.float64]]:
        """Landmark positions, base descriptors (float, pre-normalization), first id and physical
        sizes (m) of metre m."""
        if m not in self._metres:
            rng = np.random.default_rng((self.seed, m))
            n = rng.poisson(self.density)
            side = np.where(rng.random(n) < 0.5, -1.0, 1.0)
            pts = np.column_stack((side * self.half_width, rng.uniform(-1.0, 1.2, n), m + rng.random(n)))
            base = self.pool[rng.integers(0, len(self.pool), n)].astype(np.float32)
            base = sift_normalize(base + rng.normal(0.0, BASE_SIGMA, base.shape)).astype(np.float32)
            size = rng.uniform(*SIZE_M, n)
            if len(self._metres) >= 64:  # keep memory bounded: drop the oldest generated metre
                self._metres.popitem(last=False)
            self._metres[m] = (pts, base, m * 100000, size)
        return self._metres[m]

    def view(self, z: float, camera: CameraModel, rng: np.random.Generator, yaw: float = 0.0) -> View:
        """What a camera at (0, 0, z) looking along +z (turned by ``yaw`` rad, left +) sees."""
        pts_l, base_l, ids_l, size_l = [], [], [], []
        for m in range(max(0, math.floor(z) - 1), math.floor(z + self.max_range) + 1):
            pts, base, first, size_m = self._metre(m)
            pts_l.append(pts)
            base_l.append(base)
            ids_l.append(first + np.arange(len(pts)))
            size_l.append(size_m)
        world = np.concatenate(pts_l) - np.array([0.0, 0.0, z])
        c, s = math.cos(yaw), math.sin(yaw)
        # camera frame: x right, y down, z forward; world x right, y up; yaw turns left (+)
        cam = np.column_stack((c * world[:, 0] + s * world[:, 2], -world[:, 1], -s * world[:, 0] + c * world[:, 2]))
        tilt = camera.tilt_rad  # positive tilt looks down: rotate the level ray into the tilted camera
        ct, st = math.cos(tilt), math.sin(tilt)
        cam = np.column_stack((cam[:, 0], ct * cam[:, 1] - st * cam[:, 2], st * cam[:, 1] + ct * cam[:, 2]))
        near = np.linalg.norm(world, axis=1) < self.max_range
        pix, inside = camera.project_camera_points(cam)
        keep = np.flatnonzero(inside & near)
        n = len(keep)
        base = np.concatenate(base_l)[keep]
        sigma = OBS_SIGMA * np.exp(rng.normal(0.0, LOG_SPREAD, (n, 1)))
        desc = sift_normalize(base + rng.normal(0.0, 1.0, base.shape) * sigma)
        xy = pix[keep] + rng.normal(0.0, PIXEL_NOISE, (n, 2))
        landmark = np.concatenate(ids_l)[keep].astype(np.intp)
        range_m = np.linalg.norm(cam[keep], axis=1)
        per_px = camera.angular_size(pix[keep], np.ones(n))  # rad per pixel there
        size_px = np.concatenate(size_l)[keep] / range_m / per_px * np.exp(rng.normal(0.0, SIZE_SPREAD, n))
        k = round(self.clutter * n)
        if k:  # features of things that are not landmarks (people, reflections): never seen again
            junk = self.pool[rng.integers(0, len(self.pool), k)].astype(np.float32)
            desc = np.concatenate((desc, sift_normalize(junk + rng.normal(0.0, BASE_SIGMA, junk.shape))))
            xy = np.concatenate((xy, rng.uniform((0, 0), (camera.width, camera.height), (k, 2))))
            landmark = np.concatenate((landmark, np.full(k, -1, np.intp)))
            size_px = np.concatenate((size_px, rng.uniform(2.0, 12.0, k)))
        inside_img = (xy[:, 0] >= 0) & (xy[:, 0] < camera.width) & (xy[:, 1] >= 0) & (xy[:, 1] < camera.height)
        sel = np.flatnonzero(inside_img)
        m = len(sel)
        feats = Features(xy[sel].astype(np.float32), size_px[sel].astype(np.float32),
                         rng.uniform(0.0, 360.0, m).astype(np.float32), desc[sel])
        return View(feats, landmark[sel], z, yaw)
