"""``onboard sim team``: robots map two parts of the world at once over Zenoh, then cross over."""

from __future__ import annotations

import argparse
import tempfile
from pathlib import Path

from onboard.cli.args import output_dir, positive_metres, seed
from onboard.cli.output import STDERR, emit_json, table
from onboard.sim.robots import ROBOTS
from onboard.sim.team import run_team
from onboard.team.link import import_zenoh


def register(ssub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    t = ssub.add_parser("team", help="a team maps at once over loopback Zenoh; each navigates to the other's view")
    t.add_argument("--robots", type=_robots, default=["create", "p3at"],
                   help=f"comma-separated robots, two or more of {', '.join(ROBOTS)} (default create,p3at)")
    t.add_argument("--seed", type=seed, default=0, help="seed of the robots' runs and goals (default 0)")
    t.add_argument("--route-m", type=positive_metres, help="map only the first metres of the corridor loop")
    t.add_argument("--json", action="store_true", help="print one JSON document")
    t.add_argument("--out", metavar="DIR", help="keep each robot's map and navigation files in DIR")
    t.set_defaults(handler=_team)


def _robots(text: str) -> list[str]:
    kinds = [k.strip() for k in text.split(",") if k.strip()]
    bad = [k for k in kinds if k not in ROBOTS]
    if bad or len(kinds) < 2:
        raise argparse.ArgumentTypeError(f"{text!r}: two or more of {', '.join(ROBOTS)}, comma-separated")
    return kinds


def _team(args: argparse.Namespace) -> int:
    import_zenoh()  # the team extra, or exit 2 with the command that installs it
    out = output_dir(args.out)
    with tempfile.TemporaryDirectory(prefix="onboard-team-") as tmp:
        result = run_team(args.robots, args.seed, out_dir=out or Path(tmp), route_m=args.route_m, progress=STDERR)
    doc = result.summary()
    if args.json:
        emit_json(doc)
    else:
        table([(k, v) for k, v in doc.items()])
    return 0 if doc["success_rate"] == 1.0 else 1
