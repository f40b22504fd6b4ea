"""Device drivers: robot bases, pan servos, cameras, and their protocol simulators.

Backends are found through registries of ``name -> "module:Class"`` (python-can's habit) and
imported on first use, so ``import onboard.drivers`` stays light and an optional SDK that is
missing (phidget22) only matters to the config that asks for it. Each backend class has
``from_config(section, *, clock, threaded)``.

    base = open_base(cfg.robot, clock=clock, threaded=False)   # -> MobileBase
    pan = open_pan(cfg.pan, clock=clock, threaded=False)       # -> PanUnit
    camera = open_camera(cfg.camera)                           # -> Camera (v4l2 | replay)
"""

from __future__ import annotations

import importlib
import time
from typing import TYPE_CHECKING, Any

from onboard.errors import ConfigError, DriverUnavailable

if TYPE_CHECKING:
    from onboard.config import CameraConfig, PanConfig, RobotConfig
    from onboard.drivers.base import Camera, Clock, MobileBase, PanUnit

#: robot.kind -> backend
BASES = {
    "create1": "onboard.drivers.create:CreateBase",
    "create2": "onboard.drivers.create:CreateBase",
    "p3at": "onboard.drivers.p3at:P3ATBase",
}
#: pan.kind -> backend
PANS = {
    "phidget": "onboard.drivers.pan:PhidgetPanServo",
    "sim": "onboard.drivers.pan:SimPanServo",
    "fixed": "onboard.drivers.pan:FixedPan",
}
#: camera.kind -> backend ("sim" cameras are rendered by onboard.sim, not opened here)
CAMERAS = {
    "v4l2": "onboard.drivers.camera:V4L2Camera",
    "replay": "onboard.drivers.camera:ReplayCamera",
}


def backend_class(registry: dict[str, str], kind: str, key: str) -> Any:
    """Import and return the class registered for ``kind``; ConfigError names ``key`` if unknown."""
    if kind not in registry:
        raise ConfigError(f"{key}: no driver for {kind!r} here (known: {', '.join(sorted(registry))})")
    module_name, _, class_name = registry[kind].partition(":")
    try:
        module = importlib.import_module(module_name)
    except ImportError as err:
        raise DriverUnavailable(f"{key} {kind!r}: driver unavailable ({err})") from err
    return getattr(module, class_name)


def open_base(cfg: RobotConfig, *, clock: Clock = time.monotonic, threaded: bool = True) -> MobileBase:
    """Connect to the mobile base a ``robot`` config section describes."""
    cls = backend_class(BASES, cfg.kind, "robot.kind")
    base: MobileBase = cls.from_config(cfg, clock=clock, threaded=threaded)
    return base


def open_pan(cfg: PanConfig, *, clock: Clock = time.monotonic, threaded: bool = True) -> PanUnit:
    """Open the pan unit a ``pan`` config section describes."""
    cls = backend_class(PANS, cfg.kind, "pan.kind")
    pan: PanUnit = cls.from_config(cfg, clock=clock, threaded=threaded)
    return pan


def open_camera(cfg: CameraConfig, *, clock: Clock = time.monotonic, threaded: bool = True) -> Camera:
    """Open the camera a ``camera`` config section describes (kinds v4l2 and replay)."""
    if cfg.kind == "sim":
        raise ConfigError("camera.kind: 'sim' cameras are rendered by the simulated world "
                          "(onboard.sim), not opened by onboard.drivers.open_camera")
    cls = backend_class(CAMERAS, cfg.kind, "camera.kind")
    camera: Camera = cls.from_config(cfg, clock=clock, threaded=threaded)
    return camera
