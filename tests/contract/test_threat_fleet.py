"""The threat service in fleet mode (services/threat/README.md, "Fleet mode"): one process serving two
vehicles subscribes once per topic for every vehicle and hands each message to its own vehicle.

The real `python -m services.threat --vehicle f1 --vehicle f2` process against a test session that plays
three vehicles' localization: each served vehicle's tiles follow its own state, its e-brake its own
perception, a vehicle it does not serve gets nothing, and a malformed message on one vehicle's key is
dropped with a log line while both go on. Behaviour only, no timings.
"""

from __future__ import annotations

import threading

import pytest

from common import keys
from common.clock import Stamper
from common.schemas import EmergencyBrake, Obstacle, PerceivedObstacles, SdfTile, VehicleState
from tests.factories import write_contract_scenario
from tests.service_process import Inbox, free_port, listening_bus, start_service, stop_service, wait_alive, wait_dropped

pytestmark = pytest.mark.timeout(120)

SERVED = ("f1", "f2")
OTHER = "f3"  # on the bus, not served by this process
START = {"f1": (0.0, 0.0), "f2": (2.0, -1.0), OTHER: (4.0, 1.0)}
# Golf cart (the contract scenario's vehicle) at 1.5 m/s: an obstacle 1 m ahead of the bumper is an emergency.
AHEAD = 2.05 + 0.3 + 1.0


class Fleet:
    """Every vehicle's state at 20 Hz, from one thread, as a simulator stepping them together publishes."""

    def __init__(self, bus) -> None:
        self.pubs = {v: bus.publisher(keys.STATE.for_vehicle(v)) for v in START}
        self.stamps = {v: Stamper(v) for v in START}
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.wait(0.05):
            for v, (x, y) in START.items():
                self.pubs[v].put(VehicleState(header=self.stamps[v].header(), x=x, y=y, psi=0.0, v=1.5, delta=0.0))

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)


@pytest.fixture(scope="module")
def fleet(tmp_path_factory):
    tmp = tmp_path_factory.mktemp("threat-fleet")
    port = free_port()
    bus = listening_bus(port)
    tiles = {v: Inbox() for v in START}
    ebrakes = {v: Inbox() for v in START}
    for v in START:
        bus.subscribe(keys.SDF.for_vehicle(v), SdfTile, tiles[v].add)
        bus.subscribe(keys.EBRAKE.for_vehicle(v), EmergencyBrake, ebrakes[v].add)
    log_path = tmp / "stderr.jsonl"
    proc = start_service("services.threat", SERVED[0], port, log_path, "--vehicle", SERVED[1],
                         "--scenario", str(write_contract_scenario(tmp)))
    states = Fleet(bus)
    perception = {v: bus.publisher(keys.OBSTACLES.for_vehicle(v)) for v in START}
    try:
        for v in SERVED:
            wait_alive(bus, proc, log_path, v, "threat", timeout_s=60.0)
        yield bus, proc, log_path, tiles, ebrakes, perception
    finally:
        states.close()
        try:
            stop_service(proc, log_path)
        finally:
            bus.close()


def perceive(perception, vehicle: str, obstacles: list[Obstacle]) -> None:
    perception[vehicle].put(PerceivedObstacles(header=Stamper(vehicle).header(), obstacles=obstacles,
                                               sensor_range_m=20.0))


def test_each_served_vehicles_tiles_follow_its_own_state(fleet):
    bus, proc, log_path, tiles, ebrakes, perception = fleet
    for v in SERVED:
        tile = tiles[v].wait_for(since=tiles[v].mark())
        assert tile.header.vehicle == v and (tile.center_x, tile.center_y) == START[v]


def test_an_obstacle_ahead_of_one_vehicle_brakes_that_vehicle_only(fleet):
    bus, proc, log_path, tiles, ebrakes, perception = fleet
    x, y = START["f2"]
    marks = {v: ebrakes[v].mark() for v in SERVED}
    perceive(perception, "f2", [Obstacle(id="ped", kind="pedestrian", x=x + AHEAD, y=y, radius_m=0.3)])
    perceive(perception, "f1", [])
    on = ebrakes["f2"].wait_for(lambda m: m.active, since=marks["f2"], timeout_s=5.0)
    assert on.header.vehicle == "f2" and "ped" in on.reason
    # f1 has had tiles since (its cycles ran) and never a set flag
    tiles["f1"].wait_for(since=tiles["f1"].mark())
    assert not any(m.active for m in ebrakes["f1"].items[marks["f1"]:])
    perceive(perception, "f2", [])
    ebrakes["f2"].wait_for(lambda m: not m.active, since=ebrakes["f2"].mark(), timeout_s=10.0)


def test_a_vehicle_it_does_not_serve_gets_nothing(fleet):
    bus, proc, log_path, tiles, ebrakes, perception = fleet
    perceive(perception, OTHER, [Obstacle(id="ped", kind="pedestrian", x=START[OTHER][0] + AHEAD,
                                          y=START[OTHER][1], radius_m=0.3)])
    for v in SERVED:  # a few cycles of the served vehicles
        tiles[v].wait_for(lambda m: True, since=tiles[v].mark())
        tiles[v].wait_for(lambda m: True, since=tiles[v].mark())
    assert tiles[OTHER].items == [] and ebrakes[OTHER].items == []
    assert not bus.alive_now(keys.alive(OTHER, "threat"), timeout_s=0.5)


def test_a_malformed_message_on_one_vehicles_key_is_dropped_and_both_go_on(fleet):
    bus, proc, log_path, tiles, ebrakes, perception = fleet

    class Case:  # the shape tests/service_process.wait_dropped reads
        name, words = "broken JSON", "JSON"

    key = keys.OBSTACLES.for_vehicle("f1")
    perception["f1"].put_bytes(b"{not json")
    wait_dropped(log_path, key, [Case()], proc)
    for v in SERVED:
        tiles[v].wait_for(since=tiles[v].mark())
    assert proc.poll() is None
