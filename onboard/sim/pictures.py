"""Pictures of a mission: the top-down world with both trajectories and the map, and the goal
view beside the navigator's final view (cv2 only; the error profiles come from the run log)."""

from __future__ import annotations

import math
from pathlib import Path

import cv2
import numpy as np

from onboard.errors import InputFileError
from onboard.sim.preview import MapCanvas
from onboard.sim.result import SUCCESS_HEADING_DEG, SUCCESS_POSITION_M, MissionResult
from onboard.sim.robots import robot_config
from onboard.vision.annotate import U8, WHITE, Caption, LegendEntry, stack
from onboard.vision.camera import CameraModel
from onboard.vision.mapping import Mapper

MAPPER_COLOUR = (200, 120, 40)
NAVIGATOR_COLOUR = (40, 40, 220)
GOAL_COLOUR = (30, 170, 30)
EDGE_COLOUR = (160, 160, 160)


def verdict(result: MissionResult) -> str:
    """'reached' or 'FAILED: why', with the final camera error when there is one."""
    error = ""
    if math.isfinite(result.final_position_error_m):
        error = (f", final camera error {100 * result.final_position_error_m:.1f} cm / "
                 f"{result.final_heading_error_deg:.2f} deg")
    return ("reached" if result.success else f"FAILED: {result.reason[:60]}") + error


def top_down_legend(result: MissionResult) -> list[LegendEntry]:
    return [
        LegendEntry(f"{result.mapper} mapping trajectory (true)", MAPPER_COLOUR, "line"),
        LegendEntry(f"{result.navigator} navigation trajectory (true)", NAVIGATOR_COLOUR, "thick"),
        LegendEntry("keyframe = map vertex (numbered: on the plan)", MAPPER_COLOUR, "dot"),
        LegendEntry("map edge (views that match)", EDGE_COLOUR, "line"),
        LegendEntry(f"{result.navigator} start / end", NAVIGATOR_COLOUR, "dot"),
        LegendEntry(f"goal view ({result.mapper} camera field of view)", GOAL_COLOUR, "wedge"),
    ]


def top_down(result: MissionResult, edges: list[tuple[int, int, int]] | None = None) -> tuple[U8, list[str]]:
    """World, map (vertices at the mapper's keyframe positions, edges), both trajectories, metre
    axes and a legend; returns the picture and every text on it."""
    assert result.world is not None
    canvas = MapCanvas(result.world, px_per_m=60.0, margin_m=0.7)
    pos = result.keyframes
    for a, b, _ in edges or []:
        if a in pos and b in pos:
            cv2.line(canvas.image, canvas.px(*pos[a]), canvas.px(*pos[b]), EDGE_COLOUR, 1, cv2.LINE_AA)
    canvas.path([(p.x, p.y) for _, p in result.mapper_trajectory], MAPPER_COLOUR, 1)
    canvas.path([(p.x, p.y) for _, p in result.navigator_trajectory], NAVIGATOR_COLOUR, 3)
    for x, y in pos.values():
        canvas.point(x, y, MAPPER_COLOUR, 3)
    canvas.axes()
    # the labels that matter most are placed first: they get the best places
    if result.goal_pose is not None:
        canvas.camera(CameraModel.from_config(robot_config(result.mapper).camera), result.goal_pose, GOAL_COLOUR,
                      f"goal (vertex {result.goal_vertex})")
    if result.navigator_trajectory:
        start, end = result.navigator_trajectory[0][1], result.navigator_trajectory[-1][1]
        canvas.point(start.x, start.y, NAVIGATOR_COLOUR, 6, f"{result.navigator} start")
        canvas.point(end.x, end.y, NAVIGATOR_COLOUR, 4)
    for v in result.navigation.path:
        if v in pos and v != result.goal_vertex:
            canvas.point(*pos[v], MAPPER_COLOUR, 3, str(v))
    title = Caption(canvas.image.shape[1], [f"{result.mapper} maps, {result.navigator} navigates: {verdict(result)}"],
                    columns=1)
    legend = Caption(canvas.image.shape[1], legend=top_down_legend(result), columns=2)
    image = stack(title.render(), canvas.image, legend.render())
    return image, title.texts + canvas.labels.texts + legend.texts


def camera_caption(kind: str) -> str:
    """Which robot's camera: kind, mount height and tilt, focal length (the sim robot's config)."""
    cam = robot_config(kind).camera
    return f"{kind} camera: {cam.mount.height_m:.2f} m high, tilt {cam.mount.tilt_deg:g} deg, fx {cam.fx:g} px"


def goal_and_final(result: MissionResult) -> tuple[U8, list[str]]:
    """The goal image (mapper's camera) beside the navigator's last frame (its own camera), each
    captioned with the robot and camera that took it, over the final error; and every text."""
    tiles, texts = [], []
    for label, kind, img in (("goal view", result.mapper, result.goal_image),
                             ("final view", result.navigator, result.final_image)):
        tile = np.full((240, 320), 0, np.uint8) if img is None else img
        tile = cv2.cvtColor(tile, cv2.COLOR_GRAY2BGR) if tile.ndim == 2 else tile
        caption = Caption(tile.shape[1] + 8, [label, camera_caption(kind)], columns=1)
        tiles.append(stack(caption.render(), cv2.copyMakeBorder(tile, 0, 4, 4, 4, cv2.BORDER_CONSTANT, value=WHITE)))
        texts += caption.texts
    h = max(t.shape[0] for t in tiles)
    row = np.hstack([cv2.copyMakeBorder(t, 0, h - t.shape[0], 0, 0, cv2.BORDER_CONSTANT, value=WHITE) for t in tiles])
    footer = Caption(row.shape[1], [f"{result.navigator} after navigating to the {result.mapper}'s view:",
                                    verdict(result),
                                    f"(success: within {100 * SUCCESS_POSITION_M:g} cm and {SUCCESS_HEADING_DEG:g} deg "
                                    f"of the goal camera on the floor plane)"], columns=1)
    image = stack(row, footer.render())
    return image, texts + footer.texts


def write_mission_pictures(result: MissionResult, out_dir: Path) -> list[Path]:
    """top_down.png and views.png in ``out_dir``; returns the paths written."""
    edges: list[tuple[int, int, int]] = []
    if result.map_path is not None and result.map_path.exists():
        with Mapper.open(result.map_path, robot_config(result.navigator), readonly=True) as mapper:
            edges = [(int(a), int(b), int(d["weight"])) for a, b, d in mapper.graph.g.edges(data=True)]
    written = []
    for name, (image, _) in (("top_down.png", top_down(result, edges)),
                             ("views.png", goal_and_final(result))):
        path = out_dir / name
        if not cv2.imwrite(str(path), image):
            raise InputFileError(f"{path}: cannot write the picture")
        written.append(path)
    return written
