"""``onboard bench ...``: benchmarks that print JSON (never part of the pass/fail suite).

Each benchmark registers its own sub-subcommand from its module; targets are in DESIGN.md §6.
"""

from __future__ import annotations

import argparse

from onboard.cli.family import register_modules

BENCH_MODULES = (
    "onboard.cli.bench_render_cmd",
    "onboard.cli.bench_localize_cmd",
    "onboard.cli.bench_perception_cmd",
    "onboard.cli.bench_loop_cmd",
    "onboard.cli.bench_recall_cmd",
    "onboard.cli.bench_places_cmd",
)


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("bench", help="benchmarks (print JSON with --json)")
    bsub = p.add_subparsers(dest="bench_command", metavar="BENCHMARK", required=True)
    register_modules(bsub, BENCH_MODULES)
