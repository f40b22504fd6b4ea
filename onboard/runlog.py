"""Run log: one JSON document per line, written as the run goes, read back for plots.

Line 1 is the header (``"type": "header"``: onboard version, start time, mode, robot, the resolved
config, clock kind, loop rate). Then one ``"type": "tick"`` record per loop tick: tick number,
clock time, the controller quantities of the paper (stage, e_au, e_du, Err_pix, phi, the command
U = [u1, u2, u3], section III-B), the current vertex and match count, odometry x y theta, the
per-stage wall times and whether the tick overran its period. A navigation run adds, after the
header, one ``"type": "map"`` line (the map file and where the mapping robot's odometry put its
keyframes: :class:`MapRecord`), and before the tick that made it, a ``"type": "plan"`` line for
each plan (the vertex path to the goal: :class:`PlanRecord`). The last line, if the run ended
normally or with a reported failure, is ``"type": "end"`` (reason, ok, error, counts, timing).
Readers skip line types they do not know.

Every line is flushed when written, so a crash loses at most the line being written; the reader
drops an incomplete last line and reports it (``RunLog.truncated``). Fields that do not apply to a
tick (e.g. e_au while mapping) are omitted and read back as None. Non-finite numbers are written
as null (strict JSON).
"""

from __future__ import annotations

import json
import math
import os
from collections.abc import Mapping
from dataclasses import dataclass, field, fields
from datetime import UTC, datetime
from pathlib import Path
from typing import Any, TextIO

from onboard import __version__
from onboard.config import Config, config_to_dict
from onboard.errors import InputFileError, OnboardError


@dataclass(frozen=True)
class TickRecord:
    """What the application reports for one tick; None = does not apply this tick.

    ``stage`` is the controller state: "1".."4" for the four-stage servo (paper III-B), or a mode
    state such as "map", "localize", "sweep", "lost". ``u1, u2, u3`` are the command
    U = [forward speed, robot turn rate, camera pan rate]. ``event`` marks one-off happenings
    ("waypoint", "replan", "bump"). ``keyframe`` is the vertex inserted as a keyframe on this
    tick, kept apart from ``event`` so that a keyframe and a bump on the same tick are both
    recorded: count the ticks with a keyframe to count the vertices a run added.
    ``obs_age`` is the age (s) of the perception result the tick acted on, from its frame's
    capture to this tick; ``dropped`` the frames perception dropped so far (busy).
    """

    stage: str | None = None
    e_au: float | None = None
    e_du: float | None = None
    Err_pix: float | None = None
    phi: float | None = None
    u1: float | None = None
    u2: float | None = None
    u3: float | None = None
    vertex: int | None = None
    matches: int | None = None
    inliers: int | None = None  # of the tick's verification (RANSAC), where it made one
    x: float | None = None
    y: float | None = None
    theta: float | None = None
    event: str | None = None
    keyframe: int | None = None
    obs_age: float | None = None
    dropped: int | None = None


_RECORD_TYPES: dict[str, type] = {
    "stage": str, "event": str, "vertex": int, "matches": int, "inliers": int, "keyframe": int, "dropped": int,
}


@dataclass(frozen=True)
class TickEntry:
    """One tick line: the loop's bookkeeping plus the application's :class:`TickRecord`."""

    n: int
    t: float
    dt: float
    record: TickRecord
    timings_ms: dict[str, float]
    tick_ms: float
    overrun: bool


@dataclass(frozen=True)
class RunHeader:
    """The first line: what ran, where and when."""

    mode: str
    clock: str
    rate_hz: float
    robot: dict[str, str] = field(default_factory=dict)
    config: dict[str, Any] = field(default_factory=dict)
    config_source: str = "<defaults>"
    start_time: str = ""
    version: str = __version__

    @classmethod
    def create(cls, cfg: Config, *, mode: str, simulated: bool) -> RunHeader:
        """The header for a run of ``cfg`` in ``mode``, stamped now (UTC)."""
        return cls(
            mode=mode,
            clock="sim" if simulated else "real",
            rate_hz=cfg.control.loop_hz,
            robot={"kind": cfg.robot.kind, "name": cfg.robot.name},
            config=config_to_dict(cfg),
            config_source=cfg.source,
            start_time=datetime.now(UTC).isoformat(timespec="milliseconds"),
        )


@dataclass(frozen=True)
class StageSummary:
    """Wall-time statistics of one loop stage, in milliseconds."""

    count: int
    mean_ms: float
    p50_ms: float
    p99_ms: float
    max_ms: float


@dataclass(frozen=True)
class RunEnd:
    """The last line: how the run ended."""

    reason: str
    ok: bool
    ticks: int
    overruns: int
    duration_s: float
    error: str | None = None
    timing: dict[str, StageSummary] = field(default_factory=dict)
    #: perception: frames dropped (busy), and the age of the results the ticks acted on (s)
    dropped_frames: int = 0
    obs_age_p50_s: float | None = None
    obs_age_p95_s: float | None = None


#: a keyframe's pose in a run log: (odometry frame, x m, y m, theta rad), as the map stores it
KeyframePose = tuple[str, float, float, float]
#: poses a map line carries at most (the plan lines carry their own path's)
MAP_POSES_MAX = 20_000


@dataclass(frozen=True)
class MapRecord:
    """The map a run navigates in: its file, vertex count, and each posed keyframe's odometry pose
    (vertex -> pose; at most :data:`MAP_POSES_MAX`, the lowest vertex ids)."""

    map: str
    vertices: int
    poses: dict[int, KeyframePose] = field(default_factory=dict)


@dataclass(frozen=True)
class PlanRecord:
    """A plan made at time ``t``: the vertex path (paper IV-C's Dijkstra) from where the robot
    localized to the goal vertex (its last), and the path vertices' poses where known."""

    t: float
    path: tuple[int, ...]
    poses: dict[int, KeyframePose] = field(default_factory=dict)

    @property
    def goal(self) -> int:
        return self.path[-1]


@dataclass(frozen=True)
class RunLog:
    """A run log read back."""

    path: Path
    header: RunHeader
    ticks: list[TickEntry]
    end: RunEnd | None
    truncated: bool
    map: MapRecord | None = None
    plans: list[PlanRecord] = field(default_factory=list)


def default_runlog_path(mode: str, env: Mapping[str, str] = os.environ, now: datetime | None = None) -> Path:
    """``$LOGS_DIRECTORY/run-<UTC time>-<mode>.jsonl`` (systemd's LogsDirectory=), else ``runs/``."""
    logs = env.get("LOGS_DIRECTORY", "").split(":")[0]
    stamp = (now or datetime.now(UTC)).strftime("%Y%m%dT%H%M%SZ")
    return Path(logs or "runs") / f"run-{stamp}-{mode}.jsonl"


class RunLogWriter:
    """Writes a run log line by line, flushing each line. Close is safe twice."""

    def __init__(self, path: str | Path, header: RunHeader) -> None:
        self.path = Path(path)
        try:
            self.path.parent.mkdir(parents=True, exist_ok=True)
            self._file: TextIO | None = self.path.open("w", encoding="utf-8")
        except OSError as err:
            raise InputFileError(f"run log {self.path}: cannot create ({err.strerror})") from err
        self._write({"type": "header", **_plain(header)})

    def write_tick(self, entry: TickEntry) -> None:
        """Append one tick line."""
        doc: dict[str, Any] = {"type": "tick", "n": entry.n, "t": entry.t, "dt": entry.dt}
        doc.update({k: v for k, v in _plain(entry.record).items() if v is not None})
        doc.update(timings_ms=entry.timings_ms, tick_ms=entry.tick_ms, overrun=entry.overrun)
        self._write(doc)

    def write_map(self, record: MapRecord) -> None:
        """Append the map line (once, after the header)."""
        poses = dict(sorted(record.poses.items())[:MAP_POSES_MAX])
        self._write({"type": "map", "map": record.map, "vertices": record.vertices, "poses": poses})

    def write_plan(self, record: PlanRecord) -> None:
        """Append a plan line (before the line of the tick that made the plan)."""
        self._write({"type": "plan", **_plain(record)})

    def write_end(self, end: RunEnd) -> None:
        """Append the end line."""
        self._write({"type": "end", **_plain(end)})

    @property
    def closed(self) -> bool:
        return self._file is None

    def close(self) -> None:
        """Flush to disk (fsync) and close."""
        f, self._file = self._file, None
        if f is None:
            return
        try:
            f.flush()
            os.fsync(f.fileno())
        except OSError as err:
            raise OnboardError(f"run log {self.path}: cannot write ({err.strerror})") from err
        finally:
            f.close()

    def _write(self, doc: dict[str, Any]) -> None:
        if self._file is None:
            raise OnboardError(f"run log {self.path}: written after close")
        line = json.dumps(_finite(doc), allow_nan=False, separators=(",", ":"))
        try:
            self._file.write(line + "\n")
            self._file.flush()
        except OSError as err:
            raise OnboardError(f"run log {self.path}: cannot write ({err.strerror})") from err

    def __enter__(self) -> RunLogWriter:
        return self

    def __exit__(self, *exc: object) -> None:
        self.close()


def read_runlog(path: str | Path) -> RunLog:
    """Read a run log; an incomplete last line is dropped (``truncated``), anything else bad raises.

    Raises :class:`InputFileError` naming the file (and line) when the file is missing, empty,
    does not start with a header, or has a garbled line before the last.
    """
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError as err:
        raise InputFileError(f"run log {p}: no such file") from err
    except (OSError, UnicodeDecodeError) as err:
        raise InputFileError(f"run log {p}: cannot read ({err})") from err
    lines = text.splitlines()
    docs: list[tuple[int, dict[str, Any]]] = []
    truncated = False
    for i, line in enumerate(lines, start=1):
        if not line.strip():
            continue
        try:
            doc = json.loads(line)
            if not isinstance(doc, dict):
                raise ValueError("not an object")
        except ValueError as err:
            if i == len(lines):
                truncated = True  # the line a crash interrupted
                break
            raise InputFileError(f"run log {p}:{i}: not a JSON record ({err})") from err
        docs.append((i, doc))
    if not docs or docs[0][1].get("type") != "header":
        raise InputFileError(f"run log {p}: line 1 is not a run log header (is this an onboard run log?)")
    header = _parse_header(p, *docs[0])
    ticks: list[TickEntry] = []
    end: RunEnd | None = None
    map_record: MapRecord | None = None
    plans: list[PlanRecord] = []
    for i, doc in docs[1:]:
        kind = doc.get("type")
        if kind == "tick":
            ticks.append(_parse_tick(p, i, doc))
        elif kind == "end":
            end = _parse_end(p, i, doc)
        elif kind == "map":
            map_record = MapRecord(str(doc.get("map", "")), int(_num(p, i, doc, "vertices")),
                                   _parse_poses(p, i, doc.get("poses", {})))
        elif kind == "plan":
            plans.append(_parse_plan(p, i, doc))
    return RunLog(path=p, header=header, ticks=ticks, end=end, truncated=truncated, map=map_record, plans=plans)


# helpers -------------------------------------------------------------------------------------------


def _plain(obj: Any) -> Any:
    """Dataclasses -> dicts (recursively), keeping field order."""
    if hasattr(obj, "__dataclass_fields__"):
        return {f.name: _plain(getattr(obj, f.name)) for f in fields(obj)}
    if isinstance(obj, dict):
        return {k: _plain(v) for k, v in obj.items()}
    return obj


def _finite(obj: Any) -> Any:
    """NaN/inf -> None, numpy scalars -> Python numbers, tuples -> lists (strict JSON)."""
    if isinstance(obj, dict):
        return {str(k): _finite(v) for k, v in obj.items()}
    if isinstance(obj, list | tuple):
        return [_finite(v) for v in obj]
    if isinstance(obj, bool) or obj is None or isinstance(obj, str):
        return obj
    if isinstance(obj, int):
        return int(obj)
    item = getattr(obj, "item", None)
    if item is not None:
        obj = item()
    if isinstance(obj, float):
        return obj if math.isfinite(obj) else None
    return obj


def _bad(p: Path, i: int, key: str, value: Any, want: str) -> InputFileError:
    return InputFileError(f"run log {p}:{i}: '{key}' should be {want}, got {value!r}")


def _num(p: Path, i: int, doc: dict[str, Any], key: str) -> float:
    value = doc.get(key)
    if isinstance(value, bool) or not isinstance(value, int | float):
        raise _bad(p, i, key, value, "a number")
    return float(value)


def _parse_header(p: Path, i: int, doc: dict[str, Any]) -> RunHeader:
    for key in ("mode", "clock"):
        if not isinstance(doc.get(key), str):
            raise _bad(p, i, key, doc.get(key), "a string")
    for key in ("robot", "config"):
        if not isinstance(doc.get(key, {}), dict):
            raise _bad(p, i, key, doc.get(key), "an object")
    return RunHeader(
        mode=doc["mode"], clock=doc["clock"], rate_hz=_num(p, i, doc, "rate_hz"),
        robot=dict(doc.get("robot", {})), config=dict(doc.get("config", {})),
        config_source=str(doc.get("config_source", "")), start_time=str(doc.get("start_time", "")),
        version=str(doc.get("version", "")),
    )


def _parse_tick(p: Path, i: int, doc: dict[str, Any]) -> TickEntry:
    rec: dict[str, Any] = {}
    for f in fields(TickRecord):
        value = doc.get(f.name)
        want = _RECORD_TYPES.get(f.name, float)
        if value is None:
            rec[f.name] = None
        elif want is str:
            if not isinstance(value, str):
                raise _bad(p, i, f.name, value, "a string")
            rec[f.name] = value
        elif want is int:
            if isinstance(value, bool) or not isinstance(value, int):
                raise _bad(p, i, f.name, value, "a whole number")
            rec[f.name] = value
        else:
            rec[f.name] = _num(p, i, doc, f.name)
    n = doc.get("n")
    if isinstance(n, bool) or not isinstance(n, int):
        raise _bad(p, i, "n", n, "a whole number")
    timings = doc.get("timings_ms", {})
    if not isinstance(timings, dict):
        raise _bad(p, i, "timings_ms", timings, "an object")
    return TickEntry(
        n=n, t=_num(p, i, doc, "t"), dt=_num(p, i, doc, "dt"), record=TickRecord(**rec),
        timings_ms={str(k): _num(p, i, timings, str(k)) for k in timings},
        tick_ms=_num(p, i, doc, "tick_ms"), overrun=bool(doc.get("overrun", False)),
    )


def _parse_poses(p: Path, i: int, raw: Any) -> dict[int, KeyframePose]:
    """``{"vertex": [frame, x, y, theta]}`` -> {vertex: pose}, every entry checked."""
    if not isinstance(raw, dict):
        raise _bad(p, i, "poses", raw, "an object")
    poses: dict[int, KeyframePose] = {}
    for key, pose in raw.items():
        if not (isinstance(key, str) and key.isdigit()):
            raise _bad(p, i, "poses", key, "vertex ids as keys")
        ok = isinstance(pose, list) and len(pose) == 4 and isinstance(pose[0], str) and all(
            isinstance(v, int | float) and not isinstance(v, bool) and math.isfinite(v) for v in pose[1:])
        if not ok:
            raise _bad(p, i, f"poses.{key}", pose, "[odometry frame, x, y, theta]")
        poses[int(key)] = (pose[0], float(pose[1]), float(pose[2]), float(pose[3]))
    return poses


def _parse_plan(p: Path, i: int, doc: dict[str, Any]) -> PlanRecord:
    path = doc.get("path")
    if not (isinstance(path, list) and path and all(isinstance(v, int) and not isinstance(v, bool) for v in path)):
        raise _bad(p, i, "path", path, "a list of vertex ids")
    return PlanRecord(_num(p, i, doc, "t"), tuple(path), _parse_poses(p, i, doc.get("poses", {})))


def _parse_end(p: Path, i: int, doc: dict[str, Any]) -> RunEnd:
    timing: dict[str, StageSummary] = {}
    raw = doc.get("timing", {})
    if not isinstance(raw, dict):
        raise _bad(p, i, "timing", raw, "an object")
    for name, s in raw.items():
        if not isinstance(s, dict):
            raise _bad(p, i, f"timing.{name}", s, "an object")
        timing[name] = StageSummary(
            count=int(_num(p, i, s, "count")), mean_ms=_num(p, i, s, "mean_ms"),
            p50_ms=_num(p, i, s, "p50_ms"), p99_ms=_num(p, i, s, "p99_ms"),
            max_ms=_num(p, i, s, "max_ms"),
        )
    error = doc.get("error")
    ages = {k: None if doc.get(k) is None else _num(p, i, doc, k) for k in ("obs_age_p50_s", "obs_age_p95_s")}
    return RunEnd(
        reason=str(doc.get("reason", "")), ok=bool(doc.get("ok", False)),
        ticks=int(_num(p, i, doc, "ticks")), overruns=int(_num(p, i, doc, "overruns")),
        duration_s=_num(p, i, doc, "duration_s"), error=None if error is None else str(error),
        timing=timing, dropped_frames=int(doc.get("dropped_frames", 0) or 0), **ages,
    )
