"""The SIFT feature budget: sparse frames are re-detected up to the budget (on the frame blurred
in proportion to its sensor noise), rich ones are untouched."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from onboard.config import SiftConfig
from onboard.vision.features import FeatureExtractor, noise_sigma
from tests.unit.vision.walls import view, wall


def test_a_rich_frame_is_not_inflated() -> None:
    img = view(wall(5, 400, 80.0), seed=1)
    plain = FeatureExtractor(SiftConfig(feature_budget=0)).extract(img)
    budget = FeatureExtractor(SiftConfig(feature_budget=300)).extract(img)
    assert len(plain) > 300
    assert np.array_equal(plain.descriptors, budget.descriptors) and np.array_equal(plain.xy, budget.xy)


def test_a_sparse_frame_reaches_the_budget_and_keeps_its_strong_features() -> None:
    img = view(wall(6, 40, 20.0), seed=2)
    plain = FeatureExtractor(SiftConfig(feature_budget=0)).extract(img)
    budget = FeatureExtractor(SiftConfig(feature_budget=120)).extract(img)
    assert len(plain) < 120 and len(budget) == 120
    # every keypoint of the default pass is among the budget's (same place, within a pixel)
    d = np.linalg.norm(plain.xy[:, None, :] - budget.xy[None, :, :], axis=2)
    assert (d.min(axis=1) < 1.0).all()


def noisy(img: np.ndarray, sigma: float, seed: int) -> np.ndarray:
    """``img`` with seeded Gaussian sensor noise of ``sigma`` grey levels added."""
    f = img.astype(np.float32) + np.random.default_rng(seed).normal(0.0, sigma, img.shape)
    return np.clip(np.rint(f), 0, 255).astype(np.uint8)


def repeatability(extractor: FeatureExtractor, scene: np.ndarray, shift_px: float) -> float:
    """Share of one noisy view's keypoints found again (within 1.5 px) in a second view, shifted
    ``shift_px`` and under other noise: features of the wall repeat, features of the noise do not."""
    a = extractor.extract(noisy(view(scene, seed=1), 3.0, 11))
    b = extractor.extract(noisy(view(scene, -shift_px, 0, seed=2), 3.0, 12))
    d = np.linalg.norm((a.xy - [shift_px, 0.0])[:, None, :] - b.xy[None, :, :], axis=2)
    return float((d.min(axis=1) < 1.5).mean())


def test_noise_sigma_reads_the_sensor_noise_not_the_wall() -> None:
    smooth = np.full((240, 320), 128.0) + cv2.GaussianBlur(
        np.random.default_rng(4).normal(0, 20, (240, 320)), (0, 0), 6)
    assert noise_sigma(np.clip(np.rint(smooth), 0, 255).astype(np.uint8)) < 0.5
    for sigma in (1.0, 3.0, 6.0):
        assert noise_sigma(noisy(smooth.astype(np.uint8), sigma, 5)) == pytest.approx(sigma, rel=0.1)


@pytest.mark.parametrize("seed", [20, 21, 22])
def test_the_sparse_pass_of_a_noisy_frame_finds_the_wall_not_the_noise(seed: int) -> None:
    """Sensor noise of 3 grey levels (the hard world's webcam) on a sparse wall: without the noise
    blur the budget fills with noise and only ~30 % of the keypoints repeat; with it ~50 %."""
    scene = wall(seed, 25, 25.0)
    denoised = repeatability(FeatureExtractor(), scene, 4.0)
    raw = repeatability(FeatureExtractor(SiftConfig(denoise_per_noise=0.0)), scene, 4.0)
    assert raw < 0.35 and denoised > 0.42


def test_a_clean_sparse_frame_is_not_blurred() -> None:
    """A frame with little noise reads below the blur's threshold: the sparse pass sees it as it is."""
    img = view(wall(6, 40, 20.0), seed=2)  # noise sigma 1
    assert np.array_equal(FeatureExtractor().extract(img).xy,
                          FeatureExtractor(SiftConfig(denoise_per_noise=0.0)).extract(img).xy)
