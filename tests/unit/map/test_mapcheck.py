"""Map records are untrusted: the per-record checks, the bounded thumbnail header read, and the
search index cache refused (and rebuilt) when its length fields lie (issue 17)."""

from __future__ import annotations

import math
import sqlite3
import struct
from pathlib import Path

import cv2
import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from onboard.bench.featureworld import CorridorWorld
from onboard.config import config_from_dict
from onboard.errors import MapDamagedError, MapFileError
from onboard.vision.features import Features
from onboard.vision.index import HnswIndex, faiss_available, hnsw_cache_problem
from onboard.vision.mapcheck import LIMITS, camera_record, thumbnail_problem, thumbnail_size
from onboard.vision.mapping import Mapper
from onboard.vision.mapstore import MapStore, camera_to_dict
from tests.unit.map.conftest import CAM, MapperFactory, build_corridor


@pytest.mark.parametrize(("change", "needle"), [
    ({"fx": "x"}, "fx = 'x', expected a positive number"),
    ({"fx": -3.0}, "fx = -3.0"),
    ({"cy": float("nan")}, "cy = nan"),
    ({"width": 2.5}, "width = 2.5, expected an integer"),
    ({"height": True}, "height = True"),
    ({"width": 10**9}, "width = 1000000000"),
    ({"distortion": [1, 2]}, "distortion = [1, 2]"),
    ({"distortion": "none"}, "distortion = 'none'"),
    ({"tilt_rad": 2.0}, "tilt_rad = 2.0"),
])
def test_camera_record_names_the_bad_field(change: dict, needle: str) -> None:  # type: ignore[type-arg]
    with pytest.raises(MapDamagedError, match="^here: " + needle.replace("[", r"\[").replace("]", r"\]")):
        camera_record({**camera_to_dict(CAM), **change}, "here")


def test_camera_record_needs_an_object_with_every_key() -> None:
    assert camera_record(camera_to_dict(CAM), "here") == CAM
    with pytest.raises(MapDamagedError, match="expected a JSON object of camera parameters, got array"):
        camera_record([1, 2], "here")
    with pytest.raises(MapDamagedError, match="missing camera parameter 'fy'"):
        camera_record({"fx": 1.0}, "here")


@pytest.mark.parametrize("ext", [".png", ".jpg"])
@pytest.mark.parametrize(("w", "h"), [(96, 72), (1, 1), (640, 17)])
def test_thumbnail_size_reads_the_header_of_real_images(ext: str, w: int, h: int) -> None:
    ok, buf = cv2.imencode(ext, np.full((h, w, 3), 128, np.uint8))
    assert ok
    assert thumbnail_size(bytes(buf)) == (w, h)
    assert thumbnail_problem(bytes(buf)) is None


def test_a_jpeg_header_claiming_16384_px_is_refused_before_decoding() -> None:
    _, buf = cv2.imencode(".jpg", np.full((72, 96, 3), 100, np.uint8))
    data = bytearray(bytes(buf))
    sof = data.index(b"\xff\xc0")
    struct.pack_into(">HH", data, sof + 5, 16384, 16384)
    assert len(data) < 2000 and thumbnail_size(bytes(data)) == (16384, 16384)
    assert "16384x16384 px, beyond the limit" in str(thumbnail_problem(bytes(data)))
    assert thumbnail_problem(b"\xff\xd8\xff") == "not a PNG or JPEG image"
    assert "bytes, more than the limit" in str(thumbnail_problem(bytes(LIMITS.thumbnail_bytes + 1)))


@given(st.binary(max_size=600))
@settings(max_examples=300, deadline=None, derandomize=True)
def test_thumbnail_header_parsing_never_raises_on_any_bytes(data: bytes) -> None:
    for blob in (data, b"\xff\xd8" + data, b"\x89PNG\r\n\x1a\n" + data):
        size = thumbnail_size(blob)
        assert size is None or (len(size) == 2 and min(size) >= 0)


def test_a_keyframe_with_a_non_finite_coordinate_is_refused_and_nothing_is_written(
        make_mapper: MapperFactory, world: CorridorWorld) -> None:
    m = make_mapper()
    build_corridor(m, world, [0.0, 2.0])
    feats = world.view(4.0, CAM, np.random.default_rng(5)).features
    feats.scale[3] = math.inf
    with pytest.raises(MapDamagedError, match=r"keyframe 2 for .*m\.map: scale of appearance \d+ is not a finite"):
        m.insert(feats, "z=4")
    assert m.n_vertices == 2 and m.store.counts()["vertices"] == 2


def _hnsw_map(make_mapper: MapperFactory, world: CorridorWorld) -> tuple[Path, int]:
    m = make_mapper("h.map", map={"ann_threshold": 200})
    build_corridor(m, world, [0.0, 2.0, 4.0])
    assert m.db.index.kind == "hnsw"
    n = m.n_features
    m.close()
    return m.store.path, n


def _set_vector_length(data: bytes, field: int, value: int) -> bytes:
    out = bytearray(data)
    at = 37
    for item in (8, 4, 4, 8)[:field]:
        (n,) = struct.unpack_from("<Q", out, at)
        at += 8 + n * item
    struct.pack_into("<Q", out, at, value)
    return bytes(out)


@pytest.mark.skipif(not faiss_available(), reason="faiss (the ann extra) is not installed")
def test_hnsw_cache_layout_check_accepts_faiss_output_and_refuses_lying_lengths() -> None:
    h = HnswIndex()
    h.add(np.random.default_rng(0).integers(0, 256, (700, 128)).astype(np.uint8))
    data = h.serialize()
    assert hnsw_cache_problem(data, 700) is None
    assert "700 features; expected 128-d, 699" in str(hnsw_cache_problem(data, 699))
    assert "longer than the cache" in str(hnsw_cache_problem(_set_vector_length(data, 0, 1 << 36), 700))
    assert "longer than the cache" in str(hnsw_cache_problem(_set_vector_length(data, 2, 1 << 28), 700))
    assert "longer than the cache" in str(hnsw_cache_problem(data[:-5], 700))
    assert "runs past the end" in str(hnsw_cache_problem(data[:30], 700))
    assert "bytes follow the index" in str(hnsw_cache_problem(data + b"\0", 700))


@pytest.mark.skipif(not faiss_available(), reason="faiss (the ann extra) is not installed")
@pytest.mark.parametrize("field, length", [(0, 1 << 36), (2, 1 << 28)])
def test_a_lying_index_cache_is_rebuilt_with_a_warning(make_mapper: MapperFactory, world: CorridorWorld,
                                                       caplog: pytest.LogCaptureFixture, field: int,
                                                       length: int) -> None:
    path, n = _hnsw_map(make_mapper, world)
    with MapStore.open(path) as store:
        (data,) = store.conn.execute("SELECT data FROM index_cache").fetchone()
        store.conn.execute("UPDATE index_cache SET data = ?", (_set_vector_length(data, field, length),))
    cfg = config_from_dict({"map": {"ann_threshold": 200}})
    with caplog.at_level("WARNING"), Mapper(MapStore.open(path, readonly=True), CAM, map_cfg=cfg.map) as again:
        assert "search index cache unusable" in caplog.text and "rebuilding" in caplog.text
        assert again.db.index.kind == "hnsw" and len(again.db.index) == n


@pytest.mark.skipif(not faiss_available(), reason="faiss (the ann extra) is not installed")
def test_an_index_cache_beyond_its_size_bound_is_not_read(make_mapper: MapperFactory, world: CorridorWorld,
                                                          caplog: pytest.LogCaptureFixture) -> None:
    path, n = _hnsw_map(make_mapper, world)
    with MapStore.open(path) as store:
        store.conn.execute("UPDATE index_cache SET data = zeroblob(?)", (2_000_000 + 4096 * n,))
    with caplog.at_level("WARNING"), MapStore.open(path, readonly=True) as store:
        assert store.index_cache("hnsw M=12 efConstruction=100") is None
        assert "is beyond the bound" in caplog.text


_COLUMNS = {"vertices": ["source", "robot", "camera", "created", "app_start", "app_count", "thumbnail",
                         "odom_frame", "odom_x", "odom_y", "odom_theta"],
            "features": ["descriptor"],
            "appearances": ["feature", "vertex", "px", "py", "x0", "y0", "scale", "orientation"],
            "edges": ["a", "b", "inliers"], "meta": ["value"]}
_VALUES = st.one_of(st.none(), st.integers(-2**63, 2**63 - 1), st.floats(allow_nan=False),
                    st.text(max_size=40), st.binary(max_size=300),
                    st.sampled_from(["{}", "[1,2]", '{"fx": "x"}', "null", "1e999", "{"]))


@pytest.fixture(scope="module")
def good_map(tmp_path_factory: pytest.TempPathFactory, pool: np.ndarray) -> tuple[Path, Features]:
    """A small good map (3 vertices, thumbnails) and a query frame near its middle."""
    world = CorridorWorld(seed=3, pool=pool)
    path = tmp_path_factory.mktemp("good") / "good.map"
    cfg = config_from_dict({"robot": {"name": "r1"}, "camera": {"fx": CAM.fx, "fy": CAM.fy, "cx": CAM.cx,
                                                                 "cy": CAM.cy}})
    with Mapper.open(path, cfg) as m:
        build_corridor(m, world, [0.0, 2.0, 4.0])
        _, buf = cv2.imencode(".jpg", np.full((72, 96, 3), 100, np.uint8))
        m.store.conn.execute("UPDATE vertices SET thumbnail = ?", (bytes(buf),))
    return path, world.view(2.5, CAM, np.random.default_rng(9)).features


@given(table=st.sampled_from(sorted(_COLUMNS)), data=st.data())
@settings(max_examples=60, deadline=None, derandomize=True, suppress_health_check=[HealthCheck.function_scoped_fixture])
def test_any_single_changed_value_opens_or_is_refused_as_a_map_file_error(
        good_map: tuple[Path, Features], tmp_path: Path, table: str, data: st.DataObject) -> None:
    """Property: set one cell of a good map to anything (its schema's constraints removed first,
    as a hostile writer would); opening and using it either works or raises MapFileError (exit 2
    in the CLI), never another exception."""
    column = data.draw(st.sampled_from(_COLUMNS[table]), label="column")
    value = data.draw(_VALUES, label="value")
    copy = tmp_path / "p.map"
    copy.write_bytes(good_map[0].read_bytes())
    conn = sqlite3.connect(copy, isolation_level=None)
    conn.execute("PRAGMA writable_schema = ON")
    conn.execute("UPDATE sqlite_master SET sql = replace(replace(sql, ' NOT NULL', ''), "
                 "' CHECK (length(descriptor) = 128)', '') WHERE type = 'table'")
    conn.execute("PRAGMA writable_schema = OFF")
    conn.close()
    conn = sqlite3.connect(copy, isolation_level=None)
    key = "a" if table == "edges" else "rowid"
    try:
        conn.execute(f"UPDATE {table} SET {column} = ? WHERE {key} = (SELECT min({key}) FROM {table})", (value,))
    except sqlite3.IntegrityError:  # a primary key clash: SQLite itself refuses that file
        return
    finally:
        conn.close()
    try:
        with Mapper(MapStore.open(copy, readonly=True), CAM) as m:
            for v in range(m.n_vertices):
                m.features_of(v)
                m.store.thumbnail(v)
            m.localize(good_map[1])
    except MapFileError:
        pass
