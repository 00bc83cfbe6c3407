"""Stage 2: lookahead distance, goal node interpolation, +-135 deg filter, target speed (II-B, II-C)."""

import math

import numpy as np
import pytest

from services.local_planner.core.inputs import path_from_lists
from services.local_planner.core.lookahead import _eligible, lookahead_distance, lookahead_goal
from services.local_planner.core.path import prepare_path
from tests import factories as F

HALF = 3 * math.pi / 4  # +-135 deg


def test_lookahead_distance_in_range():
    # L = 1.5 m/s * 3 s * 1.2 = 5.4 m, inside [2, 10].
    assert lookahead_distance(1.5, 3.0, 1.2, 2.0, 10.0) == pytest.approx(5.4)


def test_lookahead_distance_clamped_low_from_rest():
    assert lookahead_distance(0.0, 3.0, 1.2, 2.0, 10.0) == 2.0


def test_lookahead_distance_clamped_high():
    # 5 * 3 * 1.2 = 18 > 10.
    assert lookahead_distance(5.0, 3.0, 1.2, 2.0, 10.0) == 10.0


def test_lookahead_distance_uses_speed_magnitude_in_reverse():
    # |-1| * 3 * 1.2 = 3.6.
    assert lookahead_distance(-1.0, 3.0, 1.2, 2.0, 10.0) == pytest.approx(3.6)


def make(xs, ys, v_max, psi=None, kappa=None, direction=None):
    n = len(xs)
    return prepare_path(path_from_lists(
        "l", 0, xs, ys, np.zeros(n) if psi is None else psi, v_max, np.zeros(n) if kappa is None else kappa,
        np.ones(n, int) if direction is None else direction, np.zeros(n, int)))


def test_goal_interpolated_in_the_final_segment():
    # p0 = (0, 0), p1 = (3, 4) (|p1 - p0| = 5), p2 = (3, 10) (6 m further). L = 7 from the pointer 0:
    # d_acc = 5 at p1, d_seg = 6, g = p1 + (7 - 5)/6 * (p2 - p1) = (3, 4 + 2) = (3, 6).
    pp = make([0.0, 3.0, 3.0], [0.0, 4.0, 10.0], [2.0, 1.0, 1.5], psi=[0.9, 1.2, 1.5], kappa=[0.0, 0.1, 0.0])
    g = lookahead_goal(pp, pp.path.v_max, 0, 0.0, 0.0, math.atan2(4.0, 3.0), 7.0, HALF)
    assert (g.x, g.y) == pytest.approx((3.0, 6.0))
    # The goal carries the heading, speed limit and curvature of the underlying waypoint p1.
    assert (g.psi, g.v_max, g.kappa, g.index) == (1.2, 1.0, 0.1, 1)


def test_goal_on_a_straight_path_from_a_later_pointer():
    # Waypoints every 1 m; pointer 2 (x = 2), L = 2.5 -> g = p4 + (2.5 - 2)/1 * (p5 - p4) = (4.5, 0).
    xs = [float(i) for i in range(10)]
    pp = make(xs, [0.0] * 10, np.ones(10))
    g = lookahead_goal(pp, pp.path.v_max, 2, 2.0, 0.0, 0.0, 2.5, HALF)
    assert (g.x, g.y) == pytest.approx((4.5, 0.0))


def test_target_speed_is_the_minimum_over_the_walk():
    # Limits 2.0 except 0.7 at x = 2 (inside the walk from 0 to L = 3.5) and 0.3 at x = 6 (beyond it).
    xs = [float(i) for i in range(10)]
    v = np.array([2.0, 2.0, 0.7, 2.0, 2.0, 2.0, 0.3, 2.0, 2.0, 2.0])
    pp = make(xs, [0.0] * 10, v)
    g = lookahead_goal(pp, v, 0, 0.0, 0.0, 0.0, 3.5, HALF)
    assert g.v_target == 0.7
    # From pointer 3 the slow waypoint at x = 2 is behind the walk: min(2.0, 2.0, 2.0) = 2.0.
    assert lookahead_goal(pp, v, 3, 3.0, 0.0, 0.0, 1.5, HALF).v_target == 2.0


def test_half_plane_filter_at_135_degrees():
    a = math.radians(134.0)
    b = math.radians(136.0)
    assert _eligible(math.cos(a), math.sin(a), 0.0, 0.0, 0.0, HALF)
    assert not _eligible(math.cos(b), math.sin(b), 0.0, 0.0, 0.0, HALF)
    assert _eligible(math.cos(-a), math.sin(-a), 0.0, 0.0, 0.0, HALF)
    assert not _eligible(math.cos(-b), math.sin(-b), 0.0, 0.0, 0.0, HALF)
    # Reverse travel (body heading 0, travel heading pi): a point straight behind the body is eligible.
    assert _eligible(-1.0, 0.0, 0.0, 0.0, math.pi, HALF)
    assert not _eligible(1.0, 0.0, 0.0, 0.0, math.pi, HALF)


def test_goal_behind_the_vehicle_is_skipped_in_a_hairpin():
    # Out east to x = 4 then straight back west on y = 0.2. The vehicle is at x = 3.9, heading east,
    # pointer 3 (x = 3). L = 2 lands at (3.2, 0.2), atan2(0.2, -0.7) = 164 deg off the heading: not eligible.
    # Every later waypoint, (3, 0.2) .. (0, 0.2), is behind too, so the goal is the segment's last one.
    xs = [0.0, 1.0, 2.0, 3.0, 4.0, 4.0, 3.0, 2.0, 1.0, 0.0]
    ys = [0.0, 0.0, 0.0, 0.0, 0.0, 0.2, 0.2, 0.2, 0.2, 0.2]
    pp = make(xs, ys, np.ones(10))
    g = lookahead_goal(pp, pp.path.v_max, 3, 3.9, 0.0, 0.0, 2.0, HALF)
    assert g.index == 9
    # With the vehicle still at x = 2.0 the point at L = 2 from pointer 2 is (4, 0): straight ahead.
    g2 = lookahead_goal(pp, pp.path.v_max, 2, 2.0, 0.0, 0.0, 2.0, HALF)
    assert (g2.x, g2.y) == pytest.approx((4.0, 0.0))


def test_goal_walks_on_to_the_first_eligible_waypoint():
    # Vehicle at (0, 0) heading east; path from (0, 0) loops back behind it (to x = -1) and then east.
    # L = 1 from pointer 0 lands at (-1, 0): straight behind (180 deg) -> not eligible. Waypoint 2
    # (-1, 1) is at atan2(1, -1) = 135 deg: eligible (a hair of tolerance on the bound) -> the goal.
    pp = make([0.0, -1.0, -1.0, 2.0], [0.0, 0.0, 1.0, 1.0], np.array([1.0, 0.5, 0.8, 1.0]))
    g = lookahead_goal(pp, pp.path.v_max, 0, 0.0, 0.0, 0.0, 1.0, HALF + 1e-9)
    assert g.index == 2
    assert (g.x, g.y) == (-1.0, 1.0)
    assert g.v_target == 0.5  # min over waypoints 0..2


def test_short_segment_goal_is_its_last_waypoint():
    pp = make([0.0, 1.0, 2.0], [0.0, 0.0, 0.0], np.ones(3))
    g = lookahead_goal(pp, pp.path.v_max, 0, 0.0, 0.0, 0.0, 5.0, HALF)
    assert (g.x, g.y, g.index) == (2.0, 0.0, 2)


def test_on_the_last_segment_the_rollouts_stop_short_of_a_wall_behind_the_goal():
    """A goal backed up to a wall: with the lookahead floored at lookahead_min_m (2 m for the parking robot),
    every rollout from 1 m short of the goal would reach into the wall; capped at the route's end plus the stop
    margin the robot still has feasible candidates and drives on (docs/paper-readings.md, Stage 2)."""
    from services.local_planner.core import Planner, PlannerState

    p = F.params("parking_robot", "precision_arrival")
    assert p.context.lookahead_min_m >= 2.0
    path = F.straight_path(10.0)
    front = p.vehicle.front_m
    wall_x = 10.0 + front + p.context.stop_margin_m + 0.1  # just beyond where the stopped front may be
    tile = F.paint_rect(F.empty_tile(res=0.05, cx=9.0), wall_x, -3.0, wall_x + 1.0, 3.0)
    out, _ = Planner(p, warm=False).step(PlannerState(), F.inputs(F.state(9.0, 0.0, 0.0, 0.3), path, tile))
    assert out.trajectory.reason != "no_feasible_trajectory" and out.trajectory.source == "optimizer"
