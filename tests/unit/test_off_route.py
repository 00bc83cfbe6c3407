"""A vehicle at rest where its route ends but out of reach of the end point (it swung wide) is reported
`off_route`, and the mission replans from where it stands instead of waiting there for good."""

from __future__ import annotations

from services.local_planner.core import Planner, PlannerState
from services.local_planner.core.planner import REASON_OFF_ROUTE
from tests import factories as F
from tests.unit.test_mission_fsm import FWD, REC, RequestPlan, Tick, executing, of, play, status


def _step(x: float, y: float, v: float = 0.0):
    planner = Planner(F.params("golf_cart"), warm=False)  # open area: stop margin 1.5 m, near goal 0 at 3 m
    path = F.straight_path(20.0)
    out, _ = planner.step(PlannerState(), F.inputs(F.state(x, y, 0.0, v), path, F.empty_tile(cx=x, cy=y)))
    return out.trajectory


def test_at_rest_past_the_stop_point_and_beside_the_goal_is_off_route():
    # Nearest route point x = 19 (1 m from the end, inside the 1.5 m margin); 4 m left of the goal.
    t = _step(19.0, 4.0)
    assert (t.source, t.reason) == ("stop", REASON_OFF_ROUTE)


def test_the_ordinary_stop_short_of_the_goal_is_not_off_route():
    t = _step(18.5, 0.1)  # the margin short of the goal, on the route: completion's business
    assert t.reason != REASON_OFF_ROUTE


def test_moving_or_mid_route_is_not_off_route():
    assert _step(19.0, 4.0, v=0.5).reason != REASON_OFF_ROUTE
    assert _step(10.0, 4.0).reason != REASON_OFF_ROUTE


def test_the_mission_replans_from_where_an_off_route_vehicle_stands():
    fsm, actions, trace = play([(1.0, status("off_route", pointer=14)), (4.01, Tick())],
                               executing())
    assert trace == [FWD, REC]
    assert len(of(RequestPlan, actions)) == 1 and fsm.replans == 1
