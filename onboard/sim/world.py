"""The simulated indoor world: a floor plan of solid wall blocks, a floor and a ceiling.

Coordinates: metres, z up, angles in radians counter-clockwise from +x. The free interior is
``bounds`` = (xmin, ymin, xmax, ymax); walls are vertical blocks of height ``wall_height``
standing on the floor at z = 0, the ceiling is the plane z = ``wall_height``.

A :class:`Wall` is a block around a centre-line segment, ``thickness`` wide. Its four sides are
:class:`Face` s, each a vertical rectangle seen only from its front: the outward side of the
block. The renderer and every ray cast only ever see front faces, so the inside of a block is
never visible and blocks may touch or overlap freely. Each visible face carries its own texture
(:mod:`onboard.sim.textures`), indexed by its position in :attr:`World.faces`.

Ground truth for everything simulated (robot footprints and bumps, cameras, the pan servo) is
this one object; :func:`default_world` is the standard floor plan, :func:`hard_world` the same
plan as hard as a real corridor (issue 12): plain painted walls with sparse detail, identical
fixtures (doors, fire extinguishers, radiators) at several places, and ceiling :class:`Light` s
whose :class:`Lighting` differs between the mapping run and the navigating run.
"""

from __future__ import annotations

import dataclasses
import itertools
import math
from collections.abc import Sequence
from dataclasses import dataclass, field
from functools import cached_property

import numpy as np
from numpy.typing import NDArray

FloatArray = NDArray[np.float64]
IntArray = NDArray[np.intp]

#: wall paints (:func:`onboard.sim.textures.wall_texture`)
WALL_STYLES = ("posters", "plain")
#: the worlds a mission can run in (``sim.world`` in the config, ``--world`` on the command line)
WORLDS = ("default", "hard")

#: spacing of the points tested when deciding whether a face can be seen from free space, m
_FACE_PROBE_STEP_M = 0.05


@dataclass(frozen=True)
class Face:
    """One visible side of a wall: the vertical rectangle over the segment p0 -> p1.

    Its front (the side it is seen from) is on the right of p0 -> p1, so the sides of a
    counter-clockwise block face outwards. The texture coordinate ``s`` runs from p0 (s = 0) to
    p1 (s = length), left to right for a viewer in front, and ``z`` from the floor up.
    """

    x0: float
    y0: float
    x1: float
    y1: float

    @property
    def length(self) -> float:
        return math.hypot(self.x1 - self.x0, self.y1 - self.y0)

    @property
    def direction(self) -> tuple[float, float]:
        """Unit vector p0 -> p1 (the +s direction)."""
        n = self.length
        return (self.x1 - self.x0) / n, (self.y1 - self.y0) / n

    @property
    def normal(self) -> tuple[float, float]:
        """Unit outward normal (pointing at the viewer in front)."""
        ux, uy = self.direction
        return uy, -ux

    def point(self, s: float, z: float) -> FloatArray:
        """The 3-D world point at texture coordinate ``s`` along the face, height ``z``."""
        ux, uy = self.direction
        return np.array([self.x0 + s * ux, self.y0 + s * uy, z])


@dataclass(frozen=True)
class Wall:
    """A solid wall block around the centre line (x0, y0) -> (x1, y1), ``thickness`` wide."""

    x0: float
    y0: float
    x1: float
    y1: float
    thickness: float = 0.1

    @property
    def length(self) -> float:
        return math.hypot(self.x1 - self.x0, self.y1 - self.y0)

    def corners(self) -> FloatArray:
        """The block's four corners, counter-clockwise, shape (4, 2)."""
        ux, uy = (self.x1 - self.x0) / self.length, (self.y1 - self.y0) / self.length
        hx, hy = -uy * self.thickness / 2, ux * self.thickness / 2  # half-thickness, to the left
        return np.array([[self.x0 - hx, self.y0 - hy], [self.x1 - hx, self.y1 - hy],
                         [self.x1 + hx, self.y1 + hy], [self.x0 + hx, self.y0 + hy]])

    def faces(self) -> tuple[Face, ...]:
        c = self.corners()
        return tuple(Face(*(float(v) for v in (*c[i], *c[(i + 1) % 4]))) for i in range(4))


def box(xmin: float, ymin: float, xmax: float, ymax: float) -> Wall:
    """An axis-aligned wall block covering [xmin, xmax] x [ymin, ymax]."""
    if xmax - xmin >= ymax - ymin:
        yc = (ymin + ymax) / 2
        return Wall(xmin, yc, xmax, yc, ymax - ymin)
    xc = (xmin + xmax) / 2
    return Wall(xc, ymin, xc, ymax, xmax - xmin)


@dataclass(frozen=True)
class Mark:
    """A calibration target painted on a face: a 2 x 2 checkerboard in a plain grey margin.

    Its centre, an X-corner, is at texture coordinate (``s``, ``z``) of face ``face``; each of
    the four squares is ``size`` / 2 wide, and the margin adds ``size`` / 4 on every side. Used
    to check that the renderer puts known 3-D points where the pinhole model says.
    """

    face: int
    s: float
    z: float
    size: float = 0.2


#: the kinds of :class:`Fixture`: (width, height, height of the bottom edge above the floor), m
FIXTURE_SIZES: dict[str, tuple[float, float, float]] = {
    "door": (0.9, 2.05, 0.0), "extinguisher": (0.36, 0.9, 0.25), "radiator": (1.0, 0.55, 0.12)}


@dataclass(frozen=True)
class Fixture:
    """A fitted object painted on face ``face``, centred at texture coordinate ``s``.

    Every fixture of one ``kind`` looks exactly the same wherever it is (perceptual aliasing);
    its size and height above the floor are :data:`FIXTURE_SIZES` [kind].
    """

    kind: str
    face: int
    s: float

    def __post_init__(self) -> None:
        if self.kind not in FIXTURE_SIZES:
            raise ValueError(f"fixture kind {self.kind!r}: choose one of {', '.join(FIXTURE_SIZES)}")


@dataclass(frozen=True)
class Light:
    """A ceiling lamp at (x, y) just under the ceiling, of relative ``power``."""

    x: float
    y: float
    power: float = 1.0


@dataclass(frozen=True)
class Lighting:
    """The state of a world's lights during one run: a global ``gain`` and the lamps ``off``."""

    gain: float = 1.0
    off: tuple[int, ...] = ()


@dataclass(frozen=True)
class World:
    """A floor plan: wall blocks inside ``bounds``, a floor, a ceiling, textures by ``seed``.

    ``style`` picks the wall paint (:mod:`onboard.sim.textures`): ``posters`` (every place
    unique) or ``plain`` (painted walls, sparse detail). ``lights`` are ceiling lamps; a world
    without them is evenly lit and renders its textures as they are.
    """

    walls: tuple[Wall, ...]
    bounds: tuple[float, float, float, float]
    wall_height: float = 2.5
    seed: int = 0
    loop: tuple[tuple[float, float], ...] = ()
    marks: tuple[Mark, ...] = ()
    name: str = "world"
    style: str = "posters"
    fixtures: tuple[Fixture, ...] = ()
    lights: tuple[Light, ...] = ()
    faces: tuple[Face, ...] = field(init=False, compare=False, repr=False)

    def __post_init__(self) -> None:
        candidates = [f for w in self.walls for f in w.faces() if f.length > 1e-9]
        object.__setattr__(self, "faces", tuple(f for f in candidates if self._can_be_seen(f)))
        if self.style not in WALL_STYLES:
            raise ValueError(f"wall style {self.style!r}: choose one of {', '.join(WALL_STYLES)}")
        placed: list[Mark | Fixture] = [*self.marks, *self.fixtures]
        for m in placed:
            if not 0 <= m.face < len(self.faces):
                raise ValueError(f"{type(m).__name__.lower()} on face {m.face}: the world has faces "
                                 f"0..{len(self.faces) - 1}")

    def face_at(self, x: float, y: float, normal: tuple[float, float]) -> tuple[int, float]:
        """The face with outward ``normal`` through the point (x, y), and the point's ``s`` on it."""
        for i, f in enumerate(self.faces):
            ux, uy = f.direction
            s = (x - f.x0) * ux + (y - f.y0) * uy
            off = (x - f.x0) * f.normal[0] + (y - f.y0) * f.normal[1]
            if math.isclose(f.normal[0], normal[0], abs_tol=1e-9) and math.isclose(f.normal[1], normal[1],
                                                                                   abs_tol=1e-9) \
                    and abs(off) < 1e-9 and 0 <= s <= f.length:
                return i, s
        raise ValueError(f"no face with normal {normal} through ({x}, {y})")

    # geometry tables (numpy, for vectorised queries) ------------------------------------------

    @cached_property
    def _wall_frames(self) -> FloatArray:
        """Per wall: x0, y0, ux, uy, length, half-thickness."""
        rows = []
        for w in self.walls:
            n = w.length
            rows.append([w.x0, w.y0, (w.x1 - w.x0) / n, (w.y1 - w.y0) / n, n, w.thickness / 2])
        return np.array(rows, dtype=np.float64).reshape(-1, 6)

    @cached_property
    def face_table(self) -> FloatArray:
        """Per face: x0, y0, ux, uy, nx, ny, length (shape (F, 7)), for ray casting."""
        rows = []
        for f in self.faces:
            ux, uy = f.direction
            nx, ny = f.normal
            rows.append([f.x0, f.y0, ux, uy, nx, ny, f.length])
        return np.array(rows, dtype=np.float64).reshape(-1, 7)

    # queries -------------------------------------------------------------------------------------

    def wall_clearance(self, x: NDArray[np.floating] | float, y: NDArray[np.floating] | float) -> FloatArray:
        """Distance from each point to the nearest wall block or boundary (0 inside a wall)."""
        px = np.atleast_1d(np.asarray(x, dtype=np.float64))
        py = np.atleast_1d(np.asarray(y, dtype=np.float64))
        xmin, ymin, xmax, ymax = self.bounds
        best = np.minimum.reduce([px - xmin, xmax - px, py - ymin, ymax - py])
        best = np.maximum(best, 0.0)
        t = self._wall_frames
        if len(t):
            dx = px[:, None] - t[None, :, 0]
            dy = py[:, None] - t[None, :, 1]
            along = dx * t[None, :, 2] + dy * t[None, :, 3]
            across = np.abs(-dx * t[None, :, 3] + dy * t[None, :, 2])
            ea = np.maximum(np.maximum(-along, along - t[None, :, 4]), 0.0)
            ec = np.maximum(across - t[None, :, 5], 0.0)
            best = np.minimum(best, np.hypot(ea, ec).min(axis=1))
        return best

    def is_free(self, x: float, y: float, radius: float = 0.0) -> bool:
        """True when a disc of ``radius`` at (x, y) touches no wall and stays inside the bounds."""
        return bool(self.wall_clearance(x, y)[0] > radius)

    def random_free_pose(self, rng: np.random.Generator, radius: float,
                         max_tries: int = 10000) -> tuple[float, float, float]:
        """A uniformly random collision-free pose (x, y, theta) for a robot of ``radius``."""
        xmin, ymin, xmax, ymax = self.bounds
        for _ in range(max_tries):
            x, y = float(rng.uniform(xmin, xmax)), float(rng.uniform(ymin, ymax))
            if self.is_free(x, y, radius):
                return x, y, float(rng.uniform(-math.pi, math.pi))
        raise ValueError(f"no free pose for radius {radius} m found in {max_tries} tries")

    def loop_route(self, spacing: float = 0.5) -> list[tuple[float, float]]:
        """Waypoints along the corridor loop, at most ``spacing`` apart, ending where they start."""
        if not self.loop:
            return []
        corners = [*self.loop, self.loop[0]]
        route = [corners[0]]
        for (ax, ay), (bx, by) in itertools.pairwise(corners):
            n = max(1, math.ceil(math.hypot(bx - ax, by - ay) / spacing))
            route.extend((ax + (bx - ax) * k / n, ay + (by - ay) * k / n) for k in range(1, n))
            route.append((bx, by))
        return route

    def ray_cast(self, x: float, y: float, angles: NDArray[np.floating] | Sequence[float],
                 faces: IntArray | None = None) -> tuple[FloatArray, IntArray]:
        """Horizontal rays from (x, y): distance to the first front face hit, and its index.

        Rays that hit nothing (only possible outside the floor plan) give +inf and -1. ``faces``
        restricts the search to a subset of face indices.
        """
        a = np.asarray(angles, dtype=np.float64).reshape(-1)
        return self.ray_cast_dirs(x, y, np.cos(a), np.sin(a), faces)

    def ray_cast_dirs(self, x: float, y: float, dx: FloatArray, dy: FloatArray,
                      faces: IntArray | None = None) -> tuple[FloatArray, IntArray]:
        """:meth:`ray_cast` for unit direction vectors (dx, dy)."""
        idx = self.facing(x, y) if faces is None else np.asarray(faces, dtype=np.intp)
        n = len(dx)
        if len(idx) == 0 or n == 0:
            return np.full(n, np.inf), np.full(n, -1, dtype=np.intp)
        t = self.face_table[idx]
        x0, y0, ux, uy, nx, ny, ln = (t[:, k] for k in range(7))
        num = nx * (x0 - x) + ny * (y0 - y)  # < 0 for faces facing (x, y)
        den = np.outer(dx, nx) + np.outer(dy, ny)
        with np.errstate(divide="ignore", invalid="ignore"):
            dist = num[None, :] / den
            s = (x - x0)[None, :] * ux + (y - y0)[None, :] * uy + dist * (np.outer(dx, ux) + np.outer(dy, uy))
        ok = (den < -1e-12) & (dist > 0) & (s >= 0) & (s <= ln)
        dist = np.where(ok, dist, np.inf)
        j = np.argmin(dist, axis=1)
        best = dist[np.arange(n), j]
        return best, np.where(np.isfinite(best), idx[j], -1)

    def facing(self, x: float, y: float) -> IntArray:
        """Indices of the faces whose front side looks at the point (x, y)."""
        t = self.face_table
        side = t[:, 4] * (x - t[:, 0]) + t[:, 5] * (y - t[:, 1])
        return np.flatnonzero(side > 1e-9)

    def face_point(self, face: int, s: float, z: float) -> FloatArray:
        """The 3-D world point at texture coordinate (s, z) of face ``face``."""
        return self.faces[face].point(s, z)

    def _can_be_seen(self, face: Face) -> bool:
        """Whether some point just in front of the face lies in free space."""
        n = max(2, math.ceil(face.length / _FACE_PROBE_STEP_M) + 1)
        s = np.linspace(0.0, face.length, n)[1:-1] if n > 2 else np.array([face.length / 2])
        ux, uy = face.direction
        nx, ny = face.normal
        eps = 1e-3
        px = face.x0 + s * ux + eps * nx
        py = face.y0 + s * uy + eps * ny
        return bool((self.wall_clearance(px, py) > 0).any())


def _floor_plan() -> tuple[tuple[Wall, ...], tuple[tuple[float, float], ...]]:
    """The walls and corridor loop of :func:`default_world` (drawn there)."""
    t = 0.1
    walls = (
        # outer shell, outside the free interior [0, 12] x [0, 8]
        box(-t, -t, 12 + t, 0), box(-t, 8, 12 + t, 8 + t), box(-t, 0, 0, 8), box(12, 0, 12 + t, 8),
        # central block: the corridor loop runs around it
        box(1.8, 1.8, 10.2, 3.7),
        # corridor side of the rooms, with three doors
        box(0, 5.5, 1.5, 5.5 + t), box(2.5, 5.5, 5.5, 5.5 + t), box(6.5, 5.5, 9.5, 5.5 + t),
        box(10.5, 5.5, 12, 5.5 + t),
        # walls between the rooms
        box(4 - t / 2, 5.5 + t, 4 + t / 2, 8), box(8 - t / 2, 5.5 + t, 8 + t / 2, 8),
    )
    loop = ((0.9, 0.9), (11.1, 0.9), (11.1, 4.6), (0.9, 4.6))
    return walls, loop


#: the hard world's fixtures: (kind, a point on the wall, the wall's outward normal)
_HARD_FIXTURES = (
    # radiators under the outer walls of the bottom and side corridors
    ("radiator", (2.6, 0.0), (0.0, 1.0)), ("radiator", (6.2, 0.0), (0.0, 1.0)),
    ("radiator", (9.6, 0.0), (0.0, 1.0)), ("radiator", (0.0, 2.8), (1.0, 0.0)),
    ("radiator", (12.0, 2.6), (-1.0, 0.0)),
    # and one on the wall the east corridor ends at
    ("radiator", (11.25, 5.5), (0.0, -1.0)),
    # fire extinguishers on the central block, two each side
    ("extinguisher", (3.4, 1.8), (0.0, -1.0)), ("extinguisher", (7.9, 1.8), (0.0, -1.0)),
    ("extinguisher", (4.2, 3.7), (0.0, 1.0)), ("extinguisher", (8.6, 3.7), (0.0, 1.0)),
    # and one by the north-west corner, on the outer wall the mapper faces as it turns there
    ("extinguisher", (0.0, 4.0), (1.0, 0.0)),
    # closed doors: on the central block (a store room each side) and on the room wall
    ("door", (5.3, 1.8), (0.0, -1.0)), ("door", (9.3, 1.8), (0.0, -1.0)),
    ("door", (2.6, 3.7), (0.0, 1.0)), ("door", (6.3, 3.7), (0.0, 1.0)),
    ("door", (4.0, 5.5), (0.0, -1.0)), ("door", (8.0, 5.5), (0.0, -1.0)),
)
#: ceiling lamps of the hard world: along the corridor loop about 2.5 m apart, one per room
_HARD_LIGHTS = (
    *((x, 0.9) for x in (1.0, 3.5, 6.0, 8.5, 11.0)), *((x, 4.6) for x in (1.0, 3.5, 6.0, 8.5, 11.0)),
    (0.9, 2.75), (11.1, 2.75), (2.0, 6.8), (6.0, 6.8), (10.0, 6.8),
)
#: the navigating run's lighting in the hard world: darker overall, and the lamp of the bottom
#: corridor at x = 6 m off
HARD_NAVIGATION_LIGHTING = Lighting(gain=0.7, off=(2,))


def default_world(seed: int = 0) -> World:
    """The standard 12 x 8 m floor plan: a corridor loop around a central block, three rooms.

    ::

        y=8 +-----------+-----------+-----------+
            |  room A   |  room B   |  room C   |
        5.6 +---+   +---+---+   +---+---+   +---+   (doors 1 m wide at x 1.5-2.5, 5.5-6.5, 9.5-10.5)
            |          top corridor             |
        3.7 |     +-----------------------+     |
            |     |     central block     |     |   corridors 1.8 m wide all round
        1.8 |     +-----------------------+     |
            |         bottom corridor           |
        y=0 +-----------------------------------+
            x=0  1.8                     10.2   x=12

    ``seed`` picks the wall, floor and ceiling textures; the geometry is always the same.
    """
    walls, loop = _floor_plan()
    return World(walls=walls, bounds=(0.0, 0.0, 12.0, 8.0), wall_height=2.5, seed=seed, loop=loop,
                 name="default")


def hard_world(seed: int = 0) -> World:
    """:func:`default_world`'s floor plan as hard as a real corridor (issue 12).

    Plain painted walls with sparse detail; 17 fixtures of three kinds, each kind identical
    everywhere (6 radiators, 5 fire extinguishers, 6 closed doors); 15 ceiling lamps. The
    navigating run sees :data:`HARD_NAVIGATION_LIGHTING` (the mapping run all lamps at gain 1).
    """
    walls, loop = _floor_plan()
    plan = World(walls=walls, bounds=(0.0, 0.0, 12.0, 8.0), wall_height=2.5, seed=seed, loop=loop)
    fixtures = tuple(Fixture(kind, *plan.face_at(x, y, normal)) for kind, (x, y), normal in _HARD_FIXTURES)
    return dataclasses.replace(plan, name="hard", style="plain", fixtures=fixtures,
                               lights=tuple(Light(x, y) for x, y in _HARD_LIGHTS))


def make_world(name: str, seed: int = 0) -> World:
    """The world called ``name`` (one of :data:`WORLDS`)."""
    if name == "default":
        return default_world(seed)
    if name == "hard":
        return hard_world(seed)
    raise ValueError(f"world {name!r}: choose one of {', '.join(WORLDS)}")


def navigation_lighting(world: World) -> Lighting:
    """The lighting of the navigating run: the hard world's changed lights, else as when mapping."""
    return HARD_NAVIGATION_LIGHTING if world.lights else Lighting()
