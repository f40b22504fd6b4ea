"""``onboard calibrate camera|pan`` end to end: real chessboard photos, the replay camera, the sim robot.

The camera case reads the OpenCV chessboard series in ../shared/data (skipped when absent) and
compares with the reference calibration shipped beside it (OpenCV's own sample calibration of
the same 13 left images: K, 5 distortion coefficients, 0.39 px).
"""

from __future__ import annotations

import json
import shutil
import subprocess
import sys
from pathlib import Path

import cv2
import pytest
import yaml

from onboard.config import load_config

ROOT = Path(__file__).resolve().parents[3]
SAMPLES = ROOT.parent / "shared" / "data" / "opencv_samples_subset"
CLI = [sys.executable, "-c", "import sys; from onboard.cli import main; sys.exit(main())"]


def onboard(*args: str) -> subprocess.CompletedProcess[str]:
    return subprocess.run([*CLI, *args], capture_output=True, text=True, timeout=300, cwd=ROOT)


@pytest.fixture
def left_images(tmp_path: Path) -> Path:
    if not (SAMPLES / "left01.jpg").is_file():
        pytest.skip(f"OpenCV chessboard samples not available at {SAMPLES} (../shared/data is not part of a clone)")
    folder = tmp_path / "left"
    folder.mkdir()
    for p in sorted(SAMPLES.glob("left*.jpg")):
        shutil.copy(p, folder / p.name)
    return folder


def reference() -> tuple[list[float], float]:
    fs = cv2.FileStorage(str(SAMPLES / "left_intrinsics.yml"), cv2.FILE_STORAGE_READ)
    K = fs.getNode("camera_matrix").mat()
    rms = fs.getNode("avg_reprojection_error").real()
    fs.release()
    return [K[0, 0], K[1, 1], K[0, 2], K[1, 2]], rms


def test_camera_calibration_matches_the_reference(left_images: Path) -> None:
    res = onboard("calibrate", "camera", str(left_images), "--board", "9x6", "--square-mm", "25", "--json")
    assert res.returncode == 0, res.stderr
    doc = json.loads(res.stdout)
    (fx, fy, cx, cy), ref_rms = reference()
    cam = doc["camera"]
    for key, ref in zip(("fx", "fy", "cx", "cy"), (fx, fy, cx, cy), strict=True):
        assert cam[key] == pytest.approx(ref, rel=0.01), key
    assert abs(doc["rms_px"] - ref_rms) <= 0.1
    assert doc["views"] == 13 and doc["rejected"] == []
    assert set(doc["per_view_rms_px"]) == {p.name for p in left_images.iterdir()}


def test_write_scales_to_the_config_and_keeps_comments(left_images: Path, tmp_path: Path) -> None:
    cfg = tmp_path / "create.yaml"
    shutil.copy(ROOT / "configs" / "create.yaml", cfg)
    before = cfg.read_text()
    res = onboard("calibrate", "camera", str(left_images), "--write", str(cfg))
    assert res.returncode == 0, res.stderr
    text = cfg.read_text()
    # every comment line and inline comment of the original is still there
    comments = [line.split("#", 1)[1].strip() for line in before.splitlines() if "#" in line]
    assert all(c in text for c in comments)
    data = yaml.safe_load(text)["camera"]
    (fx, fy, cx, _cy), _ = reference()
    assert (data["width"], data["height"]) == (320, 240)  # the config's resolution, not the images'
    assert data["fx"] == pytest.approx(fx / 2, rel=0.01) and data["fy"] == pytest.approx(fy / 2, rel=0.01)
    assert data["cx"] == pytest.approx((cx + 0.5) / 2 - 0.5, rel=0.01)
    assert len(data["distortion"]) == 5
    assert load_config(cfg).robot.kind == "create1"  # the rest of the config is intact and valid
    assert "scaled from" in res.stdout


def test_refuses_another_aspect_ratio_and_no_images(left_images: Path, tmp_path: Path) -> None:
    cfg = tmp_path / "wide.yaml"
    cfg.write_text("camera: {width: 320, height: 180, fx: 300, fy: 300, cx: 160, cy: 90}\n")
    res = onboard("calibrate", "camera", str(left_images), "--write", str(cfg))
    assert res.returncode == 2 and "aspect ratio" in res.stderr and "Traceback" not in res.stderr
    assert "fx: 300" in cfg.read_text()  # untouched
    empty = tmp_path / "empty"
    empty.mkdir()
    res = onboard("calibrate", "camera", str(empty))
    assert res.returncode == 2 and "no images" in res.stderr
    res = onboard("calibrate", "camera", str(left_images), "--board", "9x6x2")
    assert res.returncode == 2 and "--board" in res.stderr


def test_live_views_from_the_replay_camera(left_images: Path, tmp_path: Path) -> None:
    """--live takes views from the configured camera: here the replay driver serving the photos."""
    cfg = tmp_path / "replay.yaml"
    cfg.write_text(f"camera: {{kind: replay, device: {left_images}, width: 640, height: 480, fps: 30, "
                   "fx: 500, fy: 500, cx: 320, cy: 240}\n")
    res = onboard("calibrate", "camera", "--live", "--config", str(cfg), "--views", "8", "--json")
    assert res.returncode == 0, res.stderr
    doc = json.loads(res.stdout)
    assert doc["views"] == 8
    assert doc["camera"]["fx"] == pytest.approx(reference()[0][0], rel=0.03)


def test_a_replay_is_looked_at_frame_by_frame_and_its_end_stops_the_views(left_images: Path, tmp_path: Path) -> None:
    """A replay at 240 fps, paced in real time, is over (54 ms) before a few detections end; its
    frames are looked at each in turn instead. Asked for more views than its 13 images hold, the
    replay's end stops the taking, and the calibration uses every view it took: as many as the
    same frames give one by one (every image of the folder is taken or rejected with a reason)."""
    cfg = tmp_path / "replay.yaml"
    cfg.write_text(f"camera: {{kind: replay, device: {left_images}, width: 640, height: 480, fps: 240, "
                   "fx: 500, fy: 500, cx: 320, cy: 240}\n")
    res = onboard("calibrate", "camera", "--live", "--config", str(cfg), "--views", "50")
    assert res.returncode == 0, res.stderr
    taken = res.stderr.count(" taken (frame ")
    assert taken >= 8 and f"replay ended after 13 frames with {taken} views" in res.stderr
    assert f"{taken} used" in res.stdout
    assert doc_views(onboard("calibrate", "camera", "--live", "--config", str(cfg), "--views", "50", "--json")) == taken


def doc_views(res: subprocess.CompletedProcess[str]) -> int:
    assert res.returncode == 0, res.stderr
    return int(json.loads(res.stdout)["views"])


@pytest.mark.slow
def test_pan_calibration_recovers_a_known_servo_error(tmp_path: Path) -> None:
    """The simulated servo turns 0.9 x commanded + 7 deg; the camera alone must find it."""
    cfg = tmp_path / "sim-p3at.yaml"
    shutil.copy(ROOT / "configs" / "sim-p3at.yaml", cfg)
    sets = ["--set", "sim.start_x_m=3.0", "--set", "sim.start_y_m=0.9", "--set", "sim.pan_offset_deg=7",
            "--set", "sim.pan_scale=0.9"]
    res = onboard("calibrate", "pan", "--config", str(cfg), *sets, "--json", "--write", str(cfg))
    assert res.returncode == 0, res.stderr
    doc = json.loads(res.stdout)
    assert doc["scale"] == pytest.approx(0.9, rel=0.02)
    assert abs(doc["offset_deg"] - 7.0) <= 0.5
    # position = c + k * phi must now point the horn at phi: c = 90 - 1 * 7 / 0.9, k = 1 / 0.9
    written = load_config(cfg).pan
    assert written.center_position == pytest.approx(90 - 7 / 0.9, abs=0.5 / 0.9)
    assert written.position_per_deg == pytest.approx(1 / 0.9, rel=0.02)
