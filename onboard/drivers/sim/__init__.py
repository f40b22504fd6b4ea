"""Protocol-level simulated robots: the real wire protocol on top of unicycle kinematics.

* :class:`SimCreate` (``"create1"`` / ``"create2"``) speaks the iRobot Open Interface,
  :class:`SimP3AT` speaks ARCOS. Both are pure state machines stepped by ``advance(dt)``.
* Transports: :class:`PtyServer` and :class:`TcpServer` serve one in real time (``onboard sim
  device``); ``simwire://NAME`` (registered here as a pyserial URL handler) wires one into the
  same process, stepped by a mission's simulated clock::

      sim = SimCreate("create2", start_pose=Pose2D(1.0, 2.0, 0.0))
      register_simulator("robot", sim)
      base = CreateBase("simwire://robot", model="create2", threaded=False, clock=clock)
      for each tick: sim.advance(dt); clock.advance(dt); base.pump(); base.drive(v, w)
      sim.true_pose  # where the robot really is
"""

from __future__ import annotations

import serial

from onboard.drivers.sim.create import SimCreate
from onboard.drivers.sim.device import SimRobot
from onboard.drivers.sim.p3at import SimP3AT
from onboard.drivers.sim.protocol_simwire import register_simulator, registered_simulator, unregister_simulator
from onboard.drivers.sim.serve import PtyServer, RealTimeServer, TcpServer

if __name__ not in serial.protocol_handler_packages:
    serial.protocol_handler_packages.append(__name__)


def make_simulator(kind: str, *, seed: int = 0, **kwargs: object) -> SimRobot:
    """A simulator by robot kind: create1, create2 or p3at (keyword arguments go to its class)."""
    if kind in ("create1", "create2"):
        return SimCreate(kind, seed=seed, **kwargs)  # type: ignore[arg-type]
    if kind == "p3at":
        return SimP3AT(seed=seed, **kwargs)  # type: ignore[arg-type]
    raise ValueError(f"unknown simulated robot {kind!r} (create1, create2 or p3at)")


__all__ = [
    "PtyServer", "RealTimeServer", "SimCreate", "SimP3AT", "SimRobot", "TcpServer", "make_simulator",
    "register_simulator", "registered_simulator", "unregister_simulator",
]
