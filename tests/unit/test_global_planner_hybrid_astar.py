"""hybrid_astar: the required finds (bay, three-point turn, detour), clear refusals, the output contract."""

import math

import numpy as np
import pytest

from benchmarks.global_bench import BAY, BAY_GOAL, HALL_GAP, box, cases, run
from common.scenario import World
from common.schemas import PlanRequest, Pose2D, Region
from services.global_planner.core import plan
from services.global_planner.footprint import footprint_clearance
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


# -- the replan case: a vehicle stopped by a blockage starts close in front of it ---------------------------
# The route round the blockage keeps at least this from the world. Why 0.3 m: the suite's tiles inflate
# obstacles by 0.3 m, so the local planner's obstacle cost starts there and a route that keeps it is tracked
# without being pushed off; it also covers what was measured between the plan and the drive in
# eval_blocked_corridor (up to 0.22 m path deviation, a 0.05 m tile's half cell, ~0.03 m localization error).
# The planner prefers 0.5 m (preferred_clearance_m) where the gap has room: a 2.0 m gap leaves the 0.6 m AMR
# 0.7 m each side, a 1.5 m gap 0.45 m.
REPLAN_CLEARANCE_M = 0.3
REPLAN_BUDGET = 2000  # a tenth of the default max_expansions (the search spent all 20,000 before)


def wall_replan():
    """The AMR stopped 0.45 m before the wall of the detour hall (a 1.5 m gap at its north end)."""
    front = CASES["detour"].vehicle.front_m
    x = 5.9 - 0.45 - front
    return PlanRequest(vehicle="v", route_id="r", start=Pose2D(x=x, y=0.0, psi=0.0), strategy="hybrid_astar",
                       waypoints=[Pose2D(x=11.0, y=0.0)], avoid=[Region(x=x + 0.5, y=0.0, radius_m=0.5)])


@pytest.mark.parametrize("world_of, request_of, gap_y", [
    (lambda: PlannerWorld(CASES["blocked_replan"].world), lambda: CASES["blocked_replan"].request, 0.5),
    (lambda: PlannerWorld(HALL_GAP), wall_replan, 1.5),
], ids=["pallets_2m_gap", "wall_1.5m_gap"])
def test_a_replan_from_0_45_m_before_a_wall_keeps_a_margin_within_the_budget(world_of, request_of, gap_y):
    amr, world, req = CASES["blocked_replan"].vehicle, world_of(), request_of()
    out = plan(req, amr, PlannerParams(max_expansions=REPLAN_BUDGET), world)
    assert out.ok, out.reason
    static = world.raster(validation_resolution(amr))
    assert path_problems(out.path, amr, PlannerParams(), static) == []
    p = out.path
    assert p.direction[0] == -1, "backs away first: the blocked disk is just ahead"
    assert max(p.y) > gap_y + amr.width_m / 2, "through the gap"
    clear = footprint_clearance(static, amr, p.x, p.y, p.psi)
    assert clear.min() >= REPLAN_CLEARANCE_M


def test_the_route_round_keeps_more_than_the_search_minimum_where_there_is_room():
    """Without the proximity cost the same replan hugs the pallets at the search's minimum (~0.25 m)."""
    case = CASES["blocked_replan"]
    world = case.planner_world()
    static = world.raster(validation_resolution(case.vehicle))
    clear = {}
    for cost in (0.0, PlannerParams().clearance_cost):
        out = plan(case.request, case.vehicle, PlannerParams(clearance_cost=cost), world)
        assert out.ok, out.reason
        p = out.path
        clear[cost] = footprint_clearance(static, case.vehicle, p.x, p.y, p.psi).min()
    assert clear[PlannerParams().clearance_cost] > clear[0.0] + 0.05


def test_the_last_waypoint_is_reached_along_a_straight():
    """The AMR arrived 0.3 rad off when the path turned in its last 0.18 m: the last final_straight_m is
    straight on the goal's heading (forward in the open, in reverse into the bay)."""
    for name, direction in (("blocked_replan", 1), ("bay", -1)):
        case = CASES[name]
        out = run(case, case.planner_world())
        assert out.ok, out.reason
        p = out.path
        s = np.concatenate([[0.0], np.cumsum(np.hypot(np.diff(p.x), np.diff(p.y)))])
        tail = s >= s[-1] - PlannerParams().final_straight_m + 1e-6
        assert np.allclose(np.asarray(p.kappa)[tail], 0.0)
        assert np.allclose(np.cos(np.asarray(p.psi)[tail] - p.psi[-1]), 1.0)
        assert set(np.asarray(p.direction)[tail]) == {direction}


# -- a leading waypoint already reached (strategies/reached.py, the rule waypoints uses) ------------------------
OPEN = World(bounds=(-5.0, -5.0, 15.0, 5.0))


def open_plan(start, waypoints, **params):
    amr = CASES["detour"].vehicle
    req = PlanRequest(vehicle="v", route_id="r", start=Pose2D(*start), strategy="hybrid_astar",
                      waypoints=[Pose2D(*w) for w in waypoints])
    out = plan(req, amr, PlannerParams(**params), PlannerWorld(OPEN))
    assert out.ok, out.reason
    return out.path


@pytest.mark.parametrize("start", [(0.05, 0.03, 0.0), (0.0, 0.0, 0.0), (0.6, -0.4, 0.1), (3.0, 0.4, 0.0)],
                         ids=["a_few_cm_off", "on_it", "within_1m", "passed_along_the_next_leg"])
def test_a_first_waypoint_the_start_has_reached_is_dropped(start):
    """A route listing the start first (scenarios/README.md): no wiggle back to it, no cusp."""
    p = open_plan(start, [(0.0, 0.0), (10.0, 0.0)])
    assert set(p.direction) == {1}
    assert (p.x[0], p.y[0]) == pytest.approx(start[:2])
    assert (p.x[-1], p.y[-1]) == pytest.approx((10.0, 0.0), abs=1e-6)
    assert min(p.x) >= start[0] - 1e-6  # never back towards the dropped waypoint


def test_a_first_waypoint_beyond_the_reach_is_kept():
    p = open_plan((-1.5, 0.0, 0.0), [(0.0, 1.0), (10.0, 0.0)])
    near = np.hypot(np.asarray(p.x), np.asarray(p.y) - 1.0)
    assert near.min() < 1e-6


def test_waypoint_reached_m_zero_keeps_even_a_close_first_waypoint():
    p = open_plan((0.3, 0.0, 0.0), [(0.0, 0.0, 0.0), (10.0, 0.0)], waypoint_reached_m=0.0)
    assert min(np.hypot(np.asarray(p.x), np.asarray(p.y))) < 1e-6
    assert -1 in p.direction  # back to it, as asked


def test_the_last_waypoint_is_never_dropped():
    p = open_plan((0.5, 0.0, 0.0), [(0.0, 0.0, 0.0)])
    assert (p.x[-1], p.y[-1]) == pytest.approx((0.0, 0.0), abs=1e-6)
    assert set(p.direction) == {-1}


def test_both_strategies_drop_the_same_leading_waypoints():
    """One rule (reached.first_unreached): the waypoints strategy's path starts the same way."""
    amr = CASES["detour"].vehicle
    for start in ((0.05, 0.03, 0.0), (3.0, 0.4, 0.0)):
        req = PlanRequest(vehicle="v", route_id="r", start=Pose2D(*start), strategy="waypoints",
                          waypoints=[Pose2D(0.0, 0.0), Pose2D(10.0, 0.0)])
        out = plan(req, amr, world=PlannerWorld(OPEN))
        assert out.ok and set(out.path.direction) == {1}


# -- the planning radius: comfortable, with a tighter fallback --------------------------------------------------
def max_steering_curvature(path) -> float:
    return float(np.abs(np.asarray(path.kappa)).max())


def test_the_search_plans_at_the_comfortable_radius_where_a_path_exists():
    """The bay is planned at min turning radius x search_turn_radius_margin: the tightest arc leaves the
    tracker steering headroom (tan(delta) at 1/1.25 of the lock's)."""
    case = CASES["bay"]
    params = PlannerParams()
    out = run(case, case.planner_world())
    contract_holds(out, case, case.planner_world())
    assert out.stats["turn_radius_margin"] == params.search_turn_radius_margin and out.stats["radius_fallbacks"] == 0
    r = case.vehicle.min_turn_radius_m * params.search_turn_radius_margin
    assert max_steering_curvature(out.path) <= 1.0 / r + 1e-9


def test_no_path_at_the_comfortable_radius_falls_back_to_the_tighter_one():
    """A forward-only U-turn in a 2.8 m corridor fits at 1.05 x R_min, not at 1.25: refused without the
    fallback, planned with it, at the fallback's curvature."""
    case = CASES["uturn_fallback"]
    comfortable = PlannerParams(search_turn_radius_fallback_margin=PlannerParams().search_turn_radius_margin)
    refused = run(case, case.planner_world(), comfortable)
    assert not refused.ok and "unreachable" in refused.reason
    out = run(case, case.planner_world())
    contract_holds(out, case, case.planner_world())
    fallback = PlannerParams().search_turn_radius_fallback_margin
    assert out.stats["turn_radius_margin"] == fallback and out.stats["radius_fallbacks"] == 1
    assert max_steering_curvature(out.path) == pytest.approx(1.0 / (case.vehicle.min_turn_radius_m * fallback))
    assert set(out.path.direction) == {1}


def test_a_turn_that_needs_many_cusps_at_the_comfortable_radius_takes_the_tighter_one():
    """In the 2.0 m dead end the comfortable radius turns round in five points, the fallback in three."""
    case = CASES["dead_end"]
    five = run(case, case.planner_world(), PlannerParams(search_turn_radius_fallback_margin=1.25))
    assert five.ok and five.stats["direction_changes"] == 4
    out = run(case, case.planner_world())
    assert out.ok and out.stats["direction_changes"] == 2 and out.stats["radius_fallbacks"] == 1


def test_both_radii_failing_name_both_reasons():
    case = CASES["unreachable"]
    out = run(case, case.planner_world())
    assert not out.ok and "at 1.25 x R_min" in out.reason and "at 1.05 x R_min" in out.reason


def test_a_fallback_wider_than_the_comfortable_radius_is_a_config_error():
    import msgspec

    with pytest.raises(msgspec.ValidationError, match="search_turn_radius_fallback_margin"):
        msgspec.convert({"search_turn_radius_margin": 1.1, "search_turn_radius_fallback_margin": 1.2}, PlannerParams)
    assert PlannerParams(search_turn_radius_fallback_margin=1.25).search_turn_radius_margins() == (1.25,)


# -- a start nearer the world than the search goes: leave it the way it came --------------------------------------
def stuck_in_the_bay_mouth(gap_m: float = 0.03):
    """The parking robot held beside the west car, reversing in 0.12 rad skewed, its footprint gap_m from it."""
    case = CASES["bay"]
    world = case.planner_world()
    static = world.raster(validation_resolution(case.vehicle))
    psi, y = -math.pi / 2 + 0.12, 8.0
    xs = np.arange(13.9, 15.5, 0.005)
    clear = footprint_clearance(static, case.vehicle, xs, np.full_like(xs, y), np.full_like(xs, psi))
    x = float(xs[np.argmax(clear >= gap_m)])
    req = PlanRequest(vehicle="v", route_id="r", start=Pose2D(x=x, y=y, psi=psi), strategy="hybrid_astar",
                      waypoints=[Pose2D(*BAY_GOAL)])
    return case, world, static, req


def test_a_replan_from_closer_than_the_margin_leaves_the_way_it_came_then_parks():
    case, world, static, req = stuck_in_the_bay_mouth()
    start_clear = footprint_clearance(static, case.vehicle, [req.start.x], [req.start.y], [req.start.psi])[0]
    assert 0.0 < start_clear < PlannerParams().clearance_margin_m
    out = plan(req, case.vehicle, PlannerParams(), world)
    contract_holds(out, case, world)
    p = out.path
    assert p.direction[0] == 1 and out.stats["escape_m"] > 0.0  # out of the bay first: it came in reversing
    first = [i for i, s in enumerate(p.segment_id) if s == 0]
    clear = footprint_clearance(static, case.vehicle, np.take(p.x, first), np.take(p.y, first), np.take(p.psi, first))
    assert clear.min() >= start_clear - static.resolution_m  # never nearer than it stood
    assert (p.x[-1], p.y[-1]) == pytest.approx(BAY_GOAL[:2], abs=1e-6) and p.direction[-1] == -1


def test_a_start_overlapping_the_world_is_still_refused():
    case, world, _static, req = stuck_in_the_bay_mouth()
    import msgspec

    inside = msgspec.structs.replace(req, start=msgspec.structs.replace(req.start, x=req.start.x - 0.2))
    out = plan(inside, case.vehicle, PlannerParams(), world)
    assert not out.ok and "start" in out.reason and "inside an obstacle" in out.reason


def test_the_contract_refuses_a_near_start_that_closes_in():
    """A path may start nearer than the margin only to leave: one that comes nearer still breaks the contract."""
    from services.global_planner.validate import leaving_problem

    assert leaving_problem(np.array([0.03, 0.03, 0.05, 0.08]), 0.1) == []
    assert "nearer than the path's start" in leaving_problem(np.array([0.3, 0.25, 0.15]), 0.1)[0]
    assert "overlaps the world" in leaving_problem(np.array([0.03, 0.0]), 0.1)[0]
