"""SIFT extraction and exact 2-NN ratio matching."""

from __future__ import annotations

import cv2
import numpy as np
import pytest

from onboard.errors import InputFileError
from onboard.vision.features import FeatureExtractor, knn2, match_ratio, ratio_test, read_image


def _textured(seed: int, shape: tuple[int, int] = (240, 320)) -> np.ndarray:
    rng = np.random.default_rng(seed)
    img = cv2.GaussianBlur(rng.integers(0, 256, shape, dtype=np.uint8), (0, 0), 2.0)
    for _ in range(40):
        c = tuple(int(v) for v in rng.integers(0, [shape[1], shape[0]]))
        cv2.circle(img, c, int(rng.integers(3, 20)), int(rng.integers(0, 256)), -1)
    return img


@pytest.mark.parametrize("image", [np.zeros((240, 320), np.uint8), np.full((240, 320), 128, np.uint8),
                                   np.zeros((8, 8), np.uint8), np.zeros((0, 0), np.uint8)])
def test_blank_black_and_tiny_frames_give_zero_features(image: np.ndarray) -> None:
    f = FeatureExtractor().extract(image)
    assert len(f) == 0 and f.descriptors.shape == (0, 128) and f.descriptors.dtype == np.uint8


def test_descriptors_are_lossless_uint8() -> None:
    img = _textured(0)
    f = FeatureExtractor().extract(img)
    assert len(f) > 100 and f.descriptors.dtype == np.uint8
    _, raw = cv2.SIFT_create(contrastThreshold=0.03).detectAndCompute(img, None)
    assert np.array_equal(raw, np.rint(raw)) and raw.max() <= 255  # integers 0..255 in float32
    np.testing.assert_array_equal(raw, f.descriptors.astype(np.float32))


def test_colour_and_grey_give_the_same_features() -> None:
    grey = _textured(1)
    a = FeatureExtractor().extract(grey)
    b = FeatureExtractor().extract(cv2.cvtColor(grey, cv2.COLOR_GRAY2BGR))
    np.testing.assert_array_equal(a.descriptors, b.descriptors)


def test_knn2_equals_brute_force() -> None:
    rng = np.random.default_rng(2)
    q = rng.integers(0, 256, (50, 128), dtype=np.uint8)
    t = rng.integers(0, 256, (300, 128), dtype=np.uint8)
    idx, d2 = knn2(q, t)
    full = ((q[:, None, :].astype(np.int64) - t[None, :, :].astype(np.int64)) ** 2).sum(-1)
    order = np.argsort(full, axis=1)[:, :2]
    np.testing.assert_array_equal(idx, order)
    np.testing.assert_allclose(d2, np.take_along_axis(full, order, 1), rtol=1e-5)


def test_knn2_with_one_train_row_has_no_second_neighbour() -> None:
    idx, d2 = knn2(np.zeros((2, 128), np.uint8), np.ones((1, 128), np.uint8))
    assert (idx[:, 1] == -1).all() and np.isinf(d2[:, 1]).all()
    assert not ratio_test(np.array([[1.0, 1.0]], np.float32), 0.8)[0]


def test_match_ratio_finds_the_shifted_view_one_to_one() -> None:
    img = _textured(3, (260, 340))
    a, b = img[:240, :320], img[12:252, 15:335]  # b = a shifted by (-15, -12)
    ex = FeatureExtractor()
    fa, fb = ex.extract(a), ex.extract(b)
    ia, ib = match_ratio(fa.descriptors, fb.descriptors)
    assert len(ia) > 100
    assert len(set(ib.tolist())) == len(ib)  # one-to-one
    shift = fa.xy[ia] - fb.xy[ib]
    assert np.mean(np.linalg.norm(shift - [15, 12], axis=1) < 1.0) > 0.95


def test_read_image_errors_name_the_file(tmp_path) -> None:  # type: ignore[no-untyped-def]
    with pytest.raises(InputFileError, match="no such image"):
        read_image(tmp_path / "missing.png")
    bad = tmp_path / "bad.png"
    bad.write_bytes(b"not a png")
    with pytest.raises(InputFileError, match="bad.png"):
        read_image(bad)
