"""Strategies see the world: the raster, the vehicle, the avoided regions; setups once per world;
strategies found through the `steerstack.strategies` entry-point group, a third party's too."""

import pytest

from common.scenario import Circle, World
from common.schemas import PlanRequest, Pose2D, Region
from common.vehicle import load_vehicle
from services.global_planner.core import plan
from services.global_planner.node import GlobalPlannerNode
from services.global_planner.strategies import registry
from services.global_planner.world_view import PlannerWorld
from tests.plugins import installed

PLUGIN = '''
"""A third-party strategy: a straight line, recording what it saw."""
from services.global_planner.strategies.base import DensePath

NAME = "straight_line"
SEES_WORLD = True
SEEN = []
SETUPS = []


def setup(world, vehicle, params):
    SETUPS.append(vehicle.name)
    return {"raster": world.raster(0.1)}


def plan(inp):
    SEEN.append(inp)
    n = 41
    xs = [inp.start.x + 10.0 * i / (n - 1) for i in range(n)]
    return DensePath(x=xs, y=[inp.start.y] * n, psi=[0.0] * n, kappa=[0.0] * n, v_max=[inp.v_forward_mps] * n,
                     direction=[1] * n, segment_id=[0] * n, stats={"expanded_nodes": 7.0})
'''


@pytest.fixture
def third_party(tmp_path, monkeypatch):
    """An installed distribution (a .dist-info on sys.path) registering `straight_line`."""
    with installed(tmp_path, monkeypatch, "thirdparty_strategy", PLUGIN,
                   "[steerstack.strategies]\nstraight_line = thirdparty_strategy\n", registry) as module:
        yield module


WORLD = World(bounds=(-2.0, -5.0, 20.0, 5.0), circles=[Circle(x=5.0, y=3.0, radius_m=0.5)])
AMR = load_vehicle("warehouse_amr")


def test_shipped_strategies_register_through_the_entry_point_group():
    assert {"waypoints", "hybrid_astar", "coverage", "route_graph"} <= set(registry.strategies())


def test_a_third_party_strategy_is_planned_with_and_sees_world_vehicle_and_avoid(third_party):
    world = PlannerWorld(WORLD)
    node = GlobalPlannerNode("v", AMR, world=world)
    req = PlanRequest(vehicle="v", route_id="r", start=Pose2D(x=0.0, y=0.0, psi=0.0),
                      waypoints=[Pose2D(x=10.0, y=0.0)], strategy="straight_line",
                      avoid=[Region(x=5.0, y=-3.0, radius_m=0.5)])
    first = node.answer(req)
    assert first.ok, first.reason
    assert first.path.strategy == "straight_line" and first.stats["expanded_nodes"] == 7.0
    assert "planning_time_ms" in first.stats
    assert node.answer(req).ok
    seen = third_party.SEEN[-1]
    assert seen.vehicle is AMR and seen.world is world and seen.avoid == [Region(x=5.0, y=-3.0, radius_m=0.5)]
    raster = seen.context["raster"]
    assert raster.resolution_m == pytest.approx(0.1) and raster.occupied_at([5.0], [3.0])[0]
    assert third_party.SETUPS == ["warehouse_amr"]  # once per world, however many plans
    assert world.raster(0.1) is raster  # one raster per resolution


def test_unknown_strategy_lists_the_known_ones(third_party):
    out = plan(PlanRequest(vehicle="v", route_id="r", start=Pose2D(x=0.0, y=0.0),
                           waypoints=[Pose2D(x=1.0, y=0.0)], strategy="lattice"), AMR)
    assert not out.ok
    assert out.reason.startswith("unknown strategy 'lattice'; known: auto, ")
    assert "straight_line" in out.reason and "waypoints" in out.reason


def test_a_world_strategy_without_a_world_is_a_clear_refusal(third_party):
    out = plan(PlanRequest(vehicle="v", route_id="r", start=Pose2D(x=0.0, y=0.0),
                           waypoints=[Pose2D(x=1.0, y=0.0)], strategy="straight_line"), AMR)
    assert not out.ok and "has no world" in out.reason


def test_a_path_breaking_the_contract_is_refused(third_party):
    """The straight line runs through a post: a world-aware strategy's path must keep its footprint clear."""
    world = PlannerWorld(World(bounds=(-2.0, -5.0, 20.0, 5.0), circles=[Circle(x=5.0, y=0.2, radius_m=0.3)]))
    out = plan(PlanRequest(vehicle="v", route_id="r", start=Pose2D(x=0.0, y=0.0, psi=0.0),
                           waypoints=[Pose2D(x=10.0, y=0.0)], strategy="straight_line"), AMR, world=world)
    assert not out.ok and "breaks the output contract" in out.reason and "footprint" in out.reason


def test_auto_falls_back_to_the_line_when_its_search_cannot_start_and_the_line_is_clear_of_avoided_regions():
    # A start whose footprint overlaps a post (hybrid_astar cannot start there): auto plans the plain line
    # instead; a line through a region to avoid is still refused.
    import msgspec

    world = PlannerWorld(World(bounds=(-5.0, -5.0, 30.0, 5.0), circles=[Circle(x=0.0, y=0.4, radius_m=0.2)]))
    req = PlanRequest(vehicle="v", route_id="r", start=Pose2D(x=0.0, y=0.0, psi=0.0),
                      waypoints=[Pose2D(x=10.0, y=0.0)], strategy="auto")
    out = plan(req, AMR, world=world)
    assert out.ok and out.strategy == "waypoints" and out.reason.startswith("auto: hybrid_astar")
    blocked = msgspec.structs.replace(req, avoid=[Region(x=5.0, y=0.0, radius_m=1.0)])
    out = plan(blocked, AMR, world=world)
    assert not out.ok and "avoid[0]" in out.reason
