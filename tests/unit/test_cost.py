"""Stage 6: position-aware C_obs, the four cost terms, sigmoid weights, the choice (paper VI-D, VII)."""

import math

import numpy as np
import pytest

from services.local_planner.core import kernels
from services.local_planner.core.cost import evaluate_costs, sigmoid_scale


def c_obs_of(point_costs, peak_threshold=0.5):
    """Sweep one candidate whose swept points 1..N read the given cell values, one cell each.

    Tile 10 x 10 at 1 m centred on (0, 0): B = S = 5; a point (x, 0.5) is in row floor(5 - 0.5) = 4,
    column floor(x + 5); point k (k = 1..N) is put in column k - 1 at x = k - 1 - 4.5.
    """
    n = len(point_costs)
    tile = np.zeros((10, 10), np.float32)
    tile[4, :n] = point_costs
    tx = np.array([[-9.0] + [k - 1 - 4.5 for k in range(1, n + 1)]])  # point 0 (off the tile) is not swept
    ty = np.full((1, n + 1), 0.5)
    index = kernels.tile_index(tile, 1)  # the bare tile as a one-level table
    c_max, c_obs = np.empty(1), np.empty(1)
    i_max, status = np.empty(1, np.int64), np.empty(1, np.int64)
    fp = np.zeros(1)
    kernels.sweep_candidates(tx, ty, np.ones((1, n + 1)), np.zeros((1, n + 1)), n, *index, np.zeros(n, np.int64),
                             0.0, 0.0, 1.0, fp, fp, 0.0, 0.0, 0.0, True, peak_threshold, 1, c_max, i_max, c_obs, status)
    return float(c_max[0]), int(i_max[0]), float(c_obs[0]), int(status[0])


def test_peak_in_the_first_half_counts_in_full():
    # c = 0.1, 0.2, 0.6, 0.1: c_max 0.6 at i_max 2 (0-based), N = 4; 2 > 4/2 is false -> C_obs = 0.6.
    c_max, i_max, c_obs, status = c_obs_of([0.1, 0.2, 0.6, 0.1])
    assert (i_max, status) == (2, kernels.STATUS_FEASIBLE)
    assert c_max == pytest.approx(0.6)
    assert c_obs == pytest.approx(0.6)


def test_peak_in_the_second_half_is_discounted():
    # c = 0.1, 0.1, 0.2, 0.8: i_max 3 > 2 -> C_obs = 0.8 (1 - 3/4) = 0.2.
    c_max, i_max, c_obs, _ = c_obs_of([0.1, 0.1, 0.2, 0.8])
    assert i_max == 3
    assert c_obs == pytest.approx(0.8 * (1 - 3 / 4))


def test_below_the_peak_threshold_the_mean_is_used():
    # All below 0.5: C_obs = (0.1 + 0.2 + 0.3 + 0.4) / 4 = 0.25.
    _, i_max, c_obs, _ = c_obs_of([0.1, 0.2, 0.3, 0.4])
    assert i_max == 3
    assert c_obs == pytest.approx(0.25)


def test_first_maximum_wins_a_tie():
    _, i_max, _, _ = c_obs_of([0.7, 0.2, 0.7, 0.1])
    assert i_max == 0


def test_a_cell_at_one_is_a_hard_cut():
    _, i_max, _, status = c_obs_of([0.1, 1.0, 0.2, 0.1])
    assert (i_max, status) == (1, kernels.STATUS_COLLISION)
    # Just below 1.0 is still feasible (peak, first half).
    c_max, _, c_obs, status = c_obs_of([0.1, 0.99, 0.2, 0.1])
    assert status == kernels.STATUS_FEASIBLE
    assert c_obs == pytest.approx(0.99)


def terms(end=(0.0, 0.0, 0.0), goal=(0.0, 0.0, 0.0), sum_e=0.0, n_points=1, lookahead_m=1.0):
    """The cost terms of one feasible candidate ending at `end` (x, y, psi)."""
    one = lambda v: np.array([v])  # noqa: E731
    c = evaluate_costs(one(end[0]), one(end[1]), one(end[2]), one(sum_e), n_points, one(0.0), np.array([True]),
                       *goal, lookahead_m, 3.0, 3.0, 1.0, 1.0, 1.0, 1.0)
    return c.goal[0], c.heading[0], c.path[0]


def goal_cost(dist_m, lookahead_m):
    return terms(end=(dist_m, 0.0, 0.0), lookahead_m=lookahead_m)[0]


def heading_cost(err_rad):
    return terms(end=(0.0, 0.0, err_rad))[1]


def path_cost(sum_e_m, n_points, lookahead_m):
    return terms(sum_e=sum_e_m, n_points=n_points, lookahead_m=lookahead_m)[2]


def test_goal_cost():
    # 1 - exp(-d^2 / (2 L^2)): d = 3, L = 3 -> 1 - exp(-0.5) = 0.3934693; at the goal 0.
    assert goal_cost(3.0, 3.0) == pytest.approx(1 - math.exp(-0.5))
    assert goal_cost(3.0, 3.0) == pytest.approx(0.3934693, rel=1e-6)
    assert goal_cost(0.0, 3.0) == 0.0
    # The distance in the plane: (3, 4) from a goal at (0, 0) is 5 m.
    assert terms(end=(3.0, 4.0, 0.0), lookahead_m=5.0)[0] == pytest.approx(1 - math.exp(-0.5))


def test_heading_cost_with_wrap():
    # 1 - exp(-e^2 / (2 pi^2)): e = pi/2 -> 1 - exp(-1/8) = 0.1175031.
    assert heading_cost(math.pi / 2) == pytest.approx(0.1175031, rel=1e-6)
    # 2 pi - 0.1 wraps to -0.1: 1 - exp(-0.01 / (2 pi^2)).
    assert heading_cost(2 * math.pi - 0.1) == pytest.approx(1 - math.exp(-0.01 / (2 * math.pi**2)))
    # 3 pi / 2 wraps to -pi / 2.
    assert heading_cost(3 * math.pi / 2) == pytest.approx(0.1175031, rel=1e-6)
    # 180 deg is the maximum: 1 - exp(-1/2).
    assert heading_cost(math.pi) == pytest.approx(1 - math.exp(-0.5))
    # The error is psi_end - psi_goal: -3 pi / 2 from the goal's heading wraps to pi / 2.
    assert terms(end=(0.0, 0.0, 0.25), goal=(0.0, 0.0, 0.25 + 3 * math.pi / 2))[1] == pytest.approx(0.1175031,
                                                                                                    rel=1e-6)


def test_path_cost():
    # 1 - exp(-1/2 (20 e_mean / L)^2), e_mean = Sigma_e / n.
    # Sigma_e = 50 m over 100 points: e_mean = 0.5 = 5% of L = 10 -> z = 1 -> 1 - exp(-0.5).
    assert path_cost(50.0, 100, 10.0) == pytest.approx(1 - math.exp(-0.5))
    # Sigma_e = 100 m over 100 points: e_mean = 1.0 -> z = 2 -> 1 - exp(-2) = 0.8646647.
    assert path_cost(100.0, 100, 10.0) == pytest.approx(0.8646647, rel=1e-6)
    assert path_cost(0.0, 100, 10.0) == 0.0


def test_sigmoid():
    # rho = d_eff / d_threshold; sigma = 1 / (1 + e^(2 (rho - 1))).
    assert sigmoid_scale(3.0, 3.0) == 0.5  # rho = 1
    assert sigmoid_scale(0.0, 3.0) == pytest.approx(1 / (1 + math.exp(-2)))  # 0.8807971
    assert sigmoid_scale(0.0, 3.0) == pytest.approx(0.8807971, rel=1e-6)
    assert sigmoid_scale(6.0, 3.0) == pytest.approx(1 / (1 + math.exp(2)))  # rho = 2: 0.1192029
    assert sigmoid_scale(1e6, 1.0) == 0.0  # far away, no overflow
    assert sigmoid_scale(-1e6, 1.0) == 1.0


def test_adapted_weights_double_at_rho_one():
    # sigma(1) = 0.5 -> w* = w (1 + 2 * 0.5) = 2 w.
    one = np.array([0.0])
    c = evaluate_costs(one, one, one, one, 1, one, np.array([True]), 0.0, 0.0, 0.0, 1.0, 3.0, 3.0, 1.0, 0.5, 2.0, 1.5)
    assert (c.sigma, c.w_goal, c.w_heading) == (0.5, 2.0, 1.0)


def test_total_cost_and_choice():
    # Two feasible candidates and one infeasible; L = 2, goal (2, 0, psi 0), d_eff = 6, d_thr = 3 ->
    # sigma = 1 / (1 + e^2) = 0.1192029, w_g* = 1 (1 + 2 sigma), w_h* = 0.5 (1 + 2 sigma).
    end_x = np.array([2.0, 1.0, 2.0])
    end_y = np.array([0.0, 1.0, 0.0])
    end_psi = np.array([0.0, math.pi / 2, 0.0])
    sum_e = np.array([0.1, 0.0, 0.0])
    c_obs = np.array([0.2, 0.0, 1.0])
    feasible = np.array([True, True, False])
    c = evaluate_costs(end_x, end_y, end_psi, sum_e, 1, c_obs, feasible, 2.0, 0.0, 0.0, 2.0, 6.0, 3.0,
                       1.0, 0.5, 2.0, 1.5)
    s = 1 / (1 + math.exp(2))
    wg, wh = 1.0 * (1 + 2 * s), 0.5 * (1 + 2 * s)
    # Candidate 0 (one point, so e_mean = Sigma_e): at the goal (C_goal 0, C_heading 0),
    # C_path = 1 - exp(-0.5 (20 * 0.1 / 2)^2) = 1 - e^-0.5.
    t0 = 2.0 * (1 - math.exp(-0.5)) + 1.5 * 0.2
    # Candidate 1: d^2 = 2 -> C_goal = 1 - exp(-2 / 8); heading pi/2 -> 1 - exp(-1/8); C_path 0, C_obs 0.
    t1 = wg * (1 - math.exp(-0.25)) + wh * (1 - math.exp(-0.125))
    assert c.total[0] == pytest.approx(t0)
    assert c.total[1] == pytest.approx(t1)
    assert c.total[2] == math.inf
    assert c.chosen == int(np.argmin([t0, t1]))


def test_no_feasible_candidate_chooses_none():
    z = np.zeros(2)
    c = evaluate_costs(z, z, z, z, 1, z, np.array([False, False]), 0.0, 0.0, 0.0, 1.0, 1.0, 1.0, 1, 1, 1, 1)
    assert c.chosen == -1
    assert np.all(np.isinf(c.total))


def test_obstacle_cost_is_clamped_to_unit_range():
    z = np.zeros(2)
    c = evaluate_costs(z, z, z, z, 1, np.array([-0.5, 1.5]), np.array([True, True]), 0.0, 0.0, 0.0, 1.0, 100.0,
                       1.0, 0.0, 0.0, 0.0, 1.0)
    assert c.obs.tolist() == [0.0, 1.0]
