"""One team robot in its own process, for the team tests: a map file, a real Zenoh session.

It does what a mapping robot's perception job does (:class:`onboard.app.MappingMode`): each
iteration it inserts its next own keyframe (views of the synthetic corridor at ``--zs``, one per
iteration, skipping those its map already holds, as a restarted robot resumes) and hands the
result to the team's hook (:meth:`onboard.team.ingest.TeamIngest.after_job`: publish, then drain
a few received keyframes). After each iteration it prints one JSON line of its state, and ends
when ``--stop`` exists (or after ``--max-iterations``).

    python -m tests.integration.team.peer --map M --robot R --team T --listen EP [--connect EP,...]
        --zs 0,2,4 --stop FILE
"""

from __future__ import annotations

import argparse
import json
import math
import time
from pathlib import Path

import numpy as np

from onboard.bench.featureworld import CorridorWorld, descriptor_pool
from onboard.config import config_from_dict
from onboard.team.ingest import join_team
from onboard.vision.mapping import Mapper

#: the two robots' cameras (another height, tilt and intrinsics for the second)
CAMERAS = {
    "create": {"fx": 300.0, "fy": 300.0, "cx": 160.0, "cy": 120.0},
    "p3at": {"fx": 250.0, "fy": 252.0, "cx": 165.0, "cy": 118.0, "mount": {"tilt_deg": 12.0, "height_m": 0.5}},
}


def main() -> None:
    ap = argparse.ArgumentParser()
    ap.add_argument("--map", required=True)
    ap.add_argument("--robot", required=True)
    ap.add_argument("--kind", default="create", choices=sorted(CAMERAS))
    ap.add_argument("--team", required=True)
    ap.add_argument("--listen", required=True)
    ap.add_argument("--connect", default="")
    ap.add_argument("--zs", default="")
    ap.add_argument("--stop", required=True)
    ap.add_argument("--period", type=float, default=0.05, help="seconds between iterations (a frame rate)")
    ap.add_argument("--max-iterations", type=int, default=2000)
    ap.add_argument("--catchup-s", type=float, default=0.3)
    args = ap.parse_args()
    cfg = config_from_dict({
        "robot": {"name": args.kind}, "camera": CAMERAS[args.kind],
        "team": {"enabled": True, "name": args.team, "robot": args.robot, "listen": args.listen,
                 "connect": args.connect, "catchup_s": args.catchup_s, "max_message_kb": 256}})
    world = CorridorWorld(seed=3, pool=descriptor_pool("procedural")[0])
    zs = [float(z) for z in args.zs.split(",") if z]
    with Mapper.open(args.map, cfg) as mapper, join_team(cfg, mapper) as team:
        assert team is not None
        for i in range(args.max_iterations):
            own = mapper.n_vertices - len(mapper.store.origins())
            if own < len(zs):  # the next own keyframe (a restarted robot resumes where its map is)
                z = zs[own]
                rng = np.random.default_rng(int(z * 1000) + 7)
                res = mapper.insert(world.view(z, mapper.camera, rng).features, f"{args.robot}@{z:g}")
                team.after_job(res)
            else:
                team.drain(team.per_job)
            stats = team.link.snapshot()
            print(json.dumps({"i": i, "vertices": mapper.n_vertices, "own": own,
                              "latency_ms": _p50_p95(stats.latency_s), "arrival_ms": _p50_p95(stats.arrival_s),
                              "origins": sorted(mapper.store.origins()), "members": team.link.members(),
                              "counts": stats.counts(), "t": round(time.time(), 3)}), flush=True)
            if Path(args.stop).exists():
                break
            time.sleep(args.period if math.isfinite(args.period) else 0.05)


def _p50_p95(seconds: list[float]) -> list[float] | None:
    return [round(float(np.percentile(seconds, q)) * 1000, 1) for q in (50, 95)] if seconds else None


if __name__ == "__main__":
    main()
