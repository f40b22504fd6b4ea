"""``map draw``'s picture: the appearance graph laid out where the mapping robot's odometry put
each keyframe, with thumbnails, edges labelled with their inliers, a metre scale and a caption.

Poses from different odometry frames (two robots of a merged map, or two mapping runs) cannot be
drawn together: their origins and headings are unrelated. So the vertices of ONE frame, the one
that holds the most posed vertices, are laid out by their poses, in metres; every other vertex
(no pose: a map built from an image folder, a goal photo, a map made before poses were stored;
or a pose in another frame) is placed by a spring layout around them, drawn with another border,
and the caption says how many of each and why. A map without any pose gets the spring layout of
the whole graph, and says so.
"""

from __future__ import annotations

import math
from collections import Counter
from dataclasses import dataclass, field

import cv2
import networkx as nx
import numpy as np

from onboard.vision.annotate import BLACK, U8, WHITE, Caption, Color, Labels, LegendEntry, Rect, stack, text_box
from onboard.vision.mapstore import VertexRecord

CELL = 150  # px per vertex on the canvas side (before the sqrt)
THUMB_MAX = 200  # above this many vertices, dots instead of thumbnails
THUMB_BOX = 120  # px: a drawn thumbnail's longer side at most
THUMB_MIN = 48  # px: ... and at least
SIDE_MIN, SIDE_MAX = 900, 2400  # px: the picture's longer side
MARGIN = 90  # px around the drawing
SPRING_LAYOUT_MAX = 500  # above this many vertices, a circle (the spring layout is O(n^2) per iteration)

EDGE_COLOUR: Color = (160, 120, 60)
INLIER_COLOUR: Color = (30, 30, 200)
POSED_COLOUR: Color = (40, 40, 40)
SPRING_COLOUR: Color = (0, 140, 255)
HEADING_COLOUR: Color = (40, 150, 40)


@dataclass(frozen=True)
class Layout:
    """Where each vertex goes: metres in ``frame`` for the posed ones (``by_pose``), spring-layout
    units around them for the rest; ``notes`` say what was done, for the caption."""

    at: dict[int, tuple[float, float]]
    by_pose: frozenset[int]
    frame: str | None
    notes: list[str] = field(default_factory=list)


def layout(vertices: list[VertexRecord], edges: list[tuple[int, int, int]]) -> Layout:
    """Lay out by odometry the vertices of the frame with the most poses; spring-place the rest."""
    g = nx.Graph()
    g.add_nodes_from(v.id for v in vertices)
    g.add_weighted_edges_from(edges)
    frames = Counter(v.pose.frame for v in vertices if v.pose is not None)
    n = max(1, len(vertices))
    if not frames:
        pos = nx.circular_layout(g) if n > SPRING_LAYOUT_MAX else \
            nx.spring_layout(g, seed=0, k=2.0 / math.sqrt(n), iterations=200)
        return Layout({v: (float(p[0]), float(p[1])) for v, p in pos.items()}, frozenset(), None,
                      ["layout: spring (no vertex has an odometry pose: a map built from images, or made before "
                       "poses were stored)"])
    frame = max(frames, key=lambda f: (frames[f], -min(v.id for v in vertices if v.pose and v.pose.frame == f)))
    posed = {v.id: (v.pose.x, v.pose.y) for v in vertices if v.pose is not None and v.pose.frame == frame}
    notes = [f"layout: {len(posed)} of {len(vertices)} vertices where odometry put them ({frame}), in metres"]
    rest = [v for v in vertices if v.id not in posed]
    if not rest:
        return Layout(posed, frozenset(posed), frame, notes)
    unposed = sum(1 for v in rest if v.pose is None)
    others = sorted({v.pose.frame for v in rest if v.pose is not None})
    why = [f"{unposed} without a pose"] if unposed else []
    if others:
        why.append(f"{len(rest) - unposed} in another odometry frame ({', '.join(others)})")
    notes.append(f"{len(rest)} placed by a spring layout around them: {'; '.join(why)}")
    xy = np.array(list(posed.values()))
    lo, hi = xy.min(axis=0), xy.max(axis=0)
    span = float(max(hi - lo)) or 1.0
    lengths = [math.dist(posed[a], posed[b]) for a, b, _ in edges if a in posed and b in posed]
    k = float(np.median(lengths)) if lengths else span / math.sqrt(n)
    rng = np.random.default_rng(0)
    start: dict[int, tuple[float, float]] = dict(posed)
    for v in rest:  # start beside a posed neighbour where there is one (the spring pulls it there)
        near = [posed[u] for u in g.neighbors(v.id) if u in posed]
        centre = np.mean(near, axis=0) if near else (lo + hi) / 2
        jitter = centre + rng.normal(0.0, max(k, 0.05 * span), 2)
        start[v.id] = (float(jitter[0]), float(jitter[1]))
    pos = nx.spring_layout(g, pos=start, fixed=list(posed), k=max(k, 1e-3), seed=0, iterations=100)
    return Layout({v: (float(p[0]), float(p[1])) for v, p in pos.items()}, frozenset(posed), frame, notes)


@dataclass(frozen=True)
class Drawing:
    """The picture, each vertex's pixel centre, and every text on it (for tests and reports)."""

    image: U8
    at: dict[int, tuple[int, int]]
    texts: list[str]


def draw_graph(vertices: list[VertexRecord], edges: list[tuple[int, int, int]],
               thumbs: dict[int, bytes | None]) -> Drawing:
    """The appearance graph at :func:`layout`'s positions, edges labelled with inliers."""
    lay = layout(vertices, edges)
    n = max(1, len(vertices))
    xy = np.array([lay.at[v.id] for v in vertices]).reshape(-1, 2)
    lo, hi = (xy.min(axis=0), xy.max(axis=0)) if len(xy) else (np.zeros(2), np.ones(2))
    extent = np.maximum(hi - lo, 1e-9)
    longest = int(min(SIDE_MAX, max(SIDE_MIN, CELL * math.sqrt(n) * 1.6))) - 2 * MARGIN
    # metres: one scale for x and y, the longer side fills the picture
    scale = np.full(2, longest / float(extent.max())) if lay.by_pose else longest / extent
    size = np.maximum(np.ceil(extent * scale).astype(int) + 2 * MARGIN, 2 * MARGIN + 200)
    width, height = int(size[0]), int(size[1])
    # y up (odometry) is up on the picture
    at = {v.id: (int(MARGIN + (lay.at[v.id][0] - lo[0]) * scale[0]),
                 int(height - MARGIN - (lay.at[v.id][1] - lo[1]) * scale[1])) for v in vertices}
    canvas = np.full((height, width, 3), 255, np.uint8)
    labels = Labels(canvas)
    wmax = max((w for *_, w in edges), default=1)
    for a, b, w in edges:
        cv2.line(canvas, at[a], at[b], EDGE_COLOUR, 1 + int(4 * w / wmax), cv2.LINE_AA)
    box = _thumb_box(at, lay.by_pose or frozenset(at)) if len(vertices) <= THUMB_MAX else 0
    rects = {v.id: _vertex(canvas, v, at[v.id], thumbs.get(v.id) if box else None, box, v.id in lay.by_pose)
             for v in vertices}
    for v in vertices:  # the id in its thumbnail's corner (or beside its dot): always shown
        labels.reserve(rects[v.id])
        x0, y0, x1, _ = rects[v.id]
        w, h, base = text_box(str(v.id))
        corner = (x0 + 2, y0 + 2) if x1 - x0 > 20 else (x1 + 2, y0 - h - base)
        cv2.rectangle(canvas, (corner[0] - 1, corner[1] - 1), (corner[0] + w + 1, corner[1] + h + base), WHITE, -1)
        labels.text_at(corner, str(v.id), BLACK)
    shown = 0
    for a, b, w in sorted(edges, key=lambda e: -e[2]):  # the strongest edges get their labels first
        mid = ((at[a][0] + at[b][0]) // 2, (at[a][1] + at[b][1]) // 2)
        shown += labels.add(mid, str(w), INLIER_COLOUR, gap=3, scale=0.5, clear=6)
    if lay.by_pose:
        _scale_bar(canvas, labels, float(scale[0]))
    crowded = " (the others would overlap: strongest first)" if shown < len(edges) else ""
    lines = [f"{len(vertices)} vertices, {len(edges)} edges; edge labels: inliers (verified matches), on "
             f"{shown} of {len(edges)} edges{crowded}", *lay.notes]
    legend = [LegendEntry("edge (line width: inliers; red numbers: its inliers)", EDGE_COLOUR, "thick")]
    if lay.by_pose:
        legend += [LegendEntry("vertex at its odometry pose (thin frame)", POSED_COLOUR, "line"),
                   LegendEntry("heading of the robot at that keyframe", HEADING_COLOUR, "line")]
    if len(lay.by_pose) < len(vertices):
        legend.append(LegendEntry("vertex placed by the spring layout (orange frame)", SPRING_COLOUR, "thick"))
    caption = Caption(width, lines, legend)
    image = stack(canvas, caption.render())
    return Drawing(image, at, labels.texts + caption.texts)


def _thumb_box(at: dict[int, tuple[int, int]], posed: frozenset[int]) -> int:
    """Thumbnail size: THUMB_BOX, or less where these vertices lie close (each ~0.9 of the median gap)."""
    pts = np.array([at[v] for v in sorted(posed)], float).reshape(-1, 2)
    if len(pts) < 2:
        return THUMB_BOX
    d = np.linalg.norm(pts[:, None, :] - pts[None, :, :], axis=2)
    np.fill_diagonal(d, np.inf)
    gap = float(np.median(d.min(axis=1)))
    return int(np.clip(0.9 * gap, THUMB_MIN, THUMB_BOX))


def _vertex(canvas: U8, v: VertexRecord, at: tuple[int, int], data: bytes | None, box: int, posed: bool) -> Rect:
    """One vertex: its thumbnail (or a dot), framed by how it was placed; its heading when posed.
    Returns the rectangle it covers."""
    height, width = canvas.shape[:2]
    x, y = at
    colour, thick = (POSED_COLOUR, 1) if posed else (SPRING_COLOUR, 3)
    img = _fit(cv2.imdecode(np.frombuffer(data, np.uint8), cv2.IMREAD_COLOR), box) if data else None
    if img is None:
        cv2.circle(canvas, (x, y), 7, colour, -1, cv2.LINE_AA)
        rect: Rect = (x - 8, y - 8, x + 9, y + 9)
    else:
        h, w = img.shape[:2]
        x0 = int(np.clip(x - w // 2, 0, width - w))
        y0 = int(np.clip(y - h // 2, 0, height - h))
        canvas[y0:y0 + h, x0:x0 + w] = img
        cv2.rectangle(canvas, (x0, y0), (x0 + w - 1, y0 + h - 1), colour, thick)
        rect = (x0, y0, x0 + w, y0 + h)
    if posed and v.pose is not None:  # a short arrow out of the thumbnail's side
        r = 0.5 * max(rect[2] - rect[0], rect[3] - rect[1])
        c, s = math.cos(v.pose.theta), -math.sin(v.pose.theta)  # y down on the picture
        tail = (int(x + r * 0.75 * c), int(y + r * 0.75 * s))
        head = (int(x + (r + 14) * c), int(y + (r + 14) * s))
        cv2.arrowedLine(canvas, tail, head, HEADING_COLOUR, 2, cv2.LINE_AA, tipLength=0.4)
    return rect


def _scale_bar(canvas: U8, labels: Labels, px_per_m: float) -> None:
    """A bar of a round number of metres, bottom left, labelled."""
    metres = next((m for m in (0.5, 1, 2, 5, 10, 20, 50, 100) if m * px_per_m >= 80), 100)
    height = canvas.shape[0]
    x0, y0 = 20, height - 30
    x1 = int(x0 + metres * px_per_m)
    cv2.line(canvas, (x0, y0), (x1, y0), BLACK, 3)
    for x in (x0, x1):
        cv2.line(canvas, (x, y0 - 6), (x, y0 + 6), BLACK, 2)
    labels.text_at((x0, y0 - 26), f"{metres:g} m (odometry)")


def _fit(img: U8 | None, box: int) -> U8 | None:
    """A thumbnail scaled down to fit ``box`` (a map from elsewhere may store any size)."""
    if img is None or max(img.shape[:2]) <= box:
        return img
    f = box / max(img.shape[:2])
    return cv2.resize(img, (max(1, round(img.shape[1] * f)), max(1, round(img.shape[0] * f))),
                      interpolation=cv2.INTER_AREA)
