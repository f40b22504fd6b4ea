"""Fixtures for the loop tests: a simulated clock and a recording base on it."""

from __future__ import annotations

from collections.abc import Iterator

import pytest
from loop_helpers import RecordingBase

from onboard.clock import SimClock


@pytest.fixture
def sim_clock() -> SimClock:
    return SimClock()


@pytest.fixture
def base(sim_clock: SimClock) -> Iterator[RecordingBase]:
    b = RecordingBase(sim_clock)
    yield b
    b.close()
