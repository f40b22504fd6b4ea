"""``onboard sim ...``: the three simulation levels (DESIGN.md section 5).

Each level registers its own sub-subcommand from its module: ``sim servo`` (paper Fig. 6, random
3-D points), ``sim device`` (protocol-level robots behind a pty/TCP port), ``sim mission`` and
``sim campaign`` (rendered world, two heterogeneous robots).
"""

from __future__ import annotations

import argparse

from onboard.cli.family import register_modules

SIM_MODULES = (
    "onboard.cli.sim_servo_cmd",
    "onboard.cli.sim_device_cmd",
    "onboard.cli.sim_mission_cmd",
    "onboard.cli.sim_team_cmd",
)


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("sim", help="simulations: servo (Fig. 6), device (protocol robots), mission, campaign, team")
    ssub = p.add_subparsers(dest="sim_command", metavar="LEVEL", required=True)
    register_modules(ssub, SIM_MODULES)
