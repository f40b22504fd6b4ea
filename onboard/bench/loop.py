"""Loop benchmark: the loop's own cost per tick, and how punctually ticks start on the real clock.

* overhead: ``ticks`` ticks of a step that does nothing on a simulated clock (so no sleeping),
  bare, with five named empty stages (grab, perceive, map, control, command), and with five
  stages plus a run log line per tick; reported as wall microseconds per tick.
* punctuality: ``real_seconds`` at ``rate_hz`` on the real clock with the five empty stages and
  the run log: how late each tick starts after its slot (p50/p99/max, ms) and overruns.
"""

from __future__ import annotations

import tempfile
import time
from pathlib import Path
from typing import Any

import numpy as np

from onboard.clock import RealClock, SimClock
from onboard.loop import Loop, Tick
from onboard.runlog import RunHeader, RunLogWriter, TickRecord

STAGES = ("grab", "perceive", "map", "control", "command")


def _staged(tick: Tick) -> TickRecord:
    for name in STAGES:
        with tick.stage(name):
            pass
    return TickRecord(stage="1", e_au=1.0, e_du=0.5, Err_pix=2.0, phi=0.1, u1=0.1, u2=0.0, u3=0.0,
                      vertex=3, matches=120, x=0.0, y=0.0, theta=0.0)


def _per_tick_us(step: Any, ticks: int, runlog: Path | None) -> float:
    clock = SimClock()
    writer = None if runlog is None else RunLogWriter(runlog, RunHeader(mode="bench", clock="sim", rate_hz=100.0))
    loop = Loop(100.0, clock=clock, emergency_stop=lambda: None, stall_timeout_s=10.0,
                max_seconds=ticks / 100.0, runlog=writer)
    start = time.perf_counter()
    report = loop.run(step)
    return (time.perf_counter() - start) / report.ticks * 1e6


def run(ticks: int = 20000, real_seconds: float = 2.0, rate_hz: float = 100.0) -> dict[str, Any]:
    with tempfile.TemporaryDirectory() as tmp:
        overhead = {
            "bare_us": _per_tick_us(lambda tick: None, ticks, None),
            "five_stages_us": _per_tick_us(_staged, ticks, None),
            "five_stages_runlog_us": _per_tick_us(_staged, ticks, Path(tmp) / "sim.jsonl"),
        }
        clock = RealClock()
        late: list[float] = []
        loop = Loop(rate_hz, clock=clock, emergency_stop=lambda: None, stall_timeout_s=1.0, max_seconds=real_seconds,
                    runlog=RunLogWriter(Path(tmp) / "real.jsonl", RunHeader(mode="bench", clock="real",
                                                                            rate_hz=rate_hz)))
        t0: list[float] = []

        def step(tick: Tick) -> TickRecord:
            if not t0:
                t0.append(tick.t)
            late.append((tick.t - (t0[0] + tick.n / rate_hz)) * 1e3)
            return _staged(tick)

        report = loop.run(step)
    lateness = np.asarray(late)
    return {
        "ticks": ticks,
        "overhead_per_tick": {k: round(v, 2) for k, v in overhead.items()},
        "real_clock": {
            "rate_hz": rate_hz, "seconds": real_seconds, "ticks": report.ticks, "overruns": report.overruns,
            "achieved_hz": round(report.rate_hz, 2),
            "start_lateness_ms": {"p50": round(float(np.percentile(lateness, 50)), 3),
                                  "p99": round(float(np.percentile(lateness, 99)), 3),
                                  "max": round(float(lateness.max()), 3)},
        },
    }
