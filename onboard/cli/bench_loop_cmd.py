"""``onboard bench loop``: the loop's own cost per tick and its punctuality on the real clock."""

from __future__ import annotations

import argparse

from onboard.bench.loop import run
from onboard.cli.output import emit_json, progress, table


def register(sub: argparse._SubParsersAction) -> None:  # type: ignore[type-arg]
    p = sub.add_parser("loop", help="loop overhead per tick (simulated clock) and tick punctuality (real clock)")
    p.add_argument("--ticks", type=int, default=20000, help="ticks per overhead measurement (default 20000)")
    p.add_argument("--seconds", type=float, default=2.0, help="real-clock run length (default 2)")
    p.add_argument("--rate", type=float, default=100.0, help="real-clock loop rate, Hz (default 100)")
    p.add_argument("--json", action="store_true", help="print one JSON document")
    p.set_defaults(handler=_run)


def _run(args: argparse.Namespace) -> int:
    progress(f"bench loop: {args.ticks} simulated ticks x3, then {args.seconds:g} s at {args.rate:g} Hz")
    doc = run(ticks=args.ticks, real_seconds=args.seconds, rate_hz=args.rate)
    if args.json:
        emit_json(doc)
        return 0
    o, r = doc["overhead_per_tick"], doc["real_clock"]
    late = r["start_lateness_ms"]
    table([
        ("bare tick, us", o["bare_us"]),
        ("five timed stages, us", o["five_stages_us"]),
        ("five stages + run log line, us", o["five_stages_runlog_us"]),
        (f"real clock {r['rate_hz']:g} Hz: achieved Hz / overruns", f"{r['achieved_hz']} / {r['overruns']}"),
        ("tick start lateness p50 / p99 / max, ms", f"{late['p50']} / {late['p99']} / {late['max']}"),
    ], header=("loop benchmark", "value"))
    return 0
