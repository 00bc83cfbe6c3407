"""The baselines' pieces, checked against values computed by hand."""

import math

import numpy as np
import pytest

from benchmarks.baselines import approach_speed, constant_command, hit_cost, tile_values
from benchmarks.baselines.dwa import dynamic_window, steering_from_omega
from benchmarks.baselines.dwa_kernel import score_samples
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


def unicycle_rollouts(x, y, psi, v, omega, dt_s, n_steps):
    """The NumPy rollouts DWA used before its kernel: constant (v, omega), exact; (samples, n_steps + 1)."""
    k = np.arange(n_steps + 1) * dt_s
    heading = psi + omega[:, None] * k[None, :]
    turning = np.abs(omega) > 1e-9
    safe = np.where(turning, omega, 1.0)[:, None]
    vx = v[:, None]
    xs = np.where(turning[:, None], x + vx / safe * (np.sin(heading) - math.sin(psi)),
                  x + vx * k[None, :] * math.cos(psi))
    ys = np.where(turning[:, None], y - vx / safe * (np.cos(heading) - math.cos(psi)),
                  y + vx * k[None, :] * math.sin(psi))
    return xs, ys, heading


def numpy_scores(x, y, psi, vv, ww, dt, n_steps, offset, tile, hit_threshold, decel, goal, L, v_top, weights):
    """The NumPy scoring DWA used before its kernel (the oracle): (moving admissible sample exists, totals)."""
    xs, ys, hs = unicycle_rollouts(x, y, psi, vv, ww, dt, n_steps)
    cost = tile_values(tile, xs + offset * np.cos(hs), ys + offset * np.sin(hs))
    hit = (cost > hit_threshold) | (cost >= 1.0)
    arc = vv[:, None] * (np.arange(n_steps + 1) * dt)[None, :]
    dist = np.where(hit.any(axis=1), arc[np.arange(arc.shape[0]), np.argmax(hit, axis=1)], np.inf)
    admissible = vv <= np.sqrt(2.0 * dist * decel)
    d_goal = np.hypot(xs[:, -1] - goal[0], ys[:, -1] - goal[1]) / max(L, 1e-6)
    dpsi = np.abs(np.arctan2(np.sin(hs[:, -1] - goal[2]), np.cos(hs[:, -1] - goal[2]))) / math.pi
    clearance = np.minimum(cost.max(axis=1), 1.0)
    velocity = 1.0 - vv / max(v_top, 1e-6)
    w_goal, w_heading, w_clearance, w_velocity = weights
    total = w_goal * d_goal + w_heading * dpsi + w_clearance * clearance + w_velocity * velocity
    return bool(np.any(admissible & (vv > 0.0))), np.where(admissible, total, np.inf)


def random_tile(rng, rows=120, cols=100):
    """Free space with a few inflated disks (the threat tile's 1 - d / inflation ramp) and a wall."""
    yy, xx = np.mgrid[0:rows, 0:cols]
    data = np.zeros((rows, cols))
    for _ in range(rng.integers(0, 6)):
        r0, c0, radius, ramp = rng.uniform(0, rows), rng.uniform(0, cols), rng.uniform(1, 6), rng.uniform(2, 8)
        d = np.hypot(yy - r0, xx - c0) - radius
        data = np.maximum(data, np.clip(1.0 - d / ramp, 0.0, 1.0))
    if rng.random() < 0.3:
        data[:, rng.integers(0, cols)] = 1.0
    return TileIn(data.astype(np.float32), rng.uniform(-2, 2), rng.uniform(-2, 2), rng.choice([0.05, 0.1, 0.15]))


def test_compiled_dwa_scoring_chooses_what_the_numpy_scoring_chose():
    rng = np.random.default_rng(7)
    chosen = set()
    for _ in range(300):
        tile = random_tile(rng)
        vs = np.linspace(*sorted(rng.uniform(0.0, 2.5, 2)), 7)
        if rng.random() < 0.2:
            vs[0] = 0.0  # at rest: the window starts at v = 0
        ws = np.linspace(*sorted(rng.uniform(-1.5, 1.5, 2)), 21)
        if rng.random() < 0.2:
            ws[10] = 0.0  # a straight sample
        vv, ww = (a.ravel() for a in np.meshgrid(vs, ws, indexing="ij"))
        x, y, psi = rng.uniform(-1, 1), rng.uniform(-1, 1), rng.uniform(-math.pi, math.pi)
        goal = (x + rng.uniform(-4, 4), y + rng.uniform(-4, 4), rng.uniform(-math.pi, math.pi))
        args = (x, y, psi, vv, ww, 0.1, 25, rng.uniform(0.0, 1.0))
        hit_threshold, decel, L, v_top = rng.uniform(0.0, 1.0), rng.uniform(0.5, 3.0), rng.uniform(1, 8), 2.5
        weights = (1.0, 0.5, 1.0, 0.3)
        moving, expected = numpy_scores(*args, tile, hit_threshold, decel, goal, L, v_top, weights)
        total = np.empty(vv.shape[0])
        assert score_samples(*args, tile.data, tile.center_x, tile.center_y, tile.resolution_m, hit_threshold, decel,
                             *goal, L, v_top, *weights, total) == moving
        assert np.array_equal(np.isinf(total), np.isinf(expected))
        np.testing.assert_allclose(total[np.isfinite(total)], expected[np.isfinite(expected)], rtol=1e-12, atol=1e-12)
        if moving:
            assert np.argmin(total) == np.argmin(expected)
            chosen.add(int(np.argmin(expected)))
    assert len(chosen) > 20  # the inputs exercised many different choices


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
