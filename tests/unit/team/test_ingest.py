"""Received keyframes into the map (onboard.team.ingest) over a real loopback Zenoh session:
twice, late or out of order changes nothing; the sender's edges and origins are kept."""

from __future__ import annotations

import contextlib
import json
import time
import uuid
from collections.abc import Iterator
from pathlib import Path
from typing import Any

import numpy as np
import pytest

zenoh = pytest.importorskip("zenoh")

from onboard.bench.featureworld import CorridorWorld, descriptor_pool  # noqa: E402
from onboard.config import TeamConfig, config_from_dict  # noqa: E402
from onboard.sim.team import free_port  # noqa: E402
from onboard.team.archive import Archive  # noqa: E402
from onboard.team.ingest import TeamIngest  # noqa: E402
from onboard.team.link import TeamLink, vertex_key  # noqa: E402
from onboard.vision.mapping import Mapper  # noqa: E402
from onboard.vision.mapstore import MapStore  # noqa: E402
from tests.unit.map.conftest import CAM  # noqa: E402


@pytest.fixture
def world() -> CorridorWorld:
    return CorridorWorld(seed=3, pool=descriptor_pool("procedural")[0])


def _map_a(path: Path, world: CorridorWorld) -> None:
    cfg = config_from_dict({"robot": {"name": "create"}, "camera": {"fx": CAM.fx, "fy": CAM.fy, "cx": CAM.cx,
                                                                     "cy": CAM.cy}})
    rng = np.random.default_rng(1)
    with Mapper.open(path, cfg, synchronous="OFF") as m:
        for z in (0.0, 1.0, 2.0, 3.0):
            assert m.insert(world.view(z, m.camera, rng).features, f"a@{z:g}").inserted


def _sender_config(port: int) -> object:
    """A plain Zenoh session that connects to the robot's loopback port only (no listener, no scouting)."""
    conf = zenoh.Config()
    conf.insert_json5("mode", '"peer"')
    conf.insert_json5("listen/endpoints", "[]")
    conf.insert_json5("connect/endpoints", json.dumps([f"tcp/127.0.0.1:{port}"]))
    conf.insert_json5("scouting/multicast/enabled", "false")
    return conf


def _wait_subscribed(sender: object, team: str) -> None:
    """Until the sender's session knows the robot's subscriber (a put before that goes nowhere)."""
    publisher = sender.declare_publisher(vertex_key(team, "create1", 0))  # type: ignore[attr-defined]
    deadline = time.monotonic() + 20.0
    while not publisher.matching_status:
        assert time.monotonic() < deadline, "the robot's subscriber never reached the sender"
        time.sleep(0.02)
    publisher.undeclare()


@contextlib.contextmanager
def _receiver(path: Path, team: str, per_job: int, camera: dict[str, float] | None = None,
              **team_keys: object) -> Iterator[tuple[Mapper, TeamLink, TeamIngest, Any]]:
    """Robot p3at1's map at ``path`` on the team, its ingest, and a sender session connected to it
    (the robot's subscriber already known to the sender)."""
    port = free_port()
    cfg = config_from_dict({"robot": {"name": "p3at"}, **({"camera": camera} if camera else {}), "team": {
        "enabled": True, "name": team, "robot": "p3at1", "listen": f"tcp/127.0.0.1:{port}", "catchup_s": 3600,
        **team_keys}})
    with Mapper.open(path, cfg, synchronous="OFF") as mapper:
        link = TeamLink(cfg.team, "p3at1", path, mapper.store.meta)
        try:
            with zenoh.open(_sender_config(port)) as sender:
                _wait_subscribed(sender, team)
                yield mapper, link, TeamIngest(mapper, link, per_job), sender
        finally:
            link.close()


def _drain_until(ingest: TeamIngest, done: int, what: str) -> None:
    deadline = time.monotonic() + 30.0
    while time.monotonic() < deadline:
        ingest.drain(10)
        s = ingest.link.snapshot()
        if s.inserted + s.duplicates + s.malformed >= done:
            return
        time.sleep(0.02)
    raise AssertionError(f"not {what}: {ingest.link.snapshot().counts()}")


def test_keyframes_twice_late_and_out_of_order_change_nothing(tmp_path: Path, world: CorridorWorld) -> None:
    a_path, b_path = tmp_path / "a.map", tmp_path / "b.map"
    _map_a(a_path, world)
    with MapStore.open(a_path) as store:
        archive = Archive(a_path, store.meta, "create1")
        origins = archive.origins()
        messages = {v: archive.keyframe(v, origins) for v in range(4)}
        a_edges = {(x, y) for x, y, _ in store.edges()}
        archive.close()
    team = f"ingest{uuid.uuid4().hex[:8]}"
    block = zenoh.CongestionControl.BLOCK
    with _receiver(b_path, team, 2, {"fx": 250.0, "fy": 252.0, "cx": 165.0, "cy": 118.0}) as (mapper, link, ingest,
                                                                                             sender):
        order = [2, 0, 2, 3, 1, 0]  # out of order, twice, late
        for v in order:
            sender.put(vertex_key(team, "create1", v), messages[v], congestion_control=block)
        _drain_until(ingest, len(order), "all six handled")
        counts = mapper.store.counts()
        for v in order:  # everything once more: nothing changes
            sender.put(vertex_key(team, "create1", v), messages[v], congestion_control=block)
        _drain_until(ingest, 2 * len(order), "the repeats handled")
        s = link.snapshot()
        assert (s.inserted, s.duplicates, s.malformed) == (4, 8, 0)
        assert mapper.store.counts() == counts and mapper.n_vertices == 4
        local = mapper.store.origins()
        assert sorted(local) == [("create1", v) for v in range(4)]
        b_edges = {(min(local[("create1", x)], local[("create1", y)]), max(local[("create1", x)],
                    local[("create1", y)])) for x, y in a_edges}
        assert b_edges <= {(x, y) for x, y, _ in mapper.store.edges()}  # A's edges, whatever the order
        assert [mapper.vertex(local[("create1", v)]).source for v in range(4)] == ["a@0", "a@1", "a@2", "a@3"]


def test_a_team_config_listens_on_loopback_only_by_default() -> None:
    team = config_from_dict({"team": {"enabled": True}}).team
    assert team.endpoints("listen") == ["tcp/127.0.0.1:7447"] and team.connect == ""
    assert team.multicast_scouting is False and TeamConfig().enabled is False


def test_a_flood_is_dropped_beyond_the_queue_counted_and_inserted_a_few_a_job(tmp_path: Path,
                                                                             world: CorridorWorld) -> None:
    a_path, b_path = tmp_path / "a.map", tmp_path / "b.map"
    _map_a(a_path, world)
    with MapStore.open(a_path) as store:
        archive = Archive(a_path, store.meta, "create1")
        origins = archive.origins()
        messages = [archive.keyframe(v, origins) for v in range(4)]
        archive.close()
    team = f"flood{uuid.uuid4().hex[:8]}"
    with _receiver(b_path, team, 1, queue=2) as (mapper, link, ingest, sender):
        for v, data in enumerate(messages):
            sender.put(vertex_key(team, "create1", v), data, congestion_control=zenoh.CongestionControl.BLOCK)
        deadline = time.monotonic() + 20.0
        while link.snapshot().received < 4:
            assert time.monotonic() < deadline, f"not all received: {link.snapshot().counts()}"
            time.sleep(0.02)
        s = link.snapshot()
        assert (s.received, s.queue_full) == (4, 2) and link.waiting == 2  # two wait, two were dropped
        assert [ingest.drain(ingest.per_job), mapper.n_vertices] == [1, 1]  # one a job
        assert [ingest.drain(ingest.per_job), mapper.n_vertices] == [1, 2]
        assert ingest.drain(ingest.per_job) == 0 and sorted(mapper.store.origins()) == [("create1", 0),
                                                                                     ("create1", 1)]


def test_a_keyframe_under_another_origins_key_is_dropped_as_malformed(tmp_path: Path, world: CorridorWorld) -> None:
    """The key names the origin (catch-up and held ids go by it): a message whose contents name
    another robot or vertex id is counted malformed and changes nothing; the right key inserts."""
    a_path, b_path = tmp_path / "a.map", tmp_path / "b.map"
    _map_a(a_path, world)
    with MapStore.open(a_path) as store:
        archive = Archive(a_path, store.meta, "create1")
        message = archive.keyframe(2, archive.origins())
        archive.close()
    team = f"key{uuid.uuid4().hex[:8]}"
    block = zenoh.CongestionControl.BLOCK
    with _receiver(b_path, team, 4) as (mapper, link, ingest, sender):
        sender.put(vertex_key(team, "mallory", 2), message, congestion_control=block)  # another robot
        sender.put(vertex_key(team, "create1", 3), message, congestion_control=block)  # another id
        _drain_until(ingest, 2, "both handled")
        assert link.snapshot().malformed == 2 and mapper.n_vertices == 0 and mapper.store.origins() == {}
        sender.put(vertex_key(team, "create1", 2), message, congestion_control=block)
        _drain_until(ingest, 3, "the right key handled")
        s = link.snapshot()
        assert (s.inserted, s.malformed) == (1, 2) and mapper.store.origins() == {("create1", 2): 0}
