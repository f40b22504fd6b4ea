"""A simulated team (issue 15): robots map two parts of the world at once, then cross over.

Each robot is its own process with its own map file and its own Zenoh session on loopback
(ports picked free, a team name of this run only), and maps its part of the corridor loop
through the real mapping loop (:func:`onboard.sim.mission.build_map`) while the others map
theirs; keyframes cross live. When its route ends, a robot *settles*: it keeps draining what
the others send (and catches up from their queryables) until it holds every vertex each other
robot reports, then waits until every other robot says the same (bounded). Then each robot
navigates, on its own map, to the view of a keyframe that only another robot took
(:func:`onboard.sim.mission.navigate_mission`), scored against the ground truth like a mission.

The parts overlap by a few metres at both ends, where the robots' keyframes get linked by
the ordinary verified edges of insertion (paper IV-B), so a robot's plan can cross into the
part it never saw.
"""

from __future__ import annotations

import contextlib
import dataclasses
import math
import multiprocessing
import os
import socket
import time
from collections.abc import Callable
from dataclasses import dataclass, field
from pathlib import Path
from typing import Any

import numpy as np

from onboard.config import TeamConfig
from onboard.drivers.base import Pose2D
from onboard.errors import ConfigError
from onboard.sim.mission import ROUTE_SPACING_M, BuiltMap, build_map, navigate_mission, navigator_start
from onboard.sim.pose import CameraPose
from onboard.sim.robots import robot_config
from onboard.sim.world import World, make_world
from onboard.team.ingest import TeamIngest
from onboard.team.link import TeamStats
from onboard.vision.camera import CameraModel
from onboard.vision.mapstore import MapStore

#: metres of route both neighbouring parts map
OVERLAP_M = 2.0
#: wall seconds a robot waits, after its route, for the team to hold everything
SETTLE_S = 120.0
#: the settle loop's poll (s)
SETTLE_POLL_S = 0.1


@dataclass
class TeamPart:
    """What one robot process brings back: its map, its own keyframes' true poses, its counts."""

    robot: str
    kind: str
    map_path: Path
    route: list[tuple[float, float]]
    poses: dict[int, CameraPose]  # own vertices (local id) -> true camera pose
    camera: CameraModel
    trajectory: list[tuple[float, Pose2D]]
    sim_seconds: float
    wall_seconds: float
    stats: TeamStats = field(default_factory=TeamStats)
    settled: bool = False


def split_route(route: list[tuple[float, float]], parts: int, closed: bool = True) -> list[list[tuple[float, float]]]:
    """``route`` cut into ``parts`` consecutive pieces that overlap by OVERLAP_M where they meet;
    ``closed``: the route is a loop, the last piece wraps to overlap the first."""
    loop = route[:-1] if closed and route[0] == route[-1] else route
    n = len(loop)
    k = max(1, int(OVERLAP_M / ROUTE_SPACING_M))
    out = []
    for p in range(parts):
        a, b = p * n // parts, (p + 1) * n // parts
        hi = b + k + 1 if closed or p < parts - 1 else n
        out.append([loop[i % n] for i in range(a - k if p else a, hi)])
    return out


def free_port() -> int:
    """A free TCP port on loopback (for a Zenoh listener of this run)."""
    with socket.socket(socket.AF_INET, socket.SOCK_STREAM) as s:
        s.bind(("127.0.0.1", 0))
        return int(s.getsockname()[1])


def team_configs(robots: list[str], name: str) -> list[TeamConfig]:
    """One loopback-only team config per robot: each listens on its port and connects to the others."""
    ports = [free_port() for _ in robots]
    ends = [f"tcp/127.0.0.1:{p}" for p in ports]
    return [TeamConfig(enabled=True, name=name, robot=r, listen=ends[i],
                       connect=",".join(e for j, e in enumerate(ends) if j != i), catchup_s=1.0)
            for i, r in enumerate(robots)]


def settle(team: TeamIngest, members: int, limit_s: float = SETTLE_S) -> bool:
    """After the route: drain and catch up until this map holds every vertex each other robot
    reported once it had mapped its part, and each of them says it holds all (phase
    ``settled``) or has left after mapping; or ``limit_s``. Whether it settled."""
    link = team.link
    link.phase = "mapped"
    known: dict[str, dict[str, Any]] = {}
    deadline = time.monotonic() + limit_s
    while time.monotonic() < deadline:
        team.drain(link.cfg.queue)
        answers = {str(s["robot"]): s for s in link.team_status() if s["robot"] != link.robot}
        known.update(answers)
        held = link.status()["held"]
        mapped = [s for s in known.values() if s.get("phase") in ("mapped", "settled")]
        if len(mapped) >= members - 1 and all(held.get(s["robot"], 0) >= s.get("vertices", 0) for s in mapped):
            link.phase = "settled"
            if all(s.get("phase") == "settled" or s["robot"] not in answers for s in mapped):
                return True
        time.sleep(SETTLE_POLL_S)
    return False


def map_part(kind: str, team: TeamConfig, route: list[tuple[float, float]], map_path: Path, seed: int,
             world_name: str, members: int) -> TeamPart:
    """One robot of the team maps ``route`` (a process of its own: see :func:`run_team`)."""
    t0 = time.perf_counter()
    world = make_world(world_name, 0)
    cfg = dataclasses.replace(robot_config(kind), team=team)
    settled: list[bool] = []
    stats: list[TeamStats] = []

    def after(ingest: TeamIngest) -> None:
        settled.append(settle(ingest, members))
        stats.append(ingest.link.snapshot())

    rig, poses, seconds = build_map(world, cfg, map_path, route, seed=seed, settle=after)
    return TeamPart(team.robot, kind, map_path, route, poses, rig.camera_model, rig.trajectory, seconds,
                    time.perf_counter() - t0, stats[0] if stats else TeamStats(), bool(settled and settled[0]))


def _map_part(task: tuple[Any, ...]) -> TeamPart:
    return map_part(*task)


@dataclass
class TeamMissionResult:
    """One cross navigation: ``robot`` to the view of a keyframe ``goal_from`` took."""

    robot: str
    goal_from: str
    success: bool
    position_error_m: float
    heading_error_deg: float
    reason: str


def _cross_goal(local_of: dict[int, int]) -> Callable[[World, BuiltMap, Any, np.random.Generator], tuple[int, Pose2D]]:
    """Choose a goal among the other robot's vertices (``local_of``: its id -> ours) and a start
    near this robot's own route."""
    def choose(world: World, built: BuiltMap, nav_cfg: Any, rng: np.random.Generator) -> tuple[int, Pose2D]:
        theirs = sorted(v for v in local_of.values() if v in built.keyframe_poses)
        goal = int(rng.choice(theirs))
        return goal, navigator_start(world, rng, built.route, nav_cfg.sim.robot_radius_m)
    return choose


def _navigate(task: tuple[TeamPart, TeamPart, int, Path, str]) -> TeamMissionResult:
    me, other, seed, work, world_name = task
    work.mkdir(parents=True, exist_ok=True)
    with MapStore.open(me.map_path, readonly=True) as store:
        local_of = {remote: v for (robot, remote), v in store.origins().items() if robot == other.robot}
    poses = {**me.poses, **{local_of[r]: p for r, p in other.poses.items() if r in local_of}}
    if not any(v in poses for v in local_of.values()):
        return TeamMissionResult(me.robot, other.robot, False, math.inf, math.inf,
                                 f"none of {other.robot}'s keyframes reached {me.robot}'s map")
    world = make_world(world_name, 0)
    built = BuiltMap(other.kind, me.map_path, me.route, poses, other.camera, me.trajectory, me.sim_seconds,
                     me.wall_seconds)
    res = navigate_mission(world, built, me.kind, seed, work=work, choose_goal=_cross_goal(local_of))
    return TeamMissionResult(me.robot, other.robot, res.success, res.final_position_error_m,
                             res.final_heading_error_deg, res.reason)


@dataclass
class TeamRunResult:
    """A team run: the parts mapped, the cross navigations, the network's numbers."""

    parts: list[TeamPart]
    missions: list[TeamMissionResult]
    vertices: dict[str, int]

    def summary(self) -> dict[str, Any]:
        sizes = np.array([b for p in self.parts for b in p.stats.published_bytes], float)
        lat = np.array([t * 1000 for p in self.parts for t in p.stats.latency_s], float)
        net = np.array([t * 1000 for p in self.parts for t in p.stats.arrival_s], float)
        ok = sum(m.success for m in self.missions)
        return {
            "robots": [p.robot for p in self.parts],
            "vertices": self.vertices,
            "own_vertices": {p.robot: len(p.poses) for p in self.parts},
            "shared_vertices": sum(p.stats.inserted + p.stats.caught_up for p in self.parts),
            "bytes_per_keyframe": _stats(sizes),
            # publish -> in the other's map (live keyframes; the rest came by catch-up), and its network share
            "latency_ms": {"p50": _pct(lat, 50), "p95": _pct(lat, 95), "samples": len(lat)},
            "network_latency_ms": {"p50": _pct(net, 50), "p95": _pct(net, 95)},
            "settled": {p.robot: p.settled for p in self.parts},
            "counts": {p.robot: p.stats.counts() for p in self.parts},
            "missions": [dataclasses.asdict(m) for m in self.missions],
            "success_rate": ok / len(self.missions) if self.missions else 0.0,
            "wall_seconds": round(max((p.wall_seconds for p in self.parts), default=0.0), 1),
        }


def _pct(a: np.ndarray, q: float) -> float | None:
    return round(float(np.percentile(a, q)), 1) if len(a) else None


def _stats(a: np.ndarray) -> dict[str, float | None]:
    return {"median": _pct(a, 50), "p95": _pct(a, 95)}


def run_team(kinds: list[str], seed: int, *, out_dir: Path, world: str = "default", route_m: float | None = None,
             progress: Callable[[str], None] | None = None) -> TeamRunResult:
    """``kinds`` robots (e.g. create, p3at) map their parts at once over loopback Zenoh, then each
    navigates to a view only the next robot took. Maps and run files go to ``out_dir``.
    ``route_m``: only the loop's first metres are mapped (split like the loop, not closed)."""
    if len(kinds) < 2:
        raise ConfigError(f"--robots {','.join(kinds)}: a team needs two or more robots")
    for k in kinds:
        robot_config(k)  # a bad name fails before any work
    names = [k if kinds.count(k) == 1 else f"{k}{i}" for i, k in enumerate(kinds)]
    out_dir.mkdir(parents=True, exist_ok=True)
    the_world = make_world(world, 0)
    route = the_world.loop_route(ROUTE_SPACING_M)
    if route_m is not None:
        route = route[:max(2 * len(kinds), int(route_m / ROUTE_SPACING_M) + 1)]
    routes = split_route(route, len(kinds), closed=route_m is None)
    teams = team_configs(names, f"sim{os.getpid()}s{seed}")
    tasks = []
    for i, (kind, team, route) in enumerate(zip(kinds, teams, routes, strict=True)):
        path = out_dir / f"{team.robot}.sqlite"
        for f in (path, path.with_name(path.name + "-wal"), path.with_name(path.name + "-shm")):
            f.unlink(missing_ok=True)
        tasks.append((kind, team, route, path, seed + i, world, len(kinds)))
    if progress:
        progress(f"{', '.join(names)} map {len(kinds)} parts of the corridor loop at once")
    ctx = multiprocessing.get_context("spawn")  # not fork: see onboard.sim.mission.run_campaign
    with ctx.Pool(len(kinds)) as pool:
        parts = pool.map(_map_part, tasks)
    vertices = {}
    for p in parts:
        with MapStore.open(p.map_path, readonly=True) as store:
            vertices[p.robot] = store.counts()["vertices"]
    if progress:
        progress("mapped: " + ", ".join(f"{r} {n} vertices ({len(p.poses)} its own)"
                                        for (r, n), p in zip(vertices.items(), parts, strict=True)))
    nav_tasks = [(p, parts[(i + 1) % len(parts)], seed + 100 + i, out_dir / f"{p.robot}-navigates", world)
                 for i, p in enumerate(parts)]
    with contextlib.ExitStack() as stack:
        pool = stack.enter_context(ctx.Pool(len(kinds)))
        missions = pool.map(_navigate, nav_tasks)
    return TeamRunResult(parts, missions, vertices)

