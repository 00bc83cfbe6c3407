"""coverage and route_graph: the output contract, headland turns, covered fraction, lane routes; `auto`;
bad requests (an open polygon, a non-convex field, an unconnected stop) refused naming the problem."""

import itertools
import math

import msgspec
import numpy as np
import pytest

from benchmarks.global_bench import FIELD, cases, run
from common.scenario import World
from common.schemas import PlanRequest, Pose2D
from services.global_planner.core import choose_strategy, plan
from services.global_planner.strategies.base import PlannerParams
from services.global_planner.strategies.coverage import inset
from services.global_planner.validate import path_problems, validation_resolution
from common.lane_graph import GraphEdge, GraphNode, RouteGraph
from services.global_planner.world_view import PlannerWorld

CASES = cases()
COVER = CASES["coverage"]
GRAPH = CASES["route_graph"]


@pytest.fixture(scope="module")
def field_world():
    return COVER.planner_world()


def cover(world, **changes):
    return plan(msgspec.structs.replace(COVER.request, **changes), COVER.vehicle, world=world)


def contract(out, vehicle, world):
    assert out.ok, out.reason
    assert path_problems(out.path, vehicle, PlannerParams(), world.raster(validation_resolution(vehicle))) == []


def runs(path):
    return [(d, len(list(g))) for d, g in itertools.groupby(path.direction)]


def test_rows_closer_than_twice_the_turning_radius_get_fishtail_turns(field_world):
    out = cover(field_world)  # 6 m swaths; the tractor's 2R is about 8 m
    contract(out, COVER.vehicle, field_world)
    assert out.stats["rows"] >= 8
    assert -1 in out.path.direction  # each headland turn has its reverse leg
    assert 0.4 < out.stats["covered_fraction"] <= 1.0
    assert out.stats["path_length_m"] > 0.9 * out.stats["rows"] * 80


def test_rows_at_least_twice_the_turning_radius_apart_get_forward_loop_turns(field_world):
    out = cover(field_world, implement_width_m=10.0)
    contract(out, COVER.vehicle, field_world)
    # Every turn but maybe the last (the narrower closing row) is driven forward.
    reverse_runs = [r for r in runs(out.path) if r[0] == -1]
    assert len(reverse_runs) <= 2


def test_no_headland_covers_more_of_the_field_than_a_wide_one(field_world):
    wide = cover(field_world, headland_m=20.0)
    narrow = cover(field_world, headland_m=12.0)
    assert wide.ok and narrow.ok
    assert narrow.stats["covered_fraction"] > wide.stats["covered_fraction"]


@pytest.mark.parametrize("changes, words", [
    (dict(waypoints=[Pose2D(x=x, y=y) for x, y in FIELD[:-1]]), "does not close"),
    (dict(waypoints=[Pose2D(x=x, y=y) for x, y in [(0, 0), (60, 0), (30, 10), (60, 40), (0, 40), (0, 0)]]),
     "not convex"),
    (dict(implement_width_m=None, strategy="coverage"), "implement_width_m is needed"),
    (dict(headland_m=45.0), "leaves no field"),
    (dict(headland_m=1.0), "does not fit in the field"),
])
def test_bad_coverage_requests_are_refused_naming_the_problem(field_world, changes, words):
    out = cover(field_world, **changes)
    assert not out.ok and words in out.reason


def test_inset_of_a_square():
    sq = np.array([(0.0, 0.0), (10.0, 0.0), (10.0, 10.0), (0.0, 10.0)])
    got = inset(sq, 2.0)
    assert sorted(map(tuple, np.round(got, 9))) == [(2.0, 2.0), (2.0, 8.0), (8.0, 2.0), (8.0, 8.0)]


def test_route_graph_takes_the_shortest_lanes_and_keeps_clear():
    world = GRAPH.planner_world()
    out = run(GRAPH, world)
    contract(out, GRAPH.vehicle, world)
    p = out.path
    assert (p.x[-1], p.y[-1]) == pytest.approx((30.0, 10.0))
    # 30 m along the bottom aisle and 10 m up a cross aisle (fillets cut the corners).
    assert 38.0 < out.stats["path_length_m"] <= 40.0 + 1e-6


def test_route_graph_respects_one_way_lanes_and_refuses_unconnected_stops():
    nodes = [GraphNode(id="a", x=0.0, y=0.0), GraphNode(id="b", x=20.0, y=0.0), GraphNode(id="c", x=20.0, y=10.0),
             GraphNode(id="d", x=0.0, y=10.0)]
    ring = RouteGraph(nodes=nodes, edges=[GraphEdge(a="a", b="b", one_way=True), GraphEdge(a="b", b="c"),
                                          GraphEdge(a="c", b="d"), GraphEdge(a="d", b="a")])
    world = PlannerWorld(World(bounds=(-5.0, -5.0, 25.0, 15.0)), graph=ring)
    amr = GRAPH.vehicle
    back = PlanRequest(vehicle="v", route_id="r", start=Pose2D(x=15.0, y=0.0, psi=math.pi), strategy="route_graph",
                       waypoints=[Pose2D(x=5.0, y=0.0)])
    out = plan(back, amr, world=world)
    assert out.ok, out.reason
    assert max(out.path.y) > 9.0  # round the ring: the bottom lane is one way eastwards
    split = PlannerWorld(World(bounds=(-5.0, -5.0, 25.0, 15.0)),
                         graph=RouteGraph(nodes=nodes, edges=[GraphEdge(a="a", b="b"), GraphEdge(a="c", b="d")]))
    out = plan(msgspec.structs.replace(back, waypoints=[Pose2D(x=10.0, y=10.0)]), amr, world=split)
    assert not out.ok and "no route over the lane graph from start to waypoints[0]" in out.reason


def test_auto_picks_from_the_task():
    req = GRAPH.request
    assert choose_strategy(msgspec.structs.replace(req, implement_width_m=3.0), None) == "coverage"
    assert choose_strategy(req, GRAPH.planner_world()) == "route_graph"
    assert choose_strategy(req, PlannerWorld(World(bounds=(0.0, 0.0, 1.0, 1.0)))) == "hybrid_astar"
    assert choose_strategy(req, None) == "waypoints"
    out = plan(msgspec.structs.replace(CASES["detour"].request, strategy="auto"), CASES["detour"].vehicle,
               world=CASES["detour"].planner_world())
    assert out.ok and out.strategy == "hybrid_astar"


def straight_forward_runs(path) -> list[float]:
    """Lengths of the forward straight runs longer than a metre (the rows, with their run-in and run-out)."""
    out, start = [], None
    for i in range(len(path.x) + 1):
        on = i < len(path.x) and path.direction[i] == 1 and abs(path.kappa[i]) < 1e-9
        if on and start is None:
            start = i
        elif not on and start is not None:
            length = float(np.hypot(np.diff(path.x[start:i]), np.diff(path.y[start:i])).sum())
            if length > 1.0:
                out.append(length)
            start = None
    return out


def test_rows_are_entered_along_a_run_in_and_the_last_runs_out(field_world):
    """Each row starts after up to row_run_in_m of straight in the headland (the tracker settles off the turn
    before the implement starts), and the last row runs out as far (the vehicle comes to rest beyond it)."""
    run_in = PlannerParams().row_run_in_m
    bare = plan(COVER.request, COVER.vehicle, PlannerParams(row_run_in_m=0.0), field_world)
    out = cover(field_world)
    contract(out, COVER.vehicle, field_world)
    assert out.stats["covered_fraction"] == bare.stats["covered_fraction"]  # the rows themselves are the same
    n = int(out.stats["rows"])
    rows, rows_bare = straight_forward_runs(out.path)[-n:], straight_forward_runs(bare.path)[-n:]  # not the join
    extra = np.array(rows) - np.array(rows_bare)
    assert (extra >= run_in / 2 - 1e-6).all()  # at least the halved run-in fits
    assert extra[-1] >= extra[:-1].min() + run_in / 2 - 1e-6  # and the run-out after the last row


def test_turns_that_do_not_fit_at_the_comfortable_radius_use_the_tighter_one(field_world):
    """A forward-only tractor, 10 m swaths, a 10 m headland: its loop turns fit at 1.05 x R_min, not at 1.25."""
    forward = msgspec.structs.replace(COVER.vehicle, max_reverse_speed_mps=0.0)
    req = msgspec.structs.replace(COVER.request, implement_width_m=10.0, headland_m=10.0)
    comfortable = PlannerParams(search_turn_radius_fallback_margin=PlannerParams().search_turn_radius_margin)
    refused = plan(req, forward, comfortable, field_world)
    assert not refused.ok and "does not fit" in refused.reason
    out = plan(req, forward, PlannerParams(), field_world)
    contract(out, forward, field_world)
    assert out.stats["turn_radius_margin"] == PlannerParams().search_turn_radius_fallback_margin
    assert set(out.path.direction) == {1}
