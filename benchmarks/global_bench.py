"""`steerstack bench global`: the global planner's strategies on their required cases, p50/p99 per case.

The cases (`CASES`) are the ones the unit tests require the strategies to
solve (tests/unit/test_global_planner_strategies.py imports them from here):
the parking robot reversing into a 2.4 x 5.0 m bay between parked cars, the
warehouse AMR turning round in a dead-end aisle (at the comfortable turning
radius that takes four cusps, at the fallback two), a forward-only U-turn
only the fallback radius fits (what a fallback costs: the comfortable search
first runs out of poses), a detour round a wall, a field coverage, a route-graph route, and the replan of a vehicle stopped 0.45 m before pallets across its
lane (eval_blocked_corridor's). Each case is planned `--repeat`
times on one world (its setups cached after the first plan, as in the
service); the bench prints planning time p50/p99 and the expanded nodes.
Targets (for reading the figures, never asserted): bay p50 <= 300 ms,
dead end p50 <= 1 s.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import dataclass

import msgspec
import numpy as np

from common.scenario import Polygon, World
from common.schemas import PlanRequest, Pose2D, Region
from common.vehicle import VehicleProfile, load_vehicle
from services.global_planner.core import PlanOutcome, plan
from services.global_planner.strategies.base import PlannerParams
from common.lane_graph import GraphEdge, GraphNode, RouteGraph
from services.global_planner.world_view import PlannerWorld


def box(x0: float, y0: float, x1: float, y1: float) -> Polygon:
    return Polygon(points=[(x0, y0), (x1, y0), (x1, y1), (x0, y1)])


@dataclass(frozen=True)
class Case:
    name: str
    vehicle: VehicleProfile
    world: World
    request: PlanRequest
    graph: RouteGraph | None = None

    def planner_world(self) -> PlannerWorld:
        return PlannerWorld(self.world, graph=self.graph)


def _req(start, goals, strategy, **kw) -> PlanRequest:
    return PlanRequest(vehicle="v", route_id="r", start=Pose2D(*start), strategy=strategy,
                       waypoints=[Pose2D(*g) for g in goals], **kw)


# Parking garage: aisle y 0..7 (wall at y = 0), bays 2.4 m wide and 5.0 m deep north of it (y 7..12), a wall
# behind them; the free bay spans x 13.8..16.2, parked cars 1.8 x 4.5 m fill the bays either side.
BAY = (13.8, 7.0, 16.2, 12.0)
PARKED = [box(cx - 0.9, 7.3, cx + 0.9, 11.8) for cx in (8.2, 10.6, 12.6, 17.4, 19.8, 22.2)]
PARKING = World(bounds=(0.0, 0.0, 30.0, 12.2), polygons=PARKED)
# The car ends centred in the bay, nose to the aisle: rear axle 0.7 m from its rear bumper at y = 11.7.
BAY_GOAL = (15.0, 11.0, -math.pi / 2)

# Dead-end aisle, 2.0 m between shelves, closed at x = 12; a cross aisle at x < 0.
AISLE_W = 2.0
DEAD_END = World(bounds=(-3.0, -3.0, 12.0, AISLE_W + 3.0),
                 polygons=[box(0.0, -3.0, 12.0, 0.0), box(0.0, AISLE_W, 12.0, AISLE_W + 3.0)])

# A corridor 2.8 m wide, open at neither end, for an AMR that cannot reverse: a forward U-turn fits at 1.05 x
# R_min but not at the comfortable 1.25 (the search's fallback radius, and what it costs).
UTURN_W = 2.8
UTURN = World(bounds=(-1.0, -1.0, 12.0, UTURN_W + 1.0),
              polygons=[box(-1.0, -1.0, 12.0, 0.0), box(-1.0, UTURN_W, 12.0, UTURN_W + 1.0)])

# A hall with a wall across the straight route; a 1.5 m gap at its north end (or none).
HALL_GAP = World(bounds=(0.0, -3.0, 12.0, 3.0), polygons=[box(5.9, -3.0, 6.1, 1.5)])
HALL_SHUT = World(bounds=(0.0, -3.0, 12.0, 3.0), polygons=[box(5.9, -3.0, 6.1, 3.0)])

# A 5 m corridor (y -2.5..2.5) with pallets across its south lane leaving a 2.0 m gap at the north wall
# (eval_blocked_corridor's world); the AMR stopped with 'blocked' on the lane at y = -1, its front 0.45 m
# from the pallets, and the mission asks round the blocked disk just ahead of it.
PALLETS = box(10.0, -2.5, 11.2, 0.5)
CORRIDOR = World(bounds=(-2.0, -2.5, 24.0, 2.5), polygons=[PALLETS, box(4.0, 2.1, 4.4, 2.5), box(16.0, 2.1, 16.4, 2.5)])
BLOCKED_START = (8.9, -1.0, 0.0)
BLOCKED_AT = Region(x=9.4, y=-1.0, radius_m=0.5)

# A convex field for the tractor (the field is open ground: the world's bounds are around it).
FIELD = [(0.0, 0.0), (120.0, 0.0), (126.0, 80.0), (0.0, 76.0), (0.0, 0.0)]
FIELD_WORLD = World(bounds=(-10.0, -10.0, 136.0, 90.0))

# Warehouse aisles: a ladder of two long aisles joined by three cross aisles.
GRAPH = RouteGraph(
    nodes=[GraphNode(id=n, x=x, y=y) for n, x, y in (
        ("a0", 0.0, 0.0), ("a1", 15.0, 0.0), ("a2", 30.0, 0.0),
        ("b0", 0.0, 10.0), ("b1", 15.0, 10.0), ("b2", 30.0, 10.0))],
    edges=[GraphEdge(a=a, b=b) for a, b in (("a0", "a1"), ("a1", "a2"), ("b0", "b1"), ("b1", "b2"),
                                             ("a0", "b0"), ("a1", "b1"), ("a2", "b2"))],
)
WAREHOUSE = World(bounds=(-3.0, -3.0, 33.0, 13.0), polygons=[box(2.0, 2.0, 13.0, 8.0), box(17.0, 2.0, 28.0, 8.0)])


def cases() -> dict[str, Case]:
    robot, amr, tractor = load_vehicle("parking_robot"), load_vehicle("warehouse_amr"), load_vehicle("tractor")
    forward_amr = msgspec.structs.replace(amr, max_reverse_speed_mps=0.0)
    return {c.name: c for c in (
        Case("bay", robot, PARKING, _req((4.0, 3.5, 0.0), [BAY_GOAL], "hybrid_astar")),
        Case("dead_end", amr, DEAD_END, _req((10.0, AISLE_W / 2, 0.0), [(9.5, AISLE_W / 2, math.pi)],
                                             "hybrid_astar")),
        Case("uturn_fallback", forward_amr, UTURN, _req((6.0, UTURN_W / 2, 0.0), [(3.0, UTURN_W / 2, math.pi)],
                                                        "hybrid_astar")),
        Case("detour", amr, HALL_GAP, _req((1.0, 0.0, 0.0), [(11.0, 0.0, 0.0)], "hybrid_astar")),
        Case("blocked_replan", amr, CORRIDOR, _req(BLOCKED_START, [(22.0, -1.0)], "hybrid_astar",
                                                   avoid=[BLOCKED_AT])),
        Case("unreachable", amr, HALL_SHUT, _req((1.0, 0.0, 0.0), [(11.0, 0.0, 0.0)], "hybrid_astar")),
        Case("coverage", tractor, FIELD_WORLD, _req((0.0, -5.0, 0.0), FIELD, "coverage", implement_width_m=6.0,
                                                    headland_m=12.0)),
        Case("route_graph", amr, WAREHOUSE, _req((0.0, 0.0, 0.0), [(30.0, 10.0)], "route_graph"), GRAPH),
    )}


def run(case: Case, world: PlannerWorld, params: PlannerParams = PlannerParams()) -> PlanOutcome:
    return plan(case.request, case.vehicle, params, world, time.monotonic)


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="steerstack bench global", description=__doc__.splitlines()[0])
    ap.add_argument("--repeat", type=int, default=20, help="plans per case (default 20)")
    ap.add_argument("--case", action="append", help="only these cases (default: all)")
    ap.add_argument("--json", action="store_true", help="one JSON object instead of the table")
    args = ap.parse_args(argv)
    known = cases()
    names = args.case or list(known)
    unknown = [n for n in names if n not in known]
    if unknown:
        print(f"unknown case(s) {', '.join(unknown)}; known: {', '.join(known)}", file=sys.stderr)
        return 2
    results = {}
    for name in names:
        case = known[name]
        world = case.planner_world()
        run(case, world)  # setups, rasters and compiled kernels: once per world, as in the service
        times, outcome = [], None
        for _ in range(args.repeat):
            t0 = time.perf_counter()
            outcome = run(case, world)
            times.append((time.perf_counter() - t0) * 1e3)
        results[name] = {
            "ok": outcome.ok, "reason": outcome.reason[:120],
            "p50_ms": float(np.percentile(times, 50)), "p99_ms": float(np.percentile(times, 99)),
            **{k: v for k, v in outcome.stats.items() if k != "planning_time_ms"},
        }
    if args.json:
        print(json.dumps(results, indent=2))
        return 0
    print(f"{'case':<12} {'ok':<5} {'p50 ms':>8} {'p99 ms':>8}  stats")
    for name, r in results.items():
        extra = ", ".join(f"{k}={v:g}" for k, v in r.items() if k not in ("ok", "reason", "p50_ms", "p99_ms"))
        print(f"{name:<12} {str(r['ok']):<5} {r['p50_ms']:8.1f} {r['p99_ms']:8.1f}  {extra}")
        if not r["ok"]:
            print(f"{'':<12} reason: {r['reason']}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
