"""Epipolar geometry on real frames with motion-capture ground truth (TUM fr3, CC BY 4.0,
Sturm et al., IROS 2012), and the ``onboard geometry`` command.

Measured on the 42 pairs of up to 3 frames apart with a baseline >= 0.1 m: the angle between the
estimated and the true baseline direction (the epipole's ray) has median 0.73 deg / p90 1.9 deg
with the calibrated E (USAC_ACCURATE + LM polish), against 1.05 / 4.6 deg for an uncalibrated F by
MAGSAC and 3.3 / 18 deg by classic RANSAC. The ground truth itself carries 1-3 px of error.
"""

from __future__ import annotations

import itertools
import json
import subprocess
import sys
from pathlib import Path

import numpy as np
import pytest

from onboard.vision.features import FeatureExtractor, read_image
from onboard.vision.geometry import RansacParams, epipoles
from onboard.vision.pairs import pair_geometry
from tests.tum import TUM_CAMERA, relative_pose, tum_frames

REPO = Path(__file__).resolve().parents[2]


def _baseline_angle_errors(calibrated: bool, method: str) -> np.ndarray:
    frames = tum_frames()
    ex = FeatureExtractor()
    feats = [ex.extract(read_image(f.path)) for f in frames]
    k_inv = np.linalg.inv(TUM_CAMERA.K)
    errors = []
    for i, j in itertools.combinations(range(len(frames)), 2):
        T = relative_pose(frames[i], frames[j])
        if j - i > 3 or np.linalg.norm(T[:3, 3]) < 0.1:
            continue
        cams = (TUM_CAMERA, TUM_CAMERA) if calibrated else (None, None)
        pg = pair_geometry(feats[i], feats[j], RansacParams(method=method), 0.8, *cams)
        assert pg.F is not None, f"pair {i}-{j}: {pg.status}"
        ray = k_inv @ epipoles(pg.F)[0]
        truth = T[:3, 3]
        cos = abs(ray @ truth) / (np.linalg.norm(ray) * np.linalg.norm(truth))
        errors.append(np.degrees(np.arccos(min(1.0, cos))))
    return np.array(errors)


def test_calibrated_epipoles_match_ground_truth() -> None:
    err = _baseline_angle_errors(True, "accurate")
    assert len(err) >= 40
    assert np.median(err) < 1.5 and np.percentile(err, 90) < 4.0  # measured 0.73 / 1.9 deg


def test_calibrated_estimate_beats_uncalibrated_ransac() -> None:
    e_err = _baseline_angle_errors(True, "accurate")
    f_err = _baseline_angle_errors(False, "ransac")
    assert np.median(f_err) > 2.0 * np.median(e_err)


def _cli(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([sys.executable, "-m", "onboard", *args], capture_output=True, text=True, timeout=120)


def test_geometry_command_json_and_drawing(tmp_path) -> None:  # type: ignore[no-untyped-def]
    frames = tum_frames()
    out = tmp_path / "pair.png"
    r = _cli("geometry", str(frames[0].path), str(frames[2].path), "--intrinsics", "535.4,539.2,320.1,247.6",
             "--json", "--draw", str(out))
    assert r.returncode == 0, r.stderr
    doc = json.loads(r.stdout)
    assert doc["status"] == "ok" and doc["inliers"] >= 100 and doc["matches"] >= doc["inliers"]
    assert np.array(doc["F"]).shape == (3, 3)
    # epipole_a is the image of B's camera centre in A: compare with the ground truth direction
    T = relative_pose(frames[0], frames[2])
    truth = TUM_CAMERA.K @ T[:3, 3]
    ray = np.linalg.inv(TUM_CAMERA.K) @ np.array([*doc["epipole_a"], 1.0])
    cos = abs(ray @ T[:3, 3]) / np.linalg.norm(ray) / np.linalg.norm(T[:3, 3])
    assert np.degrees(np.arccos(min(1.0, cos))) < 3.0, (doc["epipole_a"], truth[:2] / truth[2])
    assert out.stat().st_size > 10_000


@pytest.mark.parametrize(("args", "needle"), [
    (("missing_a.png", "missing_b.png"), "no such image file"),
    (("{img}", "{img}", "--intrinsics", "1,2"), "--intrinsics"),
    (("{img}", "{img}", "--config", str(REPO / "configs" / "create.yaml")), "camera.width/height are 320x240"),
])
def test_geometry_command_bad_input_exits_2(args: tuple[str, ...], needle: str) -> None:
    img = str(tum_frames()[0].path)
    r = _cli("geometry", *(a.format(img=img) for a in args))
    assert r.returncode == 2 and needle in r.stderr and "Traceback" not in r.stderr
