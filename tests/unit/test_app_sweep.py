"""The recovery sweep of the navigation mode (paper V-B): pan angles visited in order."""

from __future__ import annotations

import itertools
import math

import pytest

from onboard.drivers.pan import SimPanServo
from onboard.navigation import Sweep


@pytest.mark.parametrize("start_deg", [0.0, 40.0, -75.0])
def test_sweep_goes_to_the_nearer_end_then_across(start_deg: float) -> None:
    clock = iter(range(10**6))
    pan = SimPanServo(min_deg=-90, max_deg=90, clock=lambda: float(next(clock)))
    try:
        sweep = Sweep.around(pan, math.radians(start_deg), step_deg=25.0)
        deg = [math.degrees(a) for a in sweep.angles]
        assert deg[0] == pytest.approx(start_deg)
        assert min(deg) == pytest.approx(-90.0) and max(deg) == pytest.approx(90.0)
        steps = [b - a for a, b in itertools.pairwise(deg)]
        assert all(abs(s) <= 25.0 + 1e-9 for s in steps)
        turn = next(i for i, s in enumerate(steps) if (s > 0) != (steps[0] > 0))  # one reversal only
        assert all((s > 0) == (steps[turn] > 0) for s in steps[turn:])
        nearer = -90.0 if start_deg + 90 < 90 - start_deg else 90.0
        assert deg[turn] == pytest.approx(nearer)
    finally:
        pan.close()


def test_a_frame_within_half_a_step_of_the_first_angle_counts_as_where_the_sweep_started() -> None:
    clock = iter(range(10**6))
    pan = SimPanServo(min_deg=-90, max_deg=90, clock=lambda: float(next(clock)))
    try:
        sweep = Sweep.around(pan, math.radians(30.0), step_deg=25.0)
        first, second = (math.degrees(a) for a in sweep.angles[:2])
        assert (first, second) == (pytest.approx(30.0), pytest.approx(50.0))  # 60 deg to +90 in 3 steps
        sweep.index = 3  # moved on: a late frame taken near the first angle still counts
        assert sweep.at_start(math.radians(30.0)) and sweep.at_start(math.radians(39.0))
        assert sweep.at_start(math.radians(21.0))  # the other way, as near
        assert not sweep.at_start(math.radians(41.0)) and not sweep.at_start(sweep.angles[2])
        # on its way across the sweep passes near the first angle (22.5 deg) and goes on beyond
        across = [round(math.degrees(a), 1) for a in sweep.angles[4:] if sweep.at_start(a)]
        assert across == [22.5]
    finally:
        pan.close()
