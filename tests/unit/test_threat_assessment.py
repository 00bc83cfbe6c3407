"""Threat assessment: corridor geometry, emergency, hysteresis, severity, danger, static map."""

import math

import numpy as np
import pytest

from common.scenario import Polygon, World
from common.schemas import Header, Obstacle, VehicleState
from common.vehicle import VehicleProfile
from services.threat.core import (
    Corridor,
    EmergencyLatch,
    ThreatCore,
    ThreatParams,
    ThreatState,
    TileSpec,
    emergency_distance,
    severity,
)

# front_m = 2.5, rear overhang 0.5, corridor half-width 0.5 + 0.3 = 0.8, hard decel 2 m/s^2.
VEHICLE = VehicleProfile(
    name="test", wheelbase_m=2.0, length_m=3.0, width_m=1.0, rear_overhang_m=0.5, track_m=0.8,
    max_steer_rad=0.5, max_steer_rate_radps=0.5, max_speed_mps=3.0, max_reverse_speed_mps=1.0,
    max_accel_mps2=1.0, comfort_decel_mps2=1.0, hard_decel_mps2=2.0,
)
OPEN = World(bounds=(-50.0, -50.0, 50.0, 50.0))
SPEC = TileSpec(rows=64, cols=64, resolution_m=0.2, inflation_m=0.5)
S = 1_000_000_000  # ns per second


def state(x=0.0, y=0.0, psi=0.0, v=0.0, delta=0.0) -> VehicleState:
    return VehicleState(header=Header(vehicle="t", seq=0, stamp_ns=0), x=x, y=y, psi=psi, v=v, delta=delta)


def person(x, y, radius=0.3, vx=0.0, vy=0.0, id="p") -> Obstacle:
    return Obstacle(id=id, kind="pedestrian", x=x, y=y, radius_m=radius, vx=vx, vy=vy)


def core(world=OPEN, **params) -> ThreatCore:
    return ThreatCore.from_world(world, VEHICLE, SPEC, ThreatParams(**params))


def test_emergency_distance_hand_value():
    # v = 2: v^2 / (2 * 2) = 1.0 stopping + 2 * 0.5 reaction + 0.5 margin.
    assert emergency_distance(2.0, VEHICLE, ThreatParams()) == pytest.approx(2.5)
    assert emergency_distance(-2.0, VEHICLE, ThreatParams()) == pytest.approx(2.5)


def test_emergency_for_obstacle_in_corridor_inside_stopping_distance():
    # Disk at x = 2.5 (bumper) + 0.3 (radius) + 2.0: gap 2.0 m <= 2.5 m.
    result, st = core().assess(ThreatState(), state(v=2.0), [person(4.8, 0.0)], 0)
    assert result.emergency and result.emergency_raw and st.latch.active
    assert result.forward_distance_m == pytest.approx(2.0)
    assert result.danger and result.obstacle_id == "p"
    assert "p" in result.reason


def test_no_emergency_for_obstacle_outside_corridor():
    # Half-width 0.8; a 0.3 m disk at y = 1.3 stays 0.2 m clear of it.
    result, _ = core().assess(ThreatState(), state(v=2.0), [person(4.8, 1.3)], 0)
    assert not result.emergency and result.forward_distance_m is None and result.severity == 0.0
    # Just touching the corridor edge counts.
    result, _ = core().assess(ThreatState(), state(v=2.0), [person(4.8, 1.1)], 0)
    assert result.emergency


def test_obstacle_beyond_stopping_distance_is_danger_not_emergency():
    result, _ = core().assess(ThreatState(), state(v=2.0), [person(5.8, 0.0)], 0)  # gap 3.0 m
    assert not result.emergency and result.danger
    assert result.forward_distance_m == pytest.approx(3.0)
    # severity: max(1 - 3/15, 1 - (3/2)/4) = max(0.8, 0.625)
    assert result.severity == pytest.approx(0.8)
    far, _ = core().assess(ThreatState(), state(v=2.0), [person(13.8, 0.0)], 0)  # gap 11 m > danger 8 m
    assert not far.danger and far.forward_distance_m == pytest.approx(11.0)


def test_stationary_vehicle_keeps_emergency_for_obstacle_within_margin():
    result, _ = core().assess(ThreatState(), state(v=0.0), [person(2.5 + 0.3 + 0.4, 0.0)], 0)  # gap 0.4 <= 0.5
    assert result.emergency


def test_reverse_corridor_is_behind():
    # v = -1: limit 0.25 + 0.5 + 0.5 = 1.25; disk 1.0 m behind the rear bumper (0.5 m behind the axle).
    behind = [person(-(0.5 + 0.3 + 1.0), 0.0)]
    result, st = core().assess(ThreatState(), state(v=-1.0), behind, 0)
    assert result.emergency and result.forward_distance_m == pytest.approx(1.0) and st.direction == -1
    forward, _ = core().assess(ThreatState(), state(v=1.0), behind, 0)
    assert not forward.emergency and forward.forward_distance_m is None
    # At standstill the last direction of travel is kept.
    still, _ = core().assess(st, state(v=0.0), behind, 0)
    assert still.emergency


def test_corridor_follows_the_steering_arc():
    delta = math.atan(0.4)  # kappa = tan(delta) / 2 = 0.2 -> radius 5 m, turning left
    on_arc = person(math.sin(1.2) / 0.2, (1 - math.cos(1.2)) / 0.2)  # rear axle travel 6 m
    result, _ = core().assess(ThreatState(), state(v=1.0, delta=delta), [on_arc], 0)
    assert result.forward_distance_m == pytest.approx(6.0 - 0.3 - 2.5)
    straight_ahead, _ = core().assess(ThreatState(), state(v=1.0, delta=delta), [person(6.0, 0.0)], 0)
    assert straight_ahead.forward_distance_m is None


def test_corridor_round_trip_world_coordinates():
    c = Corridor.ahead(3.0, -2.0, 0.7, math.atan(0.4), -1, VEHICLE, 0.3, 10.0)
    s = np.array([1.0, 3.0, 6.0])
    e = np.array([-0.5, 0.0, 0.7])
    x, y = c.to_world(s, e)
    s2, e2 = c.to_corridor(x, y)
    np.testing.assert_allclose(s2, s, atol=1e-9)
    np.testing.assert_allclose(e2, e, atol=1e-9)


def test_predicted_position_entering_the_corridor_counts():
    # At y = 1.5 the disk is outside; at 2 m/s towards the path it is at y = 0.5 after 0.5 s.
    result, _ = core().assess(ThreatState(), state(v=2.0), [person(4.8, 1.5, vy=-2.0)], 0)
    assert result.emergency
    no_prediction, _ = core(prediction_s=0.0).assess(ThreatState(), state(v=2.0), [person(4.8, 1.5, vy=-2.0)], 0)
    assert not no_prediction.emergency


def test_hysteresis_release_after_clear_for_release_time():
    latch = EmergencyLatch()
    latch = latch.update(True, 0, 1.0)
    assert latch.active
    latch = latch.update(False, int(0.1 * S), 1.0)  # clear from t = 0.1 s
    assert latch.active
    latch = latch.update(False, int(1.05 * S), 1.0)  # 0.95 s clear
    assert latch.active
    latch = latch.update(False, int(1.1 * S), 1.0)  # 1.0 s clear
    assert not latch.active


def test_hysteresis_restarts_when_the_obstacle_returns():
    c = core()
    st = ThreatState()
    near, clear = [person(4.8, 0.0)], []
    _, st = c.assess(st, state(v=2.0), near, 0)
    _, st = c.assess(st, state(v=2.0), clear, int(0.5 * S))
    _, st = c.assess(st, state(v=2.0), near, int(0.9 * S))  # back: the clear timer restarts
    r, st = c.assess(st, state(v=2.0), clear, int(1.0 * S))
    assert r.emergency and not r.emergency_raw and "holding" in r.reason
    r, st = c.assess(st, state(v=2.0), clear, int(1.9 * S))
    assert r.emergency
    r, st = c.assess(st, state(v=2.0), clear, int(2.0 * S))
    assert not r.emergency and r.reason == ""


def test_severity_monotone_in_distance_and_closing_speed():
    p = ThreatParams()
    gaps = np.linspace(0.0, 20.0, 41)
    by_gap = [severity(g, 1.0, p) for g in gaps]
    assert all(a >= b for a, b in zip(by_gap, by_gap[1:]))
    closings = np.linspace(-2.0, 10.0, 49)
    by_speed = [severity(4.0, c, p) for c in closings]
    assert all(a <= b for a, b in zip(by_speed, by_speed[1:]))
    assert severity(0.0, 0.0, p) == 1.0 and severity(30.0, 0.0, p) == 0.0
    assert all(0.0 <= v <= 1.0 for v in by_gap + by_speed)


def test_approaching_obstacle_raises_severity():
    c = core()
    still, _ = c.assess(ThreatState(), state(v=1.0), [person(10.8, 0.0)], 0)  # gap 8 m
    coming, _ = c.assess(ThreatState(), state(v=1.0), [person(10.8, 0.0, vx=-3.0)], 0)
    assert coming.severity > still.severity


def test_static_wall_is_no_threat_by_default():
    wall = Polygon(points=[(8.05, -5.0), (9.0, -5.0), (9.0, 5.0), (8.05, 5.0)])
    world = World(bounds=(-20.0, -20.0, 20.0, 20.0), polygons=[wall])
    result, _ = core(world).assess(ThreatState(), state(v=1.0), [], 0)
    assert not result.danger and result.severity == 0.0 and result.forward_distance_m is None


def test_static_emergency_needs_static_threats():
    with pytest.raises(ValueError, match="static_threats"):
        ThreatParams(static_emergency=True)


def test_static_wall_sets_danger_but_not_emergency_with_static_threats():
    wall = Polygon(points=[(8.05, -5.0), (9.0, -5.0), (9.0, 5.0), (8.05, 5.0)])
    world = World(bounds=(-20.0, -20.0, 20.0, 20.0), polygons=[wall])
    result, _ = core(world, static_threats=True).assess(ThreatState(), state(v=1.0), [], 0)
    # Wall cells start at x = 8.0; bumper at 2.5; conservative by up to half a cell (0.1 m).
    assert result.danger and result.obstacle_id == "static_map"
    assert 5.3 <= result.forward_distance_m <= 5.5
    near_wall = Polygon(points=[(3.05, -5.0), (4.0, -5.0), (4.0, 5.0), (3.05, 5.0)])  # gap ~0.5 m
    near = World(bounds=(-20.0, -20.0, 20.0, 20.0), polygons=[near_wall])
    assert not core(near, static_threats=True).assess(ThreatState(), state(v=1.0), [], 0)[0].emergency
    assert core(near, static_threats=True, static_emergency=True).assess(ThreatState(), state(v=1.0), [], 0)[0].emergency


def test_params_cross_check():
    with pytest.raises(ValueError, match="danger_range_m"):
        ThreatParams(danger_range_m=20.0, corridor_range_m=10.0)
