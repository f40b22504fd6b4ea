"""``onboard map ...`` end to end in real subprocesses, on rendered texture crops (no ../shared needed).

Includes the crash test: ``map build`` is killed with SIGKILL while it writes, and the file must
open again with every keyframe committed before the kill.
"""

from __future__ import annotations

import json
import os
import signal
import sqlite3
import subprocess
import sys
import time
from pathlib import Path

import cv2
import pytest

from onboard.bench.featureworld import procedural_texture
from onboard.vision.camera import CameraModel
from onboard.vision.mapping import Mapper
from onboard.vision.mapstore import MapStore

CLI = [sys.executable, "-c", "import sys; from onboard.cli import main; sys.exit(main())"]
CONFIG = """\
robot: {name: crop-bot}
camera: {fx: 300.0, fy: 300.0, cx: 160.0, cy: 120.0, width: 320, height: 240}
vision: {keyframe: {max_shared_features: 250, shared_fraction: 0.0}}  # the absolute rule: counts known
"""


def onboard(*args: str, check: bool = True) -> subprocess.CompletedProcess[str]:
    res = subprocess.run([*CLI, *args], capture_output=True, text=True, timeout=120)
    if check and res.returncode != 0:
        raise AssertionError(f"exit {res.returncode}: {res.stderr}")
    return res


def crops(folder: Path, n: int, seed: int = 5) -> list[Path]:
    """n 320x240 views sliding over a textured wall (a snake path over the texture)."""
    folder.mkdir(parents=True, exist_ok=True)
    tex = procedural_texture(seed, 768)
    xs = list(range(0, 768 - 320 + 1, 16))
    out = []
    for k in range(n):
        row, col = divmod(k, len(xs))
        x = xs[col] if row % 2 == 0 else xs[::-1][col]
        y = (row * 96) % (768 - 240)
        p = folder / f"f{k:04d}.png"
        cv2.imwrite(str(p), tex[y:y + 240, x:x + 320])
        out.append(p)
    return out


@pytest.fixture(scope="module")
def built(tmp_path_factory: pytest.TempPathFactory) -> dict[str, Path]:
    root = tmp_path_factory.mktemp("cli")
    cfg = root / "robot.yaml"
    cfg.write_text(CONFIG)
    frames = crops(root / "frames", 29)  # one sweep along the wall
    res = onboard("map", "build", str(root / "frames"), "--config", str(cfg), "--out", str(root / "a.map"), "--json")
    return {"root": root, "cfg": cfg, "map": root / "a.map", "first": frames[0], "last": frames[-1],
            "mid": frames[14], "doc": json.loads(res.stdout), "stderr": res.stderr}  # type: ignore[dict-item]


def test_build_json_and_progress(built: dict) -> None:  # type: ignore[type-arg]
    doc = built["doc"]
    assert set(doc) == {"vertices", "features", "edges", "seconds", "connectivity"}
    assert doc["vertices"] >= 3 and doc["edges"] >= doc["vertices"] - 1 and doc["features"] > 1000
    assert doc["connectivity"] == {"components": 1, "largest_component": doc["vertices"], "isolated_vertices": 0,
                                   "isolated": []}
    assert "[29/29] f0028.png" in built["stderr"]


def test_info(built: dict) -> None:  # type: ignore[type-arg]
    doc = json.loads(onboard("map", "info", str(built["map"]), "--json").stdout)
    assert doc["integrity"] == "ok" and doc["schema_version"] == 1
    assert doc["vertices"] == built["doc"]["vertices"] and doc["features"] == built["doc"]["features"]
    assert doc["robots"] == [{"robot": "crop-bot", "vertices": doc["vertices"]}]
    assert doc["cameras"][0]["fx"] == 300.0 and doc["appearances"] >= doc["features"]
    assert doc["connectivity"]["components"] == 1 and doc["connectivity"]["isolated_vertices"] == 0


def test_info_reports_components_and_isolated_vertices(built: dict, tmp_path: Path) -> None:  # type: ignore[type-arg]
    m = tmp_path / "cut.map"
    m.write_bytes(built["map"].read_bytes())
    with sqlite3.connect(m) as conn:  # cut every edge of vertex 0
        conn.execute("DELETE FROM edges WHERE a = 0 OR b = 0")
    conn.close()
    doc = json.loads(onboard("map", "info", str(m), "--json").stdout)
    assert doc["connectivity"] == {"components": 2, "largest_component": doc["vertices"] - 1, "isolated_vertices": 1,
                                   "isolated": [0]}
    line = next(t for t in onboard("map", "info", str(m)).stdout.splitlines() if t.startswith("isolated vertices"))
    assert line.split() == ["isolated", "vertices", "1:", "0"]


def test_draw(built: dict) -> None:  # type: ignore[type-arg]
    out = built["root"] / "graph.png"
    onboard("map", "draw", str(built["map"]), "-o", str(out))
    img = cv2.imread(str(out))
    assert img is not None and img.shape[0] >= 900 and (img < 200).any()


def test_merge_cli(built: dict, tmp_path: Path) -> None:  # type: ignore[type-arg]
    b = tmp_path / "b.map"
    onboard("map", "build", *map(str, crops(tmp_path / "fb", 20)[8:]), "--config", str(built["cfg"]),
            "--set", "robot.name=other-bot", "--out", str(b))
    doc = json.loads(onboard("map", "merge", str(built["map"]), str(b), "-o", str(tmp_path / "c.map"),
                             "--json").stdout)
    assert doc["cross_edges"] >= 1 and doc["vertices"] > built["doc"]["vertices"]


@pytest.mark.parametrize("args, needle", [
    (["map", "localize", "{map}", "{root}/missing.png"], "missing.png: no such image file"),
    (["map", "info", "{root}/nothing.map"], "nothing.map: no such map file"),
    (["map", "info", "{cfg}"], "robot.yaml: not an onboard map file"),
    (["map", "build", "{root}/frames", "--config", "{cfg}", "--out", "{root}/x.map", "--set", "vision.bogus=1"],
     "unknown key 'vision.bogus'"),
    (["map", "build", "{root}/empty", "--config", "{cfg}", "--out", "{root}/x.map"], "directory holds no images"),
    (["map", "info", "{root}"], "is a directory, not a map file"),
    (["map", "localize", "{map}", "{root}"], "is a directory, not an image file"),
    (["map", "localize", "{map}", "{root}/big.png"],
     "big.png: the image is 640x480 but camera.width/height are 320x240"),
    (["map", "build", "{root}/big.png", "--config", "{cfg}", "--out", "{root}/x.map"],
     "big.png: the image is 640x480 but camera.width/height are 320x240 ({cfg}: camera)"),
    (["geometry", "{root}/big.png", "{root}/big.png", "--config", "{cfg}"],
     "big.png: the image is 640x480 but camera.width/height are 320x240"),
])
def test_bad_input_exits_2_naming_it(built: dict, args: list[str], needle: str) -> None:  # type: ignore[type-arg]
    (built["root"] / "empty").mkdir(exist_ok=True)
    cv2.imwrite(str(built["root"] / "big.png"), cv2.resize(cv2.imread(str(built["mid"])), (640, 480)))
    fmt = {"map": built["map"], "root": built["root"], "cfg": built["cfg"]}
    res = onboard(*[a.format(**fmt) for a in args], check=False)
    assert res.returncode == 2, res.stderr
    assert needle.format(**fmt) in res.stderr and "Traceback" not in res.stderr
    assert not (built["root"] / "x.map").exists()  # a failed build of a new map leaves no file


def test_a_failed_build_of_a_new_map_leaves_no_file_but_keeps_a_map_with_keyframes(
        built: dict, tmp_path: Path) -> None:  # type: ignore[type-arg]
    empty = tmp_path / "empty.png"
    empty.write_bytes(b"")
    new = tmp_path / "new.sqlite"
    res = onboard("map", "build", str(empty), "--config", str(built["cfg"]), "--out", str(new), check=False)
    assert res.returncode == 2 and "empty.png" in res.stderr
    assert sorted(p.name for p in tmp_path.iterdir()) == ["empty.png"]
    res = onboard("map", "build", str(built["first"]), str(empty), "--config", str(built["cfg"]), "--out", str(new),
                  check=False)
    assert res.returncode == 2
    with MapStore.open(new, readonly=True) as store:  # the keyframe committed before the bad image stays
        assert store.counts()["vertices"] == 1


def test_corrupt_map_exits_2(built: dict, tmp_path: Path) -> None:  # type: ignore[type-arg]
    bad = tmp_path / "bad.map"
    data = bytearray(built["map"].read_bytes())
    data[4096 * 2:4096 * 6] = bytes(4096 * 4)
    bad.write_bytes(bytes(data))
    res = onboard("map", "localize", str(bad), str(built["mid"]), check=False)
    assert res.returncode == 2 and "bad.map: corrupt" in res.stderr and "Traceback" not in res.stderr


def _vertices(path: Path) -> int:
    try:
        conn = sqlite3.connect(f"file:{path}?mode=ro", uri=True, timeout=0.2)
        try:
            return int(conn.execute("SELECT count(*) FROM vertices").fetchone()[0])
        finally:
            conn.close()
    except sqlite3.Error:
        return 0


def test_kill_9_during_build_keeps_every_committed_keyframe(tmp_path: Path) -> None:
    cfg = tmp_path / "robot.yaml"
    cfg.write_text(CONFIG)
    frames = crops(tmp_path / "frames", 145)
    out = tmp_path / "crash.map"
    proc = subprocess.Popen([*CLI, "map", "build", str(tmp_path / "frames"), "--config", str(cfg),
                             "--out", str(out)], stdout=subprocess.DEVNULL, stderr=subprocess.DEVNULL)
    seen = 0
    deadline = time.monotonic() + 90
    while seen < 4 and time.monotonic() < deadline and proc.poll() is None:
        if out.exists():
            seen = _vertices(out)
        time.sleep(0.01)
    os.kill(proc.pid, signal.SIGKILL)
    proc.wait(timeout=10)
    assert proc.returncode == -signal.SIGKILL, "the build finished before it could be killed"
    assert seen >= 4
    with MapStore.open(out) as store:  # opens again: WAL rolled forward, quick_check ok
        counts = store.counts()
        with Mapper(store, CameraModel(300.0, 300.0, 160.0, 120.0)) as m:  # rebuilds the search index
            assert m.n_vertices == counts["vertices"] >= seen
            total = sum(v.app_count for v in m.vertices)
            assert total == counts["appearances"] == m.db.n_appearances
            res = m.localize(cv2.imread(str(frames[0]), cv2.IMREAD_GRAYSCALE))
            assert res.ok and res.vertex == 0
    # and the robot can keep mapping into it
    res = onboard("map", "build", *map(str, frames[-10:]), "--config", str(cfg), "--out", str(out), "--json")
    assert json.loads(res.stdout)["vertices"] >= counts["vertices"]

