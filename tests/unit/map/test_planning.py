"""Dijkstra in appearance space, cost 1/w (paper IV-C)."""

from __future__ import annotations

import pytest

from onboard.errors import PlanningError
from onboard.vision.graph import AppearanceGraph
from onboard.vision.planning import plan


def _graph() -> AppearanceGraph:
    g = AppearanceGraph()
    for v in range(7):
        g.add_vertex(v, f"img{v}")
    # 0-1-2-3 strong chain, 0-3 a weak shortcut, 4-5 apart, 6 alone
    g.add_edges([(0, 1, 100), (1, 2, 100), (2, 3, 100), (0, 3, 20), (4, 5, 50)])
    return g


def test_prefers_well_matched_images_over_fewer_hops() -> None:
    p = plan(_graph(), 0, 3)
    assert p.path == [0, 1, 2, 3]  # 3/100 = 0.03 < 1/20 = 0.05
    assert p.cost == pytest.approx(0.03)


def test_a_weak_edge_wins_when_it_is_the_cheaper_sum() -> None:
    g = _graph()
    g.add_edge(0, 3, 40)  # stronger similarity found later replaces the weak one: 1/40 < 0.03
    assert plan(g, 0, 3).path == [0, 3] and g.weight(0, 3) == 40
    g.add_edge(0, 3, 10)  # a weaker one does not
    assert g.weight(0, 3) == 40


def test_same_vertex_is_a_zero_cost_plan() -> None:
    p = plan(_graph(), 2, 2)
    assert p.path == [2] and p.cost == 0.0


def test_unreachable_and_unknown_goals_are_clear_errors() -> None:
    with pytest.raises(PlanningError, match="goal vertex 5 is unreachable from vertex 0"):
        plan(_graph(), 0, 5)
    with pytest.raises(PlanningError, match="goal vertex 9 is not in the map"):
        plan(_graph(), 0, 9)
    with pytest.raises(ValueError):
        _graph().add_edge(1, 1, 5)


def test_min_weight_keeps_the_servo_on_strong_edges_and_falls_back_when_it_must() -> None:
    g = _graph()
    g.add_edge(0, 3, 40)  # the paper's cost takes this one hop (1/40 < 3/100)
    assert plan(g, 0, 3).path == [0, 3]
    assert plan(g, 0, 3, min_weight=50).path == [0, 1, 2, 3]
    g.add_vertex(7, "img7")
    g.add_edge(3, 7, 30)  # the only way to 7 is weak: taken rather than no plan, and only that one
    p = plan(g, 0, 7, min_weight=50)
    assert p.path == [0, 1, 2, 3, 7] and p.cost == pytest.approx(0.03 + 1 / 30)  # reported in 1/w
    with pytest.raises(PlanningError, match="goal vertex 5 is unreachable"):
        plan(g, 0, 5, min_weight=50)


def test_avoided_vertices_are_planned_around_and_crossed_only_when_the_goal_needs_them() -> None:
    g = _graph()
    assert plan(g, 0, 3, avoid=frozenset({1})).path == [0, 3]  # the weak shortcut rather than vertex 1
    g.add_vertex(7, "img7")
    g.add_edge(3, 7, 100)
    p = plan(g, 0, 7, avoid=frozenset({3}))  # the only way to 7 is through 3: taken, cost still in 1/w
    assert p.path == [0, 1, 2, 3, 7] and p.cost == pytest.approx(0.04)
    assert plan(g, 0, 3, avoid=frozenset({0, 3})).path == [0, 1, 2, 3]  # start and goal are never avoided
