"""``onboard bench perception``: SIFT + localization, and SIFT + the waypoint observation, per 320x240 frame."""

from __future__ import annotations

import argparse

from onboard.bench.perception import run
from onboard.cli.args import config_overrides, count, seed
from onboard.cli.output import emit_json, progress, table
from onboard.config import load_config
from onboard.sim.robots import CONFIG_DIR


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("perception", help="SIFT + localization or a waypoint observation per frame (target 60 Hz)")
    p.add_argument("--config", default=str(CONFIG_DIR / "sim-create.yaml"), help="robot config (camera, vision)")
    config_overrides(p)
    p.add_argument("--features", type=int, default=10_000, help="map size in DB features (default 10000)")
    p.add_argument("--queries", type=count, default=100, help="frames to time (default 100)")
    p.add_argument("--seed", type=seed, default=0, help="seed of the rendered world and frames (default 0)")
    p.add_argument("--json", action="store_true", help="print one JSON document")
    p.set_defaults(handler=_run)


def _run(args: argparse.Namespace) -> int:
    cfg = load_config(args.config, args.overrides)
    progress(f"bench perception: map to {args.features} features, {args.queries} held-out frames")
    doc = run(cfg, target_features=args.features, queries=args.queries, seed=args.seed)
    if args.json:
        emit_json(doc)
    else:
        table([(k, v) for k, v in doc.items()])
    return 0
