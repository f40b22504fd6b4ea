"""The map's origins table (issue 15): kept with its keyframe, checked on open, optional in old maps."""

from __future__ import annotations

import sqlite3
from pathlib import Path

import numpy as np
import pytest

from onboard.bench.featureworld import CorridorWorld, descriptor_pool
from onboard.config import config_from_dict
from onboard.errors import MapDamagedError
from onboard.vision.mapping import Mapper
from onboard.vision.mapstore import MapStore

CFG = config_from_dict({"robot": {"name": "p3at"}, "camera": {"fx": 300.0, "fy": 300.0, "cx": 160.0, "cy": 120.0}})


def _map(path: Path) -> None:
    world = CorridorWorld(seed=3, pool=descriptor_pool("procedural")[0])
    rng = np.random.default_rng(2)
    with Mapper.open(path, CFG, synchronous="OFF") as m:
        m.insert(world.view(0.0, m.camera, rng).features, "own")
        m.insert(world.view(1.0, m.camera, rng).features, "theirs", robot="create", origin=("create1", 41))


def test_a_received_keyframe_keeps_its_origin(tmp_path: Path) -> None:
    _map(tmp_path / "m.map")
    with MapStore.open(tmp_path / "m.map", readonly=True) as s:
        assert s.origins() == {("create1", 41): 1}
        assert [r.robot for r in s.vertex_records()] == ["p3at", "create"]


def test_an_origin_of_a_vertex_that_does_not_exist_is_refused_on_open(tmp_path: Path) -> None:
    _map(tmp_path / "m.map")
    conn = sqlite3.connect(tmp_path / "m.map")
    conn.execute("PRAGMA foreign_keys = OFF")
    conn.execute("UPDATE origins SET vertex = 99")
    conn.commit()
    conn.close()
    with pytest.raises(MapDamagedError, match=r"origins row \('create1', 41\).*got vertex 99"):
        MapStore.open(tmp_path / "m.map", readonly=True)


def test_a_map_from_before_the_team_opens_and_gains_the_table_when_written(tmp_path: Path) -> None:
    _map(tmp_path / "m.map")
    conn = sqlite3.connect(tmp_path / "m.map")
    conn.execute("DROP TABLE origins")
    conn.commit()
    conn.close()
    with MapStore.open(tmp_path / "m.map", readonly=True) as s:
        assert s.origins() == {} and s.counts()["vertices"] == 2
    with MapStore.open(tmp_path / "m.map") as s:  # a writable open adds the (empty) table
        assert s.origins() == {}
        assert s.conn.execute("SELECT count(*) FROM origins").fetchone()[0] == 0
