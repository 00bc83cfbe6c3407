"""The `route_graph` strategy: the shortest route over the world's lane graph, densified.

The graph (common.lane_graph.RouteGraph: nodes, and lanes between them, optionally
one-way or costlier than their length) comes with the planner's world. The
start and each waypoint join the graph at the nearest point of the nearest
lane (a lane is entered or left part-way along it; a one-way lane only in its
direction). Between consecutive stops Dijkstra finds the cheapest lane
sequence; the resulting polyline (start, join point, nodes, leave point,
stop, ...) is densified by the `waypoints` strategy (fillets at
min turning radius x turn_radius_margin). An unconnected stop is refused
naming it.
"""

from __future__ import annotations

import heapq
import math
from dataclasses import replace

import numpy as np

from common.schemas import Pose2D
from services.global_planner.strategies import waypoints
from services.global_planner.strategies.base import DensePath, PlanError, StrategyInput
from common.lane_graph import RouteGraph

NAME = "route_graph"
SEES_WORLD = True


class _Index:
    """Node positions and the lanes as segments, built once per world."""

    def __init__(self, graph: RouteGraph) -> None:
        self.pos = {n.id: (n.x, n.y) for n in graph.nodes}
        self.edges = graph.edges
        self.adj: dict[str, list[tuple[str, float]]] = {n: [] for n in self.pos}
        for e in graph.edges:
            w = math.dist(self.pos[e.a], self.pos[e.b]) * e.cost_factor
            self.adj[e.a].append((e.b, w))
            if not e.one_way:
                self.adj[e.b].append((e.a, w))

    def join(self, x: float, y: float):
        """(edge index, parameter t along a->b, the point, its distance) of the lane nearest (x, y)."""
        best = None
        for i, e in enumerate(self.edges):
            a, b = np.array(self.pos[e.a]), np.array(self.pos[e.b])
            ab = b - a
            t = float(np.clip(np.dot(np.array([x, y]) - a, ab) / max(float(ab @ ab), 1e-12), 0.0, 1.0))
            p = a + t * ab
            d = math.dist((x, y), p)
            if best is None or d < best[3]:
                best = (i, t, (float(p[0]), float(p[1])), d)
        return best


def setup(world, vehicle, params):
    return _Index(world.graph) if world.graph is not None else None


def plan(inp: StrategyInput) -> DensePath:
    index: _Index | None = inp.context
    if index is None or not index.edges:
        raise PlanError("this planner's world has no route graph (give graph = 'FILE.toml' in --params)")
    stops = [(inp.start.x, inp.start.y)] + [(w.x, w.y) for w in inp.waypoints]
    names = ["start"] + [f"waypoints[{i}]" for i in range(len(inp.waypoints))]
    polyline = [stops[0]]
    for k in range(1, len(stops)):
        polyline += _route(index, stops[k - 1], stops[k], names[k - 1], names[k])[1:]
    cleaned = [polyline[0]]
    for p in polyline[1:]:
        if math.dist(p, cleaned[-1]) > 1e-6:
            cleaned.append(p)
    dense_inp = replace(inp, waypoints=[Pose2D(x=x, y=y) for x, y in cleaned[1:]],
                        directions=[1] * (len(cleaned) - 1))
    out = waypoints.plan(dense_inp)
    out.stats["route_points"] = float(len(cleaned))
    return out


def _route(index: _Index, a, b, a_name: str, b_name: str) -> list[tuple[float, float]]:
    """Polyline from point a to point b over the lanes (a and b included)."""
    ja, jb = index.join(*a), index.join(*b)
    ea, eb = index.edges[ja[0]], index.edges[jb[0]]
    # Virtual nodes: "@a" on a's lane, "@b" on b's lane, linked to their lane's ends.
    adj = {k: list(v) for k, v in index.adj.items()}
    adj["@a"], adj["@b"] = [], []

    def link(virtual: str, e, t: float, leaving: bool) -> None:
        pa, pb = index.pos[e.a], index.pos[e.b]
        length = math.dist(pa, pb) * e.cost_factor
        to_b, to_a = (1 - t) * length, t * length
        if leaving:  # from the virtual node onto the lane
            adj[virtual].append((e.b, to_b))
            if not e.one_way:
                adj[virtual].append((e.a, to_a))
        else:  # from the lane's ends to the virtual node
            adj[e.a].append((virtual, to_a))
            if not e.one_way:
                adj[e.b].append((virtual, to_b))

    link("@a", ea, ja[1], leaving=True)
    link("@b", eb, jb[1], leaving=False)
    if ja[0] == jb[0] and (not ea.one_way or jb[1] >= ja[1]):  # along one lane
        length = math.dist(index.pos[ea.a], index.pos[ea.b]) * ea.cost_factor
        adj["@a"].append(("@b", abs(jb[1] - ja[1]) * length))
    dist, prev = {"@a": 0.0}, {}
    heap = [(0.0, "@a")]
    while heap:
        d, n = heapq.heappop(heap)
        if n == "@b":
            break
        if d > dist.get(n, math.inf):
            continue
        for m, w in adj.get(n, []):
            nd = d + w
            if nd < dist.get(m, math.inf):
                dist[m], prev[m] = nd, n
                heapq.heappush(heap, (nd, m))
    if "@b" not in dist:
        raise PlanError(f"no route over the lane graph from {a_name} to {b_name} (one-way lanes or a graph in "
                        "separate pieces)")
    chain = ["@b"]
    while chain[-1] != "@a":
        chain.append(prev[chain[-1]])
    chain.reverse()
    points = {"@a": ja[2], "@b": jb[2], **index.pos}
    return [a] + [points[n] for n in chain] + [b]
