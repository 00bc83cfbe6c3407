"""Global planner core and the `waypoints` strategy."""

import math

import numpy as np
import pytest

from common.schemas import Header, PlanRequest, Pose2D, Region
from common.vehicle import VehicleProfile
from services.global_planner.core import PlannerParams, RouteRevisions, plan, to_global_path
from services.global_planner.strategies import registry

# min turning radius = 2 / tan(0.5) = 3.6604 m; fillet radius 1.2 x that = 4.3925 m.
VEHICLE = VehicleProfile(
    name="test", wheelbase_m=2.0, length_m=3.0, width_m=1.0, rear_overhang_m=0.5, track_m=0.8,
    max_steer_rad=0.5, max_steer_rate_radps=0.5, max_speed_mps=3.0, max_reverse_speed_mps=1.0,
    max_accel_mps2=1.0, comfort_decel_mps2=1.0, hard_decel_mps2=2.0,
)
R_MIN = 2.0 / math.tan(0.5)
R_FILLET = 1.2 * R_MIN


def request(points, directions=(), start=(0.0, 0.0), **kw) -> PlanRequest:
    return PlanRequest(
        vehicle="t", route_id="r", start=Pose2D(x=start[0], y=start[1], psi=0.0),
        waypoints=[Pose2D(x=x, y=y) for x, y in points], directions=list(directions), **kw,
    )


def arrays(path):
    return {k: np.asarray(getattr(path, k)) for k in ("x", "y", "psi", "kappa", "v_max", "direction", "segment_id")}


def spacing(p) -> np.ndarray:
    return np.hypot(np.diff(p["x"]), np.diff(p["y"]))


def test_straight_leg_spacing_heading_and_speed():
    out = plan(request([(10.0, 0.0)]), VEHICLE)
    assert out.ok and out.reason == ""
    p = arrays(out.path)
    # 10 m at <= 0.25 m: 40 intervals of exactly 0.25 m, 41 points.
    assert len(p["x"]) == 41
    np.testing.assert_allclose(spacing(p), 0.25)
    assert (p["psi"] == 0.0).all() and (p["kappa"] == 0.0).all()
    assert (p["v_max"] == 3.0).all() and (p["direction"] == 1).all() and (p["segment_id"] == 0).all()
    assert (p["x"][-1], p["y"][-1]) == (10.0, 0.0)


def test_diagonal_leg_heading():
    p = arrays(plan(request([(3.0, 3.0)]), VEHICLE).path)
    np.testing.assert_allclose(p["psi"], math.pi / 4)
    assert spacing(p).max() <= 0.25 + 1e-12


def test_corner_fillet_radius_and_curvature():
    out = plan(request([(20.0, 0.0), (20.0, 20.0)]), VEHICLE)
    assert out.ok and out.reason == ""
    p = arrays(out.path)
    assert spacing(p).max() <= 0.25 + 1e-12
    arc = np.flatnonzero(p["kappa"] != 0.0)
    assert p["kappa"][arc] == pytest.approx(1.0 / R_FILLET)  # left turn: positive
    assert 1.0 / p["kappa"][arc].max() >= R_MIN
    # Arc points lie on a circle of radius R around (20 - R, R), tangent to both legs.
    centre = np.array([20.0 - R_FILLET, R_FILLET])
    radii = np.hypot(p["x"][arc] - centre[0], p["y"][arc] - centre[1])
    np.testing.assert_allclose(radii, R_FILLET, atol=1e-9)
    # Discrete curvature from heading change over arc length agrees with 1/R.
    ds = spacing(p)[arc[1:-1]]
    dpsi = np.diff(p["psi"])[arc[1:-1]]
    np.testing.assert_allclose(dpsi / ds, 1.0 / R_FILLET, rtol=1e-3)
    assert p["psi"][-1] == pytest.approx(math.pi / 2)


def test_right_turn_has_negative_curvature():
    p = arrays(plan(request([(20.0, 0.0), (20.0, -20.0)]), VEHICLE).path)
    assert p["kappa"].min() == pytest.approx(-1.0 / R_FILLET)


def test_short_legs_shrink_the_fillet_and_warn():
    # 90 degree corner needs tangent length R = 4.39 m; legs of 2 m allow only 2 m -> R = 2 m < R_MIN.
    out = plan(request([(2.0, 0.0), (2.0, 2.0)]), VEHICLE)
    assert out.ok
    assert "below the minimum turning radius" in out.reason and "waypoints[0]" in out.reason
    p = arrays(out.path)
    assert p["kappa"].max() == pytest.approx(1.0 / 2.0)
    assert spacing(p).max() <= 0.25 + 1e-12


def test_leg_shared_between_two_corners():
    # Zig-zag: the middle 6 m leg is shared by two 90 degree corners needing 4.39 m each -> 3 m each.
    out = plan(request([(10.0, 0.0), (10.0, 6.0), (20.0, 6.0)]), VEHICLE)
    p = arrays(out.path)
    assert set(np.round(np.abs(p["kappa"][p["kappa"] != 0]), 9)) == {round(1 / 3.0, 9)}
    assert "below the minimum turning radius" in out.reason


def test_reverse_leg_flips_heading_and_starts_a_segment():
    out = plan(request([(10.0, 0.0), (5.0, 0.0)], directions=[1, -1]), VEHICLE)
    assert out.ok
    p = arrays(out.path)
    fwd, rev = p["segment_id"] == 0, p["segment_id"] == 1
    assert (p["direction"][fwd] == 1).all() and (p["direction"][rev] == -1).all()
    # Travelling west in reverse: the body still faces east.
    np.testing.assert_allclose(p["psi"][rev], 0.0, atol=1e-12)
    assert (p["v_max"][rev] == 1.0).all() and (p["v_max"][fwd] == 3.0).all()
    # The cusp is sharp: forward ends at (10, 0) and reverse starts there.
    last_fwd, first_rev = np.flatnonzero(fwd)[-1], np.flatnonzero(rev)[0]
    assert first_rev == last_fwd + 1
    assert (p["x"][last_fwd], p["x"][first_rev]) == (10.0, 10.0)
    assert (p["kappa"] == 0.0).all()
    assert p["x"][-1] == 5.0


def test_reverse_leg_heading_opposite_to_travel_on_a_diagonal():
    p = arrays(plan(request([(-3.0, -4.0)], directions=[-1]), VEHICLE).path)
    travel = np.arctan2(np.diff(p["y"]), np.diff(p["x"]))
    body = p["psi"][:-1]
    np.testing.assert_allclose(np.cos(body - travel), -1.0, atol=1e-9)
    assert (p["segment_id"] == 0).all() and (p["direction"] == -1).all()


def test_segment_ids_increment_on_each_direction_change():
    out = plan(request([(5.0, 0.0), (2.0, 0.0), (8.0, 0.0)], directions=[1, -1, 1]), VEHICLE)
    p = arrays(out.path)
    assert sorted(set(p["segment_id"].tolist())) == [0, 1, 2]
    assert (np.diff(p["segment_id"]) >= 0).all()


def test_request_speed_cap():
    p = arrays(plan(request([(5.0, 0.0), (0.0, 0.0)], directions=[1, -1], v_max_mps=0.5), VEHICLE).path)
    assert (p["v_max"] == 0.5).all()


@pytest.mark.parametrize(
    "req, words",
    [
        (request([]), "waypoints: empty"),
        (request([(float("nan"), 1.0)]), "waypoints[0].x"),
        (request([(1.0, 1.0)], start=(0.0, float("inf"))), "start.y"),
        (request([(1.0, 1.0)], strategy="rrt_star"), "unknown strategy 'rrt_star'; known: auto, "),
        (request([(1.0, 1.0)], directions=[1, 1]), "directions: 2 entries"),
        (request([(1.0, 1.0)], directions=[0]), "directions[0]=0"),
        (request([(1.0, 1.0)], v_max_mps=-1.0), "v_max_mps"),
        (request([(1e6, 0.0)]), "max_path_length_m"),
        (request([(0.0, 0.0)]), "coincides with the start"),
        (request([(5.0, 0.0), (1.0, 0.0)]), "turns back on itself at waypoints[0]"),
    ],
)
def test_bad_requests_are_refused_with_a_reason(req, words):
    out = plan(req, VEHICLE)
    assert not out.ok and out.path is None
    assert words in out.reason


def test_waypoint_repeating_the_previous_point_is_dropped():
    out = plan(request([(0.0, 0.0), (5.0, 0.0), (5.0, 0.0), (10.0, 0.0)]), VEHICLE)
    assert out.ok and out.reason == ""
    p = arrays(out.path)
    assert len(p["x"]) == 41 and spacing(p).min() > 0.0


def test_registry_and_wire_message():
    assert "waypoints" in registry.strategies()
    out = plan(request([(1.0, 0.0)]), VEHICLE, PlannerParams(max_spacing_m=0.2))
    rev = RouteRevisions()
    assert [rev.next("a"), rev.next("a"), rev.next("b")] == [0, 1, 0]
    msg = to_global_path(out.path, Header(vehicle="t", seq=0, stamp_ns=1), "a", 1, "waypoints")
    assert msg.route_id == "a" and msg.revision == 1 and len(msg.x) == len(msg.segment_id) == 6


def test_a_route_through_an_avoided_region_is_refused_with_the_region_named():
    """A replan after a blockage names the blocked region; `waypoints` cannot route round it, so it says so
    instead of returning the same blocked line (every strategy's output is checked the same way)."""
    blocked = Region(x=10.0, y=0.0, radius_m=0.5)
    out = plan(request([(20.0, 0.0)], avoid=[blocked]), VEHICLE)
    assert not out.ok and "avoid[0] at (10.00, 0.00)" in out.reason and "cannot route round it" in out.reason
    clear = plan(request([(20.0, 0.0)], avoid=[Region(x=10.0, y=3.0, radius_m=0.5)]), VEHICLE)
    assert clear.ok  # a region off the route is no obstacle to it


@pytest.mark.parametrize("region, words", [
    (Region(x=math.nan, y=0.0, radius_m=1.0), "avoid[0]"),
    (Region(x=1.0, y=0.0, radius_m=0.0), "radius_m > 0"),
])
def test_a_bad_avoided_region_is_a_clear_refusal(region, words):
    out = plan(request([(20.0, 0.0)], avoid=[region]), VEHICLE)
    assert not out.ok and words in out.reason
