"""``map draw`` lays the map out where the mapping robot's odometry put each keyframe (issue 14):
one odometry frame by pose, in metres; vertices without a pose or in another frame by a spring
layout around them; a map without poses by the spring layout; the caption says which."""

from __future__ import annotations

import math
from itertools import combinations

import cv2
import numpy as np
import pytest

from onboard.cli.map_draw import draw_graph, layout
from onboard.vision.annotate import Labels
from onboard.vision.mapstore import VertexPose, VertexRecord
from tests.unit.map.conftest import CAM

#: an L-shaped drive: 4 m east, then 3 m north (a corner), one keyframe a metre
ROUTE = [(0.0, 0.0, 0.0), (1.0, 0.0, 0.0), (2.0, 0.0, 0.0), (3.0, 0.0, 0.0), (4.0, 0.0, math.pi / 2),
         (4.0, 1.0, math.pi / 2), (4.0, 2.0, math.pi / 2), (4.0, 3.0, math.pi / 2)]
CHAIN = [(k, k + 1, 50 + k) for k in range(len(ROUTE) - 1)]


def _vertex(k: int, pose: VertexPose | None) -> VertexRecord:
    return VertexRecord(k, f"frame {k}", "r1", CAM, 0.0, 0, 0, pose)


def _thumb(k: int) -> bytes:
    ok, buf = cv2.imencode(".jpg", np.full((72, 96, 3), 40 + 20 * k, np.uint8))
    assert ok
    return bytes(buf)


def test_one_runs_keyframes_are_drawn_where_its_odometry_put_them_to_one_scale() -> None:
    vertices = [_vertex(k, VertexPose("r1 run", x, y, t)) for k, (x, y, t) in enumerate(ROUTE)]
    drawing = draw_graph(vertices, CHAIN, {k: _thumb(k) for k in range(len(ROUTE))})
    scales = []
    for a, b in combinations(range(len(ROUTE)), 2):
        (xa, ya, _), (xb, yb, _) = ROUTE[a], ROUTE[b]
        (ua, va), (ub, vb) = drawing.at[a], drawing.at[b]
        scales.append(math.dist((ua, va), (ub, vb)) / math.dist((xa, ya), (xb, yb)))
        if xb != xa:
            assert np.sign(ub - ua) == np.sign(xb - xa)  # east is right
        if yb != ya:
            assert np.sign(vb - va) == -np.sign(yb - ya)  # north is up
    assert max(scales) / min(scales) < 1.01, scales  # one scale for x and y: the route's shape, not a spring's
    assert any("8 of 8 vertices where odometry put them (r1 run), in metres" in t for t in drawing.texts)
    assert any(t.endswith("m (odometry)") for t in drawing.texts)  # the metre scale
    assert not any("spring" in t for t in drawing.texts)


def test_the_frame_with_most_poses_is_drawn_by_pose_and_the_rest_by_spring_and_the_caption_says_why() -> None:
    vertices = [_vertex(k, VertexPose("create run", x, y, t)) for k, (x, y, t) in enumerate(ROUTE[:6])]
    vertices += [_vertex(6, VertexPose("p3at run", 50.0, -20.0, 1.0)), _vertex(7, None)]  # a team mate, a goal
    edges = [*CHAIN, (2, 6, 30)]
    lay = layout(vertices, edges)
    assert lay.by_pose == frozenset(range(6)) and lay.frame == "create run"
    assert all(lay.at[k] == pytest.approx(ROUTE[k][:2]) for k in range(6))
    assert math.dist(lay.at[6], lay.at[2]) < 5.0  # pulled beside its neighbour, not at its own frame's (50, -20)
    assert lay.notes[1] == "2 placed by a spring layout around them: 1 without a pose; 1 in another odometry frame " \
                           "(p3at run)"
    texts = draw_graph(vertices, edges, {}).texts
    assert "vertex placed by the spring layout (orange frame)" in texts


def test_a_map_without_poses_gets_the_spring_layout_and_says_so() -> None:
    vertices = [_vertex(k, None) for k in range(len(ROUTE))]
    lay = layout(vertices, CHAIN)
    assert lay.by_pose == frozenset() and lay.frame is None and len(lay.at) == len(ROUTE)
    assert lay.notes[0].startswith("layout: spring (no vertex has an odometry pose")
    drawing = draw_graph(vertices, CHAIN, {})
    assert not any(t.endswith("m (odometry)") for t in drawing.texts)


def test_every_edge_label_is_an_edges_inliers_and_the_caption_counts_them() -> None:
    vertices = [_vertex(k, VertexPose("r1 run", x, y, t)) for k, (x, y, t) in enumerate(ROUTE)]
    drawing = draw_graph(vertices, CHAIN, {k: _thumb(k) for k in range(len(ROUTE))})
    weights = {str(w) for *_, w in CHAIN}
    shown = [t for t in drawing.texts if t in weights]
    assert shown and len(shown) == len(set(shown))
    assert any(f"on {len(shown)} of {len(CHAIN)} edges" in t for t in drawing.texts)


def test_numbers_side_by_side_keep_a_clear_gap_so_they_do_not_read_as_one() -> None:
    labels = Labels(np.full((120, 400, 3), 255, np.uint8))
    for x in range(100, 200, 8):  # crowded anchors in a row, as on collinear edges of a corridor
        labels.add((x, 60), "82", (0, 0, 200), gap=3, clear=6)
    rects = [r for _, r in labels.placed]
    assert len(rects) >= 3
    for a, b in combinations(rects, 2):
        dx = max(a[0] - b[2], b[0] - a[2])
        dy = max(a[1] - b[3], b[1] - a[3])
        assert max(dx, dy) >= 6, (a, b)
