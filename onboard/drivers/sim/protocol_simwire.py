"""pyserial URL handler ``simwire://NAME``: a serial port wired to an in-process simulator.

The real drivers open ``serial.serial_for_url("simwire://NAME")`` and talk to the simulator
registered under NAME with :func:`register_simulator`. Host writes are fed to the simulator
synchronously (its immediate replies are ready at once); its time-driven output is buffered for
reads, and simulated time passes only when the owner calls ``sim.advance(dt)``. So a mission on a
simulated clock steps robot, driver and world deterministically. A read with a timeout waits
(in real time) for output another thread produces; ``sim.disconnect()`` makes reads and writes
raise SerialException, as an unplugged USB adapter does.
"""

from __future__ import annotations

import threading
import time
import urllib.parse
from typing import Any

from serial.serialutil import PortNotOpenError, SerialBase, SerialException

from onboard.drivers.sim.device import SimRobot

_registry: dict[str, SimRobot] = {}
_registry_lock = threading.Lock()


def register_simulator(name: str, sim: SimRobot) -> str:
    """Make ``sim`` reachable as ``simwire://name``; returns that URL. Replaces an earlier one."""
    if not name or "/" in name:
        raise ValueError(f"simulator name must be non-empty without '/', got {name!r}")
    with _registry_lock:
        _registry[name] = sim
    return f"simwire://{name}"


def unregister_simulator(name: str) -> None:
    """Forget the simulator registered under ``name`` (no error if there is none)."""
    with _registry_lock:
        _registry.pop(name, None)


def registered_simulator(name: str) -> SimRobot | None:
    with _registry_lock:
        return _registry.get(name)


class Serial(SerialBase):
    """The pyserial port class for ``simwire://`` URLs."""

    def __init__(self, *args: Any, **kwargs: Any) -> None:
        self._sim: SimRobot | None = None
        super().__init__(*args, **kwargs)

    def open(self) -> None:
        if self._sim is not None:
            raise SerialException("Port is already open.")
        if self._port is None:
            raise SerialException("Port must be configured before it can be used.")
        name = self._name_from_url(str(self._port))
        sim = registered_simulator(name)
        if sim is None:
            raise SerialException(f"simwire://{name}: no simulator registered under {name!r} "
                                  "(onboard.drivers.sim.register_simulator)")
        self._sim = sim
        self.is_open = True

    @staticmethod
    def _name_from_url(url: str) -> str:
        parts = urllib.parse.urlsplit(url)
        if parts.scheme.lower() != "simwire" or not parts.netloc:
            raise SerialException(f"expected simwire://NAME, got {url!r}")
        return parts.netloc

    def close(self) -> None:
        self.is_open = False
        self._sim = None

    def _reconfigure_port(self, *args: Any, **kwargs: Any) -> None:
        """Baud rate and framing mean nothing on a simulated wire."""

    def _live(self) -> SimRobot:
        if self._sim is None:
            raise PortNotOpenError()
        if self._sim.disconnected:
            raise SerialException(f"{self.portstr}: device disconnected")
        return self._sim

    @property
    def in_waiting(self) -> int:
        return self._live().pending_output

    def read(self, size: int = 1) -> bytes:
        sim = self._live()
        timeout = self._timeout
        deadline = None if timeout is None else time.monotonic() + timeout
        data = bytearray()
        while len(data) < size:
            wait = 1.0 if deadline is None else max(0.0, deadline - time.monotonic())
            data += sim.read_output(size - len(data), timeout=wait)
            sim = self._live()
            if deadline is not None and time.monotonic() >= deadline:
                break
        return bytes(data)

    def write(self, data: bytes | bytearray | memoryview) -> int:
        payload = bytes(data)
        self._live().feed(payload)
        return len(payload)

    def reset_input_buffer(self) -> None:
        self._live().read_output()

    def reset_output_buffer(self) -> None:
        """Writes are delivered synchronously: nothing is ever queued."""

    def flush(self) -> None:
        """Writes are delivered synchronously."""

    @property
    def out_waiting(self) -> int:
        return 0

    def _update_break_state(self) -> None:
        """No break line on a simulated wire."""

    def _update_rts_state(self) -> None:
        """No RTS line on a simulated wire."""

    def _update_dtr_state(self) -> None:
        """No DTR line on a simulated wire."""

    @property
    def cts(self) -> bool:
        return True

    @property
    def dsr(self) -> bool:
        return True

    @property
    def ri(self) -> bool:
        return False

    @property
    def cd(self) -> bool:
        return True
