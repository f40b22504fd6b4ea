"""Heterogeneous two-robot missions in the rendered world (paper V-B, simulated).

A mission: the *mapper* robot is driven along the corridor loop by a (simulated) person and
builds the map through the real mapping loop; a goal image is taken by the mapper's camera at
one of its keyframes; the *navigator*, a different robot with another camera height, tilt and
intrinsics, starts elsewhere, is shown the goal image, localizes, plans and drives there through
the real navigation loop. Both run the drivers, vision and control that run on robots, on a
simulated clock, reproducibly by seed. The score compares the navigator's final camera with the
camera that took the goal image, and counts the places accepted wrongly by the ground truth
(:mod:`onboard.sim.groundtruth`): the navigator's localizations and the mapper's edges.

The world is ``default`` or ``hard`` (:func:`onboard.sim.world.make_world`; issue 12): the hard
world's mapping and navigating runs see different lighting through a webcam with motion blur,
auto-exposure and noise (:func:`onboard.sim.camera_effects.run_conditions`).
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import multiprocessing
import re
import shutil
import tempfile
import time
from collections.abc import Callable, Iterator, Sequence
from dataclasses import dataclass, field
from pathlib import Path

import cv2
import numpy as np

from onboard.app import LoopSettings, goal_query, run_mapping, run_navigation
from onboard.clock import SimClock
from onboard.config import Config
from onboard.drivers.base import Pose2D
from onboard.errors import PlanningError
from onboard.navigation import NavigationOutcome
from onboard.perception_worker import CostMeter
from onboard.sim.camera_effects import run_conditions, still_image
from onboard.sim.groundtruth import Covisibility, WrongPlaces, mapping_wrong_links, navigation_wrong_places, pose_error
from onboard.sim.pictures import write_mission_pictures
from onboard.sim.pose import CameraPose
from onboard.sim.result import SUCCESS_HEADING_DEG, SUCCESS_POSITION_M, MissionResult, RunTiming
from onboard.sim.rig import RouteTeleop, SimRig
from onboard.sim.robots import ROBOTS, robot_config
from onboard.sim.world import World, make_world
from onboard.team.ingest import TeamIngest, join_team
from onboard.vision.camera import CameraModel
from onboard.vision.mapping import Mapper

#: mapping drives at this speed (m/s) and frame rate (Hz)
MAPPING_SPEED = 0.25
MAPPING_HZ = 5.0
#: and turns at most this fast (rad/s), as a person mapping a plain corridor turns slowly at its
#: corners. Measured (issue 12): at the robots' 1 rad/s a frame turned 10 deg from the one before,
#: blurred by 6-12 px, and in the hard world the maps of the south-east and north-west corners
#: broke in two (3 of 4, Create and P3-AT); at 0.4 rad/s (5 deg a frame at MAPPING_HZ) the
#: south-east corner held for both, the north-west one still breaks on a blank stretch of wall
MAPPING_TURN_RATE = 0.4
#: simulated time limits
MAPPING_MAX_S = 400.0
NAVIGATION_MAX_S = 600.0
#: spacing of World.loop_route's points (m)
ROUTE_SPACING_M = 0.5


def loop_status(progress: Callable[[str], None] | None) -> Callable[[str], None] | None:
    """Where a mission's loops send their periodic status lines: ``progress.status`` when the
    progress sink has one (the CLI's updating line), else ``progress`` itself."""
    return getattr(progress, "status", progress)


def _route_start(route: list[tuple[float, float]]) -> Pose2D:
    (x0, y0), (x1, y1) = route[0], route[1]
    return Pose2D(x0, y0, math.atan2(y1 - y0, x1 - x0))


def build_map(world: World, cfg: Config, map_path: Path, route: list[tuple[float, float]], *, seed: int,
              runlog: Path | None = None, bump_at_s: Sequence[float] = (), cpu_scale: float = 0.0,
              progress: Callable[[str], None] | None = None,
              settle: Callable[[TeamIngest], None] | None = None) -> tuple[SimRig, dict[int, CameraPose], float]:
    """Drive the mapper along ``route`` through the real mapping loop.

    Returns the rig (closed), the true camera pose of every keyframe vertex it inserted itself,
    and the simulated seconds it took. ``bump_at_s``: times (s) at which the bumper is pressed
    (as in :func:`navigate_mission`). ``cpu_scale``: perception's compute charged (see
    LoopSettings). With ``cfg.team`` on the robot maps in its team (:mod:`onboard.team`), and
    ``settle`` runs on the team's ingest after the loop, before the map closes.
    """
    cfg = dataclasses.replace(cfg, control=dataclasses.replace(cfg.control, loop_hz=MAPPING_HZ))
    clock = SimClock()
    lighting, effects = run_conditions(world, navigating=False)
    rig = SimRig("mapper", cfg, world, clock, _route_start(route), seed=seed, lighting=lighting, effects=effects)
    rig.scripted_bumps = sorted(bump_at_s)
    poses: dict[int, CameraPose] = {}
    try:
        mapper = Mapper.open(map_path, rig.cfg)
        try:
            teleop = RouteTeleop(rig, route[1:], MAPPING_SPEED, min(MAPPING_TURN_RATE, cfg.robot.max_turn_rate_rad_s))
            settings = LoopSettings(clock, simulated=True, max_seconds=MAPPING_MAX_S, runlog_path=runlog,
                                    on_status=loop_status(progress), cpu_scale=cpu_scale)
            with join_team(rig.cfg, mapper) as team:
                run_mapping(rig.robot, mapper, teleop, settings, team.after_job if team else None)
                if team is not None and settle is not None:
                    settle(team)
            frame_poses = rig.camera.poses
            received = set(mapper.store.origins().values())  # a team mate's frames are not ours
            for v in range(mapper.n_vertices):
                if v in received:
                    continue
                match = re.fullmatch(r"frame (\d+)", mapper.vertex(v).source)
                if match and int(match.group(1)) in frame_poses:
                    poses[v] = frame_poses[int(match.group(1))]
        finally:
            mapper.close()
    finally:
        rig.close()
    return rig, poses, clock.now()


def navigator_start(world: World, rng: np.random.Generator, route: list[tuple[float, float]],
                    radius: float) -> Pose2D:
    """A start near the explored corridor: a route point, a small offset, a heading near the route's."""
    for _ in range(1000):
        k = int(rng.integers(0, len(route) - 1))
        (x0, y0), (x1, y1) = route[k], route[k + 1]
        heading = math.atan2(y1 - y0, x1 - x0) + float(rng.choice([0.0, math.pi]))
        x = x0 + float(rng.uniform(-0.25, 0.25))
        y = y0 + float(rng.uniform(-0.25, 0.25))
        if world.is_free(x, y, radius + 0.05):
            return Pose2D(x, y, heading + float(rng.uniform(-0.5, 0.5)))
    raise RuntimeError("no free start pose near the route")


#: a mission's own choice of goal vertex and navigator start (world, built map, navigator config, seeded rng)
GoalChoice = Callable[[World, "BuiltMap", Config, np.random.Generator], tuple[int, Pose2D]]


@dataclass
class BuiltMap:
    """A map the mapper robot built, with the ground truth the missions score against."""

    kind: str
    path: Path
    route: list[tuple[float, float]]
    keyframe_poses: dict[int, CameraPose]
    camera: CameraModel
    trajectory: list[tuple[float, Pose2D]]
    sim_seconds: float
    wall_seconds: float
    world: str = "default"
    #: the mapper's verified edges between keyframes, scored against ground truth
    wrong_links: WrongPlaces = field(default_factory=WrongPlaces)


def _map_edges(path: Path, cfg: Config) -> list[tuple[int, int]]:
    """Every edge (a < b) of the map file at ``path``."""
    with Mapper.open(path, cfg, readonly=True, create=False) as m:
        return [(a, b) for a in range(m.n_vertices) for b in m.graph.neighbours(a) if a < b]


def map_world(world: World, kind: str, path: Path, *, seed: int, route_length_m: float | None = None,
              runlog: Path | None = None, progress: Callable[[str], None] | None = None,
              cpu_scale: float = 0.0) -> BuiltMap:
    """The ``kind`` robot maps the corridor loop (or its first ``route_length_m`` metres)."""
    t0 = time.perf_counter()
    route = world.loop_route(ROUTE_SPACING_M)
    if route_length_m is not None:
        route = route[:max(2, int(route_length_m / ROUTE_SPACING_M) + 1)]
    if path.exists():
        path.unlink()
    if progress:
        progress(f"{kind} maps {len(route) * ROUTE_SPACING_M:.0f} m of the corridor loop")
    cfg = robot_config(kind)
    rig, poses, seconds = build_map(world, cfg, path, route, seed=seed, runlog=runlog, progress=progress,
                                    cpu_scale=cpu_scale)
    wrong = mapping_wrong_links(_map_edges(path, cfg), poses, Covisibility(world), rig.camera_model)
    return BuiltMap(kind, path, route, poses, rig.camera_model, rig.trajectory, seconds, time.perf_counter() - t0,
                    world.name, wrong)


def navigate_mission(world: World, built: BuiltMap, navigator_kind: str, seed: int, *, work: Path,
                     keep_logs: bool = False, bump_at_s: Sequence[float] = (),
                     progress: Callable[[str], None] | None = None,
                     choose_goal: GoalChoice | None = None, cpu_scale: float = 0.0,
                     perception_cost: CostMeter | None = None,
                     max_seconds: float = NAVIGATION_MAX_S) -> MissionResult:
    """The navigator is shown one of the mapper's keyframe images and drives there.

    The map file is copied first: the goal may be inserted (paper IV-C), and missions on the same
    built map stay independent. ``bump_at_s``: navigation times (s) at which the navigator's
    bumper is pressed as if something hit it (a test of the bump recovery). ``choose_goal``
    picks the goal vertex and the start (default: a random keyframe, a start near the route).
    ``cpu_scale`` and ``perception_cost``: perception's compute charged on the simulated clock
    (see LoopSettings). ``max_seconds``: the navigation's simulated time limit.
    """
    nav_cfg = robot_config(navigator_kind)
    result = MissionResult(seed, built.kind, navigator_kind, world=world, mapper_trajectory=built.trajectory,
                           world_name=world.name, mapping_wrong=built.wrong_links)
    result.keyframes = {v: (float(p.position[0]), float(p.position[1])) for v, p in built.keyframe_poses.items()}
    result.mapping_wall_seconds = built.wall_seconds
    t_wall = time.perf_counter()
    if not built.keyframe_poses:
        result.reason = "mapping produced no keyframes"
        return result
    rng = np.random.default_rng(seed)
    start: Pose2D | None = None
    if choose_goal is not None:
        goal_vertex, start = choose_goal(world, built, nav_cfg, rng)
    else:
        goal_vertex = int(rng.choice(sorted(built.keyframe_poses)))
    goal_pose = built.keyframe_poses[goal_vertex]
    result.goal_vertex, result.goal_pose = goal_vertex, goal_pose
    result.goal_image = still_image(world, built.camera, goal_pose, seed)
    if start is None:
        start = navigator_start(world, rng, built.route, nav_cfg.sim.robot_radius_m)
    if progress:
        progress(f"{navigator_kind} navigates from ({start.x:.1f}, {start.y:.1f}) to the view of vertex {goal_vertex}")
    map_path = work / "map.sqlite"
    if map_path.resolve() != built.path.resolve():
        shutil.copyfile(built.path, map_path)
    clock = SimClock()
    lighting, effects = run_conditions(world, navigating=True)
    rig = SimRig("navigator", nav_cfg, world, clock, start, seed=seed + 1, lighting=lighting, effects=effects)
    rig.scripted_bumps = sorted(bump_at_s)
    try:
        with Mapper.open(map_path, rig.cfg) as mapper:
            goal = goal_query(result.goal_image, built.camera, nav_cfg)
            settings = LoopSettings(clock, simulated=True, max_seconds=max_seconds,
                                    runlog_path=work / "navigation.jsonl" if keep_logs else None,
                                    on_status=loop_status(progress), cpu_scale=cpu_scale,
                                    perception_cost=perception_cost)
            try:
                run = run_navigation(rig.robot, mapper, goal, settings, goal_label=f"vertex {goal_vertex}")
                nav = run.navigation or NavigationOutcome(reason="no outcome")
                result.navigation_runlog = run.runlog
                result.timing = RunTiming.of(run.report, cpu_scale)
            except PlanningError as err:
                nav = NavigationOutcome(reason=f"unreachable: {err}")
            result.vertices, result.features, result.edges = mapper.n_vertices, mapper.n_features, mapper.n_edges
            vertex_poses = {**built.keyframe_poses,  # and a goal inserted into the map: the goal camera's
                            **{v: goal_pose for v in range(mapper.n_vertices)
                               if v not in built.keyframe_poses and mapper.vertex(v).source.startswith("goal ")}}
        final_pose = rig.camera_pose()
        result.final_image = rig.robot.camera.latest().image
    finally:
        rig.close()
    result.navigator_trajectory = rig.trajectory
    result.sim_seconds = built.sim_seconds + clock.now()
    result.final_position_error_m, result.final_heading_error_deg = pose_error(final_pose, goal_pose)
    result.navigation = nav
    result.navigation_wrong = navigation_wrong_places(nav.accepted, rig.camera.poses, vertex_poses, Covisibility(world),
                                                      rig.camera_model, built.camera)
    if nav.path:  # the goal image was localized at (or inserted as) the last vertex of the plan
        goal_at = nav.path[-1]
        result.navigation_wrong.check("goal", goal_at, goal_at, goal_pose, vertex_poses.get(goal_at))
    close_enough = (result.final_position_error_m <= SUCCESS_POSITION_M
                    and result.final_heading_error_deg <= SUCCESS_HEADING_DEG)
    result.success = nav.success and close_enough
    result.reason = nav.reason if not nav.success or close_enough else (
        f"stopped off the goal ({result.final_position_error_m:.2f} m, {result.final_heading_error_deg:.1f} deg)")
    result.map_path = map_path if keep_logs else None
    result.wall_seconds = built.wall_seconds + time.perf_counter() - t_wall
    return result


def run_mission(mapper_kind: str, navigator_kind: str, seed: int, *, out_dir: Path | None = None,
                route_length_m: float | None = None, bump_at_s: Sequence[float] = (),
                progress: Callable[[str], None] | None = None, world: str | None = None,
                choose_goal: GoalChoice | None = None, cpu_scale: float = 0.0,
                perception_cost: CostMeter | None = None) -> MissionResult:
    """One heterogeneous mission: map, then navigate; ``out_dir`` keeps the map, run logs, images.

    ``world``: ``default`` or ``hard``; None = the mapper's config's ``sim.world``.
    ``cpu_scale``: both runs charge perception's compute at that multiple of its measured CPU
    time (0 = free, reproducible for a seed; see :mod:`onboard.perception_worker`);
    ``perception_cost`` replaces the measure (navigation only) for a deterministic charge.
    """
    mapper_cfg, _ = robot_config(mapper_kind), robot_config(navigator_kind)  # bad names fail before any work
    the_world = make_world(world or mapper_cfg.sim.world, 0)
    with tempfile.TemporaryDirectory(prefix="onboard-mission-") as tmp:
        work = out_dir if out_dir is not None else Path(tmp)
        work.mkdir(parents=True, exist_ok=True)
        built = map_world(the_world, mapper_kind, work / "map.sqlite", seed=seed, route_length_m=route_length_m,
                          runlog=work / "mapping.jsonl" if out_dir else None, progress=progress, cpu_scale=cpu_scale)
        return navigate_mission(the_world, built, navigator_kind, seed, work=work, keep_logs=out_dir is not None,
                                bump_at_s=bump_at_s, progress=progress, choose_goal=choose_goal,
                                cpu_scale=cpu_scale, perception_cost=perception_cost)


@dataclass
class CampaignResult:
    """N random missions."""

    missions: list[MissionResult]

    def summary(self) -> dict[str, object]:
        ok = [m for m in self.missions if m.success]
        pos = np.array([m.final_position_error_m for m in self.missions if math.isfinite(m.final_position_error_m)])
        yaw = np.array([m.final_heading_error_deg for m in self.missions
                        if math.isfinite(m.final_heading_error_deg)])
        failures: dict[str, int] = {}
        for m in self.missions:
            if not m.success:
                key = m.reason.split(":")[0]
                failures[key] = failures.get(key, 0) + 1
        return {
            "missions": len(self.missions),
            "success_rate": len(ok) / len(self.missions) if self.missions else 0.0,
            "position_error_m": _stats(pos), "heading_error_deg": _stats(yaw),
            "failures": failures,
            "wrong_place_acceptances": self.wrong_places(),
            "timing": RunTiming.combined([m.timing for m in self.missions]),
            "wall_seconds": round(sum(m.wall_seconds for m in self.missions), 1),
            "runs": [m.summary() for m in self.missions],
        }


    def wrong_places(self) -> dict[str, object]:
        """Wrong-place acceptances: the navigators' (all missions), each map's (once per mapper robot)."""
        nav = [m.navigation_wrong for m in self.missions]
        by_kind: dict[str, int] = {}
        for w in nav:
            for k, n in w.wrong.items():
                by_kind[k] = by_kind.get(k, 0) + n
        maps = {m.mapper: m.mapping_wrong for m in self.missions}
        return {"navigation": sum(w.total for w in nav), "navigation_checked": sum(w.checked for w in nav),
                "navigation_by_kind": by_kind, "missions_with_wrong": sum(1 for w in nav if w.total),
                "navigation_worst_m": round(max((w.worst_m for w in nav), default=0.0), 2),
                "mapping": {k: w.total for k, w in sorted(maps.items())},
                "mapping_checked": {k: w.checked for k, w in sorted(maps.items())},
                "mapping_worst_m": {k: round(w.worst_m, 2) for k, w in sorted(maps.items())}}


def _stats(a: np.ndarray) -> dict[str, float | None]:
    if len(a) == 0:
        return {"median": None, "p95": None}
    return {"median": round(float(np.median(a)), 4), "p95": round(float(np.percentile(a, 95)), 4)}


def _one_thread_per_worker() -> None:
    """Campaign workers run one OpenCV thread each: ``jobs`` workers share the cores without contention."""
    cv2.setNumThreads(1)


def _campaign_mission(task: tuple[BuiltMap, str, int, Path | None, float]) -> MissionResult:
    """One campaign mission on a copy of ``built``; a failed one keeps its logs and pictures in ``keep``."""
    built, navigator_kind, seed, keep, cpu_scale = task
    with tempfile.TemporaryDirectory(prefix="onboard-campaign-") as tmp:
        work = Path(tmp) if keep is None else keep
        work.mkdir(parents=True, exist_ok=True)
        result = navigate_mission(make_world(built.world, 0), built, navigator_kind, seed, work=work,
                                  keep_logs=keep is not None, cpu_scale=cpu_scale)
        if keep is not None:
            if result.success:
                shutil.rmtree(keep)
            else:
                write_mission_pictures(result, keep)
    # the world, the images and the trajectories stay in the worker: only the numbers travel back
    return dataclasses.replace(result, world=None, goal_image=None, final_image=None, mapper_trajectory=[],
                               navigator_trajectory=[])


def run_campaign(n: int, seed: int, *, jobs: int = 1, route_length_m: float | None = None,
                 out_dir: Path | None = None, progress: Callable[[str], None] | None = None,
                 world: str = "default", cpu_scale: float = 0.0) -> CampaignResult:
    """``n`` random missions (random mapper, start and goal), seeded.

    Each robot maps the world once (the same real mapping loop as a mission); every mission then
    navigates on a fresh copy of the map its mapper built, with ``jobs`` worker processes.
    ``out_dir``: each failed mission keeps its map, run log and pictures in ``mission-K-seed-S``.
    ``cpu_scale``: perception's compute charged in mapping and navigation (see :func:`run_mission`).
    """
    rng = np.random.default_rng(seed)
    plan = []
    for _ in range(n):
        mapper_kind = str(rng.choice(ROBOTS))
        plan.append((mapper_kind, "p3at" if mapper_kind == "create" else "create", int(rng.integers(0, 2**31 - 1))))
    the_world = make_world(world, 0)
    with tempfile.TemporaryDirectory(prefix="onboard-campaign-maps-") as tmp:
        maps = {kind: map_world(the_world, kind, Path(tmp) / f"{kind}.sqlite", seed=seed, route_length_m=route_length_m,
                                progress=progress, cpu_scale=cpu_scale)
                for kind in sorted({m for m, _, _ in plan})}
        tasks = [(maps[m], nav, s, None if out_dir is None else out_dir / f"mission-{k + 1:03d}-seed-{s}", cpu_scale)
                 for k, (m, nav, s) in enumerate(plan)]
        missions: list[MissionResult] = []
        # spawn, not fork: a forked child inherits locks held by this process's threads (BLAS, faiss)
        with contextlib.ExitStack() as stack:
            results: Iterator[MissionResult]
            if jobs > 1:
                pool = stack.enter_context(multiprocessing.get_context("spawn").Pool(jobs, _one_thread_per_worker))
                results = pool.imap(_campaign_mission, tasks)
            else:
                results = map(_campaign_mission, tasks)
            for k, m in enumerate(results):
                missions.append(m)
                if progress:
                    progress(f"[{k + 1}/{n}] {m.mapper}->{m.navigator} seed {m.seed}: "
                             f"{'ok' if m.success else 'FAILED (' + m.reason + ')'} "
                             f"{m.final_position_error_m:.3f} m {m.final_heading_error_deg:.2f} deg")
    return CampaignResult(missions)
