"""Team mapping over real Zenoh sessions on loopback, one process per robot (issue 15).

Each robot is ``tests/integration/team/peer.py`` in its own process with its own map file; the
sessions listen on loopback ports of this test only, with multicast scouting off and a team
name of this test only, so nothing leaves 127.0.0.1 and two test runs never see each other.
Waits are bounded polls of the robots' JSON lines.
"""

from __future__ import annotations

import json
import os
import signal
import subprocess
import sys
import threading
import time
import uuid
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

zenoh = pytest.importorskip("zenoh")

from onboard.sim.team import free_port  # noqa: E402
from onboard.team.ingest import join_team  # noqa: E402,F401  (the team extra is importable)
from onboard.vision.mapstore import MapStore  # noqa: E402

ROOT = Path(__file__).resolve().parents[3]
WAIT_S = 60.0


class Peer:
    """A robot process and the JSON lines it printed."""

    def __init__(self, tmp: Path, robot: str, team: str, port: int, connect: list[int], zs: str,
                 kind: str = "create", period: float = 0.05) -> None:
        self.robot, self.map, self.stop = robot, tmp / f"{robot}.map", tmp / f"{robot}.stop"
        self.stop.unlink(missing_ok=True)
        cmd = [sys.executable, "-m", "tests.integration.team.peer", "--map", str(self.map), "--robot", robot,
               "--kind", kind, "--team", team, "--listen", f"tcp/127.0.0.1:{port}",
               "--connect", ",".join(f"tcp/127.0.0.1:{p}" for p in connect), "--zs", zs, "--stop", str(self.stop),
               "--period", str(period)]
        self.proc = subprocess.Popen(cmd, cwd=ROOT, stdout=subprocess.PIPE, stderr=subprocess.PIPE, text=True)
        self.lines: list[dict[str, Any]] = []
        self._reader = threading.Thread(target=self._read, daemon=True)
        self._reader.start()

    def _read(self) -> None:
        assert self.proc.stdout is not None
        for line in self.proc.stdout:
            self.lines.append(json.loads(line))

    @property
    def last(self) -> dict[str, Any]:
        return self.lines[-1] if self.lines else {"i": -1, "vertices": 0, "origins": [], "members": [], "counts": {}}

    def wait(self, what: str, cond: Callable[[dict[str, Any]], bool]) -> dict[str, Any]:
        deadline = time.monotonic() + WAIT_S
        while time.monotonic() < deadline:
            if self.lines and cond(self.lines[-1]):
                return self.lines[-1]
            if self.proc.poll() is not None:
                break
            time.sleep(0.05)
        err = self.proc.stderr.read() if self.proc.poll() is not None and self.proc.stderr else ""
        raise AssertionError(f"{self.robot}: not {what} (last: {self.last}) {err[-2000:]}")

    def finish(self) -> None:
        self.stop.touch()
        try:
            self.proc.wait(20)
        finally:
            if self.proc.poll() is None:
                self.proc.kill()
                self.proc.wait(5)

    def kill(self) -> None:
        self.proc.send_signal(signal.SIGKILL)
        self.proc.wait(10)


@pytest.fixture
def team_name() -> str:
    return f"test{os.getpid()}{uuid.uuid4().hex[:8]}"


@pytest.fixture
def peers() -> Any:
    made: list[Peer] = []
    yield made
    for p in made:
        if p.proc.poll() is None:
            p.proc.kill()
            p.proc.wait(5)


def _holds(robot: str, n: int) -> Callable[[dict[str, Any]], bool]:
    return lambda s: sum(1 for r, _ in s["origins"] if r == robot) >= n


def _sorted(rows: np.ndarray) -> np.ndarray:
    return rows[np.lexsort(rows.T[::-1])]


def test_a_vertex_inserted_by_one_robot_appears_in_the_others_map_file(tmp_path: Path, team_name: str,
                                                                       peers: list[Peer]) -> None:
    pa, pb = free_port(), free_port()
    a = Peer(tmp_path, "create1", team_name, pa, [pb], "0,2,4,6")
    b = Peer(tmp_path, "p3at1", team_name, pb, [pa], "5,7,9,11", kind="p3at")
    peers += [a, b]
    a.wait("holding p3at1's four keyframes", _holds("p3at1", 4))
    b.wait("holding create1's four keyframes", _holds("create1", 4))
    # onboard team status, a third process: both members, 4 own vertices each, 8 held, none behind
    cfg = tmp_path / "observer.yaml"
    cfg.write_text(f"team:\n  enabled: true\n  name: {team_name}\n  listen: ''\n"
                   f"  connect: tcp/127.0.0.1:{pa}\n")
    out = subprocess.run([sys.executable, "-m", "onboard", "team", "status", "--config", str(cfg), "--json"],
                         cwd=ROOT, capture_output=True, text=True, timeout=60)
    assert out.returncode == 0, out.stderr
    status = {m["robot"]: m for m in json.loads(out.stdout)["members"]}
    assert sorted(status) == ["create1", "p3at1"]
    assert all((m["alive"], m["vertices"], m["holds"], m["behind"]) == (True, 4, 8, 0) for m in status.values())
    a.finish()
    b.finish()
    with MapStore.open(a.map, readonly=True) as sa, MapStore.open(b.map, readonly=True) as sb:
        origins = sb.origins()
        recs_a, recs_b = sa.vertex_records(), sb.vertex_records()
        own_a = [r.id for r in recs_a if r.id not in sa.origins().values()]  # ids interleave with received ones
        assert len(own_a) == 4 and sorted(origins) == [("create1", i) for i in own_a]
        assert len(recs_a) == 8 and len(recs_b) == 8
        for k, remote in enumerate(own_a):  # create1's keyframe as B's file holds it: same keypoints, camera
            mine, theirs = recs_a[remote], recs_b[origins[("create1", remote)]]
            assert (theirs.robot, theirs.source) == ("create", f"create1@{2 * k:g}")
            assert theirs.camera == mine.camera and theirs.camera.tilt_rad == 0.0
            apps_a, _ = sa.vertex_appearances(mine)
            apps_b, _ = sb.vertex_appearances(theirs)
            # the same keypoints (insertion puts the matched ones first: compare them sorted)
            np.testing.assert_allclose(_sorted(apps_b.pixel), _sorted(apps_a.pixel), rtol=1e-6)
            np.testing.assert_allclose(_sorted(apps_b.canonical), _sorted(apps_a.canonical), rtol=1e-6, atol=1e-7)
        # the overlap (z 5-6) joined the two robots' keyframes with verified edges in both maps
        theirs_b = set(origins.values())
        assert any((x in theirs_b) != (y in theirs_b) for x, y, _ in sb.edges())
        # and create1's own edges came along: its first two keyframes' edge is between their copies in B's map
        first, second = origins[("create1", own_a[0])], origins[("create1", own_a[1])]
        assert any({x, y} == {first, second} for x, y, _ in sb.edges())


def test_a_robot_killed_mid_run_catches_up_without_duplicates_and_its_mate_goes_on(
        tmp_path: Path, team_name: str, peers: list[Peer]) -> None:
    pa, pb = free_port(), free_port()
    a = Peer(tmp_path, "create1", team_name, pa, [pb], "0,2,4,6")
    b = Peer(tmp_path, "p3at1", team_name, pb, [pa], "5,6,7,8,9,10,11,12", kind="p3at", period=0.4)
    peers += [a, b]
    a.wait("holding two of p3at1's keyframes", _holds("p3at1", 2))
    b.wait("seeing create1 on the team", lambda s: "create1" in s["members"])
    a.kill()  # SIGKILL: no clean close, the liveliness token vanishes with the session
    at_kill = b.last["i"]
    # the mate's loop goes on: it keeps iterating, inserting its keyframes, and sees create1 leave
    left = b.wait("seeing create1 leave", lambda s: "create1" not in s["members"])
    b.wait("iterating on", lambda s: s["i"] >= max(at_kill, left["i"]) + 5)
    a2 = Peer(tmp_path, "create1", team_name, pa, [pb], "0,2,4,6")  # restarted on its map file
    peers.append(a2)
    b_done = b.wait("inserting all its keyframes", lambda s: s["own"] == 8)
    a2.wait("caught up with all of p3at1's keyframes", _holds("p3at1", 8))
    b.wait("holding create1's four keyframes", _holds("create1", 4))
    assert b_done["counts"]["published"] == 8
    a2.finish()
    b.finish()
    with MapStore.open(a2.map, readonly=True) as sa:
        recs = sa.vertex_records()
        assert len(recs) == 12  # 4 own + 8 received, each once
        received = sa.origins()
        own = [r for r in recs if r.id not in received.values()]
        assert [r.source for r in own] == ["create1@0", "create1@2", "create1@4", "create1@6"]
    with MapStore.open(b.map, readonly=True) as sb:
        b_recs = sb.vertex_records()
        b_own = [r.id for r in b_recs if r.id not in sb.origins().values()]
        assert sorted(received) == [("p3at1", i) for i in b_own]  # each of p3at1's 8 once
        assert sorted(sb.origins()) == [("create1", r.id) for r in own] and len(b_recs) == 12


def test_malformed_and_oversized_messages_are_counted_and_dropped(tmp_path: Path, team_name: str,
                                                                  peers: list[Peer]) -> None:
    pa, pb = free_port(), free_port()
    a = Peer(tmp_path, "create1", team_name, pa, [], "0,2")
    peers.append(a)
    a.wait("inserting its keyframes", lambda s: s["own"] == 2)
    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("listen/endpoints", json.dumps([f"tcp/127.0.0.1:{pb}"]))
    conf.insert_json5("connect/endpoints", json.dumps([f"tcp/127.0.0.1:{pa}"]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    with zenoh.open(conf) as hostile:  # a second process: this test's own session
        tok = hostile.liveliness().declare_token(f"onboard/{team_name}/mallory/alive")
        a.wait("seeing mallory", lambda s: "mallory" in s["members"])
        key = f"onboard/{team_name}/mallory/vertex"
        publisher = hostile.declare_publisher(f"{key}/1")
        deadline = time.monotonic() + WAIT_S
        while not publisher.matching_status:  # create1's subscriber is known here: puts will reach it
            assert time.monotonic() < deadline, "create1's subscriber never reached this session"
            time.sleep(0.02)
        publisher.undeclare()
        before = a.last
        hostile.put(f"{key}/1", b"OBKF\x01garbage")  # truncated
        hostile.put(f"{key}/2", b"\x00" * 1000)  # not a keyframe
        hostile.put(f"{key}/3", b"OBKF" + b"\xff" * (300 * 1024))  # beyond max_message_kb (256)
        after = a.wait("counting the three", lambda s: s["counts"]["malformed"] >= 2 and s["counts"]["oversized"] >= 1)
        tok.undeclare()
    assert after["counts"]["malformed"] == 2 and after["counts"]["oversized"] == 1
    assert after["vertices"] == before["vertices"] == 2 and after["origins"] == []
    a.finish()
    with MapStore.open(a.map, readonly=True) as sa:
        assert sa.counts()["vertices"] == 2 and sa.origins() == {}
