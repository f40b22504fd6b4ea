"""Shared output helpers for the commands: one JSON document, readable tables, progress on stderr."""

from __future__ import annotations

import json
import sys
from collections.abc import Iterable, Sequence
from typing import Any


def emit_json(doc: Any) -> None:
    """Print exactly one JSON document on stdout."""
    json.dump(doc, sys.stdout, indent=2, sort_keys=False, default=_default)
    sys.stdout.write("\n")
    sys.stdout.flush()


def _default(obj: Any) -> Any:
    tolist = getattr(obj, "tolist", None)
    if tolist is not None:
        return tolist()
    raise TypeError(f"cannot serialise {type(obj).__name__}")


def table(rows: Iterable[Sequence[Any]], header: Sequence[str] | None = None) -> None:
    """Print rows as an aligned text table."""
    body = [[_cell(c) for c in row] for row in rows]
    lines = ([list(header)] if header else []) + body
    if not lines:
        return
    widths = [max(len(line[i]) for line in lines if i < len(line)) for i in range(max(map(len, lines)))]
    for n, line in enumerate(lines):
        print("  ".join(c.ljust(w) for c, w in zip(line, widths, strict=False)).rstrip())
        if header and n == 0:
            print("  ".join("-" * w for w in widths))


def _cell(value: Any) -> str:
    if isinstance(value, float):
        return f"{value:.4g}"
    return str(value)


def progress(message: str) -> None:
    """One progress line on stderr (long jobs)."""
    print(message, file=sys.stderr, flush=True)
