"""The route of a navigation: where global localization put the robot, and the waypoints from there.

Computed by the perception job of the localize phase (:mod:`~onboard.navigation.percept`), not
by the control tick: choosing the place reads the localization's candidates, planning runs
Dijkstra over the appearance graph (paper IV-C) and each waypoint's view is read from the map,
all of it too slow for a tick. What the job needs of the navigation is handed to it when the
frame is offered (:class:`Destination`), so it reads nothing that the tick may change meanwhile.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from onboard.control.observation import USABLE_STATUS
from onboard.errors import PlanningError
from onboard.navigation.target import Target
from onboard.vision.geometry import rotation_deg
from onboard.vision.localize import LocalizeResult, Query
from onboard.vision.mapping import Mapper
from onboard.vision.planning import plan


@dataclass(frozen=True)
class Destination:
    """What a route is planned to, and around: the goal view (its label, image query and vertex),
    the vertices to avoid (a bump showed the servo cannot drive to them from where it was), the
    inliers of a place seen well (``link_inliers``) and of a strong edge (``min_weight``)."""

    goal_label: str
    goal_query: Query
    goal_vertex: int
    avoid: frozenset[int]
    link_inliers: int
    min_weight: int


@dataclass(frozen=True)
class Route:
    """The planned path (vertices) and its waypoints: the vertex localized at first (its view
    verified from here, so the servo has the overlap it needs), then the path's vertices, then
    the goal image itself (that is the view to reach). ``error`` when no path reaches the goal."""

    path: tuple[int, ...]
    waypoints: tuple[Target, ...]
    error: str | None = None


#: a localization claims that the robot's camera is at the vertex's camera. The verified rotation
#: between the two views says how far the robot's heading is from the vertex's; beyond this (issue
#: 12's wrong-place rule) the claim is refused and the robot looks on. Measured in the default
#: world (P3-AT frames at random poses and headings localized in the Create's map, seed 1): 19 of
#: 65 accepted places faced 48-179 deg away from the robot's camera (a corridor's posters seen
#: from its other end), and the estimated rotation was within 10 deg of the true one for 60 of
#: the 65.
MAX_PLACE_TURN_DEG = 45.0


def choose_place(res: LocalizeResult, dest: Destination) -> int | None:
    """The vertex localized at, or the best other verified candidate when that one is avoided.

    None when nothing verifies, when the view verified faces more than :data:`MAX_PLACE_TURN_DEG`
    away, or when only avoided vertices verify (the servo drove into something on its way to
    those from here): the robot looks on (sweeps, turns) for another place.
    """
    if not res.ok or res.vertex is None or turned_away(res):
        return None
    if res.vertex not in dest.avoid:
        return res.vertex
    others = [c for c in res.candidates if c.vertex not in dest.avoid and c.inliers >= dest.link_inliers
              and c.status in USABLE_STATUS]
    return max(others, key=lambda c: c.inliers).vertex if others else None


def turned_away(res: LocalizeResult) -> bool:
    """The accepted view's rotation from the robot's camera exceeds :data:`MAX_PLACE_TURN_DEG`, or
    may: a rival motion that explains the view nearly as well turns that far (a plane's second
    decomposition, a weak E; :data:`~onboard.vision.geometry.RIVAL_SHARE`)."""
    tv = res.two_view
    if tv is None or tv.R is None:
        return False
    return max(rotation_deg(np.eye(3), r) for r in (tv.R, *tv.rivals)) > MAX_PLACE_TURN_DEG


def no_place_reason(res: LocalizeResult) -> str:
    """Why :func:`choose_place` found no place in ``res``."""
    if not res.ok:
        return res.status
    if turned_away(res):
        return (f"only views turned more than {MAX_PLACE_TURN_DEG:g} deg from the robot's camera "
                "(by the verified motion or one that fits nearly as well)")
    return "only places a bump led away from"


def plan_route(mapper: Mapper, place: int, dest: Destination) -> Route:
    """Dijkstra (over 1/w) from ``place`` to the goal's vertex, and the waypoints' views from the map."""
    try:
        path = plan(mapper.graph, place, dest.goal_vertex, min_weight=dest.min_weight, avoid=dest.avoid).path
    except PlanningError as err:
        return Route((), (), str(err))
    targets = [Target.of_vertex(mapper, v) for v in path[:-1]]
    targets.append(Target.of_view(dest.goal_label, dest.goal_query, dest.goal_vertex,
                                  pose=mapper.vertex(dest.goal_vertex).pose))
    return Route(tuple(path), tuple(targets))
