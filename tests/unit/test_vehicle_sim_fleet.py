"""Vehicles of a fleet in one simulated world (services/vehicle_sim/fleet.py): each in the others' perception
as disks covering its footprint, with its velocity; contact counts as a collision for both."""

import math

import numpy as np
import pytest

from common.scenario import FleetVehicle, Mission, Perception, Scenario, Start, World
from common.schemas import Header, Trajectory
from common.vehicle import load_vehicle
from services.vehicle_sim import collision
from services.vehicle_sim.core import VehicleSim
from services.vehicle_sim.fleet import footprint_disks, vehicle_gap
from services.vehicle_sim.node import step_nodes
from services.vehicle_sim.node import SimNode

DT = 0.02


def fleet(starts: dict[str, tuple[float, float, float]], vehicle: str = "warehouse_amr", **over) -> Scenario:
    entries = [FleetVehicle(id=v, start=Start(x=x, y=y, psi=psi), mission=Mission(waypoints=[[x + 5.0, y]]))
               for v, (x, y, psi) in starts.items()]
    return Scenario(name="f", vehicle=vehicle, world=World(bounds=(-50.0, -50.0, 50.0, 50.0)), fleet=entries, **over)


def nodes_of(sc: Scenario) -> list[SimNode]:
    return [SimNode(v, VehicleSim(sc.for_vehicle(v), seed=i), 50.0) for i, v in enumerate(sc.vehicle_ids())]


def drive(v: float) -> Trajectory:
    return Trajectory(header=Header(vehicle="x", seq=0, stamp_ns=0), cycle_time_ns=0, x=[0.0, 0.0], y=[0.0, 0.0],
                      psi=[0.0, 0.0], v=[v, v], delta=[0.0, 0.0], t=[0.0, 10.0], source="optimizer")


@pytest.mark.parametrize("profile", ["warehouse_amr", "tractor", "utility_truck", "golf_cart"])
def test_the_disks_cover_the_footprint_rectangle(profile):
    p = load_vehicle(profile)
    x, y, psi = 3.0, -2.0, 0.7
    disks = footprint_disks(p, x, y, psi)
    assert len(disks) == math.ceil(p.length_m / p.width_m)
    corners = collision.place_footprint(np.asarray(p.footprint_corners()), x, y, psi)
    rng = np.random.default_rng(0)
    w = rng.dirichlet(np.ones(4), size=2000)  # points inside the (convex) rectangle, and its corners
    points = np.vstack([w @ corners, corners])
    d = np.hypot(points[:, None, 0] - disks[None, :, 0], points[:, None, 1] - disks[None, :, 1])
    assert np.all(np.min(d - disks[None, :, 2], axis=1) <= 1e-9)
    assert disks[0, 2] - p.width_m / 2 < p.width_m / 3  # they stick out beyond the sides by less than a third


def test_each_vehicle_perceives_the_others_as_moving_vehicle_disks():
    sc = fleet({"a": (0.0, 0.0, 0.0), "b": (5.0, 0.0, math.pi / 2)})
    a, b = nodes_of(sc)
    for k in range(1, 51):
        b.sim.apply_trajectory(drive(1.0), (k - 1) * DT)  # fresh commands: the watchdog would brake
        outs = step_nodes([a, b], k, DT)
    seen = outs[0].obstacles.obstacles  # a perception step (every 5th at 10 Hz)
    assert [o.id for o in seen] == ["b#0", "b#1"] and {o.kind for o in seen} == {"vehicle"}
    expect = footprint_disks(b.sim.profile, b.sim.state.x, b.sim.state.y, b.sim.state.psi)
    assert np.asarray([(o.x, o.y, o.radius_m) for o in seen]) == pytest.approx(expect)  # no noise here
    assert all(o.vx == pytest.approx(0.0, abs=1e-9) and o.vy == pytest.approx(b.sim.state.v) for o in seen)
    assert b.sim.state.v > 0.5
    assert [o.id for o in outs[1].obstacles.obstacles] == ["a#0", "a#1"]


def test_another_vehicle_beyond_the_sensor_range_is_not_perceived():
    sc = fleet({"a": (0.0, 0.0, 0.0), "b": (30.0, 0.0, 0.0)}, perception=Perception(range_m=20.0, rate_hz=50.0))
    outs = step_nodes(nodes_of(sc), 1, DT)
    assert outs[0].obstacles.obstacles == [] and outs[0].true.vehicle_clearance_m > 25.0


def test_contact_between_two_vehicles_is_a_collision_for_both():
    sc = fleet({"a": (0.0, 0.0, 0.0), "b": (3.0, 0.0, math.pi)})  # nose to nose, 3 m between rear axles
    a, b = nodes_of(sc)
    gap0 = step_nodes([a, b], 1, DT)[0].true.vehicle_clearance_m
    assert gap0 == pytest.approx(3.0 - 2 * 0.65, abs=1e-6)  # each front is 0.65 m ahead of its rear axle
    hit_at = None
    for k in range(2, 200):
        a.sim.apply_trajectory(drive(1.0), (k - 1) * DT)
        ta, tb = (out.true for out in step_nodes([a, b], k, DT))
        assert ta.vehicle_clearance_m == pytest.approx(tb.vehicle_clearance_m)  # one gap, seen from both sides
        if ta.collision:
            hit_at = k
            break
    assert hit_at is not None and tb.collision and ta.collision_count == tb.collision_count == 1
    assert ta.min_clearance_m == 0.0 and tb.min_clearance_m == 0.0


def test_the_gap_between_footprints_is_exact_and_symmetric():
    square = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    assert vehicle_gap(square, square + [3.0, 0.0]) == pytest.approx(2.0)
    assert vehicle_gap(square + [3.0, 4.0], square) == pytest.approx(math.hypot(2.0, 3.0))
    small = 0.25 * square + 0.4  # wholly inside: no edge crosses, still contact
    assert vehicle_gap(small, square) == 0.0 and vehicle_gap(square, small) == 0.0


def test_a_plain_scenario_simulates_as_before_without_the_others():
    sc = fleet({"a": (0.0, 0.0, 0.0)}).for_vehicle("a")
    alone, stepped = VehicleSim(sc, seed=3), VehicleSim(sc, seed=3)
    for k in range(1, 100):
        for sim in (alone, stepped):
            sim.apply_trajectory(drive(0.8), (k - 1) * DT)
        alone.step(DT, k * DT)
        stepped.advance(DT, k * DT)
        stepped.see_fleet([], k * DT)
    assert alone.ground_truth() == stepped.ground_truth()
    assert alone.localization() == stepped.localization()
