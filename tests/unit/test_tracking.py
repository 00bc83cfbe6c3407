"""Stage 1: monotonic nearest-point tracker and lateral deviation (paper II-A), by hand."""

import math

import numpy as np
import pytest

from services.local_planner.core.inputs import path_from_lists
from services.local_planner.core.path import prepare_path
from services.local_planner.core.tracking import advance_pointer, initial_pointer, lateral_deviation
from tests import factories


def xy_path(xs, ys, direction=None, segment_id=None):
    n = len(xs)
    psi = np.zeros(n)
    return prepare_path(path_from_lists("t", 0, xs, ys, psi, np.ones(n), np.zeros(n),
                                        np.ones(n, int) if direction is None else direction,
                                        np.zeros(n, int) if segment_id is None else segment_id))


LINE = xy_path([0.0, 1.0, 2.0, 3.0, 4.0, 5.0, 6.0], [0.0] * 7)


def test_scan_forward_to_nearest():
    # Vehicle at x = 3.2: distances 3.2, 2.2, 1.2, 0.2, 0.8 -> minimum at waypoint 3.
    assert advance_pointer(LINE, 0, 3.2, 0.1) == 3


def test_pointer_never_moves_backwards():
    # From pointer 5 the vehicle at x = 1 is 4 m away; waypoint 6 is 5 m away: stay at 5.
    assert advance_pointer(LINE, 5, 1.0, 0.0) == 5


def test_scan_stops_at_first_increase():
    # Out along y = 0 and back along y = 0.5: the vehicle at (1, 0.4) is 0.1 m from the
    # return leg's (1, 0.5) but the scan stops at the first minimum, waypoint 1 (0.4 m):
    # distances from pointer 0: hypot(1, 0.4) = 1.077, 0.4, hypot(1, 0.4) = 1.077 -> stop.
    pp = xy_path([0.0, 1.0, 2.0, 3.0, 2.0, 1.0, 0.0], [0.0, 0.0, 0.0, 0.25, 0.5, 0.5, 0.5])
    assert advance_pointer(pp, 0, 1.0, 0.4) == 1


def test_scan_stays_inside_the_direction_segment():
    # Forward x = 0..5 (indices 0..5), reverse from the cusp back: 5, 4.5, 4.0 (indices 6..8).
    # Vehicle at x = 4.6: waypoint 7 (x = 4.5) is nearer, but the forward segment ends at 5.
    pp = xy_path([0, 1, 2, 3, 4, 5, 5, 4.5, 4.0], [0.0] * 9, direction=np.array([1] * 6 + [-1] * 3),
                 segment_id=np.array([0] * 6 + [1] * 3))
    assert advance_pointer(pp, 3, 4.6, 0.0) == 5


def test_lateral_deviation_left_positive():
    assert lateral_deviation(LINE, 2, 2.5, 0.3) == pytest.approx(0.3)
    assert lateral_deviation(LINE, 2, 2.5, -0.3) == pytest.approx(-0.3)


def test_lateral_deviation_on_a_northbound_path():
    # Travelling north (+y), left is west (-x): a vehicle at x = +0.3 is 0.3 m to the right.
    pp = xy_path([0.0, 0.0, 0.0], [0.0, 1.0, 2.0])
    assert lateral_deviation(pp, 0, 0.3, 0.5) == pytest.approx(-0.3)


def test_lateral_deviation_at_the_last_waypoint_uses_the_last_segment():
    # Pointer on the last waypoint (6, 0): the segment 5 -> 6 (east) is used; (6.5, -0.2) is 0.2 right.
    assert lateral_deviation(LINE, 6, 6.5, -0.2) == pytest.approx(-0.2)


def test_initial_pointer_skips_the_return_leg_of_a_u_turn():
    pp = prepare_path(factories.u_turn_path(leg_m=8.0, radius_m=2.0))
    # Vehicle on the return leg (y = 4) heading west: the outbound leg (heading east) is not picked.
    i = initial_pointer(pp, 3.0, 4.0, math.pi)
    assert pp.path.y[i] == pytest.approx(4.0)
    assert pp.path.x[i] == pytest.approx(3.0)
    # Heading east at the same place the nearest east-heading waypoint is on the outbound leg.
    j = initial_pointer(pp, 3.0, 4.0, 0.0)
    assert pp.path.y[j] == pytest.approx(0.0)


def test_a_duplicated_waypoint_does_not_stall_the_pointer():
    # x = 0, 1, 2, 2, 3, 4, 5: from pointer 2 the vehicle at x = 2.6 sees 0.6, 0.6 (the duplicate: not an
    # increase, scan on), then 0.4 at x = 3 (index 4), then 1.4 -> stop at index 4.
    pp = xy_path([0.0, 1.0, 2.0, 2.0, 3.0, 4.0, 5.0], [0.0] * 7)
    assert advance_pointer(pp, 2, 2.6, 0.0) == 4
    assert advance_pointer(pp, 0, 4.9, 0.0) == 6
    # A tie between two distinct waypoints followed by an increase keeps the first: x = 1.5 from pointer 1.
    assert advance_pointer(LINE, 1, 1.5, 0.0) == 1
