"""Where a navigation run is (its phase) and how it ended (its outcome)."""

from __future__ import annotations

from dataclasses import dataclass, field
from enum import Enum


class Phase(Enum):
    """Where the navigation is: the paper's localize / follow / recover cycle."""

    LOCALIZE = "localize"
    FOLLOW = "follow"
    SWEEP = "sweep"
    TURN = "turn"
    BACK_OFF = "back_off"
    HOP = "hop"
    DONE = "done"
    FAILED = "failed"


@dataclass
class NavigationOutcome:
    """How a navigation run ended."""

    success: bool = False
    reason: str = "running"
    waypoints: int = 0
    replans: int = 0
    sweeps: int = 0
    #: intermediate waypoints passed without servoing to them: the one after already verified
    skipped: int = 0
    #: waypoints driven to by odometry from the last one reached (the servo could not follow their view)
    hops: int = 0
    #: drives by odometry the rest of the way to the goal camera, where the metric baseline put it
    #: farther than control.goal_offset_m from the camera of a servo that had settled
    corrections: int = 0
    bumps: int = 0
    #: wheel stalls held long enough to stop the base (backed away from like a bump)
    stalls: int = 0
    #: vertices a bump showed the servo cannot drive to from where it was (planned around)
    avoided: list[int] = field(default_factory=list)
    path: list[int] = field(default_factory=list)
    #: every place accepted from a camera frame: (frame seq, vertex, "localize" | "found" | "skip"),
    #: for scoring against ground truth (simulated missions count the wrong places)
    accepted: list[tuple[int, int, str]] = field(default_factory=list)
