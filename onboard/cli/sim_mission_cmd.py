"""``onboard sim mission`` and ``onboard sim campaign``: heterogeneous missions in the rendered world."""

from __future__ import annotations

import argparse
from pathlib import Path

from onboard.cli.args import (
    SIM_CPU_SCALE,
    SIM_CPU_SCALE_HELP,
    count,
    cpu_scale,
    output_dir,
    positive_metres,
    seed,
)
from onboard.cli.output import STDERR, emit_json, progress, table
from onboard.extras import install_command
from onboard.sim.mission import run_campaign, run_mission
from onboard.sim.result import MissionResult
from onboard.sim.robots import ROBOTS
from onboard.sim.world import WORLDS


def register(ssub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    m = ssub.add_parser("mission", help="one mission: a robot maps, another with a different camera navigates")
    m.add_argument("--mapper", choices=ROBOTS, default="create", help="the robot that builds the map (default create)")
    m.add_argument("--navigator", choices=ROBOTS, default="p3at",
                   help="the robot that drives to the goal by that map (default p3at)")
    m.add_argument("--seed", type=seed, default=0, help="seed of the world's textures, route and goal (default 0)")
    add_world_option(m)
    m.add_argument("--json", action="store_true", help="print one JSON document")
    m.add_argument("--out", metavar="DIR", help="keep the map, run logs and pictures in DIR")
    m.add_argument("--cpu-scale", type=cpu_scale, default=SIM_CPU_SCALE, metavar="K", help=SIM_CPU_SCALE_HELP)
    m.set_defaults(handler=_mission)
    c = ssub.add_parser("campaign", help="N random missions: success rate, final errors, failures by reason")
    c.add_argument("--missions", type=count, default=50, help="number of missions (default 50)")
    c.add_argument("--seed", type=seed, default=0,
                   help="seed of the world, the two maps and each mission's draw (default 0)")
    c.add_argument("--jobs", type=count, default=2, help="worker processes (default 2)")
    c.add_argument("--route-m", type=positive_metres, help="map only the first metres of the corridor loop")
    add_world_option(c, default="default")
    c.add_argument("--json", action="store_true", help="print one JSON document")
    c.add_argument("--out", metavar="DIR", help="keep each failed mission's map, run log and pictures in DIR")
    c.add_argument("--cpu-scale", type=cpu_scale, default=SIM_CPU_SCALE, metavar="K", help=SIM_CPU_SCALE_HELP)
    c.set_defaults(handler=_campaign)


def add_world_option(p: argparse.ArgumentParser, default: str | None = None) -> None:
    """``--world default|hard`` (shared with ``onboard demo``)."""
    where = f"default {default}" if default else "default: the mapper config's sim.world"
    p.add_argument("--world", choices=WORLDS, default=default,
                   help=f"hard: plain walls, repeated fixtures, lighting change, blur, noise ({where})")


def mission_report(result: MissionResult, out: Path | None, as_json: bool) -> int:
    """Print a mission's summary and write its pictures (shared with ``onboard demo``)."""
    doc = result.summary()
    if out is not None:
        from onboard.sim.pictures import write_mission_pictures
        pictures = [str(p) for p in write_mission_pictures(result, out)]
        if result.navigation_runlog is not None:
            pictures += _profiles(result.navigation_runlog, out / "error_profiles.png")
        doc["pictures"] = pictures
    if as_json:
        emit_json(doc)
    else:
        table([(k, _wrong_places_line(result) if k == "wrong_place_acceptances" else v) for k, v in doc.items()])
    return 0 if result.success else 1


def _wrong_places_line(result: MissionResult) -> str:
    nav, mapping = result.navigation_wrong, result.mapping_wrong
    return (f"navigation {nav.total} of {nav.checked} checked, mapping links {mapping.total} of {mapping.checked}"
            + (f" (farthest {max(nav.worst_m, mapping.worst_m):.2f} m)" if nav.total + mapping.total else ""))


def _profiles(runlog: Path, out: Path) -> list[str]:
    """The navigation run's error profiles (matplotlib; skipped with a note when it is missing)."""
    try:
        from onboard.cli.plot_cmd import draw
        from onboard.runlog import read_runlog
        fig = draw(read_runlog(runlog))
    except ModuleNotFoundError:
        progress(f"error profiles not drawn (no matplotlib): {install_command('plot')}")
        return []
    fig.savefig(out, dpi=80)
    return [str(out)]


def _mission(args: argparse.Namespace) -> int:
    if args.mapper == args.navigator:
        progress(f"note: mapper and navigator are both {args.mapper} (not a heterogeneous mission)")
    out = output_dir(args.out)
    result = run_mission(args.mapper, args.navigator, args.seed, out_dir=out, progress=STDERR, world=args.world,
                         cpu_scale=args.cpu_scale)
    return mission_report(result, out, args.json)


def _campaign(args: argparse.Namespace) -> int:
    result = run_campaign(args.missions, args.seed, jobs=args.jobs, route_length_m=args.route_m,
                          out_dir=output_dir(args.out), progress=STDERR, world=args.world,
                          cpu_scale=args.cpu_scale)
    doc = result.summary()
    if args.json:
        emit_json(doc)
    else:
        table([(k, v) for k, v in doc.items() if k != "runs"])
    return 0
