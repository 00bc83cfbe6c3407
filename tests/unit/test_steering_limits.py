"""Steering at speed: the fan's return side (Stage 5) and the steering-settle speed limit (Stage 3) of
docs/paper-readings.md, with hand-computed values, and the corner exit they were made for (a utility truck at
full lock accelerating out of a corner overshot its route by 4 m in a live run)."""

from __future__ import annotations

import math

import pytest

from common.vehicle import load_vehicle
from services.local_planner.core import Planner, PlannerState
from services.local_planner.core.candidates import candidate_rates, return_rate_bound
from services.local_planner.core.longitudinal import pursuit_curvature, steering_settle_limit
from services.vehicle_sim.plant import PlantState, step_plant
from tests import factories as F


def test_full_lock_to_straight_on_the_utility_truck():
    # All back toward straight: a = (0.15 + 0.55 / 0.3) |d kappa|, |d kappa| = tan(0.55) / 3.0 = 0.2043684,
    # T = 1.9833333, a = 0.4053307, b = 0: v = 2 * 0.2 / 0.4053307 = 0.986849.
    v = steering_settle_limit(0.55, 0.0, 3.0, 0.55, 0.3, 0.3, 3.0, 0.15, 0.2)
    assert v == pytest.approx(0.986849, rel=1e-5)


def test_steering_away_from_straight_is_slower_at_speed_and_the_root_says_so():
    # From 0 to the goal's curvature 0.1 on a 2 m wheelbase: delta_goal = atan(0.2) = 0.19739556, all away
    # from straight at u0 (1 - v / v_top), u0 = 0.5, v_top = 4, no lag: a = 0, b = 0.19739556 / 0.5 * 0.1
    # = 0.039479112, e = 0.2: v = e / (b + e / v_top) = 0.2 / (0.039479112 + 0.05) = 2.235159.
    v = steering_settle_limit(0.0, 0.1, 2.0, 0.6, 0.5, 0.5, 4.0, 0.0, 0.1)
    assert v == pytest.approx(2.235159, rel=1e-6)
    # That speed leaves exactly the tolerance: v T(v) |d kappa| / 2 = 0.1.
    t = 0.19739556 / (0.5 * (1.0 - v / 4.0))
    assert v * t * 0.1 / 2.0 == pytest.approx(0.1, rel=1e-6)


def test_through_straight_both_parts_count():
    # +0.2 -> -0.2 (wheelbase 2.5): back 0.2 at 0.4 (0.5 s) plus lag 0.1, away 0.2 at 0.4 (1 - v / 5);
    # |d kappa| = 2 tan(0.2) / 2.5 = 0.16216; a = 0.6 * 0.16216, b = 0.5 * 0.16216, e = 0.3, q = a + b + e / 5;
    # v = (q - sqrt(q^2 - 4 a e / 5)) / (2 a / 5).
    dk = 2 * math.tan(0.2) / 2.5
    a, b, e = 0.6 * dk, 0.5 * dk, 0.3
    q = a + b + e / 5
    expected = (q - math.sqrt(q * q - 4 * a * e / 5)) / (2 * a / 5)
    v = steering_settle_limit(0.2, -math.tan(0.2) / 2.5, 2.5, 0.6, 0.4, 0.4, 5.0, 0.1, 0.15)
    assert v == pytest.approx(expected, rel=1e-12)
    assert v * (0.1 + 0.5 + 0.5 / (1 - v / 5)) * dk / 2 == pytest.approx(0.15, rel=1e-9)


def test_no_change_due_means_no_limit_and_an_unreachable_curvature_is_clipped_to_full_lock():
    assert steering_settle_limit(0.3, math.tan(0.3) / 2.5, 2.5, 0.6, 0.4, 0.4, 3.0, 0.2, 0.1) > 1e6  # last-bit residue
    # kappa 10 1/m asks for more than full lock: the steering goes to 0.6 rad, no further.
    assert steering_settle_limit(0.6, 10.0, 2.5, 0.6, 0.4, 0.4, 3.0, 0.2, 0.1) == math.inf


def test_pursuit_curvature_of_a_goal_on_a_circle_is_the_circle():
    # A goal on the circle of radius 4 tangent to the heading at the origin (centre (0, 4)): 90 deg round.
    assert pursuit_curvature(0.0, 0.0, 0.0, 4.0, 4.0) == pytest.approx(0.25)
    assert pursuit_curvature(0.0, 0.0, 0.0, 4.0, -4.0) == pytest.approx(-0.25)
    assert pursuit_curvature(1.0, 1.0, 0.3, 1.0, 1.0) == 0.0
    assert pursuit_curvature(0.0, 0.0, 0.0, 5.0, 0.0) == 0.0


def test_the_return_side_of_the_fan_is_bounded_at_rest_but_never_past_straight_in_one_step():
    # u_max 0.05 at speed, 0.3 at rest: from 0.55 rad the return side gets 0.3; from 0.01 rad only
    # 0.01 / 0.1 = 0.1; from 0.002 the speed bound itself (0.02 < 0.05).
    assert return_rate_bound(0.05, 0.3, 0.55, 0.1) == 0.3
    assert return_rate_bound(0.05, 0.3, -0.01, 0.1) == pytest.approx(0.1)
    assert return_rate_bound(0.05, 0.3, 0.002, 0.1) == 0.05
    # Grid n |n| on 5 samples: -1, -0.25, 0, 0.25, 1. A positive angle returns on the negative side.
    assert candidate_rates(0.05, 0.3, 0.4, 5, 1e-6).tolist() == pytest.approx([-0.3, -0.075, 0.0, 0.0125, 0.05])
    assert candidate_rates(0.05, 0.3, -0.4, 5, 1e-6).tolist() == pytest.approx([-0.05, -0.0125, 0.0, 0.075, 0.3])
    assert candidate_rates(0.05, 0.05, 0.0, 5, 1e-6).tolist() == pytest.approx([-0.05, -0.0125, 0.0, 0.0125, 0.05])


def _corner_exit(settle_heading_rad: float) -> tuple[float, float]:
    """The truck leaves a corner at full lock, 0.9 rad behind its route's heading, at a crawl; the route ahead
    runs straight north with a 2.5 m/s limit. Returns (max heading overshoot past north [rad], max lateral
    deviation on the far side of the route [m]) over 20 s, plant at 50 Hz with the truck's steering lag."""
    params = F.params("utility_truck", steer_settle_heading_rad=settle_heading_rad)
    planner = Planner(params, warm=False)
    truck = load_vehicle("utility_truck")
    path = F.straight_path(60.0, heading=math.pi / 2, v_max=2.5)
    world = F.WorldMap([], -30.0, -10.0, 30.0, 80.0, 0.15)
    plant = PlantState(x=-0.5, y=0.0, psi=math.pi / 2 - 0.9, v=0.3, delta=0.55)
    st = PlannerState()
    overshoot, far_side = 0.0, 0.0
    for _ in range(200):
        s = F.state(plant.x, plant.y, plant.psi, plant.v, plant.delta)
        out, st = planner.step(st, F.inputs(s, path, world.tile_at(s.x, s.y)))
        t = out.trajectory
        for _ in range(5):
            plant = step_plant(plant, float(t.v[0]), float(t.delta[0]), 0.02, truck)
            overshoot = max(overshoot, plant.psi - math.pi / 2)
            far_side = max(far_side, -plant.x)  # the route is x = 0; the truck starts west of it, turning east
    return overshoot, far_side


def test_the_truck_leaves_a_corner_without_running_off_its_route():
    # The context's default tolerance (0.2 rad). The corridor is 3 m wide each side in the open.
    overshoot, far_side = _corner_exit(0.2)
    assert overshoot < 0.5 and far_side < 1.5, (overshoot, far_side)


def test_without_the_limit_the_same_corner_exit_runs_wide():
    # Why the limit exists: with the tolerance wide open the truck accelerates at full lock and swings
    # several metres past its route (9.8 m when this was written).
    overshoot, far_side = _corner_exit(math.pi)
    assert far_side > 3.0, (overshoot, far_side)


def test_the_settle_limit_is_no_limit_for_a_change_of_rounding_size():
    # delta_now = -1e-17 rad toward a straight path: a ~ 1e-18, b = 0, e = 0.4, v_top = 0.4, q = a + e / v_top ~ 1:
    # the smaller root 2 e / (q + sqrt(q^2 - 4 a e / v_top)) = 0.8 / 2 = 0.4 = v_top, no limit below the top speed.
    # The textbook (q - sqrt(q^2 - 4 a e / v_top)) / (2 a / v_top) cancelled to ~0 and held the vehicle at v_min.
    assert steering_settle_limit(-1e-17, 0.0, 0.5, 0.7, 0.2, 0.2, 0.4, 0.05, 0.2) == pytest.approx(0.4)
