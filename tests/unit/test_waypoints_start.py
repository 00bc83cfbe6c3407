"""The waypoints strategy starts where the vehicle is: a leading waypoint it has reached is not planned back to."""

from __future__ import annotations

import math

import numpy as np

from common.schemas import Pose2D
from common.vehicle import load_vehicle
from services.global_planner.strategies import waypoints
from services.global_planner.strategies.base import PlannerParams, StrategyInput


def _plan(start, pts, **params):
    truck = load_vehicle("utility_truck")
    inp = StrategyInput(start=Pose2D(x=start[0], y=start[1], psi=0.0), waypoints=[Pose2D(x=x, y=y) for x, y in pts],
                        directions=[1] * len(pts), vehicle=truck, params=PlannerParams(**params),
                        v_forward_mps=2.5, v_reverse_mps=1.0)
    return waypoints.plan(inp), truck


def test_a_start_just_past_the_first_waypoint_keeps_the_real_corner_drivable():
    # construction_pedestrian live: the truck 6 cm past waypoint (0, 0) when its mission was planned.
    path, truck = _plan((0.059, 0.003), [(0.0, 0.0), (35.0, 0.0), (35.0, 20.0)])
    kappa = np.abs(np.array(path.kappa))
    assert kappa.max() <= 1.0 / truck.min_turn_radius_m + 1e-9, kappa.max()
    assert not path.warnings
    assert path.x[0] == 0.059 and np.all(np.diff(path.x[:50]) > 0.0)  # straight on, no stub behind


def test_reached_means_near_or_passed_along_the_next_leg():
    assert waypoints._reached((0.3, 0.2), (0.0, 0.0), (10.0, 0.0), 1.0)  # near
    assert waypoints._reached((4.0, 0.5), (0.0, 0.0), (10.0, 0.0), 1.0)  # past it, beside the leg
    assert not waypoints._reached((4.0, 2.0), (0.0, 0.0), (10.0, 0.0), 1.0)  # past it, off the leg
    assert not waypoints._reached((-3.0, 0.0), (0.0, 0.0), (10.0, 0.0), 1.0)  # before it
    assert not waypoints._reached((12.0, 0.0), (0.0, 0.0), (10.0, 0.0), 1.0)  # beyond the next waypoint


def test_the_last_waypoint_is_never_dropped_and_zero_radius_keeps_the_old_behaviour():
    path, _ = _plan((0.2, 0.0), [(0.5, 0.0)])
    assert math.isclose(path.x[-1], 0.5)
    path, _ = _plan((0.059, 0.003), [(0.0, 0.0), (35.0, 0.0), (35.0, 20.0)], waypoint_reached_m=0.0)
    assert path.warnings  # the reversal stub and the tight corner, as a live run had them
