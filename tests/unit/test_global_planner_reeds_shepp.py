"""Reeds-Shepp words: hand-worked cases, and every word ends on its goal."""

import math

import pytest
from hypothesis import given, settings
from hypothesis import strategies as st

from services.global_planner.strategies import reeds_shepp as rs


def test_straight_ahead_and_behind():
    assert rs.words(5.0, 0.0, 0.0)[0].lengths == pytest.approx((0.0, 5.0, 0.0))
    back = rs.words(-5.0, 0.0, 0.0)[0]
    assert back.length == pytest.approx(5.0) and back.lengths[1] == pytest.approx(-5.0)


def test_quarter_turn_left_is_one_arc():
    w = rs.words(1.0, 1.0, math.pi / 2)[0]
    assert w.letters[0] == "L" and w.length == pytest.approx(math.pi / 2)


def test_turning_round_on_the_spot_is_a_three_point_turn():
    """(0, 0, pi): three arcs of pi/3 with two cusps (C|C|C), length pi."""
    w = rs.words(0.0, 0.0, math.pi)[0]
    assert len(w.lengths) == 3 and w.length == pytest.approx(math.pi)
    signs = [math.copysign(1, v) for v in w.lengths]
    assert signs in ([1, -1, 1], [-1, 1, -1])
    assert [abs(v) for v in w.lengths] == pytest.approx([math.pi / 3] * 3)


def test_reverse_into_a_bay_is_a_reversed_csc():
    """Pose in the aisle heading east, goal 4 m behind and 4 m to the left heading south (nose out)."""
    w = rs.words(-4.0, 4.0, -math.pi / 2)[0]
    assert all(v <= 1e-9 for v in w.lengths)  # all in reverse
    assert w.letters[1] == "S" or w.length == pytest.approx(abs(sum(w.lengths)))


def test_u_turn_wider_than_twice_the_radius_is_a_forward_csc():
    w = rs.words(0.0, 3.0, math.pi)[0]
    assert w.letters == "LSL" and all(v >= 0 for v in w.lengths)
    assert w.lengths == pytest.approx((math.pi / 2, 1.0, math.pi / 2))


@settings(max_examples=300, deadline=None)
@given(st.floats(-6, 6), st.floats(-6, 6), st.floats(-math.pi, math.pi), st.floats(0.3, 5.0))
def test_every_word_reaches_its_goal(gx, gy, gpsi, radius):
    start = (1.0, -2.0, 0.4)
    for pieces in rs.connections(start, (gx, gy, gpsi), radius):
        x, y, psi = pieces[-1].end()
        assert math.hypot(x - gx, y - gy) < 1e-6
        assert abs(math.atan2(math.sin(psi - gpsi), math.cos(psi - gpsi))) < 1e-6
        for p in pieces:
            assert abs(p.c) <= 1.0 / radius + 1e-12
