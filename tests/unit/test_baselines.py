"""The baselines' pieces, checked against values computed by hand."""

import math

import numpy as np
import pytest

from benchmarks.baselines import approach_speed, constant_command, hit_cost, tile_values
from benchmarks.baselines.dwa import dynamic_window, steering_from_omega, unicycle_rollouts
from benchmarks.baselines.pure_pursuit import pursuit_curvature, pursuit_steering
from services.local_planner.core import TileIn


def test_dynamic_window_is_what_one_cycle_of_acceleration_reaches():
    # v 1.0, a_acc 0.5, a_dec 2.0, 0.1 s: v in [0.8, 1.05]; omega 0.2 +- 1.44 * 0.1.
    v_lo, v_hi, w_lo, w_hi = dynamic_window(1.0, 0.2, 1.2, 2.0, 0.5, 2.0, 1.44, 0.1)
    assert (v_lo, v_hi) == pytest.approx((0.8, 1.05))
    assert (w_lo, w_hi) == pytest.approx((0.056, 0.344))


def test_dynamic_window_is_cut_to_the_velocity_limits():
    # At rest no reverse; near the top speed the window stops at v_max; omega at its limit stays there.
    v_lo, v_hi, w_lo, w_hi = dynamic_window(0.0, 1.95, 1.2, 2.0, 0.5, 2.0, 1.44, 0.1)
    assert (v_lo, v_hi) == pytest.approx((0.0, 0.05))
    assert (w_lo, w_hi) == pytest.approx((1.806, 2.0))
    v_lo, v_hi, _, _ = dynamic_window(1.18, 0.0, 1.2, 2.0, 0.5, 2.0, 1.44, 0.1)
    assert (v_lo, v_hi) == pytest.approx((0.98, 1.2))


def test_omega_to_steering_by_hand():
    # L 0.5 m, omega 0.4 rad/s at 1.0 m/s: tan(delta) = 0.2, delta = 0.19740 rad.
    assert steering_from_omega(1.0, 0.4, 0.5, 0.7) == pytest.approx(math.atan(0.2))
    assert steering_from_omega(1.0, -0.4, 0.5, 0.7) == pytest.approx(-0.19739556)
    # Slow and turning hard: atan(0.5 * 2 / 0.1) = 1.47 rad, clamped to the 0.7 rad limit.
    assert steering_from_omega(0.1, 2.0, 0.5, 0.7) == 0.7


def test_unicycle_rollout_is_a_circle_of_radius_v_over_omega():
    xs, ys, hs = unicycle_rollouts(0.0, 0.0, 0.0, np.array([1.0, 1.0]), np.array([0.5, 0.0]), 0.1, 20)
    # Radius 2 m, 2 s at 0.5 rad/s: heading 1 rad, x = 2 sin 1, y = 2 (1 - cos 1).
    assert (xs[0, -1], ys[0, -1], hs[0, -1]) == pytest.approx((2 * math.sin(1.0), 2 * (1 - math.cos(1.0)), 1.0))
    assert (xs[1, -1], ys[1, -1]) == pytest.approx((2.0, 0.0))


def test_pure_pursuit_curvature_is_two_sin_alpha_over_ld():
    # Target 3 m ahead, 4 m left of the rear axle heading east: Ld = 5, sin(alpha) = 0.8, kappa = 0.32.
    kappa, ld = pursuit_curvature(0.0, 0.0, 0.0, 3.0, 4.0)
    assert ld == pytest.approx(5.0)
    assert kappa == pytest.approx(2 * 0.8 / 5.0)
    # The same target seen heading north is 3 m to the right: sin(alpha) = -0.6.
    assert pursuit_curvature(0.0, 0.0, math.pi / 2, 3.0, 4.0)[0] == pytest.approx(2 * -0.6 / 5.0)
    # Wheelbase 1.65 m: delta = atan(1.65 * 0.32) = 0.4861 rad, under the 0.58 rad limit.
    assert pursuit_steering(0.32, 1.65, 0.58) == pytest.approx(math.atan(0.528))
    assert pursuit_steering(1.0, 1.65, 0.58) == 0.58


def test_tile_lookup_uses_the_tile_pixel_transform_and_unknown_is_an_obstacle():
    data = np.zeros((4, 4), dtype=np.float32)
    data[0, 3] = 0.7  # north-east cell: x in [1, 2), y in [1, 2) for a tile centred on (0, 0) at 1 m
    tile = TileIn(data, 0.0, 0.0, 1.0)
    assert tile_values(tile, np.array([1.5, -1.5, 5.0]), np.array([1.5, -1.5, 0.0])).tolist() == pytest.approx(
        [0.7, 0.0, 1.0])


def test_hit_cost_is_half_a_width_on_the_inflation_ramp():
    # Inflation 0.8 m, half width 0.2 m: within 0.2 m the cost is above 1 - 0.2/0.8 = 0.75.
    assert hit_cost(0.2, 0.8) == pytest.approx(0.75)
    assert hit_cost(1.2, 0.8) == 0.0  # the tile cannot tell 1.2 m: any non-free cell counts
    assert hit_cost(0.3, 0.0) == 1.0


def test_approach_speed_brakes_to_creep_at_the_completion_radius():
    # 0.6 m/s^2 from 3.5 m to the 0.5 m radius: sqrt(2 * 0.6 * 3) = 1.897 m/s.
    assert approach_speed(3.5, 0.5, 0.6, 0.1) == pytest.approx(math.sqrt(3.6))
    assert approach_speed(0.4, 0.5, 0.6, 0.1) == 0.1


def test_constant_command_times_start_one_step_ahead():
    cmd = constant_command(1.0, 0.1, 0.1, 3)
    assert cmd.t == pytest.approx([0.1, 0.2, 0.3]) and cmd.v == [1.0] * 3 and cmd.delta == [0.1] * 3
