"""Every scenario file loads, starts collision-free, and its nominal route keeps clear of the true world.

The nominal route is the mission's polyline with each corner replaced by a
circular fillet (what the global planner does, at a radius of at least the
vehicle's minimum turning radius); the footprint is placed along it with the
rear axle on the route and the heading along it.
"""

import math

import numpy as np
import pytest

from common import scenario as scenario_format
from common.config import ConfigError
from common.scenario import load_scenario
from services.vehicle_sim import collision
from services.vehicle_sim.core import VehicleSim
from worlds.geometry import route_poses

NAMES = scenario_format.available()
# Outdoors the GNSS error is metres; keep a wider true margin there.
MIN_NOMINAL_CLEARANCE_M = {"warehouse_amr": 0.3}
OUTDOOR_CLEARANCE_M = 1.0
# Routes drawn into a wall on purpose that must still complete (the mission's replan goes round it).
ROUTED_INTO_A_WALL = {"eval_blocked_corridor"}


@pytest.mark.parametrize("name", NAMES)
def test_start_pose_is_collision_free(name):
    sc = load_scenario(name)
    gt = VehicleSim(sc, seed=0).ground_truth()
    assert not gt.collision
    assert gt.min_clearance_m > 0.0


@pytest.mark.parametrize("name", NAMES)
def test_start_is_on_the_route_heading_along_the_first_leg(name):
    sc = load_scenario(name)
    task = sc.mission.task_list()[0]
    if sc.mission.tasks and (task.kind != "route" or len(task.waypoints) < 2):
        pytest.skip("the first task is planned from wherever the vehicle stands (goto, park, cover, a lane-graph stop)")
    first, second = task.waypoints[0], task.waypoints[1]
    assert (sc.start.x, sc.start.y) == pytest.approx(tuple(first[:2]))
    leg = math.atan2(second[1] - first[1], second[0] - first[0])
    assert math.cos(sc.start.psi - leg) == pytest.approx(1.0)


@pytest.mark.parametrize("name", NAMES)
def test_nominal_route_keeps_clear(name):
    """A scenario to be completed has a clear route; one built to be blocked (criteria outcome "failed") has not."""
    sc = load_scenario(name)
    sim = VehicleSim(sc, seed=0)
    profile = sim.profile
    need = MIN_NOMINAL_CLEARANCE_M.get(profile.name, OUTDOOR_CLEARANCE_M)
    corners = np.asarray(profile.footprint_corners())
    blocked = (sc.criteria is not None and sc.criteria.outcome == "failed") or name in ROUTED_INTO_A_WALL
    # The routes the `waypoints` strategy draws as given; the other strategies see the world and plan round
    # it (the planner checks their paths against it; tests/unit/test_new_scenarios.py plans them).
    lines = [t.waypoints for t in sc.mission.task_list() if t.kind == "route" and t.strategy in ("", "waypoints")]
    if not lines:
        pytest.skip("no waypoints route: every task is planned by a strategy that sees the world")
    for waypoints in lines:
        for radius in (profile.min_turn_radius_m, 1.5 * profile.min_turn_radius_m):
            route = route_poses(waypoints, radius, 0.1)
            worst = min(sim.world.clearance(collision.place_footprint(corners, x, y, psi)) for x, y, psi in route)
            if blocked:
                assert worst == 0.0, f"{name} should block its route, clearance {worst:.2f} m"
            else:
                assert worst >= need, f"{name}: {worst:.2f} m at fillet radius {radius:.2f} m"


def test_scenario_specifics():
    aisle = load_scenario("warehouse_aisle")
    assert aisle.vehicle == "warehouse_amr" and aisle.mission.context == "precision_arrival"
    assert (aisle.sdf_resolution_m, aisle.sdf_size_cells) == (0.05, 200)
    length = sum(np.linalg.norm(np.diff(np.asarray([w[:2] for w in aisle.mission.waypoints]), axis=0), axis=1))
    assert 25.0 <= length <= 35.0

    field = load_scenario("field_headland")
    assert field.vehicle == "tractor" and field.noise.profile == "gnss"
    arc = np.asarray([w[:2] for w in field.mission.waypoints[1:10]])
    radii = np.linalg.norm(arc - np.array([50.0, 6.0]), axis=1)
    assert radii == pytest.approx(6.0, abs=1e-3)  # the headland arc, wider than the 3.8 m minimum

    yard = load_scenario("construction_pedestrian")
    assert yard.vehicle == "utility_truck" and yard.criteria.expect_ebrake
    (ped,) = yard.actors
    ys = [p[1] for p in ped.path]
    assert min(ys) < 0.0 < max(ys)  # the pedestrian crosses the first leg (y = 0)


def test_pedestrian_blocks_a_truck_that_does_not_brake():
    """Without an emergency stop, a truck holding 3 m/s hits the pedestrian: the brake is needed."""
    from common.schemas import Header, Trajectory

    sim = VehicleSim(load_scenario("construction_pedestrian"), seed=0)
    go = Trajectory(
        header=Header(vehicle="t", seq=0, stamp_ns=0),
        cycle_time_ns=0, x=[0.0], y=[0.0], psi=[0.0], v=[3.0], delta=[0.0], t=[0.1], source="optimizer",
    )  # fmt: skip
    for k in range(1, 1000):
        sim.apply_trajectory(go, k * 0.02)
        sim.step(0.02, k * 0.02)
        if sim.ground_truth().collision or sim.ground_truth().x > 27.0:
            break
    assert sim.ground_truth().collision


def write(tmp_path, text: str):
    p = tmp_path / "bad.toml"
    p.write_text(text)
    return p


GOOD = """
name = "t"
vehicle = "warehouse_amr"
{extra}
[world]
bounds = [0.0, 0.0, 10.0, 10.0]
[start]
x = 1.0
y = 1.0
psi = 0.0
[mission]
waypoints = [[1.0, 1.0], [5.0, 1.0]]
"""


def test_good_minimal_file_loads(tmp_path):
    sc = load_scenario(write(tmp_path, GOOD.format(extra="")))
    assert sc.noise.profile == "none" and sc.perception.range_m == 20.0


@pytest.mark.parametrize(
    "extra, field",
    [
        ("inflation_m = -1.0", "inflation_m"),
        ("sdf_size_cells = 4", "sdf_size_cells"),
        ("lookahead = 3.0", "lookahead"),
        ("[noise]\nprofile = 'fog'", "profile"),
        ("[perception]\nrange_m = 0.0", "range_m"),
    ],
)
def test_bad_field_names_the_field(tmp_path, extra, field):
    with pytest.raises(ConfigError, match=field):
        load_scenario(write(tmp_path, GOOD.format(extra=extra)))


def test_bad_actor_field_names_it(tmp_path):
    actor = "[[actors]]\nid = 'p'\nkind = 'pedestrian'\nradius_m = 0.3\npath = [[1.0, 1.0]]\nspeed_mps = -1.0\n"
    with pytest.raises(ConfigError, match=r"actors\[0\]\.speed_mps"):
        load_scenario(write(tmp_path, GOOD.format(extra="") + actor))


def test_unknown_vehicle_is_an_error(tmp_path):
    with pytest.raises(ConfigError, match="vehicle profile 'hovercraft' not found"):
        load_scenario(write(tmp_path, GOOD.format(extra="").replace("warehouse_amr", "hovercraft")))


def test_occupancy_grid_npy_and_pgm(tmp_path):
    """Row 0 of a .npy is the south edge; a .pgm is an image (top row north, dark = occupied)."""
    occ = np.zeros((20, 20), dtype=np.uint8)
    occ[0:2, 10:12] = 255  # cells x 5.0..6.0, y 0.0..1.0 at 0.5 m
    np.save(tmp_path / "map.npy", occ)
    img = np.full((20, 20), 255, dtype=np.uint8)
    img[::-1][0:2, 10:12] = 0
    (tmp_path / "map.pgm").write_bytes(b"P5\n# test map\n20 20\n255\n" + img.tobytes())
    for name in ("map.npy", "map.pgm"):
        grid = f"[world.grid]\nfile = '{name}'\nresolution_m = 0.5\norigin = [0.0, 0.0]\n"
        text = GOOD.format(extra="").replace("[start]", grid + "[start]")
        sc = load_scenario(write(tmp_path, text.replace("[0.0, 0.0, 10.0, 10.0]", "[-5.0, -5.0, 15.0, 15.0]")))
        occupied = scenario_format.load_grid(sc)
        assert occupied.sum() == 4 and occupied[0:2, 10:12].all()
        # Rear axle (1, 1): the bumper x = 1.65 spans y 0.7..1.3, facing the cells' west side x = 5.0.
        assert VehicleSim(sc, seed=0).ground_truth().min_clearance_m == pytest.approx(3.35)


def test_the_suite_is_every_scenario_with_criteria(tmp_path):
    from common.scenario import suite

    names = suite()
    assert "warehouse_aisle" in names and "construction_pedestrian" in names
    assert all(load_scenario(n).criteria is not None for n in names)
    text = scenario_format.resolve_path("warehouse_aisle").read_text()
    assert "max_rms_deviation_m = 0.15" in text
    bad = tmp_path / "bad.toml"
    bad.write_text(text.replace("max_rms_deviation_m = 0.15", "max_rms_deviation_m = -1.0"))
    with pytest.raises(ConfigError, match="max_rms_deviation_m"):
        load_scenario(bad)
