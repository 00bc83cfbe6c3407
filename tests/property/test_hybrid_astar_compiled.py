"""Property: hybrid_astar's compiled expansion loop (lattice_search.py) gives the plain-Python loop's results
(tests/oracle_hybrid_astar.py): the same path bit for bit, the same statistics and the same refusals, on the
bench's cases, a futile replan like eval_blocked_hall's and random halls of posts."""

import math

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from benchmarks.global_bench import cases
from common.scenario import Circle, Polygon, World
from common.schemas import PlanRequest, Pose2D, Region
from common.vehicle import load_vehicle
from services.global_planner.core import plan
from services.global_planner.strategies import hybrid_astar
from services.global_planner.strategies.base import PlannerParams
from services.global_planner.world_view import PlannerWorld
from tests.oracle_hybrid_astar import PythonLeg

AMR = load_vehicle("warehouse_amr")


def outcome(o) -> dict:
    path = None if o.path is None else {k: np.asarray(getattr(o.path, k)).tolist()
                                        for k in ("x", "y", "psi", "kappa", "v_max", "direction", "segment_id")}
    return {"ok": o.ok, "reason": o.reason, "stats": o.stats, "path": path}


def both(monkeypatch, req, vehicle, params, world_of):
    compiled = outcome(plan(req, vehicle, params, world_of()))
    with monkeypatch.context() as m:
        m.setattr(hybrid_astar, "_Leg", PythonLeg)
        python = outcome(plan(req, vehicle, params, world_of()))
    return compiled, python


def test_the_bench_cases_plan_as_the_python_loop_did(monkeypatch):
    for name in ("bay", "dead_end", "uturn_fallback", "detour", "blocked_replan", "unreachable"):
        case = cases()[name]
        compiled, python = both(monkeypatch, case.request, case.vehicle, PlannerParams(), case.planner_world)
        assert compiled == python, name


def test_a_futile_replan_spends_its_expansions_as_the_python_loop_did(monkeypatch):
    # eval_blocked_hall's replan: a wall across an 8 m hall leaves 1 m gaps at the side walls, too narrow for
    # the AMR at the search's margins; stopped 0.45 m before it, round the blocked disk. Both searches run out.
    world = World(bounds=(-2.0, -4.0, 24.0, 4.0),
                  polygons=[Polygon(points=[(10.0, -3.0), (10.3, -3.0), (10.3, 3.0), (10.0, 3.0)])])
    req = PlanRequest(vehicle="v", route_id="r", start=Pose2D(x=8.97, y=-0.03, psi=0.012), strategy="hybrid_astar",
                      waypoints=[Pose2D(x=20.0, y=0.0)], avoid=[Region(x=9.42, y=-0.017, radius_m=0.5)])
    compiled, python = both(monkeypatch, req, AMR, PlannerParams(max_expansions=3000),
                            lambda: PlannerWorld(world))
    assert not compiled["ok"] and "max_expansions=3000 reached" in compiled["reason"]
    assert compiled == python


@settings(max_examples=10, deadline=None, suppress_health_check=[HealthCheck.too_slow,
                                                                 HealthCheck.function_scoped_fixture])
@given(
    posts=st.lists(st.tuples(st.floats(2.0, 8.0), st.floats(-2.0, 2.0), st.floats(0.2, 0.6)), max_size=4),
    goal=st.tuples(st.floats(1.0, 9.0), st.floats(-2.0, 2.0), st.floats(-math.pi, math.pi)),
)
def test_random_halls_plan_as_the_python_loop_did(monkeypatch, posts, goal):
    world = World(bounds=(-1.0, -3.0, 10.0, 3.0), circles=[Circle(x=x, y=y, radius_m=r) for x, y, r in posts])
    req = PlanRequest(vehicle="v", route_id="r", start=Pose2D(x=0.0, y=0.0, psi=0.0), strategy="hybrid_astar",
                      waypoints=[Pose2D(*goal)])
    compiled, python = both(monkeypatch, req, AMR, PlannerParams(max_expansions=3000), lambda: PlannerWorld(world))
    assert compiled == python
