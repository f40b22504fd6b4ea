"""The fixed-rate loop on a simulated clock: schedule, stop paths, stalls, overruns, shutdown order."""

from __future__ import annotations

import signal
import threading

import pytest
from loop_helpers import RecordingBase

from onboard.clock import RealClock, SimClock
from onboard.config import ControlConfig
from onboard.errors import SafetyStop
from onboard.loop import TICK, Loop, StageStats, Tick
from onboard.runlog import RunHeader, RunLogWriter, TickRecord, read_runlog


def make_loop(clock, base: RecordingBase, **kw) -> Loop:
    kw.setdefault("stall_timeout_s", 1.0)
    return Loop(kw.pop("rate_hz", 10.0), clock=clock, emergency_stop=base.stop, **kw)


def test_sim_clock_runs_ticks_on_schedule_until_max_seconds(sim_clock: SimClock, base: RecordingBase) -> None:
    loop = make_loop(sim_clock, base, max_seconds=1.0)
    seen: list[tuple[int, float, float]] = []

    def step(tick: Tick) -> None:
        seen.append((tick.n, tick.t, tick.dt))
        with tick.stage("command"):
            base.drive(0.1, 0.0)

    report = loop.run(step)
    assert [n for n, _, _ in seen] == list(range(10))
    assert [t for _, t, _ in seen] == pytest.approx([k * 0.1 for k in range(10)], abs=1e-12)
    assert all(dt == pytest.approx(0.1, abs=1e-12) for _, _, dt in seen)
    assert report.ticks == 10 and report.overruns == 0 and report.ok
    assert report.reason == "max_seconds 1 reached"
    assert report.stages["command"].count == 10 and report.stages[TICK].count == 10
    assert base.kinds()[-1] == "stop"  # motors stopped on the way out
    assert sim_clock.now() == pytest.approx(1.0, abs=1e-12)  # slept to the 11th slot, then ended


def test_same_run_twice_on_a_sim_clock_is_identical(base: RecordingBase) -> None:
    def run_once() -> list[tuple[int, float]]:
        clock = SimClock()
        out: list[tuple[int, float]] = []
        make_loop(clock, base, rate_hz=15.0, max_seconds=2.0).run(lambda tick: out.append((tick.n, tick.t)))
        return out

    first, second = run_once(), run_once()
    assert first == second and len(first) == 30


def test_stop_from_the_step_ends_after_that_tick_and_runs_shutdown_in_reverse(
        sim_clock: SimClock, base: RecordingBase) -> None:
    loop = make_loop(sim_clock, base)
    order: list[str] = []
    loop.add_shutdown(lambda: order.append("close drivers"), "drivers")
    loop.add_shutdown(lambda: order.append("close map"), "map")

    def step(tick: Tick) -> None:
        if tick.n == 3:
            loop.stop("goal reached")

    report = loop.run(step)
    assert report.ticks == 4 and report.reason == "goal reached" and report.ok
    assert order == ["close map", "close drivers"]
    with pytest.raises(RuntimeError, match="runs once"):
        loop.run(step)


def test_stage_exception_stops_motors_runs_shutdown_and_is_reraised(
        sim_clock: SimClock, base: RecordingBase, tmp_path) -> None:
    runlog = RunLogWriter(tmp_path / "run.jsonl", RunHeader(mode="test", clock="sim", rate_hz=10.0))
    loop = make_loop(sim_clock, base, runlog=runlog)
    closed: list[bool] = []
    loop.add_shutdown(lambda: closed.append(True), "map")

    def step(tick: Tick) -> None:
        with tick.stage("command"):
            base.drive(0.2, 0.0)
        if tick.n == 2:
            with tick.stage("control"):
                raise ValueError("controller diverged")

    with pytest.raises(ValueError, match="controller diverged"):
        loop.run(step)
    assert base.kinds()[-1] == "stop" and base.kinds().count("drive") == 3
    assert closed == [True]
    report = loop.report()
    assert report.reason == "error" and not report.ok and "controller diverged" in (report.error or "")
    log = read_runlog(tmp_path / "run.jsonl")
    assert len(log.ticks) == 2 and log.end is not None and not log.end.ok
    assert log.end.error == "ValueError: controller diverged"


def test_watchdog_thread_stops_motors_while_a_stage_blocks(sim_clock: SimClock, base: RecordingBase) -> None:
    loop = make_loop(sim_clock, base, stall_timeout_s=0.5)  # ticks 0..2 must not look stalled on a busy machine
    after_stall: list[str] = []

    def step(tick: Tick) -> None:
        with tick.stage("command"):
            base.drive(0.2, 0.0)
        if tick.n == 3:
            with tick.stage("perceive"):
                base.stopped.clear()
                assert base.stopped.wait(10.0), "the watchdog never stopped the motors"
            with tick.stage("command"):  # must not run: the motors were stopped
                after_stall.append("command")
                base.drive(0.2, 0.0)

    with pytest.raises(SafetyStop, match="stalled in stage 'perceive'"):
        loop.run(step)
    assert after_stall == []
    first_stop = base.kinds().index("stop")
    assert base.log[first_stop][1] == "onboard-watchdog"
    assert base.kinds()[:first_stop] == ["drive"] * 4
    assert loop.report().reason == "stall"


def test_stall_on_the_simulated_clock_is_caught_after_the_tick(sim_clock: SimClock, base: RecordingBase) -> None:
    loop = make_loop(sim_clock, base, stall_timeout_s=1.0)

    def step(tick: Tick) -> None:
        if tick.n == 5:
            with tick.stage("grab"):
                sim_clock.advance(1.5)  # a simulated camera that took 1.5 s of robot time

    with pytest.raises(SafetyStop, match="tick 5 stalled: took 1.50 s"):
        loop.run(step)
    assert set(base.kinds()) == {"stop"} and base.log[0][1] == "MainThread"
    assert loop.report().ticks == 5 and loop.report().reason == "stall"


def test_overrun_is_counted_and_the_next_tick_keeps_phase(sim_clock: SimClock, base: RecordingBase) -> None:
    loop = make_loop(sim_clock, base, max_seconds=0.8)
    starts: list[float] = []

    def step(tick: Tick) -> None:
        starts.append(tick.t)
        if tick.n == 2:
            sim_clock.advance(0.25)  # ends at 0.45: slots 0.3 and 0.4 are missed

    report = loop.run(step)
    assert starts == pytest.approx([0.0, 0.1, 0.2, 0.5, 0.6, 0.7], abs=1e-12)
    assert report.overruns == 1


def test_shutdown_failure_does_not_skip_the_rest_and_fails_the_run(
        sim_clock: SimClock, base: RecordingBase) -> None:
    loop = make_loop(sim_clock, base, max_seconds=0.3)
    ran: list[str] = []
    loop.add_shutdown(lambda: ran.append("drivers"), "drivers")

    def broken() -> None:
        raise OSError("disk full")

    loop.add_shutdown(broken, "map")
    with pytest.raises(OSError, match="disk full"):
        loop.run(lambda tick: None)
    assert ran == ["drivers"]
    assert not loop.report().ok and "disk full" in (loop.report().error or "")


def test_run_log_gets_a_line_per_tick_with_the_record_and_stage_timings(
        sim_clock: SimClock, base: RecordingBase, tmp_path) -> None:
    path = tmp_path / "run.jsonl"
    loop = make_loop(sim_clock, base, max_seconds=0.5,
                     runlog=RunLogWriter(path, RunHeader(mode="navigate", clock="sim", rate_hz=10.0)))

    def step(tick: Tick) -> TickRecord:
        with tick.stage("grab"):
            pass
        with tick.stage("control"):
            e_au = 40.0 - 10.0 * tick.n
        return TickRecord(stage="1", e_au=e_au, u2=-0.01 * e_au, matches=100 + tick.n)

    report = loop.run(step)
    log = read_runlog(path)
    assert log.header.mode == "navigate" and not log.truncated
    assert [e.n for e in log.ticks] == list(range(5)) == list(range(report.ticks))
    assert [e.record.e_au for e in log.ticks] == [40.0, 30.0, 20.0, 10.0, 0.0]
    assert log.ticks[4].record.matches == 104 and log.ticks[4].record.e_du is None
    assert set(log.ticks[0].timings_ms) == {"grab", "control"}
    assert log.end is not None and log.end.ok and log.end.ticks == 5
    assert set(log.end.timing) == {"grab", "control", TICK}


def test_signals_request_a_clean_stop_and_a_second_one_forces(sim_clock: SimClock, base: RecordingBase) -> None:
    from onboard.service import StopOnSignals

    before = signal.getsignal(signal.SIGTERM)
    loop = make_loop(sim_clock, base)
    with StopOnSignals(loop.stop) as signals:
        report = loop.run(lambda tick: signal.raise_signal(signal.SIGTERM) if tick.n == 3 else None)
    assert report.reason == "signal SIGTERM" and report.ticks == 4 and signals.received == "SIGTERM"
    assert signal.getsignal(signal.SIGTERM) is before

    loop = make_loop(sim_clock, base)
    closed: list[bool] = []
    loop.add_shutdown(lambda: closed.append(True), "map")

    def step(tick: Tick) -> None:
        signal.raise_signal(signal.SIGINT)  # first: stop requested
        signal.raise_signal(signal.SIGINT)  # second: forced

    with StopOnSignals(loop.stop), pytest.raises(KeyboardInterrupt, match="forced"):
        loop.run(step)
    assert closed == [True] and base.kinds()[-1] == "stop"
    assert loop.report().reason == "interrupted"


def test_real_clock_run_ends_at_max_seconds(base: RecordingBase) -> None:
    clock = RealClock()
    loop = Loop.from_config(ControlConfig(loop_hz=100.0), clock=clock, emergency_stop=base.stop, max_seconds=0.1)
    report = loop.run(lambda tick: None)
    assert report.ticks >= 1 and report.reason == "max_seconds 0.1 reached" and report.ok
    assert not any(t.name == "onboard-watchdog" for t in threading.enumerate())  # watchdog joined


def test_stage_stats_exact_below_capacity_and_bounded_above() -> None:
    stats = StageStats(capacity=1000)
    for x in range(1, 101):
        stats.add(float(x))
    s = stats.summary()
    assert (s.count, s.p50_ms, s.max_ms, s.mean_ms) == (100, 50.5, 100.0, 50.5)
    assert s.p99_ms == pytest.approx(99.01)
    big = StageStats(capacity=256, seed=1)
    for x in range(100_000):
        big.add(float(x % 1000))
    b = big.summary()
    assert b.count == 100_000 and b.max_ms == 999.0 and len(big._samples) == 256
    assert 300 < b.p50_ms < 700  # a uniform sample of a uniform 0..999 stream


def test_repeated_stage_names_accumulate_within_a_tick() -> None:
    tick = Tick(0, 0.0, 0.1, 0.1, guard=lambda: None)
    with tick.stage("map"):
        pass
    first = tick.timings_ms["map"]
    with tick.stage("map"):
        sum(range(10_000))
    assert tick.timings_ms["map"] > first and list(tick.timings_ms) == ["map"]


def test_bad_rates_are_rejected(sim_clock: SimClock, base: RecordingBase) -> None:
    with pytest.raises(ValueError, match="rate"):
        make_loop(sim_clock, base, rate_hz=0.0)
    with pytest.raises(ValueError, match="watchdog timeout"):
        make_loop(sim_clock, base, stall_timeout_s=0.0)


def test_a_bump_reported_by_the_step_ends_the_run_as_a_safety_stop(sim_clock: SimClock, base: RecordingBase) -> None:
    loop = make_loop(sim_clock, base)

    def step(tick: Tick) -> None:
        with tick.stage("command"):
            base.drive(0.2, 0.0)
        if tick.n == 4:  # what the app does when base.sensors().hazard is set
            raise SafetyStop("bump: robot.port /dev/robot/base-create reported bump_left")

    with pytest.raises(SafetyStop, match="bump"):
        loop.run(step)
    report = loop.report()
    assert report.reason == "safety" and not report.ok and report.ticks == 4
    assert base.kinds()[-1] == "stop" and report.duration_s == pytest.approx(0.4, abs=1e-12)
