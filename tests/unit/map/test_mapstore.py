"""The map file: reopen keeps everything; corrupt, truncated, foreign files are clear errors."""

from __future__ import annotations

import sqlite3
from pathlib import Path

import numpy as np
import pytest

from onboard.bench.featureworld import CorridorWorld
from onboard.config import config_from_dict
from onboard.errors import MapDamagedError, MapFileError
from onboard.vision.index import faiss_available
from onboard.vision.mapcheck import POSE_COLUMNS
from onboard.vision.mapping import Mapper
from onboard.vision.mapstore import SCHEMA_VERSION, MapStore, VertexPose
from tests.unit.map.conftest import CAM, CAM_OTHER, MapperFactory, build_corridor


def _built(make_mapper: MapperFactory, world: CorridorWorld, tmp_path: Path) -> Path:
    m = make_mapper("built.map")
    build_corridor(m, world, [0.0, 2.0, 4.0, 6.0])
    m.close()
    return tmp_path / "built.map"


def test_reopen_restores_db_graph_and_cameras(make_mapper: MapperFactory, world: CorridorWorld,
                                              tmp_path: Path) -> None:
    m = make_mapper("a.map")
    build_corridor(m, world, [0.0, 2.0, 4.0])
    rng = np.random.default_rng(0)
    m.insert(world.view(6.0, CAM_OTHER, rng).features, "other-robot", camera=CAM_OTHER, robot="r2")
    q = world.view(3.0, CAM, np.random.default_rng(1)).features
    before = m.localize(q)
    state = (m.n_vertices, m.n_features, m.db.n_appearances, sorted(m.graph.edges()))
    m.close()
    with Mapper(MapStore.open(tmp_path / "a.map"), CAM) as again:
        assert (again.n_vertices, again.n_features, again.db.n_appearances, sorted(again.graph.edges())) == state
        assert again.vertex(3).camera == CAM_OTHER and again.vertex(3).robot == "r2"
        assert again.vertex(0).robot == "r1" and again.vertex(0).source == "z=0"
        after = again.localize(q)
        assert (after.vertex, after.votes, after.inliers) == (before.vertex, before.votes, before.inliers)
        assert again.store.meta["schema_version"] == SCHEMA_VERSION and again.store.meta["robot"] == "r1"


def test_missing_empty_text_and_foreign_files(tmp_path: Path) -> None:
    with pytest.raises(MapFileError, match=r"nope\.map: no such map file"):
        MapStore.open(tmp_path / "nope.map")
    (tmp_path / "empty.map").write_bytes(b"")
    with pytest.raises(MapFileError, match=r"empty\.map: not an onboard map file"):
        MapStore.open(tmp_path / "empty.map")
    (tmp_path / "notes.map").write_text("these are not the maps you are looking for\n" * 10)
    with pytest.raises(MapFileError, match=r"notes\.map: not an onboard map file"):
        MapStore.open(tmp_path / "notes.map")
    conn = sqlite3.connect(tmp_path / "other.db")
    conn.execute("CREATE TABLE t (x)")
    conn.commit()
    conn.close()
    with pytest.raises(MapFileError, match=r"other\.db: not an onboard map file \(foreign SQLite"):
        MapStore.open(tmp_path / "other.db")


def test_other_schema_version(make_mapper: MapperFactory, world: CorridorWorld, tmp_path: Path) -> None:
    path = _built(make_mapper, world, tmp_path)
    conn = sqlite3.connect(path)
    conn.execute(f"PRAGMA user_version = {SCHEMA_VERSION + 1}")
    conn.close()
    with pytest.raises(MapFileError, match=f"schema version {SCHEMA_VERSION + 1}"):
        MapStore.open(path)


def test_truncated_file(make_mapper: MapperFactory, world: CorridorWorld, tmp_path: Path) -> None:
    path = _built(make_mapper, world, tmp_path)
    data = path.read_bytes()
    path.write_bytes(data[: len(data) // 2])
    with pytest.raises(MapFileError, match=r"built\.map: (corrupt|damaged)"), MapStore.open(path) as store:
        Mapper(store, CAM)


def test_corrupt_pages(make_mapper: MapperFactory, world: CorridorWorld, tmp_path: Path) -> None:
    path = _built(make_mapper, world, tmp_path)
    data = bytearray(path.read_bytes())
    page = 4096
    rng = np.random.default_rng(0)
    for p in range(2, len(data) // page, 3):  # scribble over every third page (not the header page)
        data[p * page + 100:p * page + 400] = rng.integers(0, 256, 300, dtype=np.uint8).tobytes()
    path.write_bytes(bytes(data))
    with pytest.raises(MapFileError, match=r"built\.map: corrupt"), MapStore.open(path) as store:
        Mapper(store, CAM)


def test_create_refuses_an_existing_file_and_mapper_open_extends(make_mapper: MapperFactory,
                                                                 world: CorridorWorld, tmp_path: Path) -> None:
    path = _built(make_mapper, world, tmp_path)
    with pytest.raises(MapFileError, match="already exists"):
        MapStore.create(path, robot="x", camera=CAM, settings={})
    cfg = config_from_dict({"camera": {"fx": 300.0, "fy": 300.0, "cx": 160.0, "cy": 120.0}})
    with Mapper.open(path, cfg) as m:
        assert m.n_vertices == 4
        m.insert(world.view(8.0, CAM, np.random.default_rng(2)).features, "z=8")
    with Mapper.open(path, cfg, readonly=True) as m:
        assert m.n_vertices == 5 and m.vertex(4).source == "z=8"


@pytest.mark.skipif(not faiss_available(), reason="faiss (the ann extra) is not installed")
def test_search_graph_is_cached_in_the_file_and_topped_up_after_a_crash(
        make_mapper: MapperFactory, world: CorridorWorld, tmp_path: Path,
        caplog: pytest.LogCaptureFixture) -> None:
    m = make_mapper("c.map", map={"ann_threshold": 500})
    build_corridor(m, world, [0.0, 2.0, 4.0])
    assert m.db.index.kind == "hnsw"
    q = world.view(3.0, CAM, np.random.default_rng(1)).features
    before = m.localize(q)
    m.close()  # writes the graph
    cfg = config_from_dict({"map": {"ann_threshold": 500}})
    with MapStore.open(tmp_path / "c.map") as store:
        assert store.index_cache_info() == ("hnsw M=12 efConstruction=100", m.n_features)
        again = Mapper(store, CAM, map_cfg=cfg.map)
        assert again.db.index.kind == "hnsw" and len(again.db.index) == m.n_features
        assert again.localize(q).vertex == before.vertex
        # a keyframe written, then the process dies before close(): the cache is one keyframe behind
        again.insert(world.view(6.0, CAM, np.random.default_rng(2)).features, "z=6")
        n = again.n_features
    with MapStore.open(tmp_path / "c.map") as store:
        assert store.index_cache_info()[1] < n  # type: ignore[index]
        topped = Mapper(store, CAM, map_cfg=cfg.map)
        assert len(topped.db.index) == n and topped.localize(q).vertex == before.vertex
        store.conn.execute("UPDATE index_cache SET data = zeroblob(1000)")  # a damaged cache
    with MapStore.open(tmp_path / "c.map") as store, caplog.at_level("WARNING"):
        rebuilt = Mapper(store, CAM, map_cfg=cfg.map)
        assert len(rebuilt.db.index) == n and "rebuilding" in caplog.text


def _posed(make_mapper: MapperFactory, world: CorridorWorld, name: str = "posed.map") -> Mapper:
    """A map of three keyframes: two with odometry poses in one frame, one (a goal photo) without."""
    m = make_mapper(name)
    rng = np.random.default_rng(0)
    for z, pose in ((0.0, VertexPose("r1 run A", 0.0, 0.0, 0.0)), (2.0, VertexPose("r1 run A", 2.0, 0.1, 0.05)),
                    (4.0, None)):
        assert m.insert(world.view(z, CAM, rng).features, f"z={z:g}", pose=pose).inserted
    return m


def test_a_keyframes_odometry_pose_is_kept_and_an_unknown_one_stays_unknown(
        make_mapper: MapperFactory, world: CorridorWorld, tmp_path: Path) -> None:
    _posed(make_mapper, world).close()
    with MapStore.open(tmp_path / "posed.map", readonly=True) as store:
        poses = [v.pose for v in store.vertex_records()]
    assert poses == [VertexPose("r1 run A", 0.0, 0.0, 0.0), VertexPose("r1 run A", 2.0, 0.1, 0.05), None]


def test_a_map_made_before_poses_opens_and_a_writable_open_lets_new_keyframes_keep_theirs(
        make_mapper: MapperFactory, world: CorridorWorld, tmp_path: Path) -> None:
    path = _built(make_mapper, world, tmp_path)
    with sqlite3.connect(path) as conn:  # the vertices table as it was before the pose columns
        for column in POSE_COLUMNS:
            conn.execute(f"ALTER TABLE vertices DROP COLUMN {column}")
    with MapStore.open(path, readonly=True) as store:
        assert not store.has_poses
        assert [v.pose for v in store.vertex_records()] == [None] * 4
    with Mapper(MapStore.open(path), CAM) as m:
        assert m.store.has_poses
        m.insert(world.view(8.0, CAM, np.random.default_rng(5)).features, "z=8",
                 pose=VertexPose("r1 run B", 8.0, 0.0, 0.0))
    with MapStore.open(path, readonly=True) as store:
        assert [v.pose for v in store.vertex_records()] == [None] * 4 + [VertexPose("r1 run B", 8.0, 0.0, 0.0)]


@pytest.mark.parametrize(("values", "needle"), [
    (("run", float("inf"), 0.0, 0.0), "odom_x = inf, expected a finite number"),
    (("run", 0.0, "north", 0.0), "odom_y = 'north', expected a finite number"),
    (("run", 0.0, 0.0, None), "odom_theta = None, expected a finite number"),
    ((None, 1.0, 2.0, 0.0), "odom_frame None must be text"),
    (("", 1.0, 2.0, 0.0), "odom_frame '' must be text"),
    ((b"run", 1.0, 2.0, 0.0), "odom_frame b'run' must be text"),
])
def test_a_pose_that_is_not_a_frame_and_three_finite_numbers_is_refused_naming_row_and_column(
        make_mapper: MapperFactory, world: CorridorWorld, tmp_path: Path, values: tuple[object, ...],
        needle: str) -> None:
    _posed(make_mapper, world).close()
    path = tmp_path / "posed.map"
    with sqlite3.connect(path) as conn:
        conn.execute(f"UPDATE vertices SET {' = ?, '.join(POSE_COLUMNS)} = ? WHERE id = 1", values)
    with pytest.raises(MapDamagedError, match=f"vertices row 1: {needle}"):
        MapStore.open(path, readonly=True)


def test_a_keyframe_with_a_non_finite_pose_is_not_written(make_mapper: MapperFactory, world: CorridorWorld) -> None:
    m = make_mapper()
    with pytest.raises(MapDamagedError, match="keyframe 0 .*: odom_theta = nan, expected a finite number"):
        m.insert(world.view(0.0, CAM, np.random.default_rng(0)).features, "z=0",
                 pose=VertexPose("r1 run", 0.0, 0.0, float("nan")))
    assert m.n_vertices == 0 and m.store.counts()["vertices"] == 0
