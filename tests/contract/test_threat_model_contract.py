"""The threat contract (docs/threat-models.md), run against every registered threat implementation.

The real `python -m services.threat --threat NAME` process against a test session that plays
localization (state at 20 Hz) and perception. For each implementation it checks the keys, rates and
schemas (threat/sdf, threat/assessment, threat/ebrake, threat/config), the tile's geometry conventions
on a hand-made world (row 0 north, 1.0 inside obstacles and off the world, the linear fall-off), that
a stale state gives no tile, the e-brake's rising edge, heartbeat and release (never on stale state),
and that malformed input is dropped with a log line while the service keeps running. A new
implementation is done when it passes this file unchanged.
"""

from __future__ import annotations

import threading
import time

import numpy as np
import pytest

from common import keys
from common.clock import Stamper
from common.schemas import (
    EmergencyBrake,
    Header,
    Obstacle,
    PerceivedObstacles,
    SdfTile,
    ThreatAssessment,
    ThreatConfig,
    VehicleState,
)
from services.threat import registry
from services.threat.core import ThreatParams
from tests.bad_messages import cases_for
from tests.factories import write_contract_scenario
from tests.service_process import (
    Inbox,
    free_port,
    listening_bus,
    send_raw,
    start_service,
    stop_service,
    wait_alive,
    wait_dropped,
)

pytestmark = pytest.mark.timeout(120)

V = "t1"
# Golf cart: bumper 2.05 m ahead of the rear axle, corridor half-width 0.9 m. At 1.5 m/s the
# emergency distance is 1.5^2 / 7 + 0.75 + 0.5 = 1.57 m.
IN_FRONT = Obstacle(id="ped", kind="pedestrian", x=2.05 + 0.3 + 1.0, y=0.0, radius_m=0.3)


class Localization:
    """Publishes the current state at 20 Hz until paused."""

    def __init__(self, bus) -> None:
        self.pub = bus.publisher(keys.STATE.for_vehicle(V))
        self.stamp = Stamper(V)
        self.v = 1.5
        self.x, self.y = 0.0, 0.0
        self.running = threading.Event()
        self.running.set()
        self.sent: list[VehicleState] = []
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._run, daemon=True)
        self._thread.start()

    def _run(self) -> None:
        while not self._stop.wait(0.05):
            if self.running.is_set():
                msg = VehicleState(header=self.stamp.header(), x=self.x, y=self.y, psi=0.0, v=self.v, delta=0.0)
                self.pub.put(msg)
                self.sent.append(msg)

    def close(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)


@pytest.fixture(scope="module", params=sorted(registry.implementations()))
def system(request, tmp_path_factory):
    tmp = tmp_path_factory.mktemp(f"threat-{request.param}")
    port = free_port()
    bus = listening_bus(port)
    inbox = {"sdf": Inbox(), "threat": Inbox(), "ebrake": Inbox(), "config": Inbox()}
    bus.subscribe(keys.SDF.for_vehicle(V), SdfTile, inbox["sdf"].add)
    bus.subscribe(keys.THREAT.for_vehicle(V), ThreatAssessment, inbox["threat"].add)
    bus.subscribe(keys.EBRAKE.for_vehicle(V), EmergencyBrake, inbox["ebrake"].add)
    bus.subscribe(keys.THREAT_CONFIG.for_vehicle(V), ThreatConfig, inbox["config"].add)
    log_path = tmp / "stderr.jsonl"
    proc = start_service("services.threat", V, port, log_path, "--scenario", str(write_contract_scenario(tmp)),
                         "--threat", request.param)
    loc = Localization(bus)
    perception = bus.publisher(keys.OBSTACLES.for_vehicle(V))
    try:
        wait_alive(bus, proc, log_path, V, "threat", timeout_s=60.0)  # an implementation may compile kernels
        yield bus, proc, log_path, inbox, loc, perception
    finally:
        loc.close()
        try:
            stop_service(proc, log_path)
        finally:
            bus.close()


def frames_of(msg: SdfTile) -> np.ndarray:
    return np.frombuffer(msg.data, dtype=np.float32).reshape(msg.frames, msg.rows, msg.cols)


def moved_to(loc: Localization, inbox, x: float, y: float) -> SdfTile:
    """Put the vehicle at (x, y) and return the first tile centred there."""
    loc.x, loc.y = x, y
    return inbox["sdf"].wait_for(lambda m: (m.center_x, m.center_y) == (x, y), since=inbox["sdf"].mark(),
                                 timeout_s=5.0)


def perceive(perception, obstacles) -> None:
    perception.put(PerceivedObstacles(header=Stamper(V).header(), obstacles=obstacles, sensor_range_m=20.0))


def test_sdf_tile_and_assessment_decode_and_follow_the_state(system):
    bus, proc, log_path, inbox, loc, perception = system
    perceive(perception, [])
    tile_msg = inbox["sdf"].wait_for()
    assert (tile_msg.rows, tile_msg.cols, tile_msg.resolution_m, tile_msg.dtype) == (100, 100, 0.2, "float32")
    assert tile_msg.frames == 1 or tile_msg.frame_step_s > 0.0
    frames = frames_of(tile_msg)
    assert frames.min() >= 0.0 and frames.max() <= 1.0
    tile = frames[0]
    assert tile_msg.state_seq in {s.header.seq for s in loc.sent}
    assert (tile_msg.center_x, tile_msg.center_y) == (0.0, 0.0)
    # The tile spans x, y in [-10, 10]: the yard's polygon (x 10..12) is just off it, the world
    # bounds too; the centre is free.
    assert tile[50, 50] == 0.0
    assessment = inbox["threat"].wait_for()
    assert 0.0 <= assessment.severity <= 1.0 and assessment.state_seq >= 0


def test_emergency_rises_heartbeats_and_releases(system):
    bus, proc, log_path, inbox, loc, perception = system
    mark_e, mark_t, mark_s = inbox["ebrake"].mark(), inbox["threat"].mark(), inbox["sdf"].mark()
    perceive(perception, [IN_FRONT])
    on = inbox["ebrake"].wait_for(lambda m: m.active, since=mark_e, timeout_s=5.0)
    assert on.forward_distance_m == pytest.approx(1.0, abs=1e-6) and "ped" in on.reason
    threat = inbox["threat"].wait_for(lambda m: m.emergency, since=mark_t)
    assert threat.danger and threat.obstacle_id == "ped"
    # The pedestrian is stamped in the tile: rear axle at col 50, the disk centre 3.35 m east.
    sdf = inbox["sdf"].wait_for(lambda m: True, since=inbox["sdf"].mark())
    tile = frames_of(sdf)[0]
    assert tile[49, 50 + int(3.35 / 0.2)] == 1.0
    # A heartbeat every cycle while set: gap-free, one per 10 Hz cycle of the service's own clock.
    inbox["ebrake"].wait_for(lambda m: m.active and m.header.seq >= on.header.seq + 4, since=mark_e, timeout_s=10.0)
    beats = [m for m in inbox["ebrake"].items[mark_e:] if m.active]
    assert [b.header.seq for b in beats] == list(range(beats[0].header.seq, beats[0].header.seq + len(beats)))
    mark_t = inbox["threat"].mark()
    perceive(perception, [])
    clear = inbox["threat"].wait_for(lambda m: m.obstacle_id == "", since=mark_t, timeout_s=5.0)
    assert clear.emergency  # clear now, but the flag holds
    off = inbox["ebrake"].wait_for(lambda m: not m.active, since=mark_e, timeout_s=10.0)
    # Release hysteresis: the flag held over several clear cycles before it dropped (the latch's exact clear time
    # is EmergencyLatch's unit test; here the wire shows it held and then released).
    held = [m for m in inbox["threat"].items[mark_t:]
            if m.obstacle_id == "" and clear.header.stamp_ns <= m.header.stamp_ns < off.header.stamp_ns]
    assert len(held) >= 2 and all(m.emergency for m in held)
    assert off.active is False
    assert mark_s <= inbox["sdf"].mark()


def test_malformed_inputs_are_dropped_and_the_service_keeps_running(system):
    bus, proc, log_path, inbox, loc, perception = system
    bus.publisher(keys.STATE.for_vehicle(V)).put_bytes(b"{not json")
    perception.put_bytes(b'{"header": 5}')
    time.sleep(0.3)
    mark = inbox["sdf"].mark()
    inbox["sdf"].wait_for(since=mark)
    assert proc.poll() is None
    assert bus.alive_now(keys.alive(V, "threat"))
    assert log_path.read_text().count("message_dropped") >= 2


BAD_SEQ = 10**9  # no good input has it: an output referring to it took a bad message


def test_inconsistent_inputs_are_dropped_with_a_log_line_and_good_ones_still_assessed(system):
    bus, proc, log_path, inbox, loc, perception = system
    perceive(perception, [])
    h = Header(vehicle=V, seq=BAD_SEQ, stamp_ns=time.time_ns())
    # Taken, the obstacles would raise the e-brake (a pedestrian just ahead) and a state would be a tile's state_seq.
    bad = {
        keys.STATE.for_vehicle(V): cases_for(VehicleState(h, x=0.0, y=0.0, psi=0.0, v=6.0, delta=0.0)),
        keys.OBSTACLES.for_vehicle(V): cases_for(PerceivedObstacles(h, obstacles=[IN_FRONT], sensor_range_m=20.0)),
    }
    mark_e, mark_s, mark_t = inbox["ebrake"].mark(), inbox["sdf"].mark(), inbox["threat"].mark()
    for key, cases in bad.items():
        send_raw(bus, key, [c.payload for c in cases])
    for key, cases in bad.items():
        wait_dropped(log_path, key, cases, proc)
    for _ in range(3):  # tiles go on, from the good states
        inbox["sdf"].wait_for(since=inbox["sdf"].mark())
    assert proc.poll() is None
    assert not any(m.active for m in inbox["ebrake"].items[mark_e:])
    assert all(m.state_seq != BAD_SEQ and m.obstacles_seq != BAD_SEQ for m in inbox["sdf"].items[mark_s:])
    assert all(m.state_seq != BAD_SEQ and not m.emergency for m in inbox["threat"].items[mark_t:])


def test_stale_state_stops_the_sdf(system):
    bus, proc, log_path, inbox, loc, perception = system
    loc.running.clear()
    try:
        time.sleep(0.5)  # older than 200 ms by now
        mark = inbox["sdf"].mark()
        time.sleep(0.5)
        assert inbox["sdf"].mark() == mark
        assert "state_stale" in log_path.read_text()
    finally:
        loc.running.set()
    inbox["sdf"].wait_for(since=inbox["sdf"].mark())


def test_the_config_names_the_implementation_at_start_and_at_1_hz(system):
    bus, proc, log_path, inbox, loc, perception = system
    first = inbox["config"].wait_for(timeout_s=5.0)
    second = inbox["config"].wait_for(lambda m: m.header.seq > first.header.seq, timeout_s=5.0)
    assert first.implementation == second.implementation and first.implementation in registry.implementations()
    assert first.vehicle_profile["name"] == "golf_cart"
    params = registry.params_of(first)  # the parameters it runs with decode as ThreatParams
    assert isinstance(params, ThreatParams)
    # Repeated for late joiners, far less often than the 10 Hz tiles (how often is a figure, not a test).
    tiles_between = [m for m in inbox["sdf"].items if first.header.stamp_ns < m.header.stamp_ns < second.header.stamp_ns]
    assert len(tiles_between) >= 2


def test_tiles_and_assessments_come_every_cycle_in_order(system):
    """One tile and one assessment per cycle, numbered without a gap, on increasing stamps of the service's own
    clock (the rate itself is a figure: steerstack bench fleet measures missed cycles)."""
    bus, proc, log_path, inbox, loc, perception = system
    mark_s, mark_t = inbox["sdf"].mark(), inbox["threat"].mark()
    inbox["sdf"].wait_for(since=mark_s + 10, timeout_s=10.0)
    inbox["threat"].wait_for(since=mark_t + 10, timeout_s=10.0)
    for items in (inbox["sdf"].items[mark_s:], inbox["threat"].items[mark_t:]):
        seqs = [m.header.seq for m in items]
        assert seqs == list(range(seqs[0], seqs[0] + len(seqs)))
        assert all(a.header.stamp_ns < b.header.stamp_ns for a, b in zip(items, items[1:]))


def test_the_tiles_geometry_on_a_hand_made_world(system):
    """The yard: a square x 10..12, y 3..5 and world bounds x <= 40 (tests/factories.py CONTRACT_SCENARIO_TOML);
    tiles 100 x 100 at 0.2 m, inflation 0.5 m; col = floor((x - cx + 10) / 0.2), row = floor((10 - (y - cy)) / 0.2)."""
    bus, proc, log_path, inbox, loc, perception = system
    perceive(perception, [])
    try:
        tile = frames_of(moved_to(loc, inbox, 8.0, 2.0))[0]
        assert tile[40, 65] == 1.0  # (11, 4): inside the square, north of the centre: a row above 50
        assert tile[60, 65] == 0.0  # its mirror south of the centre, (11, -0.1): free
        # Linear fall-off west of the square: cell centre x = 9.7 lies 0.3 m from the boundary (the raster's
        # cell edge at 10.0; services/threat/README.md): 1 - 0.3 / 0.5.
        assert tile[40, 58] == pytest.approx(0.4, abs=1e-6)
        assert tile[40, 55] == 0.0  # x = 9.1: beyond the inflation
        edge = frames_of(moved_to(loc, inbox, 35.0, 0.0))[0]
        assert edge[50, 85] == 1.0 and edge[50, 25] == 0.0  # x = 42 is off the world (x <= 40); x = 30 free
        # A perceived obstacle in every frame's present: frame 0 has it where it is.
        mark = inbox["sdf"].mark()
        perceive(perception, [Obstacle(id="pole", kind="static", x=37.0, y=4.0, radius_m=0.5)])
        stamped = inbox["sdf"].wait_for(lambda m: m.obstacles_seq >= 0 and frames_of(m)[0][30, 60] == 1.0,
                                        since=mark, timeout_s=5.0)
        assert frames_of(stamped)[0][70, 60] == 0.0  # (37, -4): free
    finally:
        perceive(perception, [])
        loc.x, loc.y = 0.0, 0.0


def test_a_set_ebrake_is_never_released_on_stale_state(system):
    bus, proc, log_path, inbox, loc, perception = system
    mark_e = inbox["ebrake"].mark()
    perceive(perception, [IN_FRONT])
    inbox["ebrake"].wait_for(lambda m: m.active, since=mark_e, timeout_s=5.0)
    loc.running.clear()  # the state goes stale while the brake stands
    try:
        time.sleep(0.4)
        perceive(perception, [])  # the corridor clears, but nothing fresh says where the vehicle is
        stale_mark = inbox["ebrake"].mark()
        time.sleep(2.0)  # twice release_clear_s
        assert not any(not m.active for m in inbox["ebrake"].items[mark_e:])
        assert inbox["ebrake"].mark() > stale_mark  # the heartbeat goes on while set
    finally:
        loc.running.set()
    off = inbox["ebrake"].wait_for(lambda m: not m.active, since=mark_e, timeout_s=10.0)
    assert off.active is False
