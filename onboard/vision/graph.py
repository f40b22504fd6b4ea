"""The appearance graph G = (V, E) of paper IV-A, on networkx.

A vertex is an image (a place seen from a pose); an undirected edge joins two vertices whose
images are sufficiently similar, weighted by w_ij = the number of matches supporting the
two-view geometry between them (RANSAC inliers, paper IV-B.1). No metric information is kept.
"""

from __future__ import annotations

from collections.abc import Iterable

import networkx as nx


class AppearanceGraph:
    """Vertices carry their source name; edges carry ``weight`` = inliers."""

    def __init__(self) -> None:
        self.g: nx.Graph = nx.Graph()

    def add_vertex(self, vertex: int, source: str = "") -> None:
        self.g.add_node(vertex, source=source)

    def add_edge(self, a: int, b: int, inliers: int) -> None:
        """Join a and b; a stronger similarity found later replaces a weaker one."""
        if a == b:
            raise ValueError(f"edge {a}-{b}: a vertex is not joined to itself")
        if self.g.has_edge(a, b) and self.g[a][b]["weight"] >= inliers:
            return
        self.g.add_edge(a, b, weight=int(inliers))

    def add_edges(self, edges: Iterable[tuple[int, int, int]]) -> None:
        for a, b, w in edges:
            self.add_edge(a, b, w)

    def weight(self, a: int, b: int) -> int | None:
        return int(self.g[a][b]["weight"]) if self.g.has_edge(a, b) else None

    def neighbours(self, vertex: int) -> list[int]:
        return sorted(self.g.neighbors(vertex)) if vertex in self.g else []

    def __contains__(self, vertex: object) -> bool:
        return vertex in self.g

    def __len__(self) -> int:
        return int(self.g.number_of_nodes())

    @property
    def n_edges(self) -> int:
        return int(self.g.number_of_edges())

    def edges(self) -> list[tuple[int, int, int]]:
        return [(int(a), int(b), int(d["weight"])) for a, b, d in self.g.edges(data=True)]

    def components(self) -> int:
        return int(nx.number_connected_components(self.g)) if len(self) else 0
