"""Navigation recovery (paper V-B and past it), branch by branch, in stepped simulated runs.

The real navigation loop runs on a SimClock with a SimRig Create (the real driver over
``simwire://``, the simulated pan servo, the rendered camera) on a short map of the corridor:
three keyframes 0.5 m apart, the goal the view of the last one. Faults are injected through the
simulator: the camera's lens is covered for a window of simulated time (black frames), or a
stage's time limit is cut through the config. A run is deterministic (seeded, simulated clock),
so a faulted run is the clean reference run up to the fault's start: a window opened at the
reference's first tick of stage k covers the camera in stage k. Each test asserts the outcome's
fields and the run log's events, stages and pan angles, not just that the run ended.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
import shutil
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path

import cv2
import numpy as np
import pytest

from onboard.app import LoopSettings, goal_query, run_navigation
from onboard.clock import SimClock
from onboard.config import Config
from onboard.drivers.base import STALL_HAZARD_S, Pose2D
from onboard.navigation import NavigationMode, NavigationOutcome
from onboard.runlog import RunLog, TickEntry, read_runlog
from onboard.sim.pose import CameraPose, camera_pose
from onboard.sim.render import render
from onboard.sim.result import SUCCESS_POSITION_M
from onboard.sim.rig import SimRig
from onboard.sim.robots import robot_config
from onboard.sim.world import World, default_world
from onboard.vision.camera import CameraModel
from onboard.vision.features import FeatureExtractor
from onboard.vision.localize import Query
from onboard.vision.mapping import Mapper
from onboard.vision.mapstore import VertexPose

#: keyframes along the corridor's first straight (x, m; y = 0.9 m, heading +x), the goal the last one
KEYFRAMES_X = (1.5, 2.0, 2.5)
CORRIDOR_Y = 0.9
START = Pose2D(2.0, 0.93, 0.08)
GOAL_LABEL = "goal"
MAX_S = 90.0  # simulated seconds: a bound on a run, never asserted


@dataclass(frozen=True)
class Corridor:
    world: World
    cfg: Config
    camera: CameraModel
    map_path: Path
    goal_image: np.ndarray
    goal_x: float


@dataclass(frozen=True)
class Run:
    outcome: NavigationOutcome
    log: RunLog
    final_pose: Pose2D
    #: the true camera pose of each frame rendered, by sequence number (the stepped loop grabs
    #: one per tick: frame k + 1 is tick k's)
    camera_truth: dict[int, CameraPose]

    @property
    def events(self) -> list[str]:
        return [t.record.event for t in self.log.ticks if t.record.event]

    def first(self, event: str) -> int:
        """Index into ``log.ticks`` of the first tick with ``event``."""
        k = next((k for k, t in enumerate(self.log.ticks) if t.record.event == event), None)
        assert k is not None, f"no {event!r} event in the run: {self.events}"
        return k


def build_corridor(path: Path, keyframes_x: Sequence[float] = KEYFRAMES_X, odometry: str | None = None) -> Corridor:
    """The map: the Create's camera at each keyframe, inserted through the mapper (edges by matching);
    with ``odometry`` (a mapping run's name) each keyframe keeps its base pose, as a mapping run does."""
    cfg = robot_config("create")
    world = default_world(0)
    camera = CameraModel.from_config(cfg.camera)
    extractor = FeatureExtractor(cfg.vision.sift)
    images = [render(world, camera, camera_pose(x, CORRIDOR_Y, 0.0, cfg.camera.mount)) for x in keyframes_x]
    with Mapper.open(path, cfg) as mapper:
        for x, image in zip(keyframes_x, images, strict=True):
            pose = None if odometry is None else VertexPose(odometry, x, CORRIDOR_Y, 0.0)
            res = mapper.insert(Query.from_features(extractor.extract(image), camera), f"x={x:g}", pose=pose)
            assert res.inserted
        assert mapper.n_vertices == len(keyframes_x) and mapper.n_edges >= len(keyframes_x) - 1
    return Corridor(world, cfg, camera, path, images[-1], keyframes_x[-1])


@pytest.fixture(scope="module")
def corridor(tmp_path_factory: pytest.TempPathFactory) -> Corridor:
    return build_corridor(tmp_path_factory.mktemp("corridor") / "map.sqlite")


def navigate(corridor: Corridor, work: Path, *, occlusions: Sequence[tuple[float, float]] = (),
             stalls: Sequence[tuple[float, float]] = (), cfg: Config | None = None, max_replans: int = 3,
             start: Pose2D = START) -> Run:
    """One navigation run on a copy of the map; the camera covered in ``occlusions``, the wheels
    held and stalled in ``stalls`` (sim s windows)."""
    cfg = cfg or corridor.cfg
    cfg = dataclasses.replace(cfg, control=dataclasses.replace(cfg.control, max_replans=max_replans))
    work.mkdir(parents=True, exist_ok=True)
    map_path = work / "map.sqlite"
    shutil.copyfile(corridor.map_path, map_path)
    clock = SimClock()
    rig = SimRig(f"recovery-{work.name}", cfg, corridor.world, clock, start, seed=1)
    rig.camera.occlusions = list(occlusions)
    rig.scripted_stalls = list(stalls)
    try:
        with Mapper.open(map_path, rig.cfg) as mapper:
            goal = goal_query(corridor.goal_image, corridor.camera, cfg)
            settings = LoopSettings(clock, simulated=True, max_seconds=MAX_S, runlog_path=work / "navigation.jsonl")
            result = run_navigation(rig.robot, mapper, goal, settings, goal_label=GOAL_LABEL)
    finally:
        rig.close()
    assert result.navigation is not None and result.runlog is not None
    return Run(result.navigation, read_runlog(result.runlog), rig.pose, dict(rig.camera.poses))


def reached_the_goal(run: Run, corridor: Corridor) -> None:
    """Success, and the robot really is at the goal keyframe (ground truth, not its own account)."""
    assert run.outcome.success and run.outcome.reason == "reached the goal view", run.outcome
    assert math.hypot(run.final_pose.x - corridor.goal_x, run.final_pose.y - CORRIDOR_Y) < SUCCESS_POSITION_M


@pytest.fixture(scope="module")
def reference(corridor: Corridor, tmp_path_factory: pytest.TempPathFactory) -> Run:
    """The clean run the faults are timed against: it reaches the goal through stages 1 to 4."""
    run = navigate(corridor, tmp_path_factory.mktemp("reference"))
    reached_the_goal(run, corridor)
    assert run.outcome.sweeps == 0 and run.outcome.replans == 0
    assert {"1", "2", "3", "4"} <= set(phases(run.log.ticks))
    return run


def entered(run: Run, stage: str) -> int:
    """Index of the run's first tick that the servo starts in ``stage``.

    A tick's record shows the state after its step: the tick that records stage k first moved the
    servo into it, so the next one is the first to see a frame in stage k.
    """
    return 1 + next(k for k, t in enumerate(run.log.ticks) if t.record.stage == stage)


def cover(run: Run, first: int, ticks: int | None = None) -> tuple[float, float]:
    """A window covering ``ticks`` of ``run``'s ticks from index ``first`` (None: to the end of time).

    Half a period each side of the tick times, so clock rounding never decides a tick.
    """
    t = [e.t for e in run.log.ticks]
    half = (t[1] - t[0]) / 2.0
    return t[first] - half, math.inf if ticks is None else t[first + ticks - 1] + half


def phases(ticks: Sequence[TickEntry]) -> list[str]:
    """The stage/phase sequence of ``ticks`` with repeats collapsed."""
    return [k for k, _ in itertools.groupby(t.record.stage or "" for t in ticks)]


def dwells(ticks: Sequence[TickEntry], still_deg: float = 0.5, settle: int = 2) -> list[float]:
    """Pan angles (deg) the camera held still for ``settle`` ticks or more, in order."""
    phis = [math.degrees(t.record.phi or 0.0) for t in ticks]
    out: list[float] = []
    run = [phis[0]]
    for a, b in itertools.pairwise(phis):
        if abs(b - a) < still_deg:
            run.append(b)
            continue
        if len(run) >= settle:
            out.append(run[-1])
        run = [b]
    if len(run) >= settle:
        out.append(run[-1])
    return out


def lost_in(run: Run, first: int, stage: str, lost_ticks: int) -> int:
    """The servo lost the view in ``stage``: black frames from tick ``first`` on, in that stage, until
    the ``lost_ticks``-th unusable one starts the sweep. Returns the sweep's tick index."""
    k = run.first("sweep")
    assert k == first + lost_ticks - 1, phases(run.log.ticks[first:k + 1])
    assert all(t.record.stage == stage and t.record.matches == 0 for t in run.log.ticks[first:k])
    assert run.log.ticks[k].record.stage == "sweep"  # the run's state after that tick
    return k


# --------------------------------------------------------------------------------------------
# the camera's warm-up


def test_the_robot_stands_still_and_localizes_no_frame_while_the_camera_warms_up(
        corridor: Corridor, reference: Run, tmp_path: Path) -> None:
    """A webcam's first second of frames is at the gain it started with: navigation offers them no
    job. The robot stands with the pan centred and localizes on the first frame after
    ``camera.warmup_s``; with no warm-up the same view localizes on the first tick."""
    warmup = corridor.cfg.camera.warmup_s
    assert warmup > 0
    ticks = reference.log.ticks
    k = reference.first("localized")
    assert ticks[k].t >= warmup and ticks[k - 1].t < warmup + 0.2  # the first job's frame is after it
    assert all(t.record.stage == "localize" and t.record.event is None for t in ticks[:k])
    assert all(t.record.u1 == 0.0 and t.record.u2 == 0.0 and t.record.phi == 0.0 for t in ticks[:k])
    cold = dataclasses.replace(corridor.cfg, camera=dataclasses.replace(corridor.cfg.camera, warmup_s=0.0))
    run = navigate(corridor, tmp_path, cfg=cold)
    assert run.first("localized") == 0
    reached_the_goal(run, corridor)


# --------------------------------------------------------------------------------------------
# a view lost in stages 1, 2 and 4


def test_view_lost_in_stage_1_the_sweep_visits_its_angles_in_order_and_finds_it(
        corridor: Corridor, reference: Run, tmp_path: Path) -> None:
    """Covered from stage 1's third frame for 2 s: lost, the camera sweeps to the nearer pan limit and
    back across in steps of at most 25 deg, the view is found again once the lens is clear (at
    another pan angle than it was lost at), the servo starts over from stage 1 and reaches the goal."""
    first = entered(reference, "1") + 2
    window = cover(reference, first, 20)
    run = navigate(corridor, tmp_path, occlusions=[window])
    ticks = run.log.ticks
    k = lost_in(run, first, "1", corridor.cfg.control.lost_ticks)
    f = run.first("found")
    assert all(t.record.stage == "sweep" for t in ticks[k:f]) and ticks[f].t >= window[1]
    lost_at = math.degrees(ticks[k].record.phi or 0.0)
    held = dwells(ticks[k:f])
    assert held[0] == pytest.approx(lost_at, abs=0.5)  # the sweep starts where the camera looked
    limit = corridor.cfg.pan.max_deg if corridor.cfg.pan.max_deg - lost_at < lost_at - corridor.cfg.pan.min_deg \
        else corridor.cfg.pan.min_deg
    turn = next(i for i, a in enumerate(held) if abs(a - limit) < 2.0)  # to the nearer limit first...
    out, back = held[:turn + 1], held[turn:]
    assert len(out) >= 3 and len(back) >= 2
    for leg in (out, back):  # ...then across, each leg monotonic in steps of at most 25 deg
        steps = [b - a for a, b in itertools.pairwise(leg)]
        assert all(0 < abs(s) <= 25.0 + 2.0 for s in steps), leg
        assert len({s > 0 for s in steps}) == 1, leg
    assert (out[-1] - out[0]) * (back[-1] - back[0]) < 0, held
    found_at = math.degrees(ticks[f].record.phi or 0.0)
    assert abs(found_at - lost_at) > 10.0  # found at another angle of the sweep
    assert phases(ticks[f:])[:3] == ["1", "2", "3"]  # the servo starts over on the view found
    assert run.events == ["localized", "sweep", "found", "goal"]
    assert (run.outcome.sweeps, run.outcome.replans) == (1, 0)
    reached_the_goal(run, corridor)


@pytest.fixture(scope="module")
def covered_in_stage_2_for_good(corridor: Corridor, reference: Run, tmp_path_factory: pytest.TempPathFactory) -> Run:
    """The lens covered from stage 2's second frame to the end of the run."""
    return navigate(corridor, tmp_path_factory.mktemp("covered"),
                    occlusions=[cover(reference, entered(reference, "2") + 1)])


def test_camera_covered_for_good_sweeps_replans_turns_three_times_then_gives_up(
        corridor: Corridor, reference: Run, covered_in_stage_2_for_good: Run) -> None:
    """Lost in stage 2, the sweep exhausts every angle, the robot declares itself lost and localizes
    globally: a camera sweep, then a quarter turn and another sweep, three times (a pan servo cannot
    look behind the robot); nothing verifies, and the run fails saying why."""
    run = covered_in_stage_2_for_good
    lost_in(run, entered(reference, "2") + 1, "2", corridor.cfg.control.lost_ticks)
    assert run.events == ["localized", "sweep", "replan"] + ["turn", "look"] * 3 + ["lost"]
    assert run.outcome.reason == "lost: no place in the map verifies from here (no_features)"
    assert not run.outcome.success and (run.outcome.sweeps, run.outcome.replans) == (1, 1)
    assert phases(run.log.ticks)[-8:] == ["localize", "turn"] * 3 + ["localize", "failed"]
    ticks = run.log.ticks
    # the sweep for the lost view went limit to limit before the re-plan
    phis = [math.degrees(t.record.phi or 0.0) for t in ticks[run.first("sweep"):run.first("replan") + 1]]
    assert min(phis) == pytest.approx(corridor.cfg.pan.min_deg, abs=2.0)
    assert max(phis) == pytest.approx(corridor.cfg.pan.max_deg, abs=2.0)
    starts = [k for k, t in enumerate(ticks) if t.record.event == "turn"]
    ends = [k for k, t in enumerate(ticks) if t.record.event == "look"]
    for a, b in zip(starts, ends, strict=True):  # each turn: a quarter turn by odometry, to the left
        turned = (ticks[b].record.theta or 0.0) - (ticks[a].record.theta or 0.0)
        turned = math.atan2(math.sin(turned), math.cos(turned))  # odometry's heading wraps at +-pi
        assert math.pi / 2 - 0.01 <= turned < math.pi / 2 + 0.3
    # between the turns the camera swept from limit to limit looking for any place in the map
    for a, b in itertools.pairwise([run.first("replan"), *starts, run.first("lost")]):
        phis = [math.degrees(t.record.phi or 0.0) for t in ticks[a:b]]
        assert min(phis) == pytest.approx(corridor.cfg.pan.min_deg, abs=2.0)
        assert max(phis) == pytest.approx(corridor.cfg.pan.max_deg, abs=2.0)


def test_view_lost_in_stage_2_exhausted_sweep_relocalizes_and_replans_to_the_goal(
        corridor: Corridor, reference: Run, covered_in_stage_2_for_good: Run, tmp_path: Path) -> None:
    """As above, but the lens is clear again from the re-plan on: global localization finds a place,
    the robot plans from it and reaches the goal."""
    covered = covered_in_stage_2_for_good  # the same run up to the re-plan
    first = entered(reference, "2") + 1
    replan = covered.first("replan")
    run = navigate(corridor, tmp_path, occlusions=[cover(covered, first, replan - first + 1)])
    lost_in(run, first, "2", corridor.cfg.control.lost_ticks)
    assert run.first("replan") == replan
    # the sweep went through all its angles, limit to limit, without finding the view
    phis = [math.degrees(t.record.phi or 0.0) for t in run.log.ticks[run.first("sweep"):replan + 1]]
    assert min(phis) == pytest.approx(corridor.cfg.pan.min_deg, abs=2.0)
    assert max(phis) == pytest.approx(corridor.cfg.pan.max_deg, abs=2.0)
    assert run.events[:4] == ["localized", "sweep", "replan", "localized"] and run.events[-1] == "goal"
    assert "found" not in run.events and "turn" not in run.events
    assert (run.outcome.sweeps, run.outcome.replans) == (1, 1)
    reached_the_goal(run, corridor)


def test_view_lost_in_stage_4_sweep_finds_it_at_once_and_the_servo_goes_on_in_stage_4(
        corridor: Corridor, reference: Run, tmp_path: Path) -> None:
    """Covered for one frame more than control.lost_ticks in stage 4 (at the goal): lost, found again
    at the sweep's first angle (the camera has not moved), and the servo goes on in stage 4 (it
    does not start over from stage 1) to the goal."""
    first = entered(reference, "4") + 1
    run = navigate(corridor, tmp_path, occlusions=[cover(reference, first, corridor.cfg.control.lost_ticks + 1)])
    ticks = run.log.ticks
    k = lost_in(run, first, "4", corridor.cfg.control.lost_ticks)
    f = run.first("found")
    assert all(t.record.stage == "sweep" for t in ticks[k:f])
    assert ticks[f].record.phi == pytest.approx(ticks[k].record.phi, abs=math.radians(0.5))
    assert phases(ticks[:k]) == phases(reference.log.ticks[:k])  # as the reference until the fault
    assert phases(ticks[f:]) == ["4", "done"]
    assert run.events == ["localized", "sweep", "found", "goal"]
    assert (run.outcome.sweeps, run.outcome.replans) == (1, 0)
    reached_the_goal(run, corridor)


# --------------------------------------------------------------------------------------------
# a timed-out stage


def test_timed_out_stages_replan_instead_of_sweeping_then_the_run_fails(corridor: Corridor, tmp_path: Path) -> None:
    """control.stage_timeout_s cut to 1 s: the goal is 0.5 m away and the base drives at most
    0.3 m/s, so stage 3 cannot finish in time. A stage that times out on a view it sees well does
    not sweep: at the goal a stage 1 that cannot settle keeps the heading once, any other timeout
    re-plans (localize again), and after max_replans re-plans the run fails naming the view."""
    timeout = 1.0
    control = dataclasses.replace(corridor.cfg.control, stage_timeout_s=timeout)
    run = navigate(corridor, tmp_path, cfg=dataclasses.replace(corridor.cfg, control=control), max_replans=1)
    assert not run.outcome.success and run.outcome.reason == f"lost: {GOAL_LABEL} timed out after 1 re-plans"
    assert (run.outcome.sweeps, run.outcome.replans) == (0, 1)
    events = run.events
    assert events[0] == "localized" and events[-1] == "lost" and events.count("replan") == 1
    assert set(events) <= {"localized", "keep heading", "replan", "lost"}
    assert events[events.index("replan") + 1] == "localized"
    assert "3" in phases(run.log.ticks)  # stage 3 was reached, and is where the last timeout came
    ticks = run.log.ticks
    for k, t in enumerate(ticks):  # each of those events ends a stage that ran past the time limit
        if t.record.event not in ("keep heading", "replan", "lost"):
            continue
        stage = ticks[k - 1].record.stage
        assert stage in ("1", "2", "3")
        j = k - 1
        while ticks[j - 1].record.stage == stage and ticks[j - 1].record.event is None:
            j -= 1
        assert t.t - ticks[j].t > timeout - 1e-9, (t.record.event, stage)
        if t.record.event == "keep heading":
            assert stage == "1" and ticks[k + 1].record.stage == "2"


def test_a_goal_view_that_does_not_verify_is_not_claimed_the_robot_replans_then_gives_up(
        corridor: Corridor, reference: Run, tmp_path: Path) -> None:
    """control.goal_min_inliers one above the most inliers of any stage-4 frame of the clean run:
    the servo settles on the goal's view as there, but that view does not verify as well as asked,
    so no "goal": the robot re-plans (localizes again), settles on it again, and after max_replans
    re-plans the run fails naming the median inliers and the key. The refusal is the view's: the
    robot does stand at the goal (ground truth)."""
    stage4 = [t.record.inliers for t in reference.log.ticks if t.record.stage == "4" and t.record.inliers is not None]
    need = max(stage4) + 1
    control = dataclasses.replace(corridor.cfg.control, goal_min_inliers=need)
    run = navigate(corridor, tmp_path, cfg=dataclasses.replace(corridor.cfg, control=control), max_replans=1)
    prefix = f"lost: {GOAL_LABEL}: the servo's last stage saw its view with a median of "
    suffix = f" inliers, fewer than control.goal_min_inliers ({need}) after 1 re-plans"
    reason = run.outcome.reason
    assert not run.outcome.success and reason.startswith(prefix) and reason.endswith(suffix), reason
    assert float(reason[len(prefix):-len(suffix)]) < need
    events = run.events
    assert "goal" not in events and events.count("replan") == 1 and events[-1] == "lost"
    assert events[events.index("replan") + 1] == "localized"
    ticks = run.log.ticks
    for k, t in enumerate(ticks):  # both refusals end a stage 4 that settled
        if t.record.event in ("replan", "lost"):
            assert ticks[k - 1].record.stage == "4", t.record.event
    assert math.hypot(run.final_pose.x - corridor.goal_x, run.final_pose.y - CORRIDOR_Y) < SUCCESS_POSITION_M


# --------------------------------------------------------------------------------------------
# a wheel stall


def test_a_stall_while_driving_backs_away_and_replans_to_the_goal(corridor: Corridor, reference: Run,
                                                                   tmp_path: Path) -> None:
    """In stage 3 the wheels are held for 0.8 s (an obstacle below the bumper): the driver stops
    the base once the stall has lasted STALL_HAZARD_S, and navigation treats it as a bump: back
    away BACK_OFF_M by odometry, localize, re-plan, and reach the goal."""
    first = entered(reference, "3") + 2
    start, _ = cover(reference, first)
    run = navigate(corridor, tmp_path, stalls=[(start, start + 0.8)])
    ticks = run.log.ticks
    k = run.first("stall")
    assert STALL_HAZARD_S - 1e-9 <= ticks[k].t - start < 0.8  # the held stall stopped it, not a timeout
    assert phases(ticks[:first]) == phases(reference.log.ticks[:first])  # as the reference until the fault
    backed = run.first("backed off")
    assert run.events[run.events.index("stall") + 1:][:2] == ["backed off", "localized"]
    assert ticks[k].record.x is not None and ticks[backed].record.x is not None
    assert ticks[k].record.x - ticks[backed].record.x >= NavigationMode.BACK_OFF_M - 0.02  # backed away
    assert (run.outcome.stalls, run.outcome.bumps, run.outcome.replans) == (1, 0, 1)
    reached_the_goal(run, corridor)


def test_a_goal_photo_the_map_lacks_is_inserted_with_its_thumbnail(corridor: Corridor, tmp_path: Path) -> None:
    """Paper IV-C: a goal image that does not localize becomes a vertex linked to the places it
    verifies against, and (like every vertex) stores a thumbnail of the photo for map draw and
    the web view. Localization is made to verify no candidate (vision.max_candidates and
    direct_candidates 0) so the insertion's own exhaustive verification is what links it."""
    map_path = tmp_path / "map.sqlite"
    shutil.copyfile(corridor.map_path, map_path)
    cfg = dataclasses.replace(corridor.cfg, vision=dataclasses.replace(corridor.cfg.vision, max_candidates=0,
                                                                       direct_candidates=0))
    clock = SimClock()
    rig = SimRig("goal-thumbnail", cfg, corridor.world, clock, START, seed=1)
    try:
        with Mapper.open(map_path, rig.cfg) as mapper:
            goal = goal_query(corridor.goal_image, corridor.camera, cfg)
            mode = NavigationMode(rig.robot, mapper, goal, goal_label=GOAL_LABEL, goal_image=corridor.goal_image)
            mode.perception.close()
            assert mode.goal_vertex == len(KEYFRAMES_X) and mapper.n_vertices == len(KEYFRAMES_X) + 1
            thumb = mapper.store.thumbnail(mode.goal_vertex)
    finally:
        rig.close()
    assert thumb is not None
    image = cv2.imdecode(np.frombuffer(thumb, np.uint8), cv2.IMREAD_GRAYSCALE)
    assert image is not None and image.shape[1] > 0


def test_stage3_losing_an_intermediate_waypoints_line_passes_it_when_the_next_verifies(tmp_path: Path) -> None:
    """Stage 3 goes back to stage 1 when the waypoint leaves its heading line (cut to 2 px here, so
    it happens within a second of driving); near a waypoint that line is noise and re-aligning to
    it cycles, so the next frame asks whether the waypoint after verifies, and the robot passes on
    at once ("skip" on the tick after the realign). Five keyframes 0.5 m apart, start at the first."""
    corridor = build_corridor(tmp_path / "map.sqlite", (1.0, 1.5, 2.0, 2.5, 3.0))
    cfg = dataclasses.replace(corridor.cfg, control=dataclasses.replace(corridor.cfg.control,
                                                                        realign_threshold_px=2.0))
    run = navigate(corridor, tmp_path / "run", cfg=cfg, start=Pose2D(1.0, 0.93, 0.08))
    reached_the_goal(run, corridor)
    ticks = run.log.ticks
    realigns = [k for k in range(1, len(ticks)) if ticks[k - 1].record.stage == "3" and ticks[k].record.stage == "1"]
    assert realigns, phases(ticks)
    first = realigns[0]
    assert [t.record.event for t in ticks[first + 1:first + 3]].count("skip") == 1, phases(ticks[first:first + 10])
    assert run.outcome.skipped >= 2 and run.outcome.replans == 0


# --------------------------------------------------------------------------------------------
# a marginal view


def flicker(run: Run, first: int, period: int, until_s: float = MAX_S) -> list[tuple[float, float]]:
    """Windows that cover the lens from tick ``first`` of ``run`` on, but for one tick in ``period``
    (a marginal view: it verifies on one frame and fails on the next ones), until ``until_s``."""
    t0, dt = run.log.ticks[first].t, run.log.ticks[1].t - run.log.ticks[0].t
    n = int((until_s - t0) / (period * dt)) + 1
    return [(t0 + (period * j + 1 - 0.5) * dt, t0 + (period * j + period - 1 + 0.5) * dt) for j in range(n)]


def test_a_view_seen_on_one_frame_in_four_is_followed_to_the_goal_without_a_sweep(
        corridor: Corridor, reference: Run, tmp_path: Path) -> None:
    """From stage 1's third frame on, the lens is clear one frame in four (a marginal view, as in a
    traced hard-world mission, where one frame in 3-6 verified with the robot still): the servo
    holds the robot on the three unusable frames (fewer than control.lost_ticks) and steers on the
    fourth, to the goal, never declaring the view lost (a slow stage may time out and re-plan).
    With lost_ticks at 3, the old value, the same view is lost, swept for and found again and again."""
    period = 4
    assert corridor.cfg.control.lost_ticks >= period
    occlusions = flicker(reference, entered(reference, "1") + 2, period)
    run = navigate(corridor, tmp_path / "held", occlusions=occlusions)
    assert "sweep" not in run.events and run.outcome.sweeps == 0
    assert {"1", "2", "3", "4"} <= set(phases(run.log.ticks))
    reached_the_goal(run, corridor)
    control = dataclasses.replace(corridor.cfg.control, lost_ticks=period - 1)
    flapping = navigate(corridor, tmp_path / "flapping", occlusions=occlusions,
                        cfg=dataclasses.replace(corridor.cfg, control=control))
    assert flapping.events.count("sweep") >= 3 and flapping.events.count("found") >= 3


# --------------------------------------------------------------------------------------------
# a hop by odometry


def test_a_waypoint_whose_view_is_lost_is_driven_to_by_odometry_from_the_last_one_reached(tmp_path: Path) -> None:
    """Five keyframes 0.5 m apart that keep the mapping run's odometry. The lens is covered from
    the tick after the servo reached its first intermediate waypoint: the next view is lost, the
    sweep does not find it, and the robot drives to that vertex by odometry (the anchor: its camera
    stood at the reached one) instead of re-planning. Stage 3 never realigns here (it would pass
    the waypoints before reaching one). The plan's next vertex is 1 m on, and the goal's vertex
    1.5 m, both within control.hop_max_m (1.5 m here), and the camera really moves as the mapping
    run's did (ground truth). The goal's view is then lost too, and the robot hops to its vertex
    once, the goal staying the target (its view is what to reach): still blind, the run ends
    (max_replans 0). With the lens clear from the end of the first hop the robot servos on to the
    goal with no re-plan; with hops off the same blindness ends the run at the first sweep."""
    keyframes = (1.0, 1.5, 2.0, 2.5, 3.0)
    corridor = build_corridor(tmp_path / "map.sqlite", keyframes, odometry="sim-create test run")
    cfg = dataclasses.replace(corridor.cfg, control=dataclasses.replace(corridor.cfg.control, hop_max_m=1.5,
                                                                        realign_threshold_px=0.0))
    start = Pose2D(1.0, 0.93, 0.08)
    clean = navigate(corridor, tmp_path / "clean", cfg=cfg, start=start)
    reached_the_goal(clean, corridor)
    first = clean.first("waypoint")
    reached = clean.log.ticks[first].record.vertex
    assert reached is not None and reached < len(keyframes) - 1
    lens_off = cover(clean, first + 1)

    blind = navigate(corridor, tmp_path / "blind", cfg=cfg, start=start, occlusions=[lens_off], max_replans=0)
    events = blind.events
    assert events[events.index("waypoint") + 1:][:3] == ["sweep", "hop", "hopped"]
    hopped = blind.first("hopped")
    path = clean.outcome.path
    to = path[path.index(reached) + 1]  # the next waypoint of the plan
    assert blind.log.ticks[hopped].record.vertex == to
    goal = len(keyframes) - 1
    assert blind.outcome.path[-2:] == [to, goal]  # the goal comes next
    assert events[events.index("hopped") + 1:] == ["sweep", "hop", "hopped", "sweep", "lost"]
    assert blind.outcome.hops == 2 and blind.outcome.reason == f"lost: {GOAL_LABEL} not found after 0 re-plans"
    # the camera really moved as the mapping run's did between the keyframes: along the corridor
    # (world +x) by their distance, and faces the way it did there (pan centred)
    assert len(blind.camera_truth) == len(blind.log.ticks)
    legs = [k for k, t in enumerate(blind.log.ticks) if t.record.event in ("hop", "hopped")]
    assert len(legs) == 4
    for (a, b), (x0, x1) in zip((legs[:2], legs[2:]), ((reached, to), (to, goal)), strict=True):
        before, after = blind.camera_truth[a + 1], blind.camera_truth[b + 1]
        moved = after.position[:2] - before.position[:2]
        assert np.hypot(*moved) == pytest.approx(keyframes[x1] - keyframes[x0], abs=0.02)
        assert abs(math.degrees(math.atan2(moved[1], moved[0]))) < 3.0
        axis = after.R_world_from_camera[:, 2]
        assert abs(math.degrees(math.atan2(axis[1], axis[0]))) < 3.0

    run = navigate(corridor, tmp_path / "hop", cfg=cfg, start=start,
                   occlusions=[(lens_off[0], cover(blind, hopped, 1)[1])])
    reached_the_goal(run, corridor)
    assert run.outcome.hops == 1 and run.outcome.replans == 0 and "hopped" in run.events

    off = dataclasses.replace(cfg, control=dataclasses.replace(cfg.control, hop_max_m=0.0))
    paper = navigate(corridor, tmp_path / "paper", cfg=off, start=start, occlusions=[lens_off], max_replans=0)
    assert paper.events[paper.events.index("waypoint") + 1:] == ["sweep", "lost"] and paper.outcome.hops == 0
    assert paper.outcome.reason == f"lost: vertex {to} not found after 0 re-plans"
