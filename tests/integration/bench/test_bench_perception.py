"""``onboard bench perception``: the localization step and the following step, timed per frame."""

from __future__ import annotations

from onboard.bench.perception import run
from onboard.sim.robots import robot_config


def test_each_held_out_frame_is_timed_against_the_waypoint_before_it_and_verifies() -> None:
    """A held-out frame lies 0.1 m past the map frame before it on the corridor loop: the servo's
    observation of that frame's vertex is timed with SIFT as the step of a robot following its
    route, and the median of those observations verifies as a map link would (the bench reports
    the median, not each frame's inliers)."""
    cfg = robot_config("create")
    doc = run(cfg, target_features=1500, queries=5)
    assert doc["queries"] >= 3 and doc["localized_share"] == 1.0
    assert doc["waypoint_inliers"] >= cfg.vision.min_inliers
    for key in ("waypoint_cpu_ms", "follow_step_cpu_ms", "step_cpu_ms"):
        assert set(doc[key]) == {"p50", "p95", "max"} and 0.0 < doc[key]["p50"] <= doc[key]["max"]
    # the following step is SIFT plus the observation, frame by frame
    assert doc["follow_step_cpu_ms"]["max"] >= doc["waypoint_cpu_ms"]["max"]
