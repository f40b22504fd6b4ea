"""The one teleop interface: the latest (v, omega) command, or None = stop, at a given time."""

from __future__ import annotations

from abc import ABC, abstractmethod

from onboard.teleop.bindings import Twist


class TeleopSource(ABC):
    """Where teleop commands come from (keyboard, gamepad, a script).

    The loop calls :meth:`command` once a tick with the clock's time; None means stop the
    motors. ``done`` turns True when the session is over (the operator quit, the script ended,
    the device went away), with ``reason`` saying why; the application then ends the run.
    ``close()`` is safe twice and restores whatever the source changed (e.g. the terminal).
    """

    done: bool = False
    reason: str | None = None

    @abstractmethod
    def command(self, now: float) -> Twist | None:
        """The command to apply at clock time ``now`` (None = stop)."""

    def close(self) -> None:
        """Release the input device; safe twice."""

    def _finish(self, reason: str) -> None:
        if not self.done:
            self.done, self.reason = True, reason

    def __enter__(self) -> TeleopSource:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()
