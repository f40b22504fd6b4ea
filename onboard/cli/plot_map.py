"""The map and the plan on a navigation run's trajectory (``onboard plot``).

A navigation run log carries the map's keyframe poses (``"map"`` line) and each plan (``"plan"``
lines), both in the MAPPING robot's odometry frame, while the trajectory is in the navigating
robot's own odometry (another robot, or the same one started elsewhere). What ties the two
frames together is the run itself: where the servo reached a waypoint (or the goal view), the
robot stood where the mapping robot took that keyframe (paper III-B: the servo drives the
camera to the keyframe's view). :func:`fit_frames` fits the rigid motion (rotation and
translation, no scale) between those pairs, least squares; one pair gives it from its headings.
Without a reached waypoint nothing ties them, and the picture says so instead of guessing.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass
from typing import Any

import numpy as np

from onboard.runlog import KeyframePose, RunLog

#: at most this many vertex numbers on the planned path (readable)
PATH_LABELS = 15
#: below this spread of the tie points (m), their headings decide the rotation, not their positions
MIN_SPREAD_M = 0.3


@dataclass(frozen=True)
class FrameFit:
    """The mapping odometry ``frame`` in this run's odometry: p_run = R(angle) p_map + t."""

    frame: str
    angle: float
    t: tuple[float, float]
    pairs: int
    rms_m: float

    def apply(self, x: float, y: float) -> tuple[float, float]:
        c, s = math.cos(self.angle), math.sin(self.angle)
        return c * x - s * y + self.t[0], s * x + c * y + self.t[1]


def _frame(log: RunLog) -> str | None:
    """The mapping frame the plans' vertices are in (most of them), else the map's most common."""
    counts = Counter(p[0] for plan in log.plans for p in plan.poses.values())
    if not counts and log.map is not None:
        counts = Counter(p[0] for p in log.map.poses.values())
    return counts.most_common(1)[0][0] if counts else None


def poses_of(log: RunLog) -> dict[int, KeyframePose]:
    """Every keyframe pose the run log knows (the map line's and the plans')."""
    poses: dict[int, KeyframePose] = dict(log.map.poses) if log.map is not None else {}
    for plan in log.plans:
        poses.update(plan.poses)
    return poses


def tie_points(log: RunLog, frame: str) -> list[tuple[KeyframePose, tuple[float, float, float]]]:
    """(keyframe pose, this run's odometry) where the run reached a waypoint or the goal view of a
    keyframe posed in ``frame``."""
    poses = poses_of(log)
    out = []
    for e in log.ticks:
        r = e.record
        if r.event in ("waypoint", "goal") and r.vertex in poses and poses[r.vertex][0] == frame \
                and r.x is not None and r.y is not None and r.theta is not None:
            out.append((poses[r.vertex], (r.x, r.y, r.theta)))
    return out


def fit_frames(log: RunLog) -> FrameFit | None:
    """The rigid motion from the mapping frame to this run's odometry, or None (nothing ties them)."""
    frame = _frame(log)
    if frame is None:
        return None
    pairs = tie_points(log, frame)
    if not pairs:
        return None
    src = np.array([(p[1], p[2]) for p, _ in pairs])
    dst = np.array([(q[0], q[1]) for _, q in pairs])
    if len(pairs) >= 2 and float(np.linalg.norm(src - src.mean(axis=0), axis=1).max()) >= MIN_SPREAD_M:
        a, b = src - src.mean(axis=0), dst - dst.mean(axis=0)  # Kabsch in 2D: the angle of sum(a x b, a . b)
        angle = math.atan2(float(np.sum(a[:, 0] * b[:, 1] - a[:, 1] * b[:, 0])), float(np.sum(a * b)))
    else:  # one place: the headings there give the rotation
        (p, q) = pairs[-1]
        angle = q[2] - p[3]
    c, s = math.cos(angle), math.sin(angle)
    rot = np.array([[c, -s], [s, c]])
    t = dst.mean(axis=0) - rot @ src.mean(axis=0)
    rms = float(np.sqrt(np.mean(np.sum((src @ rot.T + t - dst) ** 2, axis=1))))
    return FrameFit(frame, angle, (float(t[0]), float(t[1])), len(pairs), rms)


def draw_map_and_plan(ax: Any, log: RunLog) -> str | None:
    """The map's keyframes, the planned path(s) and the goal vertex on the trajectory axes ``ax``,
    in this run's odometry; returns a note for the title when they cannot be placed."""
    if not log.plans and log.map is None:
        return None
    fit = fit_frames(log)
    last = log.plans[-1] if log.plans else None
    route = "" if last is None else f" (planned {' > '.join(map(str, last.path[:8]))}" \
                                    f"{' > ...' if len(last.path) > 8 else ''})"
    if fit is None:
        return ("map and plan not drawn: no waypoint was reached, so nothing ties the map's odometry to this "
                f"run's{route}")
    poses = {v: p for v, p in poses_of(log).items() if p[0] == fit.frame}
    ax.plot(*zip(*(fit.apply(p[1], p[2]) for p in poses.values()), strict=True), "o", ms=3, color="0.6",
            zorder=1, label=f"map keyframe ({len(poses)}; mapping odometry fitted at {fit.pairs} "
                            f"waypoint{'s' if fit.pairs != 1 else ''} reached, rms {fit.rms_m:.2f} m)")
    for k, plan in enumerate(log.plans):
        xy = [fit.apply(poses[v][1], poses[v][2]) for v in plan.path if v in poses]
        if not xy:
            continue
        latest = k == len(log.plans) - 1
        label = (f"planned waypoints (plan {k + 1} of {len(log.plans)}, {len(plan.path)} vertices)" if latest
                 else "earlier plan" if k == 0 else None)
        ax.plot(*zip(*xy, strict=True), "D--" if latest else ":", ms=5, lw=1.0, color="tab:green",
                alpha=1.0 if latest else 0.4, mfc="none", zorder=2, label=label)
        if latest:
            step = max(1, len(plan.path) // PATH_LABELS)
            for v in plan.path[::step]:
                if v in poses:
                    ax.annotate(str(v), fit.apply(poses[v][1], poses[v][2]), fontsize=7, xytext=(-4, 6),
                                textcoords="offset points", color="darkgreen")
    if last is not None and last.goal in poses:
        ax.plot(*fit.apply(poses[last.goal][1], poses[last.goal][2]), "*", ms=18, mfc="none", mec="darkgreen",
                mew=1.5, zorder=3, label=f"goal vertex {last.goal} (where the map has it)")
    return None
