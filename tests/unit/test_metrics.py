"""Metric definitions on hand-made traces (no simulation)."""

import math

import pytest

from benchmarks.closed_loop import RunTrace
from benchmarks.metrics import measure, outcome_of, steer_reversals
from common.scenario import load_scenario
from common.schemas import GlobalPath, Header


def path_msg(route_id, xs, ys, psi=0.0):
    n = len(xs)
    return GlobalPath(header=Header(vehicle="eval", seq=0, stamp_ns=0), route_id=route_id, revision=0, x=xs, y=ys,
                      psi=[psi] * n, v_max=[1.0] * n, kappa=[0.0] * n, direction=[1] * n, segment_id=[0] * n)


def trace_of(points, v=None, route="r1", completion_sample=None, state="COMPLETED"):
    tr = RunTrace(scenario="warehouse_aisle", planner="steerstack", seed=0)
    for i, (x, y) in enumerate(points):
        tr.t_s.append(0.02 * (i + 1))
        tr.x.append(x)
        tr.y.append(y)
        tr.psi.append(0.0)
        tr.v.append(0.0 if v is None else v[i])
        tr.delta.append(0.0)
        tr.clearance_m.append(1.0 - 0.1 * i)
        tr.route_id.append(route)
    tr.paths[route] = path_msg(route, [0.0, 10.0], [0.0, 0.0])
    tr.final_route_id = route
    tr.mission_state = state
    tr.completion_sample = completion_sample
    tr.end_s = tr.t_s[-1]
    tr.sim_s, tr.wall_s = 1.0, 0.5
    tr.planner_cycle_ns = [1_000_000, 2_000_000]
    return tr


@pytest.fixture(scope="module")
def aisle():
    return load_scenario("warehouse_aisle")  # precision_arrival for the AMR: near_goal_zero 1.2 m, stopped_zero 0.15


def test_deviation_is_distance_to_the_route_driven(aisle):
    m = measure(trace_of([(1.0, 0.3), (2.0, -0.4), (3.0, 0.0)]), aisle)
    assert m.rms_path_deviation_m == pytest.approx(math.sqrt((0.09 + 0.16) / 3))
    assert m.max_path_deviation_m == pytest.approx(0.4)
    assert m.min_clearance_m == pytest.approx(0.8)
    assert m.real_time_factor == pytest.approx(2.0)


def test_samples_before_the_route_are_not_measured(aisle):
    tr = trace_of([(5.0, 3.0), (1.0, 0.1)])
    tr.route_id[0] = ""  # waiting for the plan
    assert measure(tr, aisle).max_path_deviation_m == pytest.approx(0.1)


def test_final_errors_and_overshoot_against_the_last_path_point(aisle):
    m = measure(trace_of([(8.0, 0.0), (9.5, 0.0), (10.4, 0.0), (10.3, 0.3)], completion_sample=3), aisle)
    assert m.final_position_error_m == pytest.approx(math.hypot(0.3, 0.3))
    assert m.overshoot_m == pytest.approx(0.4)
    assert not m.false_completion


@pytest.mark.parametrize("where, speed, false", [((9.0, 0.0), 0.0, False), ((8.7, 0.0), 0.0, True),
                                                 ((9.9, 0.0), 0.14, False), ((9.9, 0.0), 0.2, True)])
def test_false_completion_far_from_the_goal_or_still_moving(aisle, where, speed, false):
    # near_goal_zero_m 1.2 m, stopped_zero_mps 0.15 (warehouse_amr tuning of precision_arrival).
    m = measure(trace_of([(5.0, 0.0), where], v=[1.0, speed], completion_sample=1), aisle)
    assert m.false_completion is false


def test_outcome_collision_first_then_the_mission_state():
    tr = trace_of([(0.0, 0.0)])
    assert outcome_of(tr) == "completed"
    tr.collisions = 1
    assert outcome_of(tr) == "collision"
    tr.collisions, tr.mission_state = 0, "EXECUTING"
    assert outcome_of(tr) == "timeout"
    tr.mission_state = "FAILED"
    assert outcome_of(tr) == "failed"


def test_steer_reversals_ignore_the_deadband():
    import numpy as np

    assert steer_reversals(np.array([0.1, 0.01, -0.01, 0.1, -0.05, -0.1, 0.03])) == 2
    assert steer_reversals(np.array([0.01, -0.01])) == 0
