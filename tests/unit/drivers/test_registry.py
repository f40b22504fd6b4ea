"""The driver registry: kinds resolve to backends on first use, and importing stays light."""

from __future__ import annotations

import subprocess
import sys

import pytest

from onboard.clock import SimClock
from onboard.config import config_from_dict
from onboard.drivers import BASES, backend_class, open_base
from onboard.drivers.create import CreateBase
from onboard.drivers.p3at import P3ATBase
from onboard.drivers.sim import make_simulator, register_simulator, unregister_simulator
from onboard.errors import ConfigError, DriverError, DriverUnavailable


def test_import_is_light() -> None:
    code = "import sys, onboard.drivers; print(sorted(m for m in ('serial', 'cv2', 'numpy', 'Phidget22') " \
           "if m in sys.modules))"
    out = subprocess.run([sys.executable, "-c", code], capture_output=True, text=True, check=True).stdout
    assert out.strip() == "[]"


@pytest.mark.parametrize("kind", sorted(BASES))
def test_open_base_from_config_over_simwire(kind: str) -> None:
    sim = make_simulator(kind)
    url = register_simulator(f"registry-{kind}", sim)
    try:
        cfg = config_from_dict({"robot": {"kind": kind, "port": url, "receive_timeout_s": 0.5}})
        base = open_base(cfg.robot, clock=SimClock(), threaded=False)
        assert isinstance(base, P3ATBase if kind == "p3at" else CreateBase)
        assert base.limits.max_speed_m_s == cfg.robot.max_speed_m_s
        assert base.receive_timeout_s == 0.5
        base.close()
    finally:
        unregister_simulator(f"registry-{kind}")


def test_unknown_and_unavailable_backends() -> None:
    with pytest.raises(ConfigError, match="robot.kind: no driver for 'roomba'"):
        backend_class(BASES, "roomba", "robot.kind")
    with pytest.raises(DriverUnavailable, match="no_such_module"):
        backend_class({"x": "onboard.drivers.no_such_module:X"}, "x", "pan.kind")


def test_unregistered_simwire_port_is_a_clear_error() -> None:
    cfg = config_from_dict({"robot": {"kind": "create2", "port": "simwire://nobody"}})
    with pytest.raises(DriverError, match="no simulator registered under 'nobody'"):
        open_base(cfg.robot, threaded=False)
