"""Scripted teleop: a file of timed (v, omega) commands, so mapping runs go unattended.

YAML (a list, or a mapping with ``commands:``) or CSV (a header row, ``#`` comments allowed),
with columns/keys ``v`` (m/s), ``omega`` (rad/s, + = left) and timing, either

* ``duration``: commands run one after the other from the start of the run, or
* ``t_start`` (s from the start, increasing), optionally with ``duration``: a command lasts
  ``duration``, or without it until the next row's ``t_start``; gaps mean stop. Without a
  ``duration`` the last row must be a stop (v = omega = 0): its ``t_start`` is the script's end.

Example (CSV)::

    duration,v,omega
    3.0,0.2,0.0
    1.5,0.0,0.6

Time starts at the first :meth:`ScriptedTeleop.command` call; after the last command the source
returns stop and is ``done``. Bad files raise :class:`~onboard.errors.InputFileError` naming the
file, the row and the value.
"""

from __future__ import annotations

import bisect
import csv
import io
import math
from collections.abc import Sequence
from dataclasses import dataclass
from pathlib import Path
from typing import Any

import yaml

from onboard.errors import InputFileError
from onboard.teleop.bindings import Twist
from onboard.teleop.source import TeleopSource

_KEYS = ("t_start", "duration", "v", "omega")


@dataclass(frozen=True)
class ScriptedCommand:
    """``twist`` from ``start`` (inclusive) to ``end`` (exclusive), seconds from the run start."""

    start: float
    end: float
    twist: Twist


class ScriptedTeleop(TeleopSource):
    """Plays back a list of :class:`ScriptedCommand` (sorted, not overlapping)."""

    def __init__(self, commands: Sequence[ScriptedCommand], source: str = "<script>") -> None:
        self.commands = list(commands)
        self.source = source
        self._starts = [c.start for c in self.commands]
        self._t0: float | None = None
        #: seconds from the first command to the end of the script
        self.duration = self.commands[-1].end if self.commands else 0.0

    @classmethod
    def from_file(cls, path: str | Path) -> ScriptedTeleop:
        return cls(load_script(path), source=str(path))

    def command(self, now: float) -> Twist | None:
        if self._t0 is None:
            self._t0 = now
        rel = now - self._t0
        if rel >= self.duration:
            self._finish(f"script {self.source} ended")
            return None
        i = bisect.bisect_right(self._starts, rel) - 1
        if i >= 0 and rel < self.commands[i].end:
            return self.commands[i].twist
        return None


def load_script(path: str | Path) -> list[ScriptedCommand]:
    """Read a YAML or CSV teleop script (see the module doc)."""
    p = Path(path)
    try:
        text = p.read_text(encoding="utf-8")
    except FileNotFoundError as err:
        raise InputFileError(f"teleop script {p}: no such file") from err
    except (OSError, UnicodeDecodeError) as err:
        raise InputFileError(f"teleop script {p}: cannot read ({err})") from err
    suffix = p.suffix.lower()
    if suffix in (".yaml", ".yml"):
        rows = _yaml_rows(p, text)
    elif suffix == ".csv":
        rows = _csv_rows(p, text)
    else:
        raise InputFileError(f"teleop script {p}: unknown format '{suffix}' (use .yaml, .yml or .csv)")
    if not rows:
        raise InputFileError(f"teleop script {p}: no commands")
    return _timeline(p, rows)


def _yaml_rows(p: Path, text: str) -> list[tuple[str, dict[str, Any]]]:
    try:
        doc = yaml.safe_load(text)
    except yaml.YAMLError as err:
        raise InputFileError(f"teleop script {p}: not valid YAML: {err}") from err
    if isinstance(doc, dict) and set(doc) == {"commands"}:
        doc = doc["commands"]
    if not isinstance(doc, list):
        raise InputFileError(f"teleop script {p}: expected a list of commands (or 'commands:' with a list)")
    rows = []
    for i, item in enumerate(doc):
        where = f"{p}: command {i + 1}"
        if not isinstance(item, dict):
            raise InputFileError(f"teleop script {where}: expected a mapping with v, omega and "
                                 f"duration or t_start, got {item!r}")
        rows.append((where, item))
    return rows


def _csv_rows(p: Path, text: str) -> list[tuple[str, dict[str, Any]]]:
    lines = [(n, line) for n, line in enumerate(text.splitlines(), start=1)
             if line.strip() and not line.lstrip().startswith("#")]
    if not lines:
        return []
    reader = csv.reader(io.StringIO("\n".join(line for _, line in lines)))
    header = [h.strip() for h in next(reader)]
    rows = []
    for (n, _), values in zip(lines[1:], reader, strict=True):
        where = f"{p}:{n}"
        if len(values) != len(header):
            raise InputFileError(f"teleop script {where}: {len(values)} values for the "
                                 f"{len(header)} columns {','.join(header)}")
        rows.append((where, {h: v.strip() for h, v in zip(header, values, strict=True)}))
    if rows:
        return rows
    raise InputFileError(f"teleop script {p}: a header ({','.join(header)}) but no commands")


def _number(where: str, row: dict[str, Any], key: str) -> float | None:
    if key not in row or row[key] in (None, ""):
        return None
    value = row[key]
    try:
        if isinstance(value, bool):
            raise ValueError
        x = float(value)
    except (TypeError, ValueError):
        raise InputFileError(f"teleop script {where}: {key} = {value!r} is not a number") from None
    if not math.isfinite(x):
        raise InputFileError(f"teleop script {where}: {key} = {value!r} is not finite")
    return x


def _timeline(p: Path, rows: list[tuple[str, dict[str, Any]]]) -> list[ScriptedCommand]:
    parsed = []
    for where, row in rows:
        unknown = sorted(set(row) - set(_KEYS))
        if unknown:
            raise InputFileError(f"teleop script {where}: unknown key '{unknown[0]}' (known: {', '.join(_KEYS)})")
        v, omega = _number(where, row, "v"), _number(where, row, "omega")
        if v is None or omega is None:
            raise InputFileError(f"teleop script {where}: needs both v and omega")
        start, duration = _number(where, row, "t_start"), _number(where, row, "duration")
        if duration is not None and duration <= 0:
            raise InputFileError(f"teleop script {where}: duration = {duration:g} must be > 0")
        if start is not None and start < 0:
            raise InputFileError(f"teleop script {where}: t_start = {start:g} must be >= 0")
        parsed.append((where, start, duration, Twist(v, omega)))
    timed = [start is not None for _, start, _, _ in parsed]
    if any(timed) and not all(timed):
        where = parsed[timed.index(not timed[0])][0]
        raise InputFileError(f"teleop script {where}: give t_start on every row or on none")
    out: list[ScriptedCommand] = []
    if not timed[0]:
        t = 0.0
        for where, _, duration, twist in parsed:
            if duration is None:
                raise InputFileError(f"teleop script {where}: needs a duration (or t_start on every row)")
            out.append(ScriptedCommand(t, t + duration, twist))
            t += duration
        return out
    for k, (where, start, duration, twist) in enumerate(parsed):
        assert start is not None
        nxt = parsed[k + 1][1] if k + 1 < len(parsed) else None
        if nxt is not None and nxt <= start:
            raise InputFileError(f"teleop script {parsed[k + 1][0]}: t_start = {nxt:g} must be after {start:g}")
        if duration is not None:
            end = start + duration
            if nxt is not None and end > nxt + 1e-9:
                raise InputFileError(f"teleop script {where}: t_start {start:g} + duration {duration:g} "
                                     f"overlaps the next command at t_start {nxt:g}")
        elif nxt is not None:
            end = nxt
        elif twist != Twist(0.0, 0.0):
            raise InputFileError(f"teleop script {where}: the last command has no duration: add one, "
                                 f"or end with a stop row (v = omega = 0) whose t_start ends the script")
        else:
            out.append(ScriptedCommand(start, start, twist))  # zero length: marks the end
            continue
        out.append(ScriptedCommand(start, end, twist))
    return out
