"""hybrid_astar: the required finds (bay, three-point turn, detour), clear refusals, the output contract."""

import math

import numpy as np
import pytest

from benchmarks.global_bench import BAY, BAY_GOAL, HALL_GAP, box, cases, run
from common.scenario import World
from common.schemas import PlanRequest, Pose2D, Region
from services.global_planner.core import plan
from services.global_planner.strategies.base import PlannerParams
from services.global_planner.validate import path_problems, validation_resolution
from services.global_planner.world_view import PlannerWorld

CASES = cases()


def segments(path):
    """(direction, first index, last index) per segment."""
    out = []
    for i, (s, d) in enumerate(zip(path.segment_id, path.direction)):
        if not out or out[-1][0] != s:
            out.append([s, d, i, i])
        out[-1][3] = i
    return [(d, a, b) for _, d, a, b in out]


def contract_holds(outcome, case, world):
    assert outcome.ok, outcome.reason
    static = world.raster(validation_resolution(case.vehicle))
    assert path_problems(outcome.path, case.vehicle, PlannerParams(), static) == []


def test_parking_robot_reverses_into_the_bay_between_parked_cars():
    case = CASES["bay"]
    world = case.planner_world()
    out = run(case, world)
    contract_holds(out, case, world)
    p = out.path
    segs = segments(p)
    assert segs[-1][0] == -1, "the bay is entered in reverse"
    assert segs[0][0] == 1 and out.stats["direction_changes"] >= 1
    # Ends on the goal pose, inside the bay.
    assert (p.x[-1], p.y[-1]) == pytest.approx(BAY_GOAL[:2], abs=1e-6)
    assert math.cos(p.psi[-1] - BAY_GOAL[2]) == pytest.approx(1.0, abs=1e-6)
    x0, y0, x1, y1 = BAY
    _, first, last = segs[-1]
    inside = [(x, y) for x, y in zip(p.x[first:last + 1], p.y[first:last + 1]) if y > y0 + 1.0]
    assert inside and all(x0 < x < x1 for x, _ in inside)
    assert out.stats["expanded_nodes"] > 0 and out.stats["planning_time_ms"] > 0


def test_amr_makes_a_three_point_turn_in_the_dead_end_aisle():
    case = CASES["dead_end"]
    world = case.planner_world()
    out = run(case, world)
    contract_holds(out, case, world)
    p = out.path
    assert [d for d, _, _ in segments(p)] in ([1, -1, 1], [-1, 1, -1])  # three points: two cusps
    assert math.cos(p.psi[-1] - p.psi[0]) == pytest.approx(-1.0, abs=1e-6)  # turned round
    assert max(p.x) < 12.0 and min(p.x) > 0.0  # in the aisle, not out to the cross aisle


def test_detour_round_a_wall_when_a_way_round_exists():
    case = CASES["detour"]
    world = case.planner_world()
    out = run(case, world)
    contract_holds(out, case, world)
    p = out.path
    crossing = [y for x, y in zip(p.x, p.y) if 5.8 < x < 6.2]
    assert crossing and min(crossing) > 1.5  # through the gap north of the wall's end
    assert set(p.direction) == {1}


def test_no_way_round_is_a_clear_unreachable_refusal():
    case = CASES["unreachable"]
    out = run(case, case.planner_world())
    assert not out.ok and "unreachable" in out.reason and "waypoints[0]" in out.reason


def test_a_replan_routes_round_the_avoided_region():
    """The mission's replan after a blockage: the hall is open, the blocked disk sits on the straight line."""
    amr = CASES["detour"].vehicle
    world = PlannerWorld(World(bounds=(0.0, -3.0, 12.0, 3.0)))
    req = PlanRequest(vehicle="v", route_id="r", start=Pose2D(x=1.0, y=0.0, psi=0.0), strategy="hybrid_astar",
                      waypoints=[Pose2D(x=11.0, y=0.0, psi=0.0)], avoid=[Region(x=6.0, y=0.0, radius_m=1.0)])
    out = plan(req, amr, world=world)
    assert out.ok, out.reason
    d = np.hypot(np.asarray(out.path.x) - 6.0, np.asarray(out.path.y))
    assert d.min() >= 1.0


@pytest.mark.parametrize("goal, words", [
    ((6.0, -1.0, 0.0), "inside an obstacle"),
    ((6.0, 0.2, None), "waypoints[0]"),
])
def test_a_goal_inside_an_obstacle_is_refused(goal, words):
    amr = CASES["detour"].vehicle
    req = PlanRequest(vehicle="v", route_id="r", start=Pose2D(x=1.0, y=0.0, psi=0.0), strategy="hybrid_astar",
                      waypoints=[Pose2D(*goal)])
    out = plan(req, amr, world=PlannerWorld(HALL_GAP))
    assert not out.ok and words in out.reason and "inside an obstacle" in out.reason


def test_the_time_budget_bounds_a_hard_search():
    """A goal the search cannot reach in time is refused naming the budget, never a hang."""
    case = CASES["bay"]
    out = run(case, case.planner_world(), PlannerParams(max_expansions=100))
    assert not out.ok and "max_expansions=100" in out.reason and out.stats["expanded_nodes"] >= 100


def test_a_vehicle_that_cannot_reverse_plans_forward_only():
    import msgspec
    amr = msgspec.structs.replace(CASES["detour"].vehicle, max_reverse_speed_mps=0.0)
    world = PlannerWorld(World(bounds=(-5.0, -6.0, 15.0, 6.0), polygons=[box(5.9, -6.0, 6.1, 1.5)]))
    req = PlanRequest(vehicle="v", route_id="r", start=Pose2D(x=1.0, y=0.0, psi=0.0), strategy="hybrid_astar",
                      waypoints=[Pose2D(x=11.0, y=0.0, psi=math.pi)])
    out = plan(req, amr, world=world)
    assert out.ok, out.reason
    assert set(out.path.direction) == {1}


def test_the_time_budget_is_read_from_the_injected_clock():
    """A clock that runs fast spends the budget at once: a clear refusal naming it, not a hang."""
    ticks = iter(range(10**9))
    case = CASES["bay"]
    world = case.planner_world()
    out = plan(case.request, case.vehicle, PlannerParams(time_budget_s=5.0), world, clock=lambda: 10.0 * next(ticks))
    assert not out.ok and "time budget (5 s) ran out" in out.reason
    assert out.stats["planning_time_ms"] > 0


def test_legs_through_several_waypoints_join_into_one_path():
    """Each waypoint is a leg's goal; one without psi is reached heading along the line from the last pose."""
    amr = CASES["detour"].vehicle
    req = PlanRequest(vehicle="v", route_id="r", start=Pose2D(x=1.0, y=0.0, psi=0.0), strategy="hybrid_astar",
                      waypoints=[Pose2D(x=4.0, y=-1.5), Pose2D(x=11.0, y=0.0, psi=math.pi / 2)])
    world = PlannerWorld(HALL_GAP)
    out = plan(req, amr, world=world)
    assert out.ok, out.reason
    static = world.raster(validation_resolution(amr))
    assert path_problems(out.path, amr, PlannerParams(), static) == []
    p = out.path
    near = np.hypot(np.asarray(p.x) - 4.0, np.asarray(p.y) + 1.5)
    assert near.min() < 1e-6  # passes through the first waypoint exactly
    assert (p.x[-1], p.y[-1]) == pytest.approx((11.0, 0.0), abs=1e-6)
    assert math.cos(p.psi[-1] - math.pi / 2) == pytest.approx(1.0, abs=1e-6)
