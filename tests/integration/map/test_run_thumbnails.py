"""Maps built by the robot's own mapping loop (``onboard run --mode map``) store a thumbnail and
the robot's odometry pose per vertex.

The loop hands the Mapper a Query (features), not the image; the thumbnail must still reach the
store, or ``map draw`` shows bare dots (issue 14, item 1). The odometry at each keyframe is what
``map draw`` lays the map out by (issue 14, the map draw picture).
"""

from __future__ import annotations

import sqlite3
import subprocess
import sys
from pathlib import Path

import cv2
import numpy as np
import pytest

SIM_CREATE = Path(__file__).resolve().parents[3] / "configs" / "sim-create.yaml"
CLI = [sys.executable, "-c", "import sys; from onboard.cli import main; sys.exit(main())"]


@pytest.fixture(scope="module")
def run_map(tmp_path_factory: pytest.TempPathFactory) -> Path:
    """A map of 2 m driven straight ahead by ``onboard run --mode map`` on the simulated Create."""
    tmp_path = tmp_path_factory.mktemp("run")
    script = tmp_path / "route.yaml"
    script.write_text("- {duration: 8, v: 0.25, omega: 0.0}\n")
    map_path = tmp_path / "map.sqlite"
    r = subprocess.run([*CLI, "run", "--config", str(SIM_CREATE), "--mode", "map", "--map", str(map_path),
                        "--teleop", f"script:{script}", "--runlog", str(tmp_path / "map.jsonl"),
                        "--set", "sim.start_x_m=1.0", "--set", "sim.start_y_m=0.9", "--json"],
                       capture_output=True, text=True, timeout=300)
    assert r.returncode == 0, r.stderr
    return map_path


def test_run_mode_map_on_the_sim_stores_a_decodable_thumbnail_for_every_vertex(run_map: Path) -> None:
    with sqlite3.connect(run_map) as conn:
        thumbs = [row[0] for row in conn.execute("SELECT thumbnail FROM vertices ORDER BY id")]
    assert len(thumbs) >= 2
    assert all(t is not None for t in thumbs)
    for t in thumbs:
        img = cv2.imdecode(np.frombuffer(t, np.uint8), cv2.IMREAD_COLOR)
        assert img is not None and img.shape[1] == 96 and img.shape[0] == 72  # 320x240 scaled to 96 wide
        assert img.std() > 5.0  # a rendered view, not a blank frame


def test_run_mode_map_stores_the_odometry_of_every_keyframe_in_one_frame(run_map: Path) -> None:
    with sqlite3.connect(run_map) as conn:
        rows = conn.execute("SELECT odom_frame, odom_x, odom_y, odom_theta FROM vertices ORDER BY id").fetchall()
    assert len(rows) >= 2
    frames = {frame for frame, *_ in rows}
    assert len(frames) == 1 and next(iter(frames)).startswith("sim-create ")  # the robot's name, then the run
    x = [row[1] for row in rows]
    assert x == sorted(x) and x[-1] - x[0] > 0.8  # driven straight ahead: odometry x grows, 0.25 m/s for 8 s
    assert x[0] >= 0.0 and x[-1] <= 2.1
    assert all(abs(y) < 0.05 and abs(theta) < 0.05 for _, _, y, theta in rows)
