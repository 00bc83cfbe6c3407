"""Wire contract of the local planner process: real process, real Zenoh session on loopback."""

from __future__ import annotations

import threading
import time

import msgspec
import numpy as np
import pytest

from common import keys, logs
from common.bus import Bus
from common.clock import Stamper
from common.schemas import (
    EmergencyBrake,
    GlobalPath,
    Header,
    PlannerCommand,
    PlannerConfig,
    PlannerStatus,
    SdfTile,
    ThreatAssessment,
    Trajectory,
    VehicleState,
    decode,
)
from tests.bad_messages import cases_for, long_x_one_y
from tests.service_process import (
    free_port,
    listening_bus,
    send_raw,
    start_service,
    stop_service,
    wait_alive,
    wait_dropped,
)

V = "lp1"
pytestmark = pytest.mark.integration


class Feeder:
    """Plays vehicle_sim, threat, global planner and mission manager for one vehicle."""

    def __init__(self, bus: Bus, vehicle: str = V) -> None:
        self.bus = bus
        self.st = {k: Stamper(vehicle) for k in ("state", "sdf", "path", "cmd", "eb")}
        self.pub_state = bus.publisher(keys.STATE.for_vehicle(vehicle))
        self.pub_sdf = bus.publisher(keys.SDF.for_vehicle(vehicle))
        self.pub_path = bus.publisher(keys.PATH.for_vehicle(vehicle))
        self.pub_cmd = bus.publisher(keys.PLANNER_COMMAND.for_vehicle(vehicle))
        self.pub_eb = bus.publisher(keys.EBRAKE.for_vehicle(vehicle), express=True)
        self.send_sdf = True
        self.send_state = True
        self.send_cmd = True
        self._stop = threading.Event()
        self.tile = np.zeros((100, 100), np.float32).tobytes()
        n = 200
        x = np.arange(n) * 0.2
        self.path = GlobalPath(
            header=self.st["path"].header(), route_id="r1", revision=0, x=x.tolist(), y=[0.0] * n, psi=[0.0] * n,
            v_max=[1.0] * n, kappa=[0.0] * n, direction=[1] * n, segment_id=[0] * n,
        )
        self.thread = threading.Thread(target=self._run, daemon=True)

    def _run(self) -> None:
        k = 0
        while not self._stop.is_set():
            if self.send_state:
                self.pub_state.put(VehicleState(self.st["state"].header(), 1.0, 0.0, 0.0, 0.5, 0.0))
            if k % 5 == 0:
                if self.send_sdf:
                    self.pub_sdf.put(SdfTile(self.st["sdf"].header(), 1.0, 0.0, 0.05, 100, 100, self.tile))
                if self.send_cmd:
                    self.pub_cmd.put(PlannerCommand(self.st["cmd"].header(), True, "precision_arrival", "r1"))
            if k % 50 == 0:
                self.pub_path.put(self.path)
            k += 1
            time.sleep(0.02)

    def ebrake(self, active: bool) -> None:
        self.pub_eb.put(EmergencyBrake(self.st["eb"].header(), active, "test"))

    def stop(self) -> None:
        self._stop.set()
        self.thread.join(2)


@pytest.fixture(scope="module")
def planner_process(tmp_path_factory):
    port = free_port()
    log_path = tmp_path_factory.mktemp("lp") / "local_planner.log"
    logs.configure("warning")
    bus = listening_bus(port)
    proc = start_service("services.local_planner", V, port, log_path, "--vehicle-profile", "warehouse_amr",
                         "--context", "precision_arrival", "--log-level", "warning")
    trajs: list[tuple[float, Trajectory]] = []
    statuses: list[PlannerStatus] = []
    bus.subscribe(keys.TRAJECTORY.for_vehicle(V), Trajectory, lambda m: trajs.append((time.perf_counter(), m)))
    bus.subscribe(keys.PLANNER_STATUS.for_vehicle(V), PlannerStatus, statuses.append)
    feeder = None
    try:
        wait_alive(bus, proc, log_path, V, "local_planner", timeout_s=60.0)
        feeder = Feeder(bus)
        feeder.thread.start()
        yield proc, bus, feeder, trajs, statuses, log_path
    finally:
        if feeder is not None:
            feeder.stop()
        try:
            stop_service(proc, log_path)
        finally:
            bus.close()


def wait_for(pred, timeout=5.0):
    end = time.time() + timeout
    while time.time() < end:
        if pred():
            return True
        time.sleep(0.02)
    return False


def test_plans_at_10_hz_with_input_refs(planner_process):
    """One trajectory and one status per cycle, gap-free and in cycle order, at the rate the service says it
    runs (its PlannerConfig). How fast this machine delivers them is the pipeline bench's business."""
    proc, bus, feeder, trajs, statuses, log_path = planner_process
    assert wait_for(lambda: any(t.source == "optimizer" for _, t in trajs[-5:]), 10)
    n0 = len(trajs)
    assert wait_for(lambda: len(trajs) - n0 >= 12, 15)
    cycles = [t for _, t in trajs[n0:] if t.origin == "cycle"]
    seqs = [t.header.seq for _, t in trajs[n0:]]
    assert seqs == list(range(seqs[0], seqs[0] + len(seqs)))
    stamps = [t.cycle_time_ns for t in cycles]
    assert stamps == sorted(set(stamps))  # one cycle each, in order
    assert {c.cycle_time_ns for c in statuses} >= set(stamps[:-1])  # each cycle published its status too
    configs = []
    bus.subscribe(keys.PLANNER_CONFIG.for_vehicle(V), PlannerConfig, configs.append)
    assert wait_for(lambda: configs, 5)  # re-published at 1 Hz
    assert configs[-1].rate_hz == 10.0
    t = trajs[-1][1]
    assert t.inputs.state_seq >= 0 and t.inputs.sdf_seq >= 0 and t.inputs.path_seq >= 0
    assert t.v[0] > 0 and len(t.x) == len(t.t)
    s = statuses[-1]
    assert len(s.stage_ns) == 7 and s.candidates is not None and len(s.candidates.total) == 25


def test_ebrake_rising_edge_publishes_zero_velocity_at_once(planner_process):
    """The bypass answers the edge itself (origin "ebrake"), not a later planning cycle."""
    proc, bus, feeder, trajs, statuses, log_path = planner_process
    for _ in range(5):
        n0 = len(trajs)
        feeder.ebrake(True)
        assert wait_for(lambda: any(m.origin == "ebrake" for _, m in trajs[n0:]), 5)
        m = next(m for _, m in trajs[n0:] if m.origin == "ebrake")
        assert m.source == "ebrake" and m.inputs.emergency and all(v == 0.0 for v in m.v)
        feeder.ebrake(False)
        time.sleep(0.3)


INPUT_TOPICS = (keys.STATE, keys.PATH, keys.SDF, keys.THREAT, keys.EBRAKE, keys.PLANNER_COMMAND)


@pytest.mark.parametrize("topic", INPUT_TOPICS, ids=lambda t: f"{t.service}/{t.topic}")
def test_malformed_input_is_dropped_with_a_log_line_and_service_keeps_running(planner_process, topic):
    proc, bus, feeder, trajs, statuses, log_path = planner_process
    key = topic.for_vehicle(V)
    raw = bus.session.declare_publisher(key)
    raw.put(b"{not json")
    raw.put(b'{"header": {"vehicle": "lp1", "seq": -4, "stamp_ns": 1}, "x": "a"}')
    raw.undeclare()
    assert wait_for(lambda: log_path.read_text().count(f'"key": "{key}"') >= 2, 3), log_path.read_text()[-2000:]
    n0 = len(trajs)
    time.sleep(0.5)
    assert proc.poll() is None
    assert len(trajs) > n0 and trajs[-1][1].source == "optimizer"


BAD_SEQ = 10**9  # no good input has it: an input ref of BAD_SEQ means a bad message got through


def bad_cases(topic, feeder: Feeder):
    """Inconsistent variants of an input that, taken, would change what the planner does."""
    h = Header(vehicle=V, seq=BAD_SEQ, stamp_ns=time.time_ns())
    base = {
        keys.STATE: VehicleState(h, 1.0, 0.0, 0.0, 0.5, 0.0),
        keys.PATH: msgspec.structs.replace(feeder.path, header=h, route_id="bad"),
        keys.SDF: SdfTile(h, 1.0, 0.0, 0.05, 100, 100, np.ones((100, 100), np.float32).tobytes()),
        keys.THREAT: ThreatAssessment(h, severity=1.0, danger=True, forward_distance_m=0.5, emergency=True),
        keys.EBRAKE: EmergencyBrake(h, active=True, reason="bad", forward_distance_m=0.5),
        keys.PLANNER_COMMAND: PlannerCommand(h, active=False),
    }[topic]
    return cases_for(base) + ([long_x_one_y(base)] if topic == keys.PATH else [])


@pytest.mark.parametrize("topic", INPUT_TOPICS, ids=lambda t: f"{t.service}/{t.topic}")
def test_inconsistent_input_is_dropped_with_a_log_line_and_good_inputs_still_plan(planner_process, topic):
    proc, bus, feeder, trajs, statuses, log_path = planner_process
    key = topic.for_vehicle(V)
    cases = bad_cases(topic, feeder)
    n0 = len(trajs)
    send_raw(bus, key, [c.payload for c in cases])
    wait_dropped(log_path, key, cases, proc)
    assert wait_for(lambda: len(trajs) > n0 + 5, 5), "the planner stopped publishing"
    assert proc.poll() is None
    taken = [t for _, t in trajs[n0:]]
    # Neither the e-brake bypass nor an emergency, inactive or stale-input stop: the bad inputs never arrived.
    assert all((t.source, t.origin) == ("optimizer", "cycle") for t in taken), {(t.source, t.reason) for t in taken}
    refs = {getattr(t.inputs, f) for t in taken for f in ("state_seq", "path_seq", "sdf_seq", "threat_seq",
                                                          "command_seq", "ebrake_seq")}
    assert BAD_SEQ not in refs


def test_stale_sdf_stops_the_vehicle(planner_process):
    proc, bus, feeder, trajs, statuses, log_path = planner_process
    feeder.send_sdf = False
    try:
        assert wait_for(lambda: trajs and trajs[-1][1].reason == "stale_sdf", 3)
        assert all(v == 0.0 for v in trajs[-1][1].v)
    finally:
        feeder.send_sdf = True
    assert wait_for(lambda: trajs[-1][1].source == "optimizer", 3)


def test_stale_state_stops_the_vehicle(planner_process):
    proc, bus, feeder, trajs, statuses, log_path = planner_process
    feeder.send_state = False
    try:
        assert wait_for(lambda: trajs and trajs[-1][1].reason == "stale_state", 3)
    finally:
        feeder.send_state = True
    assert wait_for(lambda: trajs[-1][1].source == "optimizer", 3)


def test_a_command_that_stops_coming_stops_the_vehicle_and_a_fresh_one_resumes_the_route(planner_process):
    """The mission manager's command aged by receipt: past command_timeout_s (5 s by default) the planner
    publishes a stop trajectory, reason stale_command, recorded in its InputRefs (replay gives the core the
    same decision); the route is kept, and the next command drives on along it."""
    proc, bus, feeder, trajs, statuses, log_path = planner_process
    assert wait_for(lambda: trajs and trajs[-1][1].source == "optimizer", 5)
    feeder.send_cmd = False
    try:
        assert wait_for(lambda: trajs[-1][1].reason == "stale_command", 10)
        stop = trajs[-1][1]
        assert stop.source == "stop" and all(v == 0.0 for v in stop.v)
        assert stop.inputs.unavailable == "stale_command" and stop.inputs.command_seq >= 0
        assert wait_for(lambda: statuses and statuses[-1].reason == "stale_command", 3)
        assert statuses[-1].route_id == "r1"  # the route is kept
    finally:
        feeder.send_cmd = True
    assert wait_for(lambda: trajs[-1][1].source == "optimizer", 3)
    assert trajs[-1][1].inputs.unavailable == "" and statuses[-1].route_id == "r1"


def test_trajectory_decodes_against_schema(planner_process):
    proc, bus, feeder, trajs, statuses, log_path = planner_process
    from common.schemas import encode

    _, t = trajs[-1]
    assert decode(encode(t), Trajectory) == t
