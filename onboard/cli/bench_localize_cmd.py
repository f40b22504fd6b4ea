"""``onboard bench localize``: paper Fig. 5 and the map's scaling to 1M features (prints JSON)."""

from __future__ import annotations

import argparse

from onboard.bench.localize import BenchSettings, plot, run
from onboard.cli.args import picture_path, seed
from onboard.cli.output import emit_json, progress, table
from onboard.errors import ConfigError


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("localize", help="majority voting vs image-image (Fig. 5); DB scaling to 1M features",
                       description="Grows maps along a synthetic corridor (exact geometry, SIFT-like "
                                   "descriptors) through the real Mapper and measures localization. "
                                   "The full run reaches 1M features and takes several minutes; for "
                                   "one-core numbers run with OMP_NUM_THREADS=1 OPENBLAS_NUM_THREADS=1 (faiss "
                                   "is also timed on two threads).")
    p.add_argument("--json", action="store_true", help="print one JSON document")
    p.add_argument("--plot", type=picture_path, metavar="OUT.png", help="write Fig. 5 and the scaling curves")
    p.add_argument("--max-features", type=int, default=1_000_000,
                   help="largest DB checkpoint (checkpoints 10k, 100k, 1M up to this)")
    p.add_argument("--fig5-max", type=int, default=1000, help="largest graph for Fig. 5 (vertices)")
    p.add_argument("--queries", type=int, default=40, help="query frames per scaling checkpoint")
    p.add_argument("--rules", default="place,paper", help="DB rules to compare (place, paper)")
    p.add_argument("--seed", type=seed, default=0,
                   help="seed of the synthetic descriptor pool and corridor worlds (default 0)")
    p.set_defaults(handler=_run)


def _run(args: argparse.Namespace) -> int:
    rules = tuple(r.strip() for r in args.rules.split(",") if r.strip())
    if not rules or any(r not in ("place", "paper") for r in rules):
        raise ConfigError(f"--rules {args.rules!r}: expected a comma list of place, paper")
    if args.max_features < 1000 or args.queries < 1:
        raise ConfigError("--max-features must be >= 1000 and --queries >= 1")
    base = BenchSettings()
    checkpoints = tuple(c for c in base.checkpoints if c <= args.max_features) or (args.max_features,)
    settings = BenchSettings(checkpoints=checkpoints, queries=args.queries, seed=args.seed, rules=rules,
                             fig5_sizes=tuple(s for s in base.fig5_sizes if s <= args.fig5_max))
    doc = run(settings, progress)
    if args.plot:
        plot(doc, str(args.plot))
    if args.json:
        emit_json(doc)
        return 0
    f5 = doc["fig5"]
    table([(r["vertices"], r["features"], r["majority_ms"], r["image_rebuild_ms"], r["image_precomputed_ms"],
            round(r["image_precomputed_ms"] / max(r["majority_ms"], 1e-9), 1)) for r in f5],
          ["vertices", "features", "majority ms", "image rebuild ms", "image precomputed ms", "speed-up"])
    print()
    table([(r["features"], r["index"], r["p50_ms"], r["p95_ms"], r["cpu_p50_ms"], r.get("p50_ms_2_threads", ""),
            r["recall"], r["bytes_per_feature"], r["verified_share"]) for r in doc["scaling"]],
          ["features", "index", "p50 ms", "p95 ms", "CPU p50 ms", "p50 ms 2 threads", "recall", "bytes/feature",
           "verified"])
    print()
    table([(r["rule"], r["features"], r["passing_share"], r["verified_share"], r["sparse_passing_share"],
            r["sparse_verified_share"], r["features_per_keyframe"]) for r in doc["rules"]],
          ["rule", "features", "features pass", "frames verified", "sparse: pass", "sparse: verified",
           "features/keyframe"])
    return 0
