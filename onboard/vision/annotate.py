"""Words on pictures for people (OpenCV only): labels that do not overlap, legends, caption strips.

Every text drawn through these helpers is also recorded (:attr:`Labels.texts`,
:attr:`Caption.texts`), so a test can check what a picture says without reading pixels.
"""

from __future__ import annotations

from collections.abc import Sequence
from dataclasses import dataclass, field
from typing import Literal

import cv2
import numpy as np
from numpy.typing import NDArray

U8 = NDArray[np.uint8]
Color = tuple[int, int, int]
Rect = tuple[int, int, int, int]  # x0, y0, x1, y1 (pixels, exclusive ends)

FONT = cv2.FONT_HERSHEY_SIMPLEX
SMALL = 0.45
BLACK: Color = (0, 0, 0)
WHITE: Color = (255, 255, 255)
#: what a legend swatch shows: a thin or thick line, a dot, a cross (marker) or a wedge (a camera)
Swatch = Literal["line", "thick", "dot", "cross", "wedge"]


def text_box(text: str, scale: float = SMALL, thickness: int = 1) -> tuple[int, int, int]:
    """Width, height above the baseline, and depth below it, of ``text`` in pixels."""
    (w, h), base = cv2.getTextSize(text, FONT, scale, thickness)
    return w, h, base


def overlaps(a: Rect, b: Rect) -> bool:
    return a[0] < b[2] and b[0] < a[2] and a[1] < b[3] and b[1] < a[3]


@dataclass
class Labels:
    """Places text labels next to anchor points on ``image`` so that no two overlap.

    Each label tries positions around its anchor (right, left, above, below, diagonals, then
    further out) and takes the first that stays inside the image and clear of every label
    placed before; a label with no free place is left out and counted in :attr:`dropped`.
    """

    image: U8
    placed: list[tuple[str, Rect]] = field(default_factory=list)
    dropped: list[str] = field(default_factory=list)

    @property
    def texts(self) -> list[str]:
        return [t for t, _ in self.placed if t]

    def reserve(self, rect: Rect) -> None:
        """Keep labels out of ``rect`` (a legend, a title)."""
        self.placed.append(("", rect))

    def add(self, anchor: tuple[int, int], text: str, color: Color, gap: int = 4, scale: float = SMALL,
            clear: int = 0) -> bool:
        """Draw ``text`` near ``anchor`` where it overlaps no other label, nor comes within ``clear``
        pixels of one (numbers side by side would read as one); False if there is no room."""
        w, h, base = text_box(text, scale)
        u, v = anchor
        height, width = self.image.shape[:2]
        for ring in (gap, 3 * gap, 6 * gap):
            for x0, y0 in ((u + ring, v - h // 2), (u - ring - w, v - h // 2), (u - w // 2, v - ring - h - base),
                           (u - w // 2, v + ring), (u + ring, v - ring - h), (u - ring - w, v - ring - h),
                           (u + ring, v + ring), (u - ring - w, v + ring)):
                rect = (x0 - 1, y0 - 1, x0 + w + 1, y0 + h + base + 1)
                if rect[0] < 0 or rect[1] < 0 or rect[2] > width or rect[3] > height:
                    continue
                near = (rect[0] - clear, rect[1] - clear, rect[2] + clear, rect[3] + clear)
                if any(overlaps(near, r) for _, r in self.placed):
                    continue
                x0r, y0r, x1r, y1r = rect
                patch = self.image[y0r:y1r, x0r:x1r]
                patch[:] = (0.3 * patch + 0.7 * 255).astype(np.uint8)  # a light backing: readable over lines
                cv2.putText(self.image, text, (x0, y0 + h), FONT, scale, color, 1, cv2.LINE_AA)
                self.placed.append((text, rect))
                return True
        self.dropped.append(text)
        return False

    def text_at(self, origin: tuple[int, int], text: str, color: Color = BLACK, scale: float = SMALL) -> Rect:
        """Draw ``text`` with its top-left corner at ``origin`` (fixed text: axes, titles) and record it."""
        w, h, base = text_box(text, scale)
        x0, y0 = origin
        cv2.putText(self.image, text, (x0, y0 + h), FONT, scale, color, 1, cv2.LINE_AA)
        rect = (x0, y0, x0 + w, y0 + h + base)
        self.placed.append((text, rect))
        return rect


@dataclass(frozen=True)
class LegendEntry:
    """One legend row: a swatch of ``color`` drawn as ``swatch``, then ``text``."""

    text: str
    color: Color
    swatch: Swatch = "line"


def _swatch(image: U8, x: int, y: int, entry: LegendEntry) -> None:
    """A 24 x 12 px swatch with its top-left corner at (x, y)."""
    c = entry.color
    if entry.swatch in ("line", "thick"):
        cv2.line(image, (x, y + 6), (x + 24, y + 6), c, 1 if entry.swatch == "line" else 3, cv2.LINE_AA)
    elif entry.swatch == "dot":
        cv2.circle(image, (x + 12, y + 6), 4, c, -1, cv2.LINE_AA)
    elif entry.swatch == "cross":
        cv2.drawMarker(image, (x + 12, y + 6), c, cv2.MARKER_CROSS, 12, 2)
    else:
        pts = np.array([(x + 2, y + 6), (x + 22, y), (x + 22, y + 12)], np.int32)
        cv2.polylines(image, [pts], True, c, 2, cv2.LINE_AA)


@dataclass
class Caption:
    """A white strip of text lines and legend rows, ``width`` pixels wide, to stack under a picture;
    a line wider than the strip wraps at its spaces (no text runs off the edge)."""

    width: int
    lines: Sequence[str] = ()
    legend: Sequence[LegendEntry] = ()
    columns: int = 2
    texts: list[str] = field(default_factory=list)

    def render(self) -> U8:
        row_h, pad = 20, 8
        lines = [part for line in self.lines for part in _wrap(line, self.width - 2 * pad)]
        rows = len(lines) + -(-len(self.legend) // max(1, self.columns))
        image = np.full((pad * 2 + row_h * rows, self.width, 3), 255, np.uint8)
        y = pad
        for line in lines:
            cv2.putText(image, line, (pad, y + 14), FONT, SMALL, BLACK, 1, cv2.LINE_AA)
            self.texts.append(line)
            y += row_h
        col_w = (self.width - 2 * pad) // max(1, self.columns)
        for k, entry in enumerate(self.legend):
            x = pad + (k % self.columns) * col_w
            yy = y + (k // self.columns) * row_h
            _swatch(image, x, yy + 2, entry)
            cv2.putText(image, entry.text, (x + 32, yy + 14), FONT, SMALL, BLACK, 1, cv2.LINE_AA)
            self.texts.append(entry.text)
        return image


def _wrap(line: str, width: int) -> list[str]:
    """``line`` split at spaces into pieces at most ``width`` pixels wide in the caption font
    (a single word wider than that stays whole)."""
    pieces: list[str] = []
    for word in line.split(" "):
        joined = f"{pieces[-1]} {word}" if pieces else word
        if pieces and cv2.getTextSize(joined, FONT, SMALL, 1)[0][0] <= width:
            pieces[-1] = joined
        else:
            pieces.append(word)
    return pieces or [line]


def stack(*images: U8) -> U8:
    """Images one above the other, left-aligned, padded white to the widest."""
    width = max(i.shape[1] for i in images)
    return np.vstack([cv2.copyMakeBorder(i, 0, 0, 0, width - i.shape[1], cv2.BORDER_CONSTANT, value=WHITE)
                      for i in images])
