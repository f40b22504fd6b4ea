"""Synthetic two-view scenes with known K, R, T (seeded), shared by the vision tests."""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from onboard.vision.camera import CameraModel, rot_y, tilt_rotation


@dataclass(frozen=True)
class Scene:
    cam_a: CameraModel
    cam_b: CameraModel
    pix_a: np.ndarray  # (N, 2) observed pixels in a (noisy)
    pix_b: np.ndarray  # (N, 2) observed pixels in b (noisy, outliers first)
    n_outliers: int
    C_b: np.ndarray  # centre of b in a's LEVEL frame
    R_b: np.ndarray  # level-b -> level-a rotation (yaw)

    def true_epipole_a_canonical(self) -> np.ndarray:
        """The image of b's centre in a's canonical (level) camera: C_b / z."""
        return self.C_b[:2] / self.C_b[2]

    def true_epipole_b_canonical(self) -> np.ndarray:
        c = -self.R_b.T @ self.C_b
        return c[:2] / c[2]


def to_camera(points_level_a: np.ndarray, centre: np.ndarray, r_level: np.ndarray, cam: CameraModel) -> np.ndarray:
    """Points in a's level frame -> the (tilted) camera frame of a camera at ``centre``."""
    level = (points_level_a - centre) @ r_level  # r_level^T (P - C)
    return level @ tilt_rotation(cam.tilt_rad)  # level -> tilted: R_tilt^T p


def make_scene(seed: int, cam_a: CameraModel, cam_b: CameraModel, *, n: int = 300, noise_px: float = 0.5,
               outliers: float = 0.3, C_b: tuple[float, float, float] = (0.3, 0.1, 1.0),
               yaw_b_deg: float = 8.0) -> Scene:
    """Random points seen by both cameras, pixel noise, and a share of outlier matches."""
    rng = np.random.default_rng(seed)
    centre = np.asarray(C_b, float)
    R_b = rot_y(np.radians(yaw_b_deg))
    pts: list[np.ndarray] = []
    while sum(len(p) for p in pts) < n:
        uv = rng.uniform([0, 0], [cam_a.width, cam_a.height], (4 * n, 2))
        depth = rng.uniform(2.5, 9.0, 4 * n)
        rays = np.column_stack((cam_a.normalize(uv), np.ones(len(uv))))
        P_tilted = rays * depth[:, None]
        P_level = P_tilted @ tilt_rotation(cam_a.tilt_rad).T
        _, ok_a = cam_a.project_camera_points(to_camera(P_level, np.zeros(3), np.eye(3), cam_a))
        _, ok_b = cam_b.project_camera_points(to_camera(P_level, centre, R_b, cam_b))
        pts.append(P_level[ok_a & ok_b])
    P = np.concatenate(pts)[:n]
    pa, _ = cam_a.project_camera_points(to_camera(P, np.zeros(3), np.eye(3), cam_a))
    pb, _ = cam_b.project_camera_points(to_camera(P, centre, R_b, cam_b))
    pa = pa + rng.normal(0.0, noise_px, pa.shape)
    pb = pb + rng.normal(0.0, noise_px, pb.shape)
    k = round(outliers * n)
    pb[:k] = rng.uniform([0, 0], [cam_b.width, cam_b.height], (k, 2))
    return Scene(cam_a, cam_b, pa, pb, k, centre, R_b)
