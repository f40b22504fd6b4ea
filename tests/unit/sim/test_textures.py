"""Procedural textures and their atlas: deterministic by seed, unique per face, marks exact."""

from __future__ import annotations

import dataclasses

import cv2
import numpy as np
import pytest

from onboard.sim.textures import (
    MIP_LEVELS,
    WALL_TEXELS_PER_M,
    build_atlas,
    paint_mark,
    world_atlas,
)
from onboard.sim.world import Mark, World, box


def small_world(seed: int = 0) -> World:
    """A 3 x 2 m room with a pillar: eight visible faces, a fast atlas."""
    t = 0.1
    walls = (box(-t, -t, 3 + t, 0), box(-t, 2, 3 + t, 2 + t), box(-t, 0, 0, 2), box(3, 0, 3 + t, 2),
             box(1.4, 0.9, 1.6, 1.1))
    return World(walls=walls, bounds=(0.0, 0.0, 3.0, 2.0), wall_height=1.0, seed=seed, name="small")


def test_atlas_is_deterministic_by_seed_and_differs_between_seeds() -> None:
    a, b = build_atlas(small_world(0)), build_atlas(small_world(0))
    assert np.array_equal(a.image, b.image)
    c = build_atlas(small_world(1))
    f = small_world().faces[0]
    assert np.mean(a.face_image(0, 1.0, f.length) != c.face_image(0, 1.0, f.length)) > 0.9


def test_every_face_has_its_own_texture_at_the_wall_density() -> None:
    world = small_world()
    atlas = build_atlas(world)
    assert len(world.faces) == 8
    textures = []
    for i, f in enumerate(world.faces):
        tex = atlas.face_image(i, world.wall_height, f.length)
        assert tex.shape == (round(world.wall_height * WALL_TEXELS_PER_M), int(np.ceil(f.length * WALL_TEXELS_PER_M)))
        assert tex.std() > 10  # rich, not a flat colour
        textures.append(cv2.resize(tex, (40, 40), interpolation=cv2.INTER_AREA).astype(np.float64).ravel())
    corr = np.corrcoef(np.array(textures))
    assert np.abs(corr[~np.eye(len(textures), dtype=bool)]).max() < 0.6


def test_mip_levels_are_box_filtered_halvings() -> None:
    atlas = build_atlas(small_world())
    for k in range(1, MIP_LEVELS + 1):
        finer, coarser = atlas.level_image(k - 1), atlas.level_image(k)
        expected = cv2.resize(finer, (coarser.shape[1], coarser.shape[0]), interpolation=cv2.INTER_AREA)
        assert np.array_equal(coarser, expected)


def test_a_marked_world_repaints_only_its_marked_faces() -> None:
    world = small_world()
    marked = dataclasses.replace(world, marks=(Mark(2, 0.7, 0.5), Mark(5, 0.1, 0.5, size=0.1)))
    fast, full = world_atlas(marked), build_atlas(marked)
    assert np.array_equal(fast.image, full.image)
    plain = world_atlas(world)
    for i, f in enumerate(world.faces):
        same = np.array_equal(fast.face_image(i, 1.0, f.length), plain.face_image(i, 1.0, f.length))
        assert same is (i not in (2, 5))


@pytest.mark.parametrize(("s", "z"), [(0.5, 0.5), (0.5013, 0.4981), (0.4421, 0.5177)])
def test_a_mark_corner_sits_at_its_coordinate_to_a_fraction_of_a_texel(s: float, z: float) -> None:
    tex = np.full((256, 256), 128, np.uint8)
    paint_mark(tex, Mark(0, s, z, size=0.2), WALL_TEXELS_PER_M, wall_height=1.0)
    # texel j spans [j, j+1) / density, so the remap coordinate of s is s * density - 0.5
    expected = np.array([s * WALL_TEXELS_PER_M - 0.5, (1.0 - z) * WALL_TEXELS_PER_M - 0.5])
    start = (expected + np.array([1.2, -0.8])).astype(np.float32).reshape(1, 1, 2)
    found = cv2.cornerSubPix(tex, start, (5, 5), (-1, -1),
                             (cv2.TERM_CRITERIA_EPS | cv2.TERM_CRITERIA_COUNT, 100, 1e-4)).reshape(2)
    assert np.hypot(*(found - expected)) < 0.12
    assert tex[int(expected[1]) - 5, int(expected[0]) + 5] > 200  # up-right square white
    assert tex[int(expected[1]) - 5, int(expected[0]) - 5] < 50


def test_a_mark_off_its_face_is_an_error() -> None:
    with pytest.raises(ValueError, match="outside its face"):
        paint_mark(np.zeros((64, 64), np.uint8), Mark(0, 5.0, 0.5), WALL_TEXELS_PER_M, wall_height=1.0)
