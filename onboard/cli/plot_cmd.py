"""``onboard plot RUNLOG -o OUT.png``: a run log as pictures.

The odometry trajectory (a map run's keyframes on it; a navigation run's localizations, waypoints
reached and goal, and the map's keyframes, the planned waypoints and the goal vertex placed by
:mod:`onboard.cli.plot_map`), and the time panels that have data for the run (:data:`PANELS`): the
navigation's stage, the error profiles e_au, e_au - e_du and Err_pix like the paper's Fig. 6 (each
change of stage dotted), the pan angle, a map run's vertex and keyframes, the match count, the
commands U = [u1, u2, u3], the loop timing (per-stage wall times per tick against the period,
overruns marked) and perception (the age of the observation each tick acted on against
``control.max_observation_age_s``, and the frames dropped). Each panel is a small function; a new
one is a :class:`Panel` in the list.
Needs matplotlib (the ``plot`` extra).
"""

from __future__ import annotations

import argparse
import importlib
import math
from collections.abc import Callable
from dataclasses import dataclass
from pathlib import Path
from typing import Any

from onboard.cli.args import picture_path
from onboard.cli.output import emit_json
from onboard.cli.plot_map import draw_map_and_plan
from onboard.errors import InputFileError, UserInputError
from onboard.extras import install_command
from onboard.runlog import RunLog, TickEntry, read_runlog


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("plot", help="plot a run log: error profiles (paper Fig. 6), trajectory, loop timing")
    p.add_argument("runlog", metavar="RUNLOG", help="a run log written by 'onboard run' (JSON lines)")
    p.add_argument("-o", "--output", required=True, type=picture_path, metavar="OUT.png",
                   help="picture to write (.png or .jpg, in an existing directory)")
    p.add_argument("--json", action="store_true", help="print one JSON document")
    p.set_defaults(handler=_plot)


def _plot(args: argparse.Namespace) -> int:
    try:
        matplotlib = importlib.import_module("matplotlib")
    except ImportError as err:
        raise UserInputError(f"plotting needs matplotlib: {install_command('plot')}") from err
    matplotlib.use("Agg")
    log = read_runlog(args.runlog)
    if not log.ticks:
        raise InputFileError(f"run log {log.path}: no tick records to plot")
    out: Path = args.output
    fig = draw(log)
    try:
        fig.savefig(out, dpi=100)
    except OSError as err:
        raise InputFileError(f"{out}: cannot write the picture ({err.strerror})") from err
    finally:
        importlib.import_module("matplotlib.pyplot").close(fig)
    summary = {
        "runlog": str(log.path), "output": str(out), "ticks": len(log.ticks), "truncated": log.truncated,
        "end": None if log.end is None else {"reason": log.end.reason, "ok": log.end.ok},
    }
    if args.json:
        emit_json(summary)
    else:
        tail = " (last line truncated)" if log.truncated else ""
        print(f"{out}: {len(log.ticks)} ticks from {log.path}{tail}")
    return 0


def _series(log: RunLog, name: str) -> list[float]:
    values = [getattr(e.record, name) for e in log.ticks]
    return [math.nan if v is None else float(v) for v in values]


def _finite(values: list[float]) -> bool:
    return any(math.isfinite(v) for v in values)


@dataclass(frozen=True)
class Panel:
    """One time panel: shown when ``has_data`` says the run log has something for it."""

    name: str
    has_data: Callable[[RunLog], bool]
    draw: Callable[[Any, RunLog, list[float]], None]


def _events(log: RunLog, t: list[float], *names: str) -> list[tuple[float, TickEntry]]:
    """(time, tick) of the ticks whose event is one of ``names``."""
    return [(ti, e) for ti, e in zip(t, log.ticks, strict=True) if e.record.event in names]


def _keyframes(log: RunLog, t: list[float]) -> list[tuple[float, TickEntry]]:
    """(time, tick) of the ticks that inserted a keyframe (``TickRecord.keyframe``, its vertex)."""
    return [(ti, e) for ti, e in zip(t, log.ticks, strict=True) if e.record.keyframe is not None]


# time panels ----------------------------------------------------------------------------------

#: the stage axis, bottom to top: navigation phases, the four servo stages (paper III-B), the end
_STAGES = ("localize", "sweep", "turn", "back_off", "hop", "1", "2", "3", "4", "done", "failed")
_STAGE_NAMES = {"1": "1 rotate robot", "2": "2 align camera", "3": "3 translate", "4": "4 align robot",
                "back_off": "back off", "hop": "hop (odometry)"}


def _stage_panel(ax: Any, log: RunLog, t: list[float]) -> None:
    stages = [e.record.stage for e in log.ticks]
    used = [s for s in _STAGES if s in stages] + sorted({s for s in stages if s and s not in _STAGES})
    level = {s: k for k, s in enumerate(used)}
    ax.step(t, [level.get(s, math.nan) if s else math.nan for s in stages], where="post", lw=1.2)
    ax.set_yticks(range(len(used)), [_STAGE_NAMES.get(s, s) for s in used], fontsize=8)
    ax.set_ylabel("stage")
    for when, e in _events(log, t, "waypoint", "goal"):
        ax.axvline(when, color="tab:green", lw=0.9, ls="--")
        ax.annotate(f"vertex {e.record.vertex}", (when, 1.0), xycoords=("data", "axes fraction"), fontsize=7,
                    rotation=90, va="top", ha="right", color="tab:green")


def _profile_panel(label: str, values: Callable[[RunLog], list[float]]) -> Panel:
    """An error profile of the paper's Fig. 6, with each change of stage dotted."""
    def draw(ax: Any, log: RunLog, t: list[float]) -> None:
        ax.plot(t, values(log), lw=1.2)
        ax.set_ylabel(label)
        for when, _ in _stage_changes(log, t):
            ax.axvline(when, ls=":", color="k", lw=0.6)
    return Panel(label, lambda log: _finite(values(log)), draw)


def _e_au_minus_e_du(log: RunLog) -> list[float]:
    return [a - d for a, d in zip(_series(log, "e_au"), _series(log, "e_du"), strict=True)]


def _map_panel(ax: Any, log: RunLog, t: list[float]) -> None:
    """Which vertex the robot is at, with each keyframe (a new vertex) marked."""
    ax.step(t, _series(log, "vertex"), where="post", lw=1.0, color="tab:blue", label="vertex the robot is at")
    keyframes = _keyframes(log, t)
    if keyframes:
        ax.plot([w for w, _ in keyframes], [float(e.record.keyframe or 0) for _, e in keyframes], "o", ms=4,
                color="tab:orange", label=f"keyframe inserted ({len(keyframes)})")
    ax.set_ylabel("vertex id")
    ax.legend(fontsize=8, loc="upper left")


def _matches_panel(ax: Any, log: RunLog, t: list[float]) -> None:
    ax.plot(t, _series(log, "matches"), lw=0.8, color="tab:purple")
    ax.set_ylabel("matches [features]")
    for when, _ in _keyframes(log, t):
        ax.axvline(when, color="tab:orange", lw=0.4, alpha=0.6)


def _pan_panel(ax: Any, log: RunLog, t: list[float]) -> None:
    ax.plot(t, [math.degrees(v) for v in _series(log, "phi")], lw=1.2)
    ax.set_ylabel("pan phi [deg]")


def _commands_panel(ax: Any, log: RunLog, t: list[float]) -> None:
    for name, label in (("u1", "u1 forward [m/s]"), ("u2", "u2 turn [rad/s]"), ("u3", "u3 pan [rad/s]")):
        values = _series(log, name)
        if any(math.isfinite(v) and v != 0.0 for v in values):
            ax.plot(t, values, lw=1.0, label=label)
    ax.legend(fontsize=8, loc="upper right")
    ax.set_ylabel("command U")


def _timing_panel(ax: Any, log: RunLog, t: list[float]) -> None:
    stages = list(dict.fromkeys(name for e in log.ticks for name in e.timings_ms))
    for name in stages:
        ax.plot(t, [e.timings_ms.get(name, math.nan) for e in log.ticks], lw=0.8, label=name)
    ax.plot(t, [e.tick_ms for e in log.ticks], "k", lw=0.8, label="tick")
    ax.axhline(1000.0 / log.header.rate_hz, color="r", ls="--", lw=0.8, label="period")
    over = [(ti, e.tick_ms) for ti, e in zip(t, log.ticks, strict=True) if e.overrun]
    if over:
        ax.plot(*zip(*over, strict=True), "rx", label=f"overrun ({len(over)})")
    ax.set_ylabel("wall time [ms]")
    ax.legend(fontsize=7, loc="upper right", ncol=2)


def _has_motion(log: RunLog) -> bool:
    return any(_finite(_series(log, u)) for u in ("u1", "u2", "u3"))


def perception_panel(ax: Any, log: RunLog, t: list[float]) -> None:
    """Observation age per tick (ms) against the stale bound, frames dropped so far, overruns."""
    age = [math.nan if e.record.obs_age is None else e.record.obs_age * 1e3 for e in log.ticks]
    ax.plot(t, age, lw=1.0, label="observation age (capture to tick)")
    bound = log.header.config.get("control", {}).get("max_observation_age_s")
    if isinstance(bound, int | float):
        ax.axhline(bound * 1e3, color="r", ls="--", lw=0.8, label="control.max_observation_age_s")
    ax.set_ylabel("age [ms]")
    ax.set_xlabel("t [s]")
    ax.grid(alpha=0.3)
    dropped = [math.nan if e.record.dropped is None else float(e.record.dropped) for e in log.ticks]
    twin = ax.twinx()
    twin.plot(t, dropped, color="tab:gray", lw=1.0, label="frames dropped (total)")
    twin.set_ylabel("frames dropped")
    lines = ax.get_legend_handles_labels()
    more = twin.get_legend_handles_labels()
    ax.legend(lines[0] + more[0], lines[1] + more[1], fontsize=7, loc="upper left")
    overruns = sum(e.overrun for e in log.ticks)
    ax.set_title(f"perception: {overruns} control-tick overruns in {len(log.ticks)} ticks", fontsize=10)


#: the time panels, top to bottom, each drawn only when the run log has data for it
PANELS: tuple[Panel, ...] = (
    Panel("stage", lambda log: any(e.record.stage not in (None, "map") for e in log.ticks), _stage_panel),
    _profile_panel("e_au [px]", lambda log: _series(log, "e_au")),
    _profile_panel("e_au - e_du [px]", _e_au_minus_e_du),
    _profile_panel("Err_pix [px]", lambda log: _series(log, "Err_pix")),
    Panel("pan", lambda log: any(math.isfinite(v) and v != 0.0 for v in _series(log, "phi")), _pan_panel),
    Panel("map", lambda log: any(e.record.keyframe is not None for e in log.ticks), _map_panel),
    Panel("matches", lambda log: _finite(_series(log, "matches")), _matches_panel),
    Panel("commands", _has_motion, _commands_panel),
    Panel("timing", lambda log: True, _timing_panel),
    Panel("perception", lambda log: any(e.record.obs_age is not None for e in log.ticks), perception_panel),
)


# the trajectory -------------------------------------------------------------------------------

#: trajectory markers for navigation events: event -> (matplotlib format, legend label)
_NAV_MARKS = {"localized": ("b^", "localized at vertex"), "waypoint": ("gD", "waypoint reached (vertex)"),
              "replan": ("m*", "re-plan"), "bump": ("rX", "bump"), "stall": ("yX", "wheel stall"),
              "sweep": ("c+", "camera sweep")}


def _trajectory_panel(ax: Any, log: RunLog, t: list[float]) -> None:
    """The odometry trajectory with the run's keyframes (map) or its waypoints and goal (navigate)."""
    x, y = _series(log, "x"), _series(log, "y")
    ax.plot(x, y, lw=1.2, color="tab:blue", label="odometry")
    finite = [(a, b) for a, b in zip(x, y, strict=True) if math.isfinite(a) and math.isfinite(b)]
    if finite:
        ax.plot(*finite[0], "go", label="start")
        ax.plot(*finite[-1], "rs", label="end")
    keyframes = _keyframes(log, t)
    if keyframes:
        ax.plot([e.record.x for _, e in keyframes], [e.record.y for _, e in keyframes], "o", ms=4,
                color="tab:orange", label=f"keyframe ({len(keyframes)} new vertices)")
        step = max(1, len(keyframes) // 15)  # at most ~15 numbers: readable
        for _, e in keyframes[::step]:
            ax.annotate(str(e.record.keyframe), (e.record.x, e.record.y), fontsize=7, xytext=(3, 3),
                        textcoords="offset points", color="tab:orange")
    for event, (fmt, label) in _NAV_MARKS.items():
        marks = _events(log, t, event)
        if not marks:
            continue
        ax.plot([e.record.x for _, e in marks], [e.record.y for _, e in marks], fmt, ms=7, label=label)
        if event in ("localized", "waypoint"):
            for _, e in marks:
                ax.annotate(str(e.record.vertex), (e.record.x, e.record.y), fontsize=8, xytext=(4, -10),
                            textcoords="offset points")
    goal = _events(log, t, "goal")
    if goal:
        e = goal[-1][1]
        ax.plot(e.record.x, e.record.y, "*", color="gold", mec="k", ms=16, label=f"goal view reached (vertex "
                f"{e.record.vertex})")
    note = draw_map_and_plan(ax, log)
    ax.set_aspect("equal", adjustable="datalim")
    ax.set_xlabel("x [m] (odometry)")
    ax.set_ylabel("y [m] (odometry)")
    ax.set_title("trajectory" if note is None else f"trajectory\n{note}", fontsize=10, wrap=True)
    ax.legend(fontsize=7, loc="upper center", bbox_to_anchor=(0.5, -0.1), ncol=2)  # below: the map stays visible


def draw(log: RunLog) -> Any:
    """The figure for ``log`` (matplotlib must be importable): the trajectory and the time panels
    that have data for this run (:data:`PANELS`)."""
    plt = importlib.import_module("matplotlib.pyplot")
    t = [e.t - log.ticks[0].t for e in log.ticks]
    panels = [p for p in PANELS if p.has_data(log)]
    rows = max(2, -(-(len(panels) + 2) // 2))
    right = len(panels) - rows  # time panels in the right column, below the trajectory
    fig = plt.figure(figsize=(14, 2.6 * rows + 0.6), layout="constrained")
    grid = fig.add_gridspec(rows, 2)
    slots = [grid[k, 0] for k in range(rows)] + [grid[rows - right + k, 1] for k in range(max(0, right))]
    first: Any = None
    for slot, panel in zip(slots, panels, strict=False):
        ax = fig.add_subplot(slot, sharex=first)
        first = first or ax
        panel.draw(ax, log, t)
        ax.grid(alpha=0.3)
        ax.set_xlabel("t [s]")
    traj = fig.add_subplot(grid[0:rows - max(0, right), 1])
    _trajectory_panel(traj, log, t)
    traj.grid(alpha=0.3)
    h = log.header
    end = "" if log.end is None else f" - {log.end.reason}"
    fig.suptitle(f"{h.robot.get('name', '?')} ({h.robot.get('kind', '?')}), mode {h.mode}, "
                 f"{h.start_time}{end}", fontsize=11)
    return fig


def _stage_changes(log: RunLog, t: list[float]) -> list[tuple[float, str]]:
    """(time, new stage) wherever the controller stage changes (the first stage is not a change)."""
    out: list[tuple[float, str]] = []
    last: str | None = None
    for ti, e in zip(t, log.ticks, strict=True):
        stage = e.record.stage
        if stage is None:
            continue
        if last is not None and stage != last:
            out.append((ti, stage))
        last = stage
    return out
