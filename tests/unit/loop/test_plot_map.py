"""``onboard plot`` of a navigation run draws the map's keyframes, the planned waypoints and the
goal vertex on the trajectory (issue 14), placed by fitting the mapping robot's odometry to this
run's where the run reached a waypoint; and says so when nothing ties the two."""

from __future__ import annotations

import math
import re
from pathlib import Path

import numpy as np
import pytest

from onboard.cli.plot_map import fit_frames
from onboard.runlog import MapRecord, PlanRecord, RunHeader, RunLogWriter, TickEntry, TickRecord, read_runlog

FRAME = "sim-create 2026-12-17T20:00:00.000+00:00"
#: the mapping robot's keyframes (its odometry): 5 m east, a corner, 3 m north
KEYFRAMES = {k: (FRAME, float(min(k, 5)), float(max(0, k - 5)), 0.0 if k < 5 else math.pi / 2) for k in range(9)}
#: the navigator's odometry is another frame: turned 90 degrees and shifted
ANGLE, SHIFT = math.pi / 2, (2.0, -1.0)
PATH = (2, 3, 4, 5, 6, 7, 8)


def _to_run(x: float, y: float) -> tuple[float, float]:
    c, s = math.cos(ANGLE), math.sin(ANGLE)
    return c * x - s * y + SHIFT[0], s * x + c * y + SHIFT[1]


def navigation_log(path: Path, reached: tuple[int, ...] = (3, 5, 7), goal: bool = True) -> None:
    """The navigator drives the path from vertex 2 to 8, reaching ``reached`` (then the goal)."""
    events = [*((v, "waypoint") for v in reached), *([(8, "goal")] if goal else [])]
    with RunLogWriter(path, RunHeader(mode="navigate", clock="sim", rate_hz=10.0,
                                      robot={"kind": "p3at", "name": "sim-p3at"})) as w:
        w.write_map(MapRecord("map.sqlite", 9, dict(KEYFRAMES)))
        w.write_plan(PlanRecord(0.0, PATH, {v: KEYFRAMES[v] for v in PATH}))
        for n, v in enumerate(PATH):
            _, x, y, theta = KEYFRAMES[v]
            rx, ry = _to_run(x, y)
            event = next((e for u, e in events if u == v), "localized" if v == 2 else None)
            w.write_tick(TickEntry(n=n, t=0.1 * n, dt=0.1, record=TickRecord(
                stage="3", x=rx, y=ry, theta=theta + ANGLE, vertex=v, event=event), timings_ms={}, tick_ms=5.0,
                overrun=False))


def test_the_map_and_plan_lines_read_back_as_written(tmp_path: Path) -> None:
    path = tmp_path / "nav.jsonl"
    navigation_log(path)
    log = read_runlog(path)
    assert log.map == MapRecord("map.sqlite", 9, KEYFRAMES)
    assert log.plans == [PlanRecord(0.0, PATH, {v: KEYFRAMES[v] for v in PATH})]
    assert log.plans[0].goal == 8 and len(log.ticks) == len(PATH)


@pytest.mark.parametrize("reached", [(3, 5, 7), (5,)])
def test_the_mapping_odometry_is_fitted_to_this_runs_at_the_waypoints_reached(
        tmp_path: Path, reached: tuple[int, ...]) -> None:
    path = tmp_path / "nav.jsonl"
    navigation_log(path, reached, goal=len(reached) > 1)  # one waypoint alone: its heading gives the rotation
    fit = fit_frames(read_runlog(path))
    assert fit is not None and fit.frame == FRAME and fit.pairs == len(reached) + (len(reached) > 1)
    assert fit.angle == pytest.approx(ANGLE) and fit.t == pytest.approx(SHIFT, abs=1e-9)
    assert fit.rms_m == pytest.approx(0.0, abs=1e-9)


def test_the_trajectory_shows_the_map_keyframes_the_planned_waypoints_and_the_goal_in_this_runs_odometry(
        tmp_path: Path) -> None:
    import matplotlib

    from onboard.cli.plot_cmd import draw

    matplotlib.use("Agg")
    path = tmp_path / "nav.jsonl"
    navigation_log(path)
    fig = draw(read_runlog(path))
    traj = next(ax for ax in fig.axes if ax.get_title().startswith("trajectory"))
    lines = {line.get_label(): line.get_xydata() for line in traj.lines}
    keyframes = lines["map keyframe (9; mapping odometry fitted at 4 waypoints reached, rms 0.00 m)"]
    np.testing.assert_allclose(keyframes, [_to_run(p[1], p[2]) for p in KEYFRAMES.values()], atol=1e-9)
    np.testing.assert_allclose(lines["planned waypoints (plan 1 of 1, 7 vertices)"],
                               [_to_run(*KEYFRAMES[v][1:3]) for v in PATH], atol=1e-9)
    np.testing.assert_allclose(lines["goal vertex 8 (where the map has it)"], [_to_run(5.0, 3.0)], atol=1e-9)
    labels = {t.get_text() for t in traj.texts}
    assert {str(v) for v in PATH} <= labels  # the plan's vertices numbered


def test_without_a_waypoint_reached_the_picture_says_why_the_map_is_not_drawn(tmp_path: Path) -> None:
    import matplotlib

    from onboard.cli.plot_cmd import draw

    matplotlib.use("Agg")
    path = tmp_path / "nav.jsonl"
    navigation_log(path, reached=(), goal=False)
    log = read_runlog(path)
    assert fit_frames(log) is None
    traj = next(ax for ax in draw(log).axes if ax.get_title().startswith("trajectory"))
    assert "map and plan not drawn: no waypoint was reached" in traj.get_title()
    assert "(planned 2 > 3 > 4 > 5 > 6 > 7 > 8)" in traj.get_title()
    assert not any(str(line.get_label()).startswith("map keyframe") for line in traj.lines)


@pytest.mark.parametrize(("line", "needle"), [
    ('{"type":"plan","t":1.0,"path":"3-4"}', "'path' should be a list of vertex ids"),
    ('{"type":"plan","t":1.0,"path":[3,4],"poses":{"3":["f",1.0,"x",0.0]}}',
     "'poses.3' should be [odometry frame, x, y, theta]"),
    ('{"type":"map","map":"m","vertices":2,"poses":{"a":["f",1,2,3]}}', "'poses' should be vertex ids as keys"),
])
def test_a_bad_map_or_plan_line_names_the_file_and_line(tmp_path: Path, line: str, needle: str) -> None:
    from onboard.errors import InputFileError

    path = tmp_path / "nav.jsonl"
    navigation_log(path)
    path.write_text(path.read_text() + line + "\n" + path.read_text().splitlines()[-1] + "\n")
    with pytest.raises(InputFileError, match=re.escape(f"nav.jsonl:{len(PATH) + 4}: {needle}")):
        read_runlog(path)
