"""Global planner wire contract: the real `python -m services.global_planner` process.

Plan requests on the queryable return a valid dense path, which is also
published on global_planner/path and re-published at 1 Hz; bad requests get
ok=False with a reason; a malformed body gets an error reply and the service
keeps running.
"""

from __future__ import annotations

import subprocess
import sys

import msgspec
import numpy as np
import pytest

from common import keys
from common.schemas import GlobalPath, PlanReply, PlanRequest, Pose2D
from tests.factories import write_contract_scenario
from tests.service_process import (
    REPO,
    Inbox,
    free_port,
    listening_bus,
    start_service,
    stop_service,
    wait_alive,
)

pytestmark = pytest.mark.timeout(120)

V = "g1"
ROUTE = PlanRequest(
    vehicle=V, route_id="yard", start=Pose2D(x=0.0, y=0.0, psi=0.0),
    waypoints=[Pose2D(x=15.0, y=0.0), Pose2D(x=15.0, y=10.0), Pose2D(x=15.0, y=5.0)], directions=[1, 1, -1],
)


@pytest.fixture(scope="module")
def system(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("global_planner")
    port = free_port()
    bus = listening_bus(port)
    paths = Inbox()
    bus.subscribe(keys.PATH.for_vehicle(V), GlobalPath, paths.add)
    log_path = tmp / "stderr.jsonl"
    proc = start_service("services.global_planner", V, port, log_path, "--scenario", str(write_contract_scenario(tmp)))
    try:
        wait_alive(bus, proc, log_path, V, "global_planner")
        yield bus, proc, log_path, paths
    finally:
        try:
            stop_service(proc, log_path)
        finally:
            bus.close()


def ask(bus, req: PlanRequest, vehicle: str = V) -> PlanReply:
    return bus.request(keys.PLAN.for_vehicle(vehicle), req, PlanReply, timeout_s=5.0)


def test_plan_returns_a_valid_path_and_publishes_it(system):
    bus, proc, log_path, paths = system
    mark = paths.mark()
    reply = ask(bus, ROUTE)
    assert reply.ok, reply.reason
    path = reply.path
    assert path.route_id == "yard" and path.strategy == "waypoints"
    n = len(path.x)
    assert n > 50 and all(len(getattr(path, f)) == n for f in ("y", "psi", "v_max", "kappa", "direction", "segment_id"))
    assert np.hypot(np.diff(path.x), np.diff(path.y)).max() <= 0.25 + 1e-9
    assert set(path.direction) == {1, -1} and set(path.segment_id) == {0, 1}
    # Golf cart: 3.0 m/s forward, 1.0 m/s reverse.
    assert max(path.v_max) == 3.0 and min(path.v_max) == 1.0
    published = paths.wait_for(lambda m: m.route_id == "yard" and m.revision == path.revision, since=mark)
    assert published.x == path.x


def test_revisions_count_per_route_and_path_is_republished(system):
    bus, proc, log_path, paths = system
    first = ask(bus, ROUTE).path.revision
    second = ask(bus, ROUTE).path.revision
    assert second == first + 1
    other = ask(bus, PlanRequest(vehicle=V, route_id="other", start=Pose2D(x=0.0, y=0.0),
                                 waypoints=[Pose2D(x=3.0, y=0.0)]))
    assert other.path.revision == 0
    # The on-change publication of "other" may still be in flight: wait for a later one, the 1 Hz re-publish
    # (6 s of slack for a loaded machine).
    again = paths.wait_for(lambda m: m.route_id == "other" and m.header.seq > other.path.header.seq, timeout_s=6.0)
    assert again.revision == 0 and again.header.seq > other.path.header.seq


@pytest.mark.parametrize(
    "req, words",
    [
        (PlanRequest(vehicle=V, route_id="bad", start=Pose2D(x=0.0, y=0.0), waypoints=[]), "waypoints: empty"),
        (PlanRequest(vehicle=V, route_id="bad", start=Pose2D(x=0.0, y=0.0), waypoints=[Pose2D(x=1.0, y=1.0)],
                     strategy="lattice"), "unknown strategy 'lattice'"),
        (PlanRequest(vehicle="someone_else", route_id="bad", start=Pose2D(x=0.0, y=0.0),
                     waypoints=[Pose2D(x=1.0, y=1.0)]), "someone_else"),
        (PlanRequest(vehicle=V, route_id="bad", start=Pose2D(x=0.0, y=0.0, psi=0.0), strategy="coverage",
                     waypoints=[Pose2D(x=0.0, y=0.0), Pose2D(x=30.0, y=0.0), Pose2D(x=30.0, y=15.0)],
                     implement_width_m=3.0), "does not close"),
    ],
)
def test_bad_request_gets_ok_false_with_a_reason(system, req, words):
    bus = system[0]
    reply = ask(bus, req)
    assert not reply.ok and reply.path is None and words in reply.reason


def test_malformed_request_is_rejected_and_the_service_keeps_running(system):
    bus, proc, log_path, paths = system
    replies = list(bus.session.get(keys.PLAN.for_vehicle(V), payload=b"{not json", timeout=5.0))
    assert replies and replies[0].err is not None
    assert b"malformed PlanRequest" in replies[0].err.payload.to_bytes()
    assert proc.poll() is None
    assert ask(bus, ROUTE).ok


def test_vehicle_profile_flag_and_missing_profile(tmp_path):
    port = free_port()
    bus = listening_bus(port)
    log_path = tmp_path / "stderr.jsonl"
    proc = start_service("services.global_planner", V, port, log_path, "--vehicle-profile", "warehouse_amr")
    try:
        wait_alive(bus, proc, log_path, V, "global_planner")
        reply = ask(bus, ROUTE)
        assert reply.ok and max(reply.path.v_max) > 0
    finally:
        try:
            stop_service(proc, log_path)
        finally:
            bus.close()
    missing = subprocess.run(
        [sys.executable, "-m", "services.global_planner", "--vehicle", V], cwd=REPO, capture_output=True, timeout=30
    )
    assert missing.returncode == 2 and b"--scenario or --vehicle-profile" in missing.stderr


def test_world_aware_plan_with_stats_and_a_goal_inside_an_obstacle(system):
    """The service loads the scenario's world: hybrid_astar routes round the block, reports its search, and
    refuses a goal inside the block by name."""
    bus = system[0]
    req = PlanRequest(vehicle=V, route_id="astar", start=Pose2D(x=0.0, y=4.0, psi=0.0), strategy="hybrid_astar",
                      waypoints=[Pose2D(x=20.0, y=4.0, psi=0.0)])
    reply = bus.request(keys.PLAN.for_vehicle(V), req, PlanReply, timeout_s=15.0)  # the first plan builds the raster
    assert reply.ok, reply.reason
    assert reply.path.strategy == "hybrid_astar" and reply.stats["expanded_nodes"] > 0
    assert reply.stats["planning_time_ms"] > 0
    xs, ys = np.asarray(reply.path.x), np.asarray(reply.path.y)
    beside = (xs > 10.0) & (xs < 12.0)
    assert beside.any() and (np.abs(ys[beside] - 4.0) > 1.0).all()  # not through the 2 x 2 m block at (11, 4)
    inside = ask(bus, msgspec.structs.replace(req, waypoints=[Pose2D(x=11.0, y=4.0, psi=0.0)]))
    assert not inside.ok and "inside an obstacle" in inside.reason
    auto = ask(bus, msgspec.structs.replace(req, strategy="auto"))
    assert auto.ok and auto.path.strategy == "hybrid_astar"
