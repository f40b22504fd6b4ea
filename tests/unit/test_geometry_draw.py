"""``onboard geometry --draw``: the pair picture carries a legend and the numbers of the estimate."""

from __future__ import annotations

import json
from pathlib import Path

import cv2
import pytest

from onboard.cli import main
from onboard.cli.geometry_cmd import pair_picture
from onboard.sim.pose import camera_pose
from onboard.sim.render import render
from onboard.sim.robots import CONFIG_DIR, robot_config
from onboard.sim.world import default_world
from onboard.vision.camera import CameraModel
from onboard.vision.features import FeatureExtractor
from onboard.vision.geometry import RansacParams
from onboard.vision.pairs import pair_geometry

SIM_CREATE = CONFIG_DIR / "sim-create.yaml"


@pytest.fixture(scope="module")
def pair(tmp_path_factory: pytest.TempPathFactory) -> tuple[Path, Path]:
    """Two views of the bottom corridor 0.6 m apart, by the Create's camera."""
    cfg = robot_config("create")
    cam, world, folder = CameraModel.from_config(cfg.camera), default_world(0), tmp_path_factory.mktemp("pair")
    paths = []
    for name, x in (("a.png", 2.0), ("b.png", 2.6)):
        paths.append(folder / name)
        cv2.imwrite(str(paths[-1]), render(world, cam, camera_pose(x, 0.9, 0.1, cfg.camera.mount)))
    return paths[0], paths[1]


def test_draw_writes_the_pair_over_a_legend_and_the_numbers(pair: tuple[Path, Path], tmp_path: Path,
                                                            capsys: pytest.CaptureFixture[str]) -> None:
    out = tmp_path / "pair.png"
    assert main(["geometry", str(pair[0]), str(pair[1]), "--config", str(SIM_CREATE), "--json",
                 "--draw", str(out)]) == 0
    doc = json.loads(capsys.readouterr().out)
    image = cv2.imread(str(out))
    assert image is not None and image.shape[1] == 640 and image.shape[0] > 240 + 100  # the caption below
    cfg = robot_config("create")
    img_a, img_b = cv2.imread(str(pair[0]), cv2.IMREAD_GRAYSCALE), cv2.imread(str(pair[1]), cv2.IMREAD_GRAYSCALE)
    ex, cam = FeatureExtractor(cfg.vision.sift), CameraModel.from_config(cfg.camera)
    fa, fb = ex.extract(img_a), ex.extract(img_b)
    pg = pair_geometry(fa, fb, RansacParams.from_config(cfg.vision), cfg.vision.ratio, cam, cam)
    _, texts = pair_picture(img_a, img_b, fa, fb, pg, doc, ("a.png", "b.png"), cfg.vision.ransac_method)
    text = " ".join(texts)  # a caption line wider than the picture wraps at a space
    for needle in ("inlier match", "outlier match", "epipolar line", "epipole", "left A: a.png", "right B: b.png",
                   f"{doc['matches']} ratio-test matches, {doc['inliers']} inliers",
                   f"epipole in A ({doc['epipole_a'][0]:.1f}, {doc['epipole_a'][1]:.1f}) px",
                   f"in B ({doc['epipole_b'][0]:.1f}, {doc['epipole_b'][1]:.1f}) px",
                   "essential: E, 5-point", f"robust method {cfg.vision.ransac_method}"):
        assert needle in text, needle
