"""Fig. 6 of the paper for one simulated run: error profiles per stage, errors to the target, path.

Needs matplotlib (the ``plot`` extra); :func:`plot_trial` raises ImportError without it.
"""

from __future__ import annotations

import math
from pathlib import Path
from typing import TYPE_CHECKING

import numpy as np

from onboard.control.servo import Stage
from onboard.control.unicycle import camera_pose
from onboard.sim.servo import TrialResult

if TYPE_CHECKING:
    from matplotlib.axes import Axes

STAGE_COLOURS = {1: "#1f77b4", 2: "#ff7f0e", 3: "#2ca02c", 4: "#d62728"}


def plot_trial(result: TrialResult, path: str | Path, title: str = "") -> None:
    """Draw ``result`` (run with ``keep_trace=True``) to ``path`` (PNG)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    tr = result.trace
    sc = result.scenario
    if not tr or sc is None:
        raise ValueError("plot_trial needs a result run with keep_trace=True")
    t = np.array([k.t for k in tr])
    # stage of each tick = the stage the servo was in when it computed the command
    ran = np.array([int(tr[i - 1].stage) if i else 1 for i in range(len(tr))])

    def col(get: str) -> np.ndarray:  # an observation field over the run, NaN where undefined
        vals = np.array([getattr(k.obs, get) for k in tr], dtype=float)
        vals[~np.isfinite(vals)] = np.nan
        return vals

    f = tr[0].obs.fx
    cap = f * math.tan(math.radians(80.0))  # epipoles near infinity would flatten everything else
    line = np.clip(-f * np.tan(np.arctan(np.tan(col("bearing")))), -cap, cap)  # e_au of the heading line
    servo = np.array([k.error for k in tr], dtype=float)  # the servo's own (filtered) stage error
    series = [
        ("stage 1: e_au, heading frame (px)", line, servo, 1),
        ("stage 2: e_au - e_du, f tan(yaw error) (px)", np.clip(f * np.tan(col("yaw_error")), -cap, cap), servo, 2),
        ("stage 3: Err_pix (px)", col("err_pix"), servo, 3),
        ("stage 4: phi (deg)", np.degrees([k.state.phi for k in tr]), np.degrees([k.state.phi for k in tr]), 4),
        ("translational error to the target (m)", np.array([k.position_error_m for k in tr]), None, 0),
        ("angular error to the target (deg)", np.array([k.heading_error_deg for k in tr]), None, 0),
    ]
    changes = [t[i] for i in range(1, len(tr)) if ran[i] != ran[i - 1]]
    fig = plt.figure(figsize=(15, 7.5))
    grid = fig.add_gridspec(2, 4)
    for n, (label, y, used, own) in enumerate(series):
        ax = fig.add_subplot(grid[n // 3, n % 3])
        ax.plot(t, y, color="0.6", lw=0.8, label="observed" if own else None)
        if own and used is not None:
            m = ran == own
            ax.plot(t[m], used[m], ".", ms=2.5, color=STAGE_COLOURS[own], label=f"servo, stage {own}")
            ax.legend(loc="best", fontsize=7)
        for c in changes:
            ax.axvline(c, ls=":", color="k", lw=0.8)
        ax.set_title(label, fontsize=9)
        ax.set_xlabel("t (s)", fontsize=8)
        ax.tick_params(labelsize=7)
        ax.grid(alpha=0.3)
    _draw_path(fig.add_subplot(grid[:, 3]), result, ran)
    outcome = result.outcome.name if result.outcome != Stage.DONE else "DONE"
    fig.suptitle(title or (f"four-stage servo: {outcome}, final error {100 * result.position_error_m:.1f} cm, "
                           f"{result.heading_error_deg:.2f} deg, {len(tr)} ticks"), fontsize=11)
    fig.tight_layout()
    fig.savefig(path, dpi=110)
    plt.close(fig)


def _draw_path(ax: Axes, result: TrialResult, ran: np.ndarray) -> None:
    sc = result.scenario
    assert sc is not None
    tr = result.trace
    ax.scatter(sc.points[:, 0], sc.points[:, 1], s=3, color="0.75", label="3-D points (top view)")
    cams = [camera_pose(k.state, sc.robot) for k in tr]
    cx, cy = np.array([c.x for c in cams]), np.array([c.y for c in cams])
    rx, ry = np.array([k.state.x for k in tr]), np.array([k.state.y for k in tr])
    ax.plot(rx, ry, "-", color="0.4", lw=0.8, label="robot centre")
    for s, colour in STAGE_COLOURS.items():
        m = ran == s
        if m.any():
            ax.plot(cx[m], cy[m], ".", ms=3, color=colour, label=f"camera, stage {s}")
    d = sc.desired_pose
    end = tr[-1].state
    arrows = ((cams[0].x, cams[0].y, cams[0].yaw, "k", "start camera"), (d.x, d.y, d.yaw, "m", "desired camera"),
              (end.x, end.y, end.theta, "tab:red", "final robot heading"))
    for x, y, yaw, colour, name in arrows:
        ax.arrow(x, y, 0.4 * math.cos(yaw), 0.4 * math.sin(yaw), width=0.02, color=colour, label=name)
    ax.set_aspect("equal")
    near = np.hypot(sc.points[:, 0] - d.x, sc.points[:, 1] - d.y) < 6.0
    xs = np.concatenate((cx, [d.x], sc.points[near, 0]))
    ys = np.concatenate((cy, [d.y], sc.points[near, 1]))
    ax.set_xlim(xs.min() - 0.5, xs.max() + 0.5)
    ax.set_ylim(ys.min() - 0.5, ys.max() + 0.5)
    ax.set_title("top-down path (m)", fontsize=9)
    ax.legend(loc="best", fontsize=7)
    ax.grid(alpha=0.3)
