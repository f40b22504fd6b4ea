"""Merging maps of one place built by two robots with different cameras (paper's future work)."""

from __future__ import annotations

from pathlib import Path

import numpy as np
import pytest

from onboard.bench.featureworld import CorridorWorld
from onboard.config import config_from_dict
from onboard.errors import MapFileError
from onboard.vision.mapping import Mapper
from onboard.vision.mapstore import MapStore, VertexPose
from onboard.vision.merge import merge_maps
from onboard.vision.planning import plan
from tests.unit.map.conftest import CAM, CAM_OTHER


def _map(path: Path, world: CorridorWorld, robot: str, cam_cfg: dict, zs: list[float], seed: int) -> None:
    cfg = config_from_dict({"robot": {"name": robot}, "camera": cam_cfg})
    rng = np.random.default_rng(seed)
    with Mapper.open(path, cfg, synchronous="OFF") as m:
        for z in zs:
            assert m.insert(world.view(z, m.camera, rng).features, f"{robot}@{z:g}",
                            pose=VertexPose(f"{robot} run", z, 0.0, 0.0)).inserted


def test_two_robots_maps_of_one_corridor_are_joined(world: CorridorWorld, tmp_path: Path) -> None:
    a, b, c = tmp_path / "a.map", tmp_path / "b.map", tmp_path / "c.map"
    _map(a, world, "create", {"fx": CAM.fx, "fy": CAM.fy, "cx": CAM.cx, "cy": CAM.cy}, [0.0, 2.0, 4.0, 6.0], 1)
    other = {"fx": CAM_OTHER.fx, "fy": CAM_OTHER.fy, "cx": CAM_OTHER.cx, "cy": CAM_OTHER.cy,
             "mount": {"tilt_deg": 12.0, "height_m": 0.5}}
    _map(b, world, "p3at", other, [5.0, 7.0, 9.0, 11.0], 2)  # overlaps A around z = 5-7
    a_bytes, b_bytes = a.read_bytes(), b.read_bytes()
    res = merge_maps(a, b, c)
    assert a.read_bytes() == a_bytes and b.read_bytes() == b_bytes  # inputs untouched
    assert res.vertices == 8 and res.cross_edges >= 1
    assert sorted(res.vertex_map) == [0, 1, 2, 3] and sorted(res.vertex_map.values()) == [4, 5, 6, 7]
    with Mapper(MapStore.open(c, readonly=True), CAM) as m:
        robots = {m.vertex(v).robot for v in range(8)}
        assert robots == {"create", "p3at"}
        # each vertex keeps its robot's odometry pose, in that robot's own frame
        assert [m.vertex(res.vertex_map[k]).pose for k in range(4)] == [
            VertexPose("p3at run", z, 0.0, 0.0) for z in (5.0, 7.0, 9.0, 11.0)]
        assert m.vertex(0).pose == VertexPose("create run", 0.0, 0.0, 0.0)
        assert m.vertex(res.vertex_map[3]).camera.tilt_rad > 0.2 and m.vertex(0).camera.tilt_rad == 0.0
        # B's landmarks seen by A became appearances of A's features, not new entries
        with MapStore.open(a, readonly=True) as sa, MapStore.open(b, readonly=True) as sb:
            assert m.n_features < sa.counts()["features"] + sb.counts()["features"]
        route = plan(m.graph, 0, res.vertex_map[3])  # from A's first place to B's last
        assert route.path[0] == 0 and route.path[-1] == res.vertex_map[3]
        far = m.localize(world.view(10.6, CAM, np.random.default_rng(3)).features)  # only B saw this
        assert far.ok and m.vertex(far.vertex).robot == "p3at"


def test_merge_refuses_to_overwrite(tmp_path: Path, world: CorridorWorld) -> None:
    a = tmp_path / "a.map"
    _map(a, world, "r", {"fx": CAM.fx, "fy": CAM.fy, "cx": CAM.cx, "cy": CAM.cy}, [0.0], 1)
    with pytest.raises(MapFileError, match="already exists"):
        merge_maps(a, a, a)
    with pytest.raises(MapFileError, match="no such map file"):
        merge_maps(a, tmp_path / "missing.map", tmp_path / "out.map")
    assert not (tmp_path / "out.map").exists()  # nothing half-written is left behind
