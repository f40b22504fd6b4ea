"""``onboard bench places``: wrong places among the other robot's views at random poses (issue 12)."""

from __future__ import annotations

import argparse

from onboard.bench.places import run
from onboard.cli.args import count, positive_metres, seed
from onboard.cli.output import emit_json, progress, table
from onboard.sim.robots import ROBOTS
from onboard.sim.world import WORLDS


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("places", help="the other robot's views at random poses localized in a map: right, wrong, "
                                      "refused (ground truth: 1 m / 45 deg)")
    p.add_argument("--world", choices=WORLDS, default="default", help="rendered world (default default)")
    p.add_argument("--mapper", choices=ROBOTS, default="create", help="robot that maps the loop (default create)")
    p.add_argument("--queries", type=count, default=100, help="random navigator views (default 100)")
    p.add_argument("--seed", type=seed, default=1, help="seed of the mapping run and the poses (default 1)")
    p.add_argument("--route-m", type=positive_metres, help="map only the first metres of the corridor loop")
    p.add_argument("--json", action="store_true", help="print one JSON document")
    p.set_defaults(handler=_run)


def _run(args: argparse.Namespace) -> int:
    progress(f"bench places: {args.mapper} maps the {args.world} world, {args.queries} random views of the other robot")
    doc = run(args.world, args.mapper, queries=args.queries, seed=args.seed, route_length_m=args.route_m)
    if args.json:
        emit_json(doc)
    else:
        table([(k, v) for k, v in doc.items()])
    return 0
