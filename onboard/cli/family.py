"""Command families: each command module exposes ``register(subparsers)``; import and register them."""

from __future__ import annotations

import argparse
import importlib
from collections.abc import Iterable


def register_modules(sub: argparse._SubParsersAction, modules: Iterable[str]) -> None:  # type: ignore[type-arg]
    """Import each command module and let it add its parsers to ``sub``."""
    for name in modules:
        importlib.import_module(name).register(sub)
