"""The one error tree of onboard.

Every error a user can cause or a device can raise is an :class:`OnboardError`, mixed with the
builtin it refines so callers can also catch ``ValueError``/``OSError``/``TimeoutError``.
Messages name what to fix: the config file and dotted key, the port, the map file.
The CLI maps :class:`UserInputError` subclasses to exit code 2 and everything else to 1.
"""

from __future__ import annotations


class OnboardError(Exception):
    """Base of every error onboard raises on purpose."""


class UserInputError(OnboardError):
    """Bad input from the user (config, files, arguments): exit code 2."""


class ConfigError(UserInputError, ValueError):
    """A config file, key or value is wrong; the message names file, dotted key and value."""


class InputFileError(UserInputError, ValueError):
    """An input file (image, route, run log) is missing or unreadable."""


class MapError(OnboardError):
    """The map file or the appearance graph cannot do what was asked."""


class MapFileError(MapError, UserInputError):
    """The map file is corrupt, truncated, foreign or of another schema version."""


class MapDamagedError(MapFileError):
    """A map record is damaged or beyond a limit: the message names the file (or source), the
    table and row, and what is wrong."""


class MapWriteError(MapFileError):
    """The map file cannot be written: the disk is full, or the file or its directory is read-only."""


class PlanningError(MapError):
    """No path in the appearance graph (e.g. the goal is unreachable)."""


class DriverError(OnboardError, OSError):
    """A device (robot base, pan servo, camera) failed; the message names the port/channel."""


class DriverTimeout(DriverError, TimeoutError):
    """A device did not answer within its bounded time."""


class DriverClosedError(DriverError):
    """A driver was used after ``close()``."""


class DriverUnavailable(DriverError, UserInputError):
    """An optional driver's SDK is not installed (the message says how: :mod:`onboard.extras`)."""


class SafetyStop(DriverError):
    """A safety condition (bump, cliff, wheel drop, mode drop) stopped the motors.

    ``cause``: what stopped them, e.g. a :attr:`~onboard.drivers.base.BaseSensors.hazard`
    ('bump', 'cliff', 'wheel_drop'), so a caller can tell a bump it may back away from.
    """

    def __init__(self, message: str, cause: str = "") -> None:
        super().__init__(message)
        self.cause = cause


class TeamError(OnboardError):
    """Team mapping (onboard.team) cannot do what was asked."""


class TeamMessageError(TeamError, ValueError):
    """A message from the team is malformed or beyond a bound (it is counted and dropped)."""


class TeamUnavailable(TeamError, UserInputError):
    """The team is configured but Zenoh (the team extra) is missing or cannot open its session."""
