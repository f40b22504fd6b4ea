"""A short heterogeneous mission end to end (issue 6 and 7): the Create maps 8 m of corridor through
the real mapping loop; the P3-AT (camera 0.25 m higher, tilted 10 degrees, other intrinsics and
lens distortion) is shown one of the Create's keyframe images and drives there through the real
navigation loop, drivers talking the real wire protocols to the simulators."""

from __future__ import annotations

import math
from pathlib import Path

from onboard.cli.plot_map import fit_frames
from onboard.navigation import NavigationMode
from onboard.runlog import TickRecord, read_runlog
from onboard.sim.mission import run_mission
from onboard.sim.result import SUCCESS_HEADING_DEG, SUCCESS_POSITION_M
from onboard.sim.robots import robot_config


def test_p3at_reaches_a_view_taken_by_the_create(tmp_path: Path) -> None:
    result = run_mission("create", "p3at", 3, out_dir=tmp_path, route_length_m=8.0)
    assert result.vertices >= 8 and result.edges >= result.vertices - 1
    assert result.success, result.reason
    assert result.final_position_error_m <= SUCCESS_POSITION_M
    assert result.final_heading_error_deg <= SUCCESS_HEADING_DEG
    # every waypoint of the (last) plan was reached, or passed because the one after it verified
    nav = result.navigation
    assert nav.waypoints + nav.skipped >= len(nav.path)
    log = read_runlog(tmp_path / "navigation.jsonl")
    # global localization from the first frame after the camera's warm-up, standing still until then
    warm = next(k for k, t in enumerate(log.ticks) if t.t >= robot_config("p3at").camera.warmup_s)
    assert log.ticks[warm].record.event == "localized"
    assert all(t.record.event is None and t.record.u1 == 0.0 for t in log.ticks[:warm])
    stages = {t.record.stage for t in log.ticks}
    assert {"1", "2", "3", "4"} <= stages  # the four stages ran (stage 4 at the goal)
    assert log.end is not None and log.end.reason == "reached the goal view"
    # the map's keyframes with the Create's odometry, one frame, and the plan: what plot draws (issue 14)
    assert log.map is not None and log.map.vertices >= result.vertices
    assert len(log.map.poses) == result.vertices and len({p[0] for p in log.map.poses.values()}) == 1
    assert log.plans and log.plans[-1].path == tuple(nav.path)
    fit = fit_frames(log)  # the Create's odometry fitted to the P3-AT's where it reached waypoints
    assert fit is not None and fit.pairs >= 2 and fit.rms_m < 0.3


def test_a_bump_backs_the_robot_away_and_it_replans_to_the_goal(tmp_path: Path) -> None:
    # the second bump comes while it backs away (coasting into the obstacle, or one behind it)
    result = run_mission("create", "p3at", 3, out_dir=tmp_path, route_length_m=4.0, bump_at_s=(4.0, 5.0))
    assert result.success, result.reason
    nav = result.navigation
    assert nav.bumps == 2 and nav.replans == 1  # one back-off and re-plan for both
    ticks = read_runlog(tmp_path / "navigation.jsonl").ticks
    events = [t for t in ticks if t.record.event]
    names = [t.record.event for t in events]
    k = names.index("bump")
    assert names[k:k + 3] == ["bump", "bump", "backed off"] and "localized" in names[k + 3:]
    bump, backed = events[k], events[k + 2]
    assert bump.t >= 4.0 and backed.t > 5.0
    before = ticks[ticks.index(bump) - 1].record

    def along(a: TickRecord, b: TickRecord) -> float:  # odometry travel from a to b along a's heading
        assert a.x is not None and a.y is not None and a.theta is not None and b.x is not None and b.y is not None
        return (b.x - a.x) * math.cos(a.theta) + (b.y - a.y) * math.sin(a.theta)

    moving = along(before, bump.record)
    assert bump.record.u1 is not None
    forward = moving > 1e-3 or (abs(moving) <= 1e-3 and bump.record.u1 >= 0.0)  # its motion, else its command
    away = along(bump.record, backed.record)
    # back against that, at least BACK_OFF_M by odometry, before looking again
    assert (away < 0.0) == forward
    assert abs(away) >= NavigationMode.BACK_OFF_M
