"""``onboard demo``: the main job: a simulated Create maps, a P3-AT with another camera navigates."""

from __future__ import annotations

import argparse
import importlib.util
import math
from itertools import pairwise

from onboard.cli.args import SIM_CPU_SCALE, SIM_CPU_SCALE_HELP, cpu_scale, output_dir, seed
from onboard.cli.output import STDERR, progress
from onboard.cli.sim_mission_cmd import add_world_option, mission_report
from onboard.sim.demo_goal import demo_goal
from onboard.sim.mission import run_mission


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("demo", help="the simulated two-robot mission with a summary and pictures")
    p.add_argument("--seed", type=seed, default=0, help="seed of the world's textures and the mission (default 0)")
    add_world_option(p)
    p.add_argument("--out", default="demo-out", metavar="DIR", help="pictures, map and run logs (default demo-out)")
    p.add_argument("--json", action="store_true", help="print one JSON document")
    p.add_argument("--cpu-scale", type=cpu_scale, default=SIM_CPU_SCALE, metavar="K", help=SIM_CPU_SCALE_HELP)
    p.set_defaults(handler=_demo)


def _demo(args: argparse.Namespace) -> int:
    out = output_dir(args.out)
    assert out is not None  # --out has a default
    progress("onboard demo: a Create (camera 0.30 m high, level, fx 290) maps the 30 m corridor loop of a 12 x 8 m "
             "rendered floor; a P3-AT (camera 0.55 m high, tilted 10 deg down, fx 255, lens distortion) is shown one "
             "of the Create's images, at least 10 m along the map and round a corner, and drives there with the "
             "four-stage epipolar servo. Real drivers, vision and control on a simulated clock.")
    result = run_mission("create", "p3at", args.seed, out_dir=out, progress=STDERR, world=args.world,
                         choose_goal=demo_goal, cpu_scale=args.cpu_scale)
    code = mission_report(result, out, args.json)
    if not args.json:
        driven = sum(math.dist((a.x, a.y), (b.x, b.y)) for (_, a), (_, b) in pairwise(result.navigator_trajectory))
        pictures = ["top_down.png", "views.png"]
        if result.navigation_runlog is not None and importlib.util.find_spec("matplotlib") is not None:
            pictures.append("error_profiles.png")
        wrong = result.navigation_wrong.total + result.mapping_wrong.total
        print(f"\n{'SUCCESS' if result.success else 'FAILED'}: {result.reason}; the {result.navigator} drove "
              f"{driven:.1f} m to the view of vertex {result.goal_vertex}. Wrong-place acceptances: "
              f"{result.navigation_wrong.total} navigating, {result.mapping_wrong.total} mapping"
              f"{'' if wrong == 0 else ' (see wrong_place_acceptances)'}. Pictures in {out}/ ({', '.join(pictures)}); "
              f"map {out}/map.sqlite; run logs {out}/mapping.jsonl and {out}/navigation.jsonl "
              f"(onboard plot RUNLOG -o OUT.png).")
    return code
