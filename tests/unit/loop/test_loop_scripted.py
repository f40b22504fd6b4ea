"""Scripted teleop files: CSV and YAML timelines, and clear errors for bad files."""

from __future__ import annotations

from pathlib import Path

import pytest

from onboard.clock import SimClock
from onboard.errors import InputFileError
from onboard.teleop.bindings import Twist
from onboard.teleop.scripted import ScriptedCommand, ScriptedTeleop, load_script


def write(tmp_path: Path, name: str, text: str) -> Path:
    path = tmp_path / name
    path.write_text(text)
    return path


def test_csv_durations_play_one_after_the_other_from_the_first_call(tmp_path: Path) -> None:
    path = write(tmp_path, "drive.csv", "# square-ish\nduration,v,omega\n1.0,0.2,0\n\n0.5,0,0.8\n")
    src = ScriptedTeleop.from_file(path)
    clock = SimClock(100.0)
    seen = []
    while not src.done:
        seen.append((round(clock() - 100.0, 3), src.command(clock())))
        clock.advance(0.25)
    assert seen == [(0.0, Twist(0.2, 0.0)), (0.25, Twist(0.2, 0.0)), (0.5, Twist(0.2, 0.0)),
                    (0.75, Twist(0.2, 0.0)), (1.0, Twist(0.0, 0.8)), (1.25, Twist(0.0, 0.8)), (1.5, None)]
    assert src.reason == f"script {path} ended" and src.duration == 1.5


def test_yaml_t_start_with_gaps_and_a_stop_row_ending_the_script(tmp_path: Path) -> None:
    path = write(tmp_path, "drive.yaml", """
commands:
  - {t_start: 0.0, v: 0.1, omega: 0.0, duration: 1.0}
  - {t_start: 2.0, v: 0.0, omega: -0.5}
  - {t_start: 3.0, v: 0, omega: 0}
""")
    assert load_script(path) == [ScriptedCommand(0.0, 1.0, Twist(0.1, 0.0)),
                                 ScriptedCommand(2.0, 3.0, Twist(0.0, -0.5)),
                                 ScriptedCommand(3.0, 3.0, Twist(0.0, 0.0))]
    src = ScriptedTeleop.from_file(path)
    assert [src.command(t) for t in (0.0, 0.99, 1.5, 2.0, 2.99)] == \
        [Twist(0.1, 0.0), Twist(0.1, 0.0), None, Twist(0.0, -0.5), Twist(0.0, -0.5)]
    assert not src.done
    assert src.command(3.0) is None and src.done


def test_a_plain_yaml_list_works(tmp_path: Path) -> None:
    path = write(tmp_path, "drive.yml", "- {duration: 2, v: 0.3, omega: 0.1}\n")
    assert load_script(path) == [ScriptedCommand(0.0, 2.0, Twist(0.3, 0.1))]


@pytest.mark.parametrize(("name", "text", "message"), [
    ("missing.csv", None, "no such file"),
    ("drive.txt", "duration,v,omega\n1,0,0\n", "unknown format '.txt'"),
    ("empty.csv", "# nothing\n", "no commands"),
    ("header.csv", "duration,v,omega\n", "a header .* but no commands"),
    ("ragged.csv", "duration,v,omega\n1,0.2\n", r"ragged.csv:2: 2 values for the 3 columns"),
    ("word.csv", "duration,v,omega\n1,fast,0\n", r"word.csv:2: v = 'fast' is not a number"),
    ("nan.csv", "duration,v,omega\n1,nan,0\n", "is not finite"),
    ("neg.csv", "duration,v,omega\n-1,0.1,0\n", "duration = -1 must be > 0"),
    ("key.csv", "duration,v,omega,speed\n1,0,0,3\n", "unknown key 'speed'"),
    ("noomega.csv", "duration,v\n1,0.1\n", "needs both v and omega"),
    ("nodur.csv", "v,omega\n0.1,0\n", "needs a duration"),
    ("mixed.yaml", "- {t_start: 0, duration: 1, v: 0, omega: 0}\n- {duration: 1, v: 0, omega: 0}\n",
     "command 2: give t_start on every row or on none"),
    ("order.csv", "t_start,duration,v,omega\n0,1,0.1,0\n0,1,0.1,0\n", r"order.csv:3: t_start = 0 must be after 0"),
    ("overlap.csv", "t_start,duration,v,omega\n0,2,0.1,0\n1,1,0.1,0\n", "overlaps the next command"),
    ("openend.csv", "t_start,v,omega\n0,0.1,0\n2,0.2,0\n", "the last command has no duration"),
    ("bad.yaml", "commands: [ {v: 1\n", "not valid YAML"),
    ("scalar.yaml", "42\n", "expected a list of commands"),
    ("item.yaml", "- forward\n", "command 1: expected a mapping"),
    ("bool.yaml", "- {duration: 1, v: true, omega: 0}\n", "v = True is not a number"),
])
def test_bad_scripts_name_the_file_row_and_value(tmp_path: Path, name: str, text: str | None, message: str) -> None:
    path = tmp_path / name
    if text is not None:
        path.write_text(text)
    with pytest.raises(InputFileError, match=message) as info:
        load_script(path)
    assert str(path) in str(info.value)


def test_a_script_drives_the_loop_unattended_and_ends_the_run(tmp_path: Path) -> None:
    from loop_helpers import RecordingBase

    from onboard.loop import Loop, Tick

    path = write(tmp_path, "map-run.csv", "duration,v,omega\n1.0,0.05,0\n0.5,0,0.2\n")
    clock = SimClock()
    base = RecordingBase(clock)
    teleop = ScriptedTeleop.from_file(path)
    loop = Loop(10.0, clock=clock, emergency_stop=base.stop, stall_timeout_s=1.0, max_seconds=60.0)
    loop.add_shutdown(base.close, "base")
    sent: list[tuple[float, float]] = []

    def step(tick: Tick) -> None:
        with tick.stage("teleop"):
            cmd = teleop.command(tick.t)
            if teleop.done:
                loop.stop(teleop.reason or "teleop done")
        with tick.stage("command"):
            sent.append(base.drive(*(cmd or (0.0, 0.0))))

    report = loop.run(step)
    assert report.reason == f"script {path} ended" and report.ticks == 16
    assert [round(v, 6) for v, _ in sent[:10]] == [0.0] + [0.05] * 9  # ramped by max_accel from rest
    assert [round(w, 6) for _, w in sent[10:15]] == [0.2] * 5 and sent[-1] == pytest.approx((0.0, 0.0))
    assert base.kinds()[-2:] == ["stop", "close"]
