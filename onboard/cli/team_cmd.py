"""``onboard team status``: the members of the configured team, their vertex counts and lag."""

from __future__ import annotations

import argparse
import dataclasses

from onboard.cli.args import config_overrides, positive_seconds
from onboard.cli.output import emit_json, table
from onboard.config import load_config
from onboard.errors import ConfigError
from onboard.team.status import team_members


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("team", help="team mapping over Zenoh: status of the members")
    tsub = p.add_subparsers(dest="team_command", metavar="WHAT", required=True)
    s = tsub.add_parser("status", help="members (liveliness), their own vertices, what they hold, how far behind")
    s.add_argument("--config", required=True, help="a robot config with a team section (its endpoints are used)")
    config_overrides(s)
    s.add_argument("--timeout", type=positive_seconds, default=3.0, help="seconds to wait at most (default 3)")
    s.add_argument("--json", action="store_true", help="print one JSON document")
    s.set_defaults(handler=_status)


def _status(args: argparse.Namespace) -> int:
    cfg = load_config(args.config, args.overrides)
    if not cfg.team.enabled:
        raise ConfigError(f"{cfg.source}: team.enabled is false: no team to ask (set team.enabled: true)")
    found = team_members(cfg.team, args.timeout)
    if args.json:
        emit_json({"team": cfg.team.name, "members": [dataclasses.asdict(m) for m in found]})
    else:
        table([(m.robot, "alive" if m.alive else "gone", m.phase, m.vertices, m.holds,
                "-" if m.behind is None else m.behind) for m in found],
              header=("robot", "token", "phase", "own vertices", "holds", "behind"))
    return 0 if found else 1
