"""Shared pieces for the map tests: a synthetic corridor of SIFT-like landmarks and mappers over it."""

from __future__ import annotations

import math
from collections.abc import Callable
from pathlib import Path
from typing import Any

import numpy as np
import pytest

from onboard.bench.featureworld import CorridorWorld, descriptor_pool
from onboard.config import config_from_dict
from onboard.vision.camera import CameraModel
from onboard.vision.mapping import Mapper

CAM = CameraModel(300.0, 300.0, 160.0, 120.0)
#: another robot: other intrinsics, 12 deg tilt, higher mount
CAM_OTHER = CameraModel(250.0, 252.0, 165.0, 118.0, tilt_rad=math.radians(12.0), height_m=0.5)


@pytest.fixture(scope="session")
def pool() -> np.ndarray:
    return descriptor_pool("procedural")[0]


@pytest.fixture
def world(pool: np.ndarray) -> CorridorWorld:
    return CorridorWorld(seed=3, pool=pool)


MapperFactory = Callable[..., Mapper]


@pytest.fixture
def make_mapper(tmp_path: Path) -> MapperFactory:
    """Mapper over a new map file; keyword args are config sections (vision=..., map=...)."""
    made: list[Mapper] = []

    def make(name: str = "m.map", **sections: Any) -> Mapper:
        data = {"robot": {"name": "r1"}, "camera": {"fx": CAM.fx, "fy": CAM.fy, "cx": CAM.cx, "cy": CAM.cy},
                **sections}
        m = Mapper.open(tmp_path / name, config_from_dict(data), synchronous="OFF")
        made.append(m)
        return m

    yield make  # type: ignore[misc]
    for m in made:
        m.close()


def build_corridor(mapper: Mapper, world: CorridorWorld, zs: list[float], seed: int = 0) -> list[int]:
    """Insert a keyframe at each z (forced, no policy); returns the vertex ids."""
    rng = np.random.default_rng(seed)
    out = []
    for z in zs:
        res = mapper.insert(world.view(z, CAM, rng).features, f"z={z:g}")
        assert res.inserted and res.vertex is not None
        out.append(res.vertex)
    return out
