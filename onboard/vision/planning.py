"""Planning in appearance space (paper IV-C): Dijkstra with edge cost 1 / w_ij.

Edges of many matched features are cheap, so the path favours well-recognised places and keeps
enough overlap between successive waypoints for the servo (paper III-B); it is not the metric
shortest path. A missing edge is an infinite dissimilarity: an unreachable goal is a
:class:`PlanningError` saying which vertices are not connected.

Past the paper: the sum of 1/w favours few hops, so one weak edge between views metres apart
(32 inliers, say) costs less than six strong ones between neighbouring keyframes (~90 each), and
the servo then has to cross those metres on a view it barely sees. ``min_weight`` plans over
edges of at least that many inliers and takes weaker ones only where the goal needs them.
``avoid`` does the same for vertices: the navigation passes those a bump showed it cannot drive
to from where it was.
"""

from __future__ import annotations

import itertools
from dataclasses import dataclass

import networkx as nx

from onboard.errors import PlanningError
from onboard.vision.camera import CameraModel
from onboard.vision.graph import AppearanceGraph
from onboard.vision.localize import LocalizeResult
from onboard.vision.mapping import Frame, Mapper


@dataclass(frozen=True)
class Plan:
    """Waypoints from start to goal (vertex ids, both ends included) and the summed 1/w cost."""

    path: list[int]
    cost: float


def edge_cost(a: int, b: int, data: dict[str, int]) -> float:
    """The paper's distance between similar images: 1 / w_ij."""
    return 1.0 / float(data["weight"])


def plan(graph: AppearanceGraph, start: int, goal: int, *, min_weight: int = 0,
         avoid: frozenset[int] = frozenset()) -> Plan:
    """Dijkstra from ``start`` to ``goal``; raises PlanningError when there is no path.

    An edge of fewer than ``min_weight`` inliers costs 1/w plus the number of vertices, more than
    any path of strong edges: the plan takes as few weak edges as the goal needs, none if it can.
    An edge into a vertex of ``avoid`` (other than start and goal) pays the same penalty.
    """
    for name, v in (("start", start), ("goal", goal)):
        if v not in graph:
            raise PlanningError(f"{name} vertex {v} is not in the map ({len(graph)} vertices)")
    penalty = float(len(graph))
    avoided = avoid - {start, goal}

    def cost(a: int, b: int, data: dict[str, int]) -> float:
        weak = data["weight"] < min_weight
        return edge_cost(a, b, data) + penalty * (int(weak) + int(a in avoided) + int(b in avoided))

    try:
        _, path = nx.single_source_dijkstra(graph.g, start, goal, weight=cost)
    except nx.NetworkXNoPath as err:
        raise PlanningError(f"goal vertex {goal} is unreachable from vertex {start}: no chain of similar "
                            f"images joins them (the map has {graph.components()} separate parts)") from err
    path = [int(v) for v in path]
    return Plan(path, sum(edge_cost(a, b, graph.g[a][b]) for a, b in itertools.pairwise(path)))


@dataclass(frozen=True)
class RoutePlan:
    """A plan between two views: the localizations of both and the path."""

    start: LocalizeResult
    goal: LocalizeResult
    plan: Plan


def plan_views(mapper: Mapper, start: Frame, goal: Frame, *, insert_goal: bool = False,
               goal_source: str = "goal", camera: CameraModel | None = None, min_weight: int = 0) -> RoutePlan:
    """Localize the current view and the goal image, then Dijkstra between their vertices.

    A goal image that localizes nowhere is inserted into the map first when ``insert_goal``
    (paper IV-C: "the image is inserted and the vertex is set as the target location"), which
    succeeds in planning only if it got an edge; otherwise it is a PlanningError.
    """
    here = mapper.localize(start, camera)
    if here.vertex is None:
        raise PlanningError(f"the current view is not in the map ({here.status})")
    there = mapper.localize(goal, camera)
    if there.vertex is None:
        if not insert_goal:
            raise PlanningError(f"the goal image is not in the map ({there.status}); "
                                "insert it (--insert-goal) to plan towards it")
        there = mapper.insert(goal, goal_source, camera)
        if there.vertex is None:
            raise PlanningError(f"the goal image cannot be inserted ({there.status})")
    return RoutePlan(here, there, plan(mapper.graph, here.vertex, there.vertex, min_weight=min_weight))
