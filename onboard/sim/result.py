"""What one heterogeneous mission did and how well (:mod:`onboard.sim.mission` runs it,
:mod:`onboard.sim.pictures` draws it)."""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from pathlib import Path

import numpy as np

from onboard.drivers.base import Pose2D
from onboard.loop import LoopReport
from onboard.navigation import NavigationOutcome
from onboard.sim.groundtruth import WrongPlaces
from onboard.sim.pose import CameraPose
from onboard.sim.world import World

#: success: the navigator says it reached the goal and its camera is this close to the goal camera
SUCCESS_POSITION_M = 0.10
SUCCESS_HEADING_DEG = 5.0


@dataclass(frozen=True)
class RunTiming:
    """The navigation loop's real-time account: the compute charge (``cpu_scale``), control-tick
    overruns, frames perception dropped, and the age of the observations the ticks acted on."""

    cpu_scale: float = 0.0
    ticks: int = 0
    overruns: int = 0
    dropped_frames: int = 0
    obs_age_p50_s: float | None = None
    obs_age_p95_s: float | None = None

    @classmethod
    def of(cls, report: LoopReport, cpu_scale: float) -> RunTiming:
        return cls(cpu_scale, report.ticks, report.overruns, report.dropped_frames, report.obs_age_p50_s,
                   report.obs_age_p95_s)

    def summary(self) -> dict[str, object]:
        return {"cpu_scale": self.cpu_scale, "ticks": self.ticks, "overruns": self.overruns,
                "dropped_frames": self.dropped_frames,
                "obs_age_p50_s": None if self.obs_age_p50_s is None else round(self.obs_age_p50_s, 4),
                "obs_age_p95_s": None if self.obs_age_p95_s is None else round(self.obs_age_p95_s, 4)}

    @staticmethod
    def combined(runs: list[RunTiming]) -> dict[str, object]:
        """Over missions: sums of ticks, overruns and dropped frames; median of the p50 ages, max of the p95s."""
        p50 = [r.obs_age_p50_s for r in runs if r.obs_age_p50_s is not None]
        p95 = [r.obs_age_p95_s for r in runs if r.obs_age_p95_s is not None]
        return {"cpu_scale": runs[0].cpu_scale if runs else 0.0, "ticks": sum(r.ticks for r in runs),
                "overruns": sum(r.overruns for r in runs), "dropped_frames": sum(r.dropped_frames for r in runs),
                "obs_age_p50_s_median": round(float(np.median(p50)), 4) if p50 else None,
                "obs_age_p95_s_max": round(max(p95), 4) if p95 else None}


@dataclass
class MissionResult:
    """What a mission did and how well; :meth:`summary` is the JSON the CLI prints."""

    seed: int
    mapper: str
    navigator: str
    success: bool = False
    reason: str = ""
    vertices: int = 0
    features: int = 0
    edges: int = 0
    #: the navigation's own account (waypoints, skips, hops, re-plans, sweeps, bumps, the last plan)
    navigation: NavigationOutcome = field(default_factory=NavigationOutcome)
    #: the navigation loop's overruns, dropped frames and observation ages
    timing: RunTiming = field(default_factory=RunTiming)
    final_position_error_m: float = math.nan
    final_heading_error_deg: float = math.nan
    goal_vertex: int | None = None
    sim_seconds: float = 0.0
    wall_seconds: float = 0.0
    mapping_wall_seconds: float = 0.0
    # for pictures (not in the summary)
    world: World | None = None
    mapper_trajectory: list[tuple[float, Pose2D]] = field(default_factory=list)
    navigator_trajectory: list[tuple[float, Pose2D]] = field(default_factory=list)
    goal_image: np.ndarray | None = None
    final_image: np.ndarray | None = None
    goal_pose: CameraPose | None = None
    keyframes: dict[int, tuple[float, float]] = field(default_factory=dict)  # vertex -> camera ground position
    map_path: Path | None = None
    navigation_runlog: Path | None = None
    world_name: str = "default"
    #: wrong-place acceptances by the ground truth (groundtruth.py): the navigator's, the mapper's edges
    navigation_wrong: WrongPlaces = field(default_factory=WrongPlaces)
    mapping_wrong: WrongPlaces = field(default_factory=WrongPlaces)

    def summary(self) -> dict[str, object]:
        nav = dataclasses.asdict(self.navigation)
        del nav["success"], nav["reason"]  # the mission's verdict (below) also checks the final pose
        del nav["accepted"]  # scored in wrong_place_acceptances
        return {
            "success": self.success, "reason": self.reason, "seed": self.seed, "world": self.world_name,
            "mapper": self.mapper, "navigator": self.navigator,
            "vertices": self.vertices, "features": self.features, "edges": self.edges,
            **nav, "goal_vertex": self.goal_vertex,
            "final_position_error_m": _round(self.final_position_error_m),
            "final_heading_error_deg": _round(self.final_heading_error_deg),
            "wrong_place_acceptances": {"navigation": self.navigation_wrong.summary(),
                                        "mapping": self.mapping_wrong.summary()},
            "sim_seconds": round(self.sim_seconds, 2), "wall_seconds": round(self.wall_seconds, 2),
            "timing": self.timing.summary(),
        }


def _round(x: float) -> float | None:
    return round(x, 4) if math.isfinite(x) else None
