"""The preview picture: a top-down map beside the rendered views."""

from __future__ import annotations

from pathlib import Path

import cv2
import pytest

from onboard.errors import InputFileError
from onboard.sim.preview import MapCanvas, default_views, write_preview
from onboard.sim.world import default_world


def test_preview_png_holds_the_map_and_the_views(tmp_path: Path) -> None:
    world = default_world()
    out = write_preview(tmp_path / "world.png", world)
    image = cv2.imread(str(out))
    canvas = MapCanvas(world)
    assert image is not None
    assert image.shape[0] >= max(canvas.image.shape[0], 2 * 240)
    assert image.shape[1] >= canvas.image.shape[1] + 2 * 320
    assert len(default_views(world)) == 4


def test_map_pixels_put_plus_y_up() -> None:
    canvas = MapCanvas(default_world(), px_per_m=10.0, margin_m=0.0)
    assert canvas.px(0.0, 0.0) == (0, 80)
    assert canvas.px(12.0, 8.0) == (120, 0)


@pytest.mark.parametrize("name", ["missing/world.png", "world.notanimage"])
def test_an_unwritable_preview_is_a_clear_error(tmp_path: Path, name: str) -> None:
    with pytest.raises(InputFileError, match="cannot write the preview"):
        write_preview(tmp_path / name, default_world(), views=[])
