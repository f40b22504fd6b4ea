"""Wrong places at random poses (issue 12): the other robot's views localized in a mapper's map.

The mapper robot maps the corridor loop (the campaign's own mapping run); the navigator's camera
is then put at ``queries`` random poses near the route (the campaign's start draw: a route point
moved by up to 0.25 m, the route's heading or its reverse, +-0.5 rad, and the pan at +-0.6 rad),
under the navigating run's lighting and camera effects, and each view is localized as navigation
does. A place navigation takes (localized, and not turned more than 45 deg by the verified motion
or a rival, :func:`~onboard.navigation.route.turned_away`) is ``wrong`` when the vertex's camera
is more than 1 m or 45 deg from the navigator's (:func:`~onboard.sim.groundtruth.is_wrong_place`).
Half the views face a way the mapper never looked: refusing them is right.
"""

from __future__ import annotations

import tempfile
from collections import Counter
from pathlib import Path
from typing import Any

import numpy as np

from onboard.navigation.route import turned_away
from onboard.sim.camera_effects import still_image
from onboard.sim.groundtruth import is_wrong_place, pose_error
from onboard.sim.mission import map_world, navigator_start
from onboard.sim.pose import camera_pose
from onboard.sim.robots import robot_config
from onboard.sim.world import make_world
from onboard.vision.camera import CameraModel
from onboard.vision.mapping import Mapper

#: the navigator's pan at a random pose is drawn from +-this (rad)
PAN_RAD = 0.6


def run(world_name: str, mapper_kind: str, *, queries: int, seed: int,
        route_length_m: float | None = None) -> dict[str, Any]:
    """Map with ``mapper_kind``, localize the other robot's views at ``queries`` random poses."""
    navigator_kind = "p3at" if mapper_kind == "create" else "create"
    world = make_world(world_name, 0)
    cfg = robot_config(navigator_kind)
    camera = CameraModel.from_config(cfg.camera)
    rng = np.random.default_rng(seed)
    statuses: Counter[str] = Counter()
    right, wrong, turned = 0, [], 0
    with tempfile.TemporaryDirectory(prefix="onboard-bench-places-") as tmp:
        built = map_world(world, mapper_kind, Path(tmp) / "map.sqlite", seed=seed, route_length_m=route_length_m)
        with Mapper.open(built.path, cfg, readonly=True, create=False) as mapper:
            for k in range(queries):
                start = navigator_start(world, rng, built.route, cfg.sim.robot_radius_m)
                pose = camera_pose(start.x, start.y, start.theta, cfg.camera.mount,
                                   float(rng.uniform(-PAN_RAD, PAN_RAD)))
                res = mapper.localize(still_image(world, camera, pose, [seed, k], navigating=True), camera)
                statuses[res.status] += 1
                if not res.ok or res.vertex is None:
                    continue
                if turned_away(res):
                    turned += 1
                    continue
                place = built.keyframe_poses[res.vertex]
                if is_wrong_place(pose, place):
                    metres, degrees = pose_error(pose, place)
                    wrong.append({"query": k, "vertex": res.vertex, "inliers": res.inliers,
                                  "m": round(metres, 2), "deg": round(degrees, 1)})
                else:
                    right += 1
        vertices = mapper.n_vertices
    return {"world": world_name, "mapper": mapper_kind, "navigator": navigator_kind, "seed": seed,
            "map_vertices": vertices, "queries": queries, "statuses": dict(sorted(statuses.items())),
            "accepted": right + len(wrong), "right": right, "wrong": len(wrong), "turned_away": turned,
            "wrong_places": wrong}
