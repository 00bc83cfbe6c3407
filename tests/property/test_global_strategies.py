"""Property: whatever hybrid_astar returns for a random hall and goal meets the output contract, and what it
refuses it refuses with a reason (never an exception)."""

import math

from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from common.scenario import Circle, World
from common.schemas import PlanRequest, Pose2D
from common.vehicle import load_vehicle
from services.global_planner.core import plan
from services.global_planner.strategies.base import PlannerParams
from services.global_planner.validate import path_problems, validation_resolution
from services.global_planner.world_view import PlannerWorld

AMR = load_vehicle("warehouse_amr")
PARAMS = PlannerParams(max_expansions=3000)


@settings(max_examples=12, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(
    posts=st.lists(st.tuples(st.floats(2.0, 8.0), st.floats(-2.0, 2.0), st.floats(0.2, 0.6)), max_size=4),
    goal=st.tuples(st.floats(1.0, 9.0), st.floats(-2.0, 2.0), st.floats(-math.pi, math.pi)),
)
def test_hybrid_astar_paths_meet_the_contract(posts, goal):
    world = PlannerWorld(World(bounds=(-1.0, -3.0, 10.0, 3.0),
                               circles=[Circle(x=x, y=y, radius_m=r) for x, y, r in posts]))
    req = PlanRequest(vehicle="v", route_id="r", start=Pose2D(x=0.0, y=0.0, psi=0.0), strategy="hybrid_astar",
                      waypoints=[Pose2D(*goal)])
    out = plan(req, AMR, PARAMS, world)
    if out.ok:
        static = world.raster(validation_resolution(AMR))
        assert path_problems(out.path, AMR, PARAMS, static) == []
        assert math.dist((out.path.x[-1], out.path.y[-1]), goal[:2]) < 1e-6
    else:
        assert out.reason.startswith("hybrid_astar: ") and len(out.reason) > len("hybrid_astar: ")
