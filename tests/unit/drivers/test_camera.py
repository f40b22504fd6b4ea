"""Cameras: replay of folders and videos, the OpenCV capture path and its lost-camera timeout."""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from onboard.clock import SimClock
from onboard.config import config_from_dict
from onboard.drivers import open_camera
from onboard.drivers.camera import ReplayCamera, ReplayEnded, V4L2Camera
from onboard.errors import ConfigError, DriverError, DriverTimeout
from tests.integration.drivers.support import raises_within


def marked(value: int, size: tuple[int, int] = (64, 48)) -> np.ndarray:
    image = np.zeros((size[1], size[0], 3), np.uint8)
    image[:, :] = value
    return image


@pytest.fixture
def folder(tmp_path: Path) -> Path:
    for name, value in (("img10.png", 30), ("img02.png", 20), ("img01.png", 10)):
        cv2.imwrite(str(tmp_path / name), marked(value))
    (tmp_path / "notes.txt").write_text("not an image")
    return tmp_path


@pytest.fixture
def video(tmp_path: Path) -> Path:
    path = tmp_path / "clip.avi"
    writer = cv2.VideoWriter(str(path), cv2.VideoWriter_fourcc(*"MJPG"), 15.0, (64, 48))
    for value in range(0, 250, 25):
        writer.write(marked(value))
    writer.release()
    return path


def test_replay_folder_in_sorted_order_then_ends(folder: Path) -> None:
    clock = SimClock()
    cam = ReplayCamera(folder, clock=clock, threaded=False)
    seen = [int(cam.latest().image[0, 0, 0])]
    for _ in range(2):
        clock.advance(0.1)
        cam.pump()
        frame = cam.latest()
        seen.append(int(frame.image[0, 0, 0]))
    assert seen == [10, 20, 30] and frame.seq == 3 and frame.timestamp == pytest.approx(0.2)
    with pytest.raises(ReplayEnded, match="after 3 frames"):
        cam.pump()
    with pytest.raises(ReplayEnded):
        cam.latest()
    cam.close()


def test_replay_loops_and_resizes(folder: Path) -> None:
    cam = ReplayCamera(folder, loop=True, size=(32, 24), threaded=False)
    values = [int(cam.latest().image[0, 0, 0])]
    for _ in range(4):
        cam.pump()
        values.append(int(cam.latest().image[0, 0, 0]))
    assert values == [10, 20, 30, 10, 20]
    assert cam.latest().image.shape == (24, 32, 3)
    cam.close()


def test_replay_video_file(video: Path) -> None:
    cam = ReplayCamera(video, threaded=False)
    values = [int(cam.latest().image[20, 30, 1])]
    with pytest.raises(ReplayEnded):
        while True:
            cam.pump()
            values.append(int(cam.latest().image[20, 30, 1]))
    assert len(values) == 10
    assert values == pytest.approx(list(range(0, 250, 25)), abs=6)  # MJPG is lossy
    cam.close()


def test_replay_threaded_ends_through_check(folder: Path) -> None:
    cam = ReplayCamera(folder, fps=200.0)
    err = raises_within(cam.latest, ReplayEnded, timeout=3.0)
    assert "replay ended" in str(err)
    cam.close()


def test_replay_bad_sources(tmp_path: Path) -> None:
    with pytest.raises(DriverError, match="no such folder"):
        ReplayCamera(tmp_path / "missing")
    with pytest.raises(DriverError, match="no images"):
        ReplayCamera(tmp_path)


def test_capture_grabber_keeps_latest_and_times_out_when_frames_stop(video: Path) -> None:
    # a video file through the same VideoCapture path a webcam uses; when it ends, frames stop
    cam = V4L2Camera(str(video), width=64, height=48, fps=15.0, frame_timeout_s=0.2)
    err = raises_within(cam.latest, DriverTimeout, timeout=5.0)
    assert "no new frame" in str(err) and str(video) in str(err)
    assert cam._frame is not None and cam._frame.seq == 10  # every frame went through, the newest kept
    cam.close()
    cam.close()


def test_capture_unthreaded_pump(video: Path) -> None:
    clock = SimClock()
    cam = V4L2Camera(str(video), frame_timeout_s=1.0, clock=clock, threaded=False)
    cam.pump()
    cam.pump()
    assert cam.latest().seq == 2
    clock.advance(1.5)
    with pytest.raises(DriverTimeout):
        cam.latest()
    cam.close()


def test_capture_missing_device_is_a_clear_error() -> None:
    with pytest.raises(DriverError, match="camera.device /dev/video97: cannot open"):
        V4L2Camera("/dev/video97", frame_timeout_s=0.1)


def test_open_camera_kinds(folder: Path) -> None:
    cfg = config_from_dict({"camera": {"kind": "replay", "device": str(folder), "width": 32, "height": 24}})
    cam = open_camera(cfg.camera, threaded=False)
    assert cam.latest().image.shape == (24, 32, 3)
    cam.close()
    with pytest.raises(ConfigError, match="rendered"):
        open_camera(config_from_dict({"camera": {"kind": "sim"}}).camera)
