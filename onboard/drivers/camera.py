"""Cameras: a V4L2 webcam through OpenCV, and a replay of an image folder or a video file.

:class:`V4L2Camera` asks for the configured size and frame rate, and a grabber thread keeps only
the newest frame with the clock time it arrived; :meth:`V4L2Camera.latest` raises DriverTimeout
when no frame came for ``camera.frame_timeout_s`` (an unplugged camera stops delivering; OpenCV
reports failed reads). :class:`ReplayCamera` serves the images of a folder in sorted file-name
order, or the frames of a video file, one per :meth:`pump` (the thread paces them at the
configured fps); at the end it starts over (``loop``) or raises :class:`ReplayEnded`.
"""

from __future__ import annotations

import logging
import os
import threading
import time
from pathlib import Path
from typing import TYPE_CHECKING, Any

import cv2
import numpy as np

from onboard.drivers.base import Camera, Clock, Frame
from onboard.errors import DriverError, DriverTimeout

if TYPE_CHECKING:
    from onboard.config import CameraConfig

log = logging.getLogger(__name__)

IMAGE_SUFFIXES = (".png", ".jpg", ".jpeg", ".bmp", ".pgm", ".ppm", ".tif", ".tiff")


class ReplayEnded(DriverError):
    """A non-looping replay delivered its last frame."""


def video_devices() -> list[str]:
    """The V4L2 device nodes present (/dev/video*), sorted."""
    return sorted(str(p) for p in Path("/dev").glob("video*"))


def camera_hint(device: str) -> str:
    """What to check when a V4L2 camera cannot be opened or went quiet."""
    found = video_devices()
    if not found:
        return "no /dev/video* at all: is the webcam plugged in (lsusb, dmesg | tail)?"
    if device.startswith("/dev/") and not os.path.exists(device):
        return f"{device} does not exist; found {', '.join(found)}: set camera.device"
    if device.startswith("/dev/") and not os.access(device, os.R_OK | os.W_OK):
        return "permission denied: add your user to the video group (sudo usermod -aG video $USER)"
    return f"found {', '.join(found)}; another program may hold the camera (fuser -v /dev/video*)"


def _source(device: str) -> tuple[int | str, int]:
    """A VideoCapture source and API: an index or /dev path through V4L2, any other path by file."""
    if device.isdigit():
        return int(device), cv2.CAP_V4L2
    if device.startswith("/dev/"):
        return device, cv2.CAP_V4L2
    return device, cv2.CAP_ANY


class V4L2Camera(Camera):
    """A webcam (V4L2 index or device path) read by ``cv2.VideoCapture``."""

    def __init__(self, device: str | int = 0, *, width: int = 320, height: int = 240, fps: float = 15.0,
                 frame_timeout_s: float = 2.0, clock: Clock = time.monotonic, threaded: bool = True) -> None:
        super().__init__(clock=clock, threaded=threaded)
        self.device = str(device)
        self.where = f"camera {self.device}"
        self.frame_timeout_s = frame_timeout_s
        self._frame: Frame | None = None
        self._seq = 0
        self._first = threading.Event()
        source, api = _source(self.device)
        self._cap = cv2.VideoCapture(source, api)
        if not self._cap.isOpened():
            self._cap.release()
            self._closed = True
            raise DriverError(f"camera.device {self.device}: cannot open: {camera_hint(self.device)}")
        self._cap.set(cv2.CAP_PROP_FRAME_WIDTH, width)
        self._cap.set(cv2.CAP_PROP_FRAME_HEIGHT, height)
        self._cap.set(cv2.CAP_PROP_FPS, fps)
        self._cap.set(cv2.CAP_PROP_BUFFERSIZE, 1)
        self.size = (int(self._cap.get(cv2.CAP_PROP_FRAME_WIDTH)), int(self._cap.get(cv2.CAP_PROP_FRAME_HEIGHT)))
        if self.size != (width, height):
            log.warning("%s: asked for %dx%d, the camera gives %dx%d", self.where, width, height, *self.size)
        self._start_thread(f"V4L2Camera({self.device})")

    @classmethod
    def from_config(cls, cfg: CameraConfig, *, clock: Clock = time.monotonic, threaded: bool = True) -> V4L2Camera:
        return cls(cfg.device, width=cfg.width, height=cfg.height, fps=cfg.fps, frame_timeout_s=cfg.frame_timeout_s,
                   clock=clock, threaded=threaded)

    def _pump_hook(self) -> None:
        ok, image = self._cap.read()  # blocks for up to one frame period
        if not ok or image is None:
            time.sleep(0.01)  # a lost camera fails at once: do not spin
            return
        self._seq += 1
        self._frame = Frame(image=np.ascontiguousarray(image, dtype=np.uint8), timestamp=self.clock(), seq=self._seq)
        self._first.set()

    def latest(self) -> Frame:
        """The newest frame. Threaded, the first call waits (real time) up to the frame timeout."""
        self.check()
        if self._frame is None and self._threaded:
            self._first.wait(self.frame_timeout_s)
            self.check()
        frame = self._frame
        now = self.clock()
        if frame is None:
            raise DriverTimeout(f"{self.where}: no frame yet (camera.frame_timeout_s = {self.frame_timeout_s}): "
                                f"{camera_hint(self.device)}")
        if now - frame.timestamp > self.frame_timeout_s:
            raise DriverTimeout(f"{self.where}: no new frame for {now - frame.timestamp:.1f} s "
                                f"(camera.frame_timeout_s = {self.frame_timeout_s}): unplugged? "
                                f"{camera_hint(self.device)}")
        return frame

    def _close_hook(self) -> None:
        self._cap.release()


class ReplayCamera(Camera):
    """Frames from an image folder (sorted by file name) or a video file.

    ``size`` (width, height) resizes frames that differ; ``fps`` paces the thread. Each
    :meth:`pump` moves to the next frame; :meth:`latest` returns the current one.
    """

    def __init__(self, source: str | Path, *, fps: float = 15.0, loop: bool = False,
                 size: tuple[int, int] | None = None, clock: Clock = time.monotonic, threaded: bool = True) -> None:
        super().__init__(clock=clock, threaded=threaded)
        self.source = Path(source)
        self.where = f"replay {self.source}"
        self.loop, self.size, self.fps = loop, size, fps
        self._files: list[Path] = []
        self._cap: Any = None
        if self.source.is_dir():
            self._files = sorted(p for p in self.source.iterdir() if p.suffix.lower() in IMAGE_SUFFIXES)
            if not self._files:
                self._closed = True
                raise DriverError(f"camera.device {self.source}: no images ({', '.join(IMAGE_SUFFIXES)}) in the folder")
        elif self.source.is_file():
            self._cap = cv2.VideoCapture(str(self.source), cv2.CAP_ANY)
            if not self._cap.isOpened():
                self._closed = True
                raise DriverError(f"camera.device {self.source}: not a readable video or image folder")
        else:
            self._closed = True
            raise DriverError(f"camera.device {self.source}: no such folder or video file")
        self._index = 0
        self._seq = 0
        self._frame: Frame | None = None
        self._ended = False
        self.pump()  # the first frame is there at once
        self._start_thread(f"ReplayCamera({self.source.name})", period_s=1.0 / fps)

    @classmethod
    def from_config(cls, cfg: CameraConfig, *, clock: Clock = time.monotonic, threaded: bool = True) -> ReplayCamera:
        return cls(cfg.device, fps=cfg.fps, size=(cfg.width, cfg.height), clock=clock, threaded=threaded)

    @property
    def frame_count(self) -> int | None:
        """Images in the folder, or the video's frame count as the container reports it."""
        if self._files:
            return len(self._files)
        return int(self._cap.get(cv2.CAP_PROP_FRAME_COUNT)) or None

    def _pump_hook(self) -> None:
        if self._ended:
            raise ReplayEnded(f"{self.where}: replay ended after {self._seq} frames")
        image = self._next_image()
        if image is None and self.loop and self._seq > 0:
            self._rewind()
            image = self._next_image()
        if image is None:
            self._ended = True
            raise ReplayEnded(f"{self.where}: replay ended after {self._seq} frames")
        if self.size is not None and (image.shape[1], image.shape[0]) != self.size:
            image = cv2.resize(image, self.size, interpolation=cv2.INTER_AREA)
        self._seq += 1
        self._frame = Frame(image=np.ascontiguousarray(image, dtype=np.uint8), timestamp=self.clock(), seq=self._seq)

    def _next_image(self) -> np.ndarray | None:
        if self._files:
            if self._index >= len(self._files):
                return None
            path = self._files[self._index]
            self._index += 1
            image = cv2.imread(str(path), cv2.IMREAD_COLOR)
            if image is None:
                raise DriverError(f"{self.where}: cannot read image {path.name}")
            return np.asarray(image)
        ok, image = self._cap.read()
        return np.asarray(image) if ok else None

    def _rewind(self) -> None:
        self._index = 0
        if self._cap is not None:
            self._cap.set(cv2.CAP_PROP_POS_FRAMES, 0)

    def latest(self) -> Frame:
        self.check()
        if self._frame is None:
            raise DriverTimeout(f"{self.where}: no frame yet")
        if self._ended:
            raise ReplayEnded(f"{self.where}: replay ended after {self._seq} frames")
        return self._frame

    def _close_hook(self) -> None:
        if self._cap is not None:
            self._cap.release()
