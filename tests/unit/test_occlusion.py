"""Occlusion in simulated perception (services/vehicle_sim/occlusion.py, `perception.occlusion`): an actor the
sensor cannot see past the static world is not perceived; one in sight, or with occlusion off, is."""

import msgspec
import numpy as np

from common.scenario import Actor, Circle, Mission, OccupancyGrid, Perception, Polygon, Scenario, Start, World
from services.vehicle_sim.core import VehicleSim
from services.vehicle_sim.occlusion import LineOfSight
from services.vehicle_sim.true_world import GridCells, TrueWorld

VAN = Polygon(points=[(8.0, -4.0), (13.0, -4.0), (13.0, -1.5), (8.0, -1.5)])  # a parked van south of the lane


def sim(actor_at: tuple[float, float], occlusion: bool = True, world: World | None = None, **perception) -> VehicleSim:
    sc = Scenario(
        name="occlusion", vehicle="utility_truck",
        world=world or World(bounds=(-20.0, -20.0, 40.0, 20.0), polygons=[VAN]),
        start=Start(x=0.0, y=0.0, psi=0.0), mission=Mission(waypoints=[[30.0, 0.0]]),
        actors=[Actor(id="ped", kind="pedestrian", radius_m=0.3, path=[actor_at], speed_mps=0.0)],
        perception=Perception(range_m=30.0, occlusion=occlusion, **perception),
    )
    return VehicleSim(sc, seed=0)


def seen(s: VehicleSim) -> list[str]:
    return [o.id for o in s.perception()]


def test_an_actor_behind_the_van_is_not_perceived():
    assert seen(sim((11.0, -5.0))) == []


def test_an_actor_in_the_open_is_perceived():
    assert seen(sim((11.0, 1.0))) == ["ped"]


def test_without_occlusion_the_hidden_actor_is_perceived_as_before():
    assert seen(sim((11.0, -5.0), occlusion=False)) == ["ped"]


def test_an_actor_partly_past_the_corner_is_perceived():
    # East of the van: the sight line to the centre (15, -1.9) crosses the van's east side (y -1.65 at x = 13);
    # the rim point square to it, 0.3 m out, passes north of the van's north-east corner (13, -1.5).
    s = sim((15.0, -1.9))
    assert LineOfSight(s.world).blocked((0.0, 0.0), (15.0, -1.9))
    assert seen(s) == ["ped"]


def test_the_sensor_position_moves_the_line_of_sight():
    # Behind the front corner of a block beside the route: hidden from the rear axle, seen from 3 m ahead.
    block = Polygon(points=[(2.0, 0.8), (4.0, 0.8), (4.0, 3.0), (2.0, 3.0)])
    world = World(bounds=(-20.0, -20.0, 40.0, 20.0), polygons=[block])
    assert seen(sim((3.5, 4.0), world=world)) == []
    assert seen(sim((3.5, 4.0), world=world, sensor_forward_m=5.0)) == ["ped"]


def test_circles_and_grid_cells_block_too():
    assert seen(sim((10.0, 0.0), world=World(bounds=(-20.0, -20.0, 40.0, 20.0),
                                             circles=[Circle(x=5.0, y=0.0, radius_m=1.0)]))) == []
    occupied = np.zeros((10, 10), dtype=bool)
    occupied[4:6, 4:6] = True  # cells (4..5, 4..5) of 1 m from (0, -5): the square x 4..6, y -1..1
    sight = LineOfSight(TrueWorld(World(bounds=(-20.0, -20.0, 40.0, 20.0)), GridCells(occupied, 1.0, (0.0, -5.0))))
    assert sight.blocked((0.0, 0.0), (10.0, 0.0)) and not sight.blocked((0.0, 0.0), (10.0, 3.0))
    assert not sight.visible((0.0, 0.0), 10.0, 0.0, 0.3) and sight.visible((0.0, 0.0), 10.0, 2.5, 0.3)


def test_a_walker_stepping_out_from_behind_the_van_is_perceived_late():
    # Walking north along x = 15 in the van's shadow (seen from the origin: bearings between its corners
    # (8, -4) and (13, -1.5)), perceived only once its rim clears the line through (13, -1.5): y about -2.0.
    walker = Actor(id="ped", kind="pedestrian", radius_m=0.3, path=[(15.0, -6.0), (15.0, 2.0)], speed_mps=1.0)
    s = VehicleSim(msgspec.structs.replace(sim((0.0, 0.0)).scenario, actors=[walker]), seed=0)
    first = None
    for k in range(1, 401):
        s.step(0.02, k * 0.02)
        if k % 5 == 0 and first is None and seen(s):
            first = s.actor_poses()["ped"][1]
    edge = -1.5 * 15.0 / 13.0  # the shadow's edge at x = 15: y -1.73; the rim is 0.3 m ahead of the centre
    assert first is not None and edge - 0.3 - 0.1 <= first < edge - 0.3 + 0.1
