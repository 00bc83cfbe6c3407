"""Stage 5: adaptive steering-rate bound, cubic shaping, one Ackermann step (paper IV-B..IV-E)."""

import math

import numpy as np
import pytest

from services.local_planner.core import kernels
from services.local_planner.core.candidates import shaped_rates, steering_rate_bound


def test_speed_bound():
    # u0 (1 - v / v_max) = 0.6 * (1 - 0.6 / 1.2) = 0.3; the proximity bound is u0 far from the goal.
    assert steering_rate_bound(0.6, 1.2, 0.6, 5.0, 0.02, 1.0) == pytest.approx(0.3)
    # Full range at rest, none at full speed (and beyond).
    assert steering_rate_bound(0.0, 1.2, 0.6, 5.0, 0.02, 1.0) == pytest.approx(0.6)
    assert steering_rate_bound(1.2, 1.2, 0.6, 5.0, 0.02, 1.0) == 0.0
    assert steering_rate_bound(1.5, 1.2, 0.6, 5.0, 0.02, 1.0) == 0.0
    # |v| in reverse.
    assert steering_rate_bound(-0.6, 1.2, 0.6, 5.0, 0.02, 1.0) == pytest.approx(0.3)


def test_proximity_bound():
    # clamp(u0 d_eff / 1.0, u_min, u0): d_eff = 0.25 -> 0.15; at rest the speed bound is 0.6.
    assert steering_rate_bound(0.0, 1.2, 0.6, 0.25, 0.02, 1.0) == pytest.approx(0.15)
    # min(speed bound 0.3, prox 0.15).
    assert steering_rate_bound(0.6, 1.2, 0.6, 0.25, 0.02, 1.0) == pytest.approx(0.15)
    # Past the goal (d_eff < 0): the floor u_min.
    assert steering_rate_bound(0.0, 1.2, 0.6, -1.0, 0.02, 1.0) == pytest.approx(0.02)
    # A 2 m taper: 0.6 * 0.5 / 2 = 0.15.
    assert steering_rate_bound(0.0, 1.2, 0.6, 0.5, 0.02, 2.0) == pytest.approx(0.15)


def test_cubic_shaping_values():
    # Samples normalised by u_max: n = -1, -0.5, 0, 0.5, 1 -> n^3 / max(|n|, eps) = n |n|
    # = -1, -0.25, 0, 0.25, 1, times u_max = 0.4.
    r = shaped_rates(0.4, 5, 1e-6)
    assert r.tolist() == pytest.approx([-0.4, -0.1, 0.0, 0.1, 0.4])


def test_cubic_shaping_with_unit_bound_is_the_papers_literal_map():
    # u_max = 1: u^3 / max(|u|, eps) of u = -1, -1/3, 1/3, 1 -> -1, -1/9, 1/9, 1.
    r = shaped_rates(1.0, 4, 1e-6)
    assert r.tolist() == pytest.approx([-1.0, -1.0 / 9.0, 1.0 / 9.0, 1.0])


def test_cubic_shaping_concentrates_near_zero_and_keeps_the_extremes():
    r = shaped_rates(0.5, 25, 1e-6)
    assert r[0] == pytest.approx(-0.5) and r[-1] == pytest.approx(0.5)
    assert r[12] == 0.0
    assert np.all(np.diff(r) > 0)
    # Spacing grows away from zero.
    assert np.diff(r)[12] < np.diff(r)[-1]


def test_single_candidate_and_zero_bound():
    assert shaped_rates(0.4, 1, 1e-6).tolist() == [0.0]
    assert shaped_rates(0.0, 5, 1e-6).tolist() == [0.0] * 5


def rollout(x0, y0, psi0, delta0, rates, v, dt, wheelbase, delta_max, ref_x=None, ref_y=None):
    n = len(v) - 1
    nc = len(rates)
    out = [np.zeros((nc, n + 1)) for _ in range(6)]
    sum_e = np.zeros(nc)
    ref_x = np.zeros(n + 1) if ref_x is None else np.asarray(ref_x, float)
    ref_y = np.zeros(n + 1) if ref_y is None else np.asarray(ref_y, float)
    kernels.rollout_candidates(x0, y0, psi0, delta0, np.asarray(rates, float), np.asarray(v, float), n, dt,
                               wheelbase, delta_max, ref_x, ref_y, n + 1, *out, sum_e)
    return (*out[:4], sum_e)


def test_one_ackermann_step_by_hand():
    # delta1 = 0.1 + 0.5 * 0.1 = 0.15; omega = v / L_wb tan(delta1) = 2 / 2 * tan(0.15) = 0.1511352;
    # psi1 = 0 + 0.1511352 * 0.1 = 0.01511352; x1 = 2 cos(psi1) 0.1 = 0.1999772; y1 = 2 sin(psi1) 0.1 = 0.0030226.
    x, y, psi, delta, _ = rollout(0.0, 0.0, 0.0, 0.1, [0.5], [2.0, 2.0], 0.1, 2.0, 0.7)
    assert delta[0].tolist() == pytest.approx([0.1, 0.15])
    assert psi[0, 1] == pytest.approx(0.01511352, rel=1e-6)
    assert x[0, 1] == pytest.approx(0.1999772, rel=1e-6)
    assert y[0, 1] == pytest.approx(0.0030226, rel=1e-4)
    # Exactly the paper's formulas (new delta -> omega -> new psi -> x, y with the new psi).
    psi1 = 2.0 / 2.0 * math.tan(0.15) * 0.1
    assert (psi[0, 1], x[0, 1], y[0, 1]) == pytest.approx((psi1, 2.0 * math.cos(psi1) * 0.1,
                                                           2.0 * math.sin(psi1) * 0.1), rel=1e-12)


def test_second_step_uses_the_profile_speed_of_its_step():
    # v_0 = 1, v_1 = 3, rate 0, delta 0 heading east: x1 = 0.1, x2 = 0.1 + 3 * 0.1 = 0.4.
    x, y, _, _, _ = rollout(0.0, 0.0, 0.0, 0.0, [0.0], [1.0, 3.0, 0.0], 0.1, 1.0, 0.5)
    assert x[0].tolist() == pytest.approx([0.0, 0.1, 0.4])
    assert y[0].tolist() == [0.0, 0.0, 0.0]


def test_steering_angle_is_clamped():
    # 0.68 + 0.5 * 0.1 = 0.73 > 0.7 -> 0.7; then it stays at the limit.
    _, _, _, delta, _ = rollout(0.0, 0.0, 0.0, 0.68, [0.5], [1.0, 1.0, 1.0], 0.1, 1.0, 0.7)
    assert delta[0].tolist() == pytest.approx([0.68, 0.7, 0.7])
    _, _, _, delta, _ = rollout(0.0, 0.0, 0.0, -0.68, [-0.5], [1.0, 1.0], 0.1, 1.0, 0.7)
    assert delta[0].tolist() == pytest.approx([-0.68, -0.7])


def test_reverse_speed_moves_backwards():
    # v = -1 heading east, straight: x1 = -0.1.
    x, _, psi, _, _ = rollout(0.0, 0.0, 0.0, 0.0, [0.0], [-1.0, -1.0], 0.1, 1.0, 0.5)
    assert x[0, 1] == pytest.approx(-0.1)
    # Steering left in reverse turns the body the other way: omega = -1 / 1 * tan(0.05) < 0.
    _, _, psi, _, _ = rollout(0.0, 0.0, 0.0, 0.0, [0.5], [-1.0, -1.0], 0.1, 1.0, 0.5)
    assert psi[0, 1] == pytest.approx(-math.tan(0.05) * 0.1)


def test_inline_deviation_sum():
    # Straight east at 1 m/s for 2 steps: points (0,0), (0.1,0), (0.2,0); reference (0,0.3), (0.1,0), (0.2,0.4).
    # Sigma_e = 0.3 + 0 + 0.4 = 0.7 (e_0 included).
    *_, sum_e = rollout(0.0, 0.0, 0.0, 0.0, [0.0], [1.0, 1.0, 1.0], 0.1, 1.0, 0.5, [0.0, 0.1, 0.2],
                        [0.3, 0.0, 0.4])
    assert sum_e[0] == pytest.approx(0.7)
