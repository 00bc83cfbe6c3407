"""The cusp rules of XII-D as we read them (docs/paper-readings.md, "Reverse manoeuvres"), with hand-computed
values: a cusp is taken in position and heading, the vehicle steers at rest before moving off on a segment,
and the lookahead and the braking distance stop at the cusp, measured from the vehicle's projection."""

from __future__ import annotations

import math

import numpy as np
import pytest

from services.local_planner.core import Planner, PlannerState
from services.local_planner.core.planner import REASON_OFF_ROUTE, REASON_STEER_AT_REST
from tests import factories as F

# cusp_path(5, 4): forward east to x = 5.0 (waypoints every 0.25 m), then reverse back west, body heading 0.
TILE = F.empty_tile(cx=5.0, cy=0.0)


def stopped_at(planner, x, psi, cycles):
    st, out = PlannerState(), None
    for k in range(cycles):
        out, st = planner.step(st, F.inputs(F.state(x, 0.0, psi), F.cusp_path(5.0, 4.0), TILE), k * 100_000_000)
    return out, st


# -- cusp acceptance: position and heading ----------------------------------------------------------------
def test_a_cusp_reached_in_position_and_heading_switches_after_the_hysteresis():
    p = F.params("warehouse_amr", "reverse_docking")  # hysteresis 5 cycles, heading tolerance 0.2 rad
    assert p.context.direction_hysteresis_cycles == 5 and p.context.cusp_heading_tolerance_rad == 0.2
    out, st = stopped_at(Planner(p), 5.0, 0.15, 4)
    assert st.direction == 1 and st.cusp_cycles == 4
    out, st = stopped_at(Planner(p), 5.0, 0.15, 5)
    assert st.direction == -1 and st.pointer == 21  # the reverse segment's first waypoint (the cusp again)


def test_a_cusp_reached_in_position_but_across_its_heading_is_not_taken_and_holds_off_route():
    p = F.params("warehouse_amr", "reverse_docking")
    out, st = stopped_at(Planner(p), 5.0, 0.3, 20)  # 0.3 rad > 0.2 rad off the cusp's heading, on its point
    assert st.direction == 1 and st.cusp_cycles == 0
    assert out.trajectory.reason == REASON_OFF_ROUTE and np.all(out.trajectory.v == 0.0)  # the mission replans


# -- steering at rest before moving off ---------------------------------------------------------------------
ARC = F.arc_path(2.0, 1.5)  # kappa 0.5: the AMR (wheelbase 0.5 m) steers atan(0.25) = 0.24498 rad


def test_at_rest_the_vehicle_steers_to_the_segments_curvature_before_it_moves():
    p = F.params("warehouse_amr", "precision_arrival")  # u0 0.6 rad/s: 0.06 rad per 0.1 s point
    out, st = Planner(p).step(PlannerState(), F.inputs(F.state(0.0, 0.0, 0.0), ARC, F.empty_tile()))
    t = out.trajectory
    assert (t.source, t.reason) == ("stop", REASON_STEER_AT_REST) and not st.settled
    assert np.all(t.v == 0.0) and np.all(t.x == 0.0) and np.all(t.y == 0.0)
    assert t.delta[:5] == pytest.approx([0.06, 0.12, 0.18, 0.24, math.atan(0.25)])
    assert len(t.delta) == 10 and t.delta[-1] == pytest.approx(0.244978663)


def test_within_the_tolerance_the_vehicle_moves_off():
    p = F.params("warehouse_amr", "precision_arrival")  # steer_rest_tolerance_rad 0.03
    planner, st = Planner(p), PlannerState()
    out, st = planner.step(st, F.inputs(F.state(0.0, 0.0, 0.0, 0.0, 0.22), ARC, F.empty_tile()))  # 0.025 off
    assert out.trajectory.source == "optimizer" and st.settled and out.trajectory.v[0] > 0.0


def test_reverse_steers_the_other_way_for_the_same_curvature():
    p = F.params("warehouse_amr", "precision_arrival")
    planner = Planner(p)
    pp, _ = planner.prepared(ARC)
    s = F.state(0.0, 0.0, 0.0)
    assert planner.segment_steering(pp, 0, s, 1) == pytest.approx(0.244978663)
    assert planner.segment_steering(pp, 0, s, -1) == pytest.approx(-0.244978663)


def test_a_vehicle_already_moving_when_the_segment_begins_is_not_stopped_to_steer():
    p = F.params("warehouse_amr", "precision_arrival")
    out, st = Planner(p).step(PlannerState(), F.inputs(F.state(0.0, 0.0, 0.0, 0.3), ARC, F.empty_tile()))
    assert out.trajectory.source == "optimizer" and st.settled


def test_the_steering_at_rest_gives_up_after_a_full_swing_and_plans_on():
    # A full swing: 2 * 0.7 rad / 0.6 rad/s + 4 lags of 0.05 s + 1 s = 3.533 s.
    p = F.params("warehouse_amr", "precision_arrival")
    planner, st = Planner(p), PlannerState()
    for t_ns in (0, 3_500_000_000):
        out, st = planner.step(st, F.inputs(F.state(0.0, 0.0, 0.0), ARC, F.empty_tile()), t_ns)
        assert out.trajectory.reason == REASON_STEER_AT_REST
    out, st = planner.step(st, F.inputs(F.state(0.0, 0.0, 0.0), ARC, F.empty_tile()), 3_600_000_000)
    assert out.trajectory.source == "optimizer" and st.settled


# -- the lookahead and the braking distance stop at the cusp --------------------------------------------------
def test_the_lookahead_is_clamped_at_the_cusp():
    p = F.params("warehouse_amr", "precision_arrival")  # at 1 m/s L = 3.6 m, clamped to 3.0 m
    planner = Planner(p)
    out, _ = planner.step(PlannerState(), F.inputs(F.state(4.4, 0.0, 0.0, 1.0), F.cusp_path(5.0, 4.0), TILE))
    d = out.diagnostics
    assert d.lookahead_m == pytest.approx(0.6)  # 5.0 - 4.4: not past the cusp
    assert (d.goal.x, d.goal.y) == pytest.approx((5.0, 0.0))


def test_the_cusp_is_braked_for_from_the_vehicles_projection():
    # At x = 4.9 the nearest waypoint is the cusp itself (x = 5.0); measured from it d_arc was 0, and the
    # vehicle stopped 0.1 m short. From the projection: d_eff = 0.1 - cusp_margin 0 - T_react * 0.
    p = F.params("warehouse_amr", "reverse_docking")
    out, st = Planner(p).step(PlannerState(), F.inputs(F.state(4.9, 0.0, 0.0), F.cusp_path(5.0, 4.0), TILE))
    assert st.pointer == 20 and out.diagnostics.d_eff_m == pytest.approx(0.1)
