"""Run log: round trip, crash-truncated tail, and clear errors for files that are not run logs."""

from __future__ import annotations

import json
import math
from datetime import UTC, datetime
from pathlib import Path

import numpy as np
import pytest

from onboard.config import config_from_dict
from onboard.errors import InputFileError
from onboard.runlog import (
    RunEnd,
    RunHeader,
    RunLogWriter,
    StageSummary,
    TickEntry,
    TickRecord,
    default_runlog_path,
    read_runlog,
)


def entry(n: int, **rec: object) -> TickEntry:
    return TickEntry(n=n, t=n * 0.1, dt=0.1, record=TickRecord(**rec), timings_ms={"grab": 1.5, "control": 0.25},
                     tick_ms=2.0, overrun=n == 2)


def write_log(path: Path, n: int = 3) -> None:
    cfg = config_from_dict({"robot": {"kind": "p3at", "name": "pioneer"}, "control": {"loop_hz": 10.0}})
    with RunLogWriter(path, RunHeader.create(cfg, mode="navigate", simulated=True)) as w:
        for i in range(n):
            w.write_tick(entry(i, stage=str(i + 1), e_au=10.0 - i, Err_pix=np.float32(3.5), vertex=i, x=0.1 * i))
        w.write_end(RunEnd(reason="goal reached", ok=True, ticks=n, overruns=1, duration_s=0.3,
                           timing={"grab": StageSummary(count=n, mean_ms=1.5, p50_ms=1.5, p99_ms=1.5, max_ms=1.5)}))


def test_round_trip(tmp_path: Path) -> None:
    path = tmp_path / "logs" / "run.jsonl"
    write_log(path)
    log = read_runlog(path)
    h = log.header
    assert (h.mode, h.clock, h.rate_hz, h.robot) == ("navigate", "sim", 10.0, {"kind": "p3at", "name": "pioneer"})
    assert h.config["robot"]["kind"] == "p3at" and h.version and h.start_time.endswith("+00:00")
    assert [t.record.stage for t in log.ticks] == ["1", "2", "3"]
    assert [t.record.e_au for t in log.ticks] == [10.0, 9.0, 8.0]
    assert log.ticks[1].record.Err_pix == 3.5 and log.ticks[1].record.vertex == 1
    assert log.ticks[0].record.phi is None and [t.overrun for t in log.ticks] == [False, False, True]
    assert log.ticks[2].timings_ms == {"grab": 1.5, "control": 0.25}
    assert log.end == RunEnd(reason="goal reached", ok=True, ticks=3, overruns=1, duration_s=0.3,
                             timing={"grab": StageSummary(3, 1.5, 1.5, 1.5, 1.5)})
    assert not log.truncated


def test_non_finite_numbers_are_written_as_null(tmp_path: Path) -> None:
    path = tmp_path / "run.jsonl"
    with RunLogWriter(path, RunHeader(mode="map", clock="real", rate_hz=15.0)) as w:
        w.write_tick(entry(0, e_au=math.nan, phi=math.inf))
    line = path.read_text().splitlines()[1]
    assert "NaN" not in line and "Infinity" not in line
    assert read_runlog(path).ticks[0].record.e_au is None


def test_every_line_is_on_disk_before_close(tmp_path: Path) -> None:
    path = tmp_path / "run.jsonl"
    w = RunLogWriter(path, RunHeader(mode="map", clock="real", rate_hz=15.0))
    w.write_tick(entry(0))
    assert len(read_runlog(path).ticks) == 1  # readable while the run goes on (a crash keeps it)
    w.close()
    w.close()


def test_truncated_last_line_is_dropped_and_reported(tmp_path: Path) -> None:
    path = tmp_path / "run.jsonl"
    write_log(path)
    lines = path.read_text().splitlines()
    path.write_text("\n".join(lines[:3]) + "\n" + lines[3][: len(lines[3]) // 2])  # crash mid-line
    log = read_runlog(path)
    assert log.truncated and len(log.ticks) == 2 and log.end is None


@pytest.mark.parametrize(("content", "message"), [
    (None, "no such file"),
    ("", "line 1 is not a run log header"),
    ('{"type": "tick", "n": 0}\n', "line 1 is not a run log header"),
    ('{"type":"header","mode":"map","clock":"sim","rate_hz":10}\n{oops\n{"type":"end"}\n', ":2: not a JSON record"),
    ('{"type":"header","mode":"map","clock":"sim","rate_hz":10}\n'
     '{"type":"tick","n":0,"t":"soon","dt":0.1,"tick_ms":1}\n\n', ":2: 't' should be a number"),
    ('{"type":"header","mode":"map","clock":"sim","rate_hz":10}\n'
     '{"type":"tick","n":0,"t":0,"dt":0.1,"tick_ms":1,"vertex":1.5}\n\n', "'vertex' should be a whole number"),
    ('{"type":"header","mode":7,"clock":"sim","rate_hz":10}\n', "'mode' should be a string"),
])
def test_bad_files_name_the_file_and_line(tmp_path: Path, content: str | None, message: str) -> None:
    path = tmp_path / "bad.jsonl"
    if content is not None:
        path.write_text(content)
    with pytest.raises(InputFileError, match=message) as info:
        read_runlog(path)
    assert str(path) in str(info.value)


def test_binary_garbage_is_a_clear_error(tmp_path: Path) -> None:
    path = tmp_path / "map.sqlite"
    path.write_bytes(b"SQLite format 3\x00\xff\xfe" * 10)
    with pytest.raises(InputFileError, match="map.sqlite"):
        read_runlog(path)


def test_default_path_uses_systemd_logs_directory() -> None:
    now = datetime(2024, 5, 1, 12, 30, 5, tzinfo=UTC)
    assert default_runlog_path("map", {"LOGS_DIRECTORY": "/var/log/onboard:/x"}, now) == \
        Path("/var/log/onboard/run-20240501T123005Z-map.jsonl")
    assert default_runlog_path("navigate", {}, now) == Path("runs/run-20240501T123005Z-navigate.jsonl")


def test_lines_are_strict_json(tmp_path: Path) -> None:
    path = tmp_path / "run.jsonl"
    write_log(path)
    docs = [json.loads(line) for line in path.read_text().splitlines()]
    assert [d["type"] for d in docs] == ["header", "tick", "tick", "tick", "end"]
    assert "e_du" not in docs[1]  # fields that do not apply are omitted
