"""The appearance map on real frames (TUM fr3 long_office, CC BY 4.0, Sturm et al., IROS 2012).

A robot with a 320x240 camera maps the even frames through localize-or-insert; the odd frames,
taken with the full 640x480 camera (other intrinsics), are localized in that map. A localization
is correct when the ground-truth pose of the returned vertex's frame is within 20 deg and 0.5 m
of the query's (frames of this sequence that close share most of their view). Frames of other
scenes (slambook, OpenCV samples) must not localize.

Measured (2026-12): 6 vertices / ~2.5k features from 8 frames; 8 of 8 odd frames localized, all
correct (precision 1.0, recall 1.0), 0 of 7 unrelated images accepted.
"""

from __future__ import annotations

from pathlib import Path

import cv2
import numpy as np
import pytest

from onboard.vision.camera import CameraModel
from onboard.vision.features import read_image
from onboard.vision.mapping import Mapper
from onboard.vision.mapstore import MapStore
from tests.tum import TUM_CAMERA, TUM_DIR, relative_pose, tum_frames

SMALL = CameraModel(TUM_CAMERA.fx / 2, TUM_CAMERA.fy / 2, TUM_CAMERA.cx / 2, TUM_CAMERA.cy / 2, 320, 240)
OTHER_SCENES = TUM_DIR.parent


def _close(T: np.ndarray) -> bool:
    angle = np.degrees(np.arccos(np.clip((np.trace(T[:3, :3]) - 1) / 2, -1, 1)))
    return bool(angle < 20.0 and np.linalg.norm(T[:3, 3]) < 0.5)


def test_map_even_frames_localize_odd_frames_with_another_camera(tmp_path: Path) -> None:
    frames = tum_frames()
    with Mapper(MapStore.create(tmp_path / "tum.map", robot="tum", camera=SMALL, settings={}), SMALL,
                robot="tum") as m:
        by_name = {}
        for f in frames[::2]:
            small = cv2.resize(read_image(f.path), (320, 240), interpolation=cv2.INTER_AREA)
            m.process(small, f.path.name)
            by_name[f.path.name] = f
        assert 4 <= m.n_vertices <= 8 and m.n_edges >= m.n_vertices - 2
        queries = frames[1::2]
        localized = correct = 0
        for f in queries:
            res = m.localize(read_image(f.path), camera=TUM_CAMERA)  # 640x480: other intrinsics
            if res.ok and res.vertex is not None:
                localized += 1
                correct += _close(relative_pose(f, by_name[m.vertex(res.vertex).source]))
        precision, recall = correct / max(1, localized), correct / len(queries)
        assert precision == 1.0 and recall >= 7 / 8, (precision, recall)
        others = sorted((OTHER_SCENES / "slambook_joinmap_rgbd5" / "color").glob("*.png"))
        others += [OTHER_SCENES / "opencv_samples_subset" / n for n in ("graf1.png", "box_in_scene.png")]
        if not all(p.is_file() for p in others):
            pytest.skip("other scenes of ../shared/data are missing")
        false = [p.name for p in others if m.localize(read_image(p), camera=TUM_CAMERA).ok]
        assert not false
