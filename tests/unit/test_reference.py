"""Stage 4: the time-indexed kinematic reference (paper III), by hand."""

import math

import numpy as np
import pytest

from services.local_planner.core.inputs import path_from_lists
from services.local_planner.core.path import prepare_path
from services.local_planner.core.reference import projected_arc, reference_trajectory
from tests import factories


def arc_profile(v, dt, t_predict_s, lookahead_m):
    """The reference's s_k on a straight 10 m path from its start, so r_k lies at x = s_k."""
    pp = prepare_path(factories.straight_path(10.0, 0.5))
    ref = reference_trajectory(pp, 0, 0.0, 0.0, np.array(v), dt, t_predict_s, lookahead_m, 0.5)
    assert ref.x.tolist() == pytest.approx(ref.s.tolist())
    return ref.s


def test_trapezoidal_arc():
    # s_k = s_{k-1} + (v_{k-1} + v_k) dt / 2, dt = 0.5:
    # s1 = (1.0 + 1.2)/2 * 0.5 = 0.55; s2 = 0.55 + (1.2 + 1.4)/2 * 0.5 = 1.2; s3 = 1.2 + 0.75 = 1.95.
    s = arc_profile([1.0, 1.2, 1.4, 1.6], 0.5, 5.0, 100.0)
    assert s.tolist() == pytest.approx([0.0, 0.55, 1.2, 1.95])


def test_arc_capped_at_the_lookahead():
    s = arc_profile([1.0, 1.2, 1.4, 1.6], 0.5, 5.0, 1.5)
    assert s.tolist() == pytest.approx([0.0, 0.55, 1.2, 1.5])


def test_arc_held_after_the_horizon():
    # T_predict / dt = 1 step: the reference holds at s1 = 0.55 afterwards.
    s = arc_profile([1.0, 1.2, 1.4, 1.6], 0.5, 0.5, 100.0)
    assert s.tolist() == pytest.approx([0.0, 0.55, 0.55, 0.55])


def test_reference_on_a_straight_path_starts_at_the_projection():
    pp = prepare_path(factories.straight_path(10.0, 0.5))
    # Vehicle at (1.3, 0.4): projection on the x axis at s = 1.3 (pointer 2 at x = 1.0).
    assert projected_arc(pp, 2, 1.3, 0.4) == pytest.approx(1.3)
    v = np.full(6, 1.0)
    ref = reference_trajectory(pp, 2, 1.3, 0.4, v, 0.1, 3.0, 10.0, 0.5)
    # Constant 1 m/s, dt 0.1: s_k = 0.1 k -> x_k = 1.3 + 0.1 k on y = 0.
    assert ref.x.tolist() == pytest.approx([1.3 + 0.1 * k for k in range(6)])
    assert ref.y.tolist() == pytest.approx([0.0] * 6)
    assert ref.n_horizon == 5  # min(round(3.0 / 0.1) = 30, 5 steps of the profile)


def test_sub_segment_interpolation_of_heading_curvature_and_steering():
    # Two waypoints 2 m apart; psi 0 -> 0.2, kappa 0 -> 0.1. v = 0.5 m/s for dt = 1 s: s1 = 0.5,
    # a quarter of the segment: x = 0.5, psi = 0.05, kappa = 0.025, delta = atan(L_wb kappa) = atan(0.05).
    pp = prepare_path(path_from_lists("r", 0, [0.0, 2.0], [0.0, 0.0], [0.0, 0.2], [1.0, 1.0], [0.0, 0.1],
                                      [1, 1], [0, 0]))
    ref = reference_trajectory(pp, 0, 0.0, 0.0, np.array([0.5, 0.5]), 1.0, 1.0, 10.0, 2.0)
    assert ref.x[1] == pytest.approx(0.5)
    assert ref.psi[1] == pytest.approx(0.05)
    assert ref.kappa[1] == pytest.approx(0.025)
    assert ref.delta[1] == pytest.approx(math.atan(2.0 * 0.025))


def test_heading_interpolates_across_the_pi_wrap():
    # psi 3.1 -> -3.1 is a 0.083 rad left turn through pi, not a 6.2 rad turn through 0:
    # half way, psi = 3.1 + (2 pi - 6.2) / 2 = pi.
    pp = prepare_path(path_from_lists("r", 0, [0.0, -2.0], [0.0, 0.0], [3.1, -3.1], [1.0, 1.0], [0.0, 0.0],
                                      [1, 1], [0, 0]))
    ref = reference_trajectory(pp, 0, 0.0, 0.0, np.array([1.0, 1.0]), 1.0, 1.0, 10.0, 2.0)
    assert ref.psi[1] == pytest.approx(math.pi)


def test_reference_holds_at_the_segment_end():
    pp = prepare_path(factories.straight_path(1.0, 0.5))
    ref = reference_trajectory(pp, 0, 0.0, 0.0, np.full(31, 1.0), 0.1, 3.0, 10.0, 0.5)
    # 3 m of arc asked for on a 1 m path: x stops at 1.0.
    assert ref.x.max() == pytest.approx(1.0)
    assert ref.x[-1] == pytest.approx(1.0)
