"""Fleet scenario files (`[[fleet]]`): loading, the field paths of bad files, each vehicle's view."""

import math

import numpy as np
import pytest

from common import scenario as scenario_format
from common.config import ConfigError
from common.scenario import load_scenario
from services.vehicle_sim import collision
from services.vehicle_sim.core import VehicleSim
from worlds.geometry import route_poses

FLEETS = scenario_format.fleet_available()

GOOD = """
name = "two"
vehicle = "warehouse_amr"
[world]
bounds = [0.0, 0.0, 30.0, 30.0]
[[fleet]]
id = "a"
start = {{ x = 1.0, y = 5.0, psi = 0.0 }}
mission = {{ waypoints = [[1.0, 5.0], [20.0, 5.0]] }}
[[fleet]]
id = "b"
vehicle = "utility_truck"
start = {{ x = 5.0, y = 20.0, psi = 0.0 }}
mission = {{ waypoints = [[5.0, 20.0], [25.0, 20.0]], context = "precision_arrival" }}
{extra}
"""


def write(tmp_path, text: str):
    p = tmp_path / "fleet.toml"
    p.write_text(text)
    return p


def test_a_fleet_file_gives_each_vehicle_its_own_view(tmp_path):
    sc = load_scenario(write(tmp_path, GOOD.format(extra="")))
    assert sc.vehicle_ids() == ["a", "b"] and sc.start is None and sc.mission is None
    a, b = sc.for_vehicle("a"), sc.for_vehicle("b")
    assert (a.start.x, a.start.y, a.vehicle, a.fleet) == (1.0, 5.0, "warehouse_amr", [])
    assert (b.start.y, b.vehicle, b.mission.context) == (20.0, "utility_truck", "precision_arrival")
    assert a.world == b.world == sc.world and a.source == sc.source
    assert b.vehicle_profile().name == "utility_truck"


def test_a_single_vehicle_scenario_is_every_vehicles_view():
    sc = load_scenario("warehouse_aisle")
    assert sc.for_vehicle("amr7") is sc and sc.vehicle_ids() == []


def test_a_vehicle_not_in_the_fleet_is_refused(tmp_path):
    sc = load_scenario(write(tmp_path, GOOD.format(extra="")))
    with pytest.raises(ConfigError, match=r"vehicle 'c' is not in the fleet of scenario 'two' \(its vehicles: a, b\)"):
        sc.for_vehicle("c")


@pytest.mark.parametrize("extra, message", [
    ("[start]\nx = 0.0\ny = 0.0\npsi = 0.0", r"own start in its \[\[fleet\]\] entry; drop the top-level start"),
    ('[[fleet]]\nid = "a"\nstart = { x = 1.0, y = 1.0, psi = 0.0 }\nmission = { waypoints = [[2.0, 2.0]] }',
     r"fleet\[2\]\.id 'a' names a vehicle twice"),
    ('[[fleet]]\nid = "a/b"\nstart = { x = 1.0, y = 1.0, psi = 0.0 }\nmission = { waypoints = [[2.0, 2.0]] }',
     r"at `\$\.fleet\[2\]\.id`"),
    ('[[fleet]]\nid = "c"\nstart = { x = 1.0, y = 1.0 }\nmission = { waypoints = [[2.0, 2.0]] }',
     r"missing required field `psi` - at `\$\.fleet\[2\]\.start`"),
    ('[[fleet]]\nid = "c"\nstart = { x = 1.0, y = 1.0, psi = 0.0 }\nmission = { waypoints = [] }',
     r"mission.waypoints must not be empty .* at `\$\.fleet\[2\]\.mission`"),
    ('[[fleet]]\nid = "c"\nstart = { x = 1.0, y = 1.0, psi = 0.0 }\nmission = { waypoints = [[2.0, 2.0]] }\n'
     'speed = 3', r"unknown field `speed` - at `\$\.fleet\[2\]`"),
])
def test_a_bad_fleet_file_names_the_field(tmp_path, extra, message):
    with pytest.raises(ConfigError, match=message):
        load_scenario(write(tmp_path, GOOD.format(extra=extra)))


def test_a_fleet_vehicle_without_a_profile_is_refused(tmp_path):
    text = GOOD.format(extra="").replace('vehicle = "warehouse_amr"\n', "", 1)
    with pytest.raises(ConfigError, match=r"fleet\[0\]\.vehicle: no profile"):
        load_scenario(write(tmp_path, text))
    with pytest.raises(ConfigError, match="unknown vehicle|not found"):
        load_scenario(write(tmp_path, GOOD.format(extra="").replace('"utility_truck"', '"hovercraft"')))


def test_a_plain_scenario_still_needs_its_start_and_mission(tmp_path):
    p = write(tmp_path, 'name = "x"\nvehicle = "warehouse_amr"\n[world]\nbounds = [0.0, 0.0, 9.0, 9.0]\n')
    with pytest.raises(ConfigError, match=r"start is required \(or give each vehicle its own in \[\[fleet\]\]"):
        load_scenario(p)


def test_fleet_files_are_kept_out_of_the_single_vehicle_lists():
    assert {"fleet_aisle_grid", "fleet_yard", "fleet_aisle_headon"} <= set(FLEETS)
    assert not set(FLEETS) & set(scenario_format.available())
    assert set(scenario_format.fleet_suite()) == set(FLEETS)  # every shipped fleet file states its criteria


@pytest.mark.parametrize("name", FLEETS)
def test_shipped_fleets_start_apart_with_clear_routes(name):
    """Every vehicle starts collision-free, on its route, apart from the others; its route keeps clear of the world."""
    sc = load_scenario(name)
    sims = {v: VehicleSim(sc.for_vehicle(v), seed=0) for v in sc.vehicle_ids()}
    for v, sim in sims.items():
        view = sim.scenario
        assert sim.ground_truth().min_clearance_m > 0.0
        assert (view.start.x, view.start.y) == pytest.approx(tuple(view.mission.waypoints[0][:2]))
        corners = np.asarray(sim.profile.footprint_corners())
        route = route_poses(view.mission.waypoints, 1.5 * sim.profile.min_turn_radius_m, 0.1)
        worst = min(sim.world.clearance(collision.place_footprint(corners, x, y, psi)) for x, y, psi in route)
        assert worst >= (0.3 if sim.profile.name == "warehouse_amr" else 1.0), f"{v}: {worst:.2f} m"
    footprints = [s.footprint() for s in sims.values()]
    gaps = [collision.convex_to_edges_distance(a, *collision.edges_of(b))
            for i, a in enumerate(footprints) for b in footprints[i + 1:]]
    assert min(gaps) > 1.0 and all(math.isfinite(g) for g in gaps)
