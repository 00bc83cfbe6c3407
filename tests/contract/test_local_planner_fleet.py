"""The local planner in fleet mode (services/local_planner/README.md, "Fleet mode"): one process serving two
vehicles subscribes once per topic for every vehicle and hands each message to its own vehicle's channel.

The real `python -m services.local_planner --vehicle f1 --vehicle f2` process against a test session that
plays every other service for three vehicles: each served vehicle is planned for from its own inputs, an
e-brake stops that vehicle only and at once, a vehicle it does not serve gets nothing (its messages are not even
decoded), and a malformed message on one vehicle's key is dropped with a log line while both go on. Behaviour only, no timings.
"""

from __future__ import annotations

import time

import pytest

from common import keys, logs
from common.schemas import Trajectory
from tests.contract.test_local_planner_contract import Feeder, wait_for
from tests.service_process import free_port, listening_bus, start_service, stop_service, wait_alive, wait_dropped

pytestmark = [pytest.mark.integration, pytest.mark.timeout(120)]

SERVED = ("f1", "f2")
OTHER = "f3"  # on the bus, not served by this process


@pytest.fixture(scope="module")
def fleet(tmp_path_factory):
    port = free_port()
    log_path = tmp_path_factory.mktemp("lp-fleet") / "local_planner.log"
    logs.configure("warning")
    bus = listening_bus(port)
    proc = start_service("services.local_planner", SERVED[0], port, log_path, "--vehicle", SERVED[1],
                         "--vehicle-profile", "warehouse_amr", "--context", "precision_arrival",
                         "--log-level", "warning")
    trajs: dict[str, list[Trajectory]] = {v: [] for v in (*SERVED, OTHER)}
    for v, got in trajs.items():
        bus.subscribe(keys.TRAJECTORY.for_vehicle(v), Trajectory, got.append)
    feeders = []
    try:
        for v in SERVED:
            wait_alive(bus, proc, log_path, v, "local_planner", timeout_s=60.0)
        feeders = [Feeder(bus, v) for v in (*SERVED, OTHER)]
        for f in feeders:
            f.thread.start()
        yield proc, bus, dict(zip((*SERVED, OTHER), feeders)), trajs, log_path
    finally:
        for f in feeders:
            f.stop()
        try:
            stop_service(proc, log_path)
        finally:
            bus.close()


def test_each_served_vehicle_is_planned_for_from_its_own_inputs(fleet):
    proc, bus, feeders, trajs, log_path = fleet
    for v in SERVED:
        assert wait_for(lambda: any(t.source == "optimizer" for t in trajs[v][-5:]), 15), v
        t = next(t for t in reversed(trajs[v]) if t.source == "optimizer")
        assert t.header.vehicle == v
    # f1's state stops: f1 stops for it, f2 (whose state still comes) does not
    feeders["f1"].send_state = False
    try:
        assert wait_for(lambda: trajs["f1"] and trajs["f1"][-1].reason == "stale_state", 5)
        n = len(trajs["f2"])
        assert wait_for(lambda: len(trajs["f2"]) > n + 3, 5)
        assert all(t.source == "optimizer" for t in trajs["f2"][n:])
    finally:
        feeders["f1"].send_state = True
    assert wait_for(lambda: trajs["f1"][-1].source == "optimizer", 5)


def test_an_ebrake_stops_that_vehicle_at_once_and_the_other_drives_on(fleet):
    proc, bus, feeders, trajs, log_path = fleet
    for v in SERVED:
        assert wait_for(lambda: trajs[v] and trajs[v][-1].source == "optimizer", 15), v
    n1, n2 = len(trajs["f1"]), len(trajs["f2"])
    feeders["f2"].ebrake(True)
    try:
        assert wait_for(lambda: any(t.origin == "ebrake" for t in trajs["f2"][n2:]), 5)
        stop = next(t for t in trajs["f2"][n2:] if t.origin == "ebrake")
        assert stop.header.vehicle == "f2" and all(v == 0.0 for v in stop.v)
        assert wait_for(lambda: len(trajs["f1"]) > n1 + 5, 5)
        assert all(t.origin == "cycle" and t.source == "optimizer" for t in trajs["f1"][n1:])
    finally:
        feeders["f2"].ebrake(False)
    assert wait_for(lambda: trajs["f2"][-1].source == "optimizer", 10)


def test_a_vehicle_it_does_not_serve_gets_nothing(fleet):
    proc, bus, feeders, trajs, log_path = fleet
    feeders[OTHER].ebrake(True)
    feeders[OTHER].ebrake(False)
    n = len(trajs["f1"])
    assert wait_for(lambda: len(trajs["f1"]) > n + 3, 5)  # a few of the served vehicles' cycles
    assert trajs[OTHER] == []
    assert not bus.alive_now(keys.alive(OTHER, "local_planner"), timeout_s=0.5)


def test_a_malformed_message_on_one_vehicles_key_is_dropped_and_both_go_on(fleet):
    proc, bus, feeders, trajs, log_path = fleet

    class Case:  # the shape tests/service_process.wait_dropped reads
        name, words = "broken JSON", "JSON"

    other = bus.session.declare_publisher(keys.PATH.for_vehicle(OTHER))
    other.put(b"{not json")  # another process's vehicle: skipped unread, never logged as a drop
    other.undeclare()
    key = keys.PATH.for_vehicle("f1")
    raw = bus.session.declare_publisher(key)
    raw.put(b"{not json")
    raw.undeclare()
    wait_dropped(log_path, key, [Case()], proc)
    assert keys.PATH.for_vehicle(OTHER) not in log_path.read_text()
    marks = {v: len(trajs[v]) for v in SERVED}
    time.sleep(0.5)
    assert proc.poll() is None
    for v in SERVED:
        assert len(trajs[v]) > marks[v] and trajs[v][-1].source == "optimizer", v
