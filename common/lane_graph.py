"""A lane or aisle network: nodes and the lanes between them (a scenario's `[world.graph]`, or a graph file).

The `route_graph` global planner strategy routes over it; it is part of the
static world because a site's lanes are as fixed as its walls.
"""

from __future__ import annotations

from pathlib import Path
from typing import Annotated

import msgspec
from msgspec import Meta

from common.config import load_toml


class GraphNode(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    id: str
    x: float
    y: float


class GraphEdge(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """A lane or aisle between two nodes; `one_way` lanes run from `a` to `b` only."""

    a: str
    b: str
    one_way: bool = False
    # Cost factor of driving it (a slow lane costs more than its length).
    cost_factor: Annotated[float, Meta(ge=1.0, le=100.0)] = 1.0


class RouteGraph(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    nodes: list[GraphNode]
    edges: list[GraphEdge]

    def __post_init__(self) -> None:
        ids = [n.id for n in self.nodes]
        if len(set(ids)) != len(ids):
            raise ValueError("graph.nodes: node ids must be unique")
        known = set(ids)
        for i, e in enumerate(self.edges):
            for end in (e.a, e.b):
                if end not in known:
                    raise ValueError(f"graph.edges[{i}]: unknown node {end!r}")
            if e.a == e.b:
                raise ValueError(f"graph.edges[{i}]: an edge from {e.a!r} to itself")


class GraphFile(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    graph: RouteGraph


def load_graph(path: str | Path) -> RouteGraph:
    return load_toml(Path(path), GraphFile).graph
