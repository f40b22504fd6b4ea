"""What every protocol simulator shares: time, ground truth, the byte pipes, fault injection.

A simulator is a pure state machine. :meth:`SimRobot.feed` consumes the bytes a host sent and may
answer at once (sync replies, sensor queries); :meth:`SimRobot.advance` integrates the unicycle
kinematics over the *given* ``dt`` and emits time-driven output (streams, SIPs) at its protocol's
period, on a fixed grid of simulated time. Output waits in a buffer until a transport (pty, TCP,
``simwire://``) takes it with :meth:`SimRobot.read_output`. All methods are thread-safe.

Ground truth for a simulated world: :attr:`SimRobot.true_pose` (world frame, metres and radians;
settable, e.g. to place the robot or to hold it against a wall) and :attr:`SimRobot.wheel_speeds`.
The world's walls reach range sensors (the P3-AT's sonar) through :attr:`SimRobot.ray_cast`.
"""

from __future__ import annotations

import math
import random
import threading
from abc import ABC, abstractmethod
from collections.abc import Callable, Iterable, Sequence

from onboard.drivers.base import Pose2D
from onboard.drivers.odometry import advance_pose

#: horizontal rays from (x, y) at absolute angles (world frame, m and rad) -> the distance each
#: travels to the first wall (inf: no echo). A simulated world's walls, as range sensors see them.
RayCast = Callable[[float, float, Sequence[float]], Iterable[float]]


class SimRobot(ABC):
    """Base of the protocol simulators."""

    #: seconds of simulated time between two time-driven outputs (stream frame, SIP)
    period_s: float = 0.1

    def __init__(self, *, start_pose: Pose2D | None = None, seed: int = 0, slip_std: float = 0.0) -> None:
        self._cond = threading.Condition(threading.RLock())
        self._out = bytearray()
        self._ticks = 0
        #: seconds of simulated time since creation
        self.time = 0.0
        #: where the robot really is (world frame); the robot's own odometry does not see slip
        self.true_pose = start_pose if start_pose is not None else Pose2D()
        self.rng = random.Random(seed)
        #: per-step relative noise on the true motion (wheel slip); 0 = odometry is exact
        self.slip_std = slip_std
        #: True: the robot still listens but sends nothing (a broken TX line, a wedged robot)
        self.silent = False
        #: True: the link is gone both ways; transports hang up (pty, TCP) or raise (simwire)
        self.disconnected = False
        self.bytes_received = 0
        #: the walls range sensors see (set by a simulated world); None: nothing echoes
        self.ray_cast: RayCast | None = None
        #: how the host reaches the robot: "serial" (a pty or simwire://, as a cable) or "tcp"
        #: (as ARIA reaches AMRISim); set by the transport
        self.link = "serial"

    # host side ---------------------------------------------------------------------------------

    def feed(self, data: bytes) -> None:
        """Consume bytes the host sent (ignored while disconnected)."""
        with self._cond:
            if self.disconnected or not data:
                return
            self.bytes_received += len(data)
            self._feed(bytes(data))

    def advance(self, dt: float) -> None:
        """Let ``dt`` seconds of simulated time pass: kinematics, then periodic output on the grid."""
        if not dt >= 0 or not math.isfinite(dt):
            raise ValueError(f"advance needs a finite dt >= 0, got {dt!r}")
        with self._cond:
            end = self.time + dt
            while (self._ticks + 1) * self.period_s <= end + 1e-12:
                self._ticks += 1
                tick_t = self._ticks * self.period_s
                self._integrate(max(0.0, tick_t - self.time))
                self.time = tick_t
                self._tick()
            self._integrate(max(0.0, end - self.time))
            self.time = end

    def read_output(self, max_bytes: int | None = None, timeout: float = 0.0) -> bytes:
        """Take buffered output, waiting up to ``timeout`` real seconds for some to appear."""
        with self._cond:
            if not self._out and timeout > 0:
                self._cond.wait_for(lambda: bool(self._out) or self.disconnected, timeout)
            n = len(self._out) if max_bytes is None else min(max_bytes, len(self._out))
            data = bytes(self._out[:n])
            del self._out[:n]
            return data

    @property
    def pending_output(self) -> int:
        """Bytes waiting to be read by the host."""
        return len(self._out)

    # fault injection ---------------------------------------------------------------------------

    def inject_garbage(self, data: bytes | int) -> None:
        """Put bytes on the wire before the next output (an int = that many seeded random bytes)."""
        blob = bytes(self.rng.randrange(256) for _ in range(data)) if isinstance(data, int) else data
        self._emit(blob)

    def disconnect(self) -> None:
        """Unplug the cable: no more bytes either way."""
        with self._cond:
            self.disconnected = True
            self._cond.notify_all()

    def reconnect(self) -> None:
        """Plug the cable back in (simwire and TCP; a pty that hung up stays gone)."""
        with self._cond:
            self.disconnected = False

    # for subclasses ----------------------------------------------------------------------------

    @property
    @abstractmethod
    def wheel_speeds(self) -> tuple[float, float]:
        """(left, right) wheel speeds in m/s the robot is driving at now."""

    @abstractmethod
    def set_bump(self, left: bool = False, right: bool = False) -> None:
        """Press (True) or release the left / right side of the bumper; held until changed."""

    @abstractmethod
    def set_wheel_stall(self, left: bool = False, right: bool = False) -> None:
        """Report the left / right wheel motor stalled (working against a load), as the robot's
        own protocol does; held until changed."""

    @abstractmethod
    def _feed(self, data: bytes) -> None:
        """Protocol parsing and immediate replies."""

    @abstractmethod
    def _integrate(self, h: float) -> None:
        """Move for ``h`` seconds at the current speeds (truth and the robot's own sensors)."""

    @abstractmethod
    def _tick(self) -> None:
        """Periodic output at a multiple of ``period_s``."""

    def _emit(self, data: bytes) -> None:
        with self._cond:
            if self.silent or self.disconnected:
                return
            self._out += data
            self._cond.notify_all()

    def _move_truth(self, v: float, omega: float, h: float) -> None:
        """Advance :attr:`true_pose` at (v m/s, omega rad/s) for h seconds, with wheel slip noise."""
        if h <= 0:
            return
        if self.slip_std > 0:
            v *= 1.0 + self.rng.gauss(0.0, self.slip_std)
            omega *= 1.0 + self.rng.gauss(0.0, self.slip_std)
        self.true_pose = advance_pose(self.true_pose, v * h, omega * h)
