"""Kinematic bicycle plant: one step by hand, and each actuator limit."""

import math

import msgspec
import pytest

from common.vehicle import load_vehicle
from services.vehicle_sim.plant import PlantState, step_plant

# warehouse_amr: wheelbase 0.5 m, max steer 0.7 rad, 0.6 rad/s, 1.2 m/s fwd, 0.4 m/s rev,
# accel 0.5 m/s^2, hard decel 2.0 m/s^2.
AMR = load_vehicle("warehouse_amr")
NO_LAG = msgspec.structs.replace(AMR, steer_lag_s=0.0)
DT = 0.02


def test_one_step_by_hand():
    s = step_plant(PlantState(x=0.0, y=0.0, psi=0.0, v=1.0, delta=0.0), 1.0, 0.1, DT, NO_LAG)
    # delta: 0 -> 0.1 asks 5 rad/s; limited to 0.6 rad/s * 0.02 s = 0.012 rad.
    assert s.delta == pytest.approx(0.012)
    # omega = v / L * tan(delta) = 1 / 0.5 * tan(0.012) = 0.0240011521; psi = omega * dt.
    assert s.psi == pytest.approx(0.000480023042, rel=1e-9)
    # Position with the new heading and the old speed.
    assert s.x == pytest.approx(0.02 * math.cos(0.000480023042), rel=1e-12)
    assert s.y == pytest.approx(0.02 * math.sin(0.000480023042), rel=1e-9)
    assert s.v == 1.0


def test_straight_line_exact():
    s = step_plant(PlantState(x=1.0, y=2.0, psi=math.pi / 2, v=0.5, delta=0.0), 0.5, 0.0, DT, NO_LAG)
    assert (s.x, s.y, s.psi, s.v) == pytest.approx((1.0, 2.01, math.pi / 2, 0.5))


def test_steering_rate_limit_over_ten_steps():
    s = PlantState(x=0.0, y=0.0, psi=0.0, v=0.0, delta=0.0)
    for _ in range(10):
        s = step_plant(s, 0.0, 0.5, DT, NO_LAG)
    assert s.delta == pytest.approx(0.6 * 0.2)  # 0.12 rad after 0.2 s at 0.6 rad/s


def test_steering_lag_when_rate_is_not_binding():
    lag = msgspec.structs.replace(AMR, steer_lag_s=0.1)
    s = step_plant(PlantState(x=0.0, y=0.0, psi=0.0, v=0.0, delta=0.0), 0.0, 0.01, DT, lag)
    # First-order lag, exact: 0.01 * (1 - exp(-0.02 / 0.1)) = 0.00181269 (rate 0.09 rad/s < 0.6).
    assert s.delta == pytest.approx(0.01 * (1.0 - math.exp(-0.2)))


def test_steering_angle_limit():
    s = PlantState(x=0.0, y=0.0, psi=0.0, v=0.0, delta=0.69)
    for _ in range(20):
        s = step_plant(s, 0.0, 2.0, DT, NO_LAG)
    assert s.delta == AMR.max_steer_rad


def test_acceleration_and_braking_limits():
    up = step_plant(PlantState(x=0.0, y=0.0, psi=0.0, v=0.0, delta=0.0), 1.0, 0.0, DT, AMR)
    assert up.v == pytest.approx(0.5 * DT)  # 0.01 m/s
    down = step_plant(PlantState(x=0.0, y=0.0, psi=0.0, v=1.0, delta=0.0), 0.0, 0.0, DT, AMR)
    assert down.v == pytest.approx(1.0 - 2.0 * DT)  # hard decel: 0.96 m/s


def test_speed_limits_forward_and_reverse():
    s = PlantState(x=0.0, y=0.0, psi=0.0, v=1.19, delta=0.0)
    s = step_plant(s, 5.0, 0.0, DT, AMR)
    assert s.v == AMR.max_speed_mps
    r = PlantState(x=0.0, y=0.0, psi=0.0, v=-0.395, delta=0.0)
    r = step_plant(r, -3.0, 0.0, DT, AMR)
    assert r.v == -AMR.max_reverse_speed_mps


def test_braking_stops_at_zero_before_reversing():
    s = step_plant(PlantState(x=0.0, y=0.0, psi=0.0, v=0.01, delta=0.0), -0.4, 0.0, DT, AMR)
    assert s.v == 0.0
    s = step_plant(s, -0.4, 0.0, DT, AMR)
    assert s.v == pytest.approx(-0.01)  # then accelerates in reverse at max_accel


def test_heading_wraps():
    s = step_plant(PlantState(x=0.0, y=0.0, psi=math.pi - 0.001, v=1.0, delta=0.5), 1.0, 0.5, DT, NO_LAG)
    assert -math.pi <= s.psi <= math.pi
    assert s.psi < 0.0
