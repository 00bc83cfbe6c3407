"""Mission manager wire contract: the real process against a fake global and local planner.

The test session listens on a free 127.0.0.1 port; the service connects to it.
The test plays the global planner (queryable global_planner/plan), the local
planner (PlannerStatus on local_planner/status, liveliness token
fleet/v1/alive/local_planner), the threat service (threat/ebrake) and
localization (localization/state).
"""

from __future__ import annotations

import subprocess
import threading
import time
from pathlib import Path

import msgspec
import pytest

from common import keys, logs
from common.bus import Bus, BusConfig
from tests import service_process
from tests.bad_messages import cases_for
from tests.service_process import Inbox, free_port, send_raw, stop_service, wait_dropped
from common.clock import Stamper
from common.schemas import (
    CandidateCosts,
    Completion,
    EmergencyBrake,
    GlobalPath,
    Header,
    MissionReply,
    MissionRequest,
    MissionState,
    PlannerCommand,
    PlannerStatus,
    PlanReply,
    PlanRequest,
    Pose2D,
    VehicleState,
)

pytestmark = pytest.mark.timeout(120)

V = "v1"
WAIT_S = 10.0
START = MissionRequest(action="start", mission_id="c1", waypoints=[Pose2D(x=2.0, y=0.0)])


class FakePeers:
    """The test's side of the wire: one session playing every peer of the mission manager."""

    def __init__(self, port: int, peers: tuple[str, ...] = ("local_planner",)) -> None:
        self.bus = Bus(BusConfig(listen=[f"tcp/127.0.0.1:{port}"]), logs.get("contract_test"))
        self.states, self.commands = Inbox(), Inbox()
        self.plan_requests: list[PlanRequest] = []
        self.bus.subscribe(keys.MISSION_STATE.for_vehicle(V), MissionState, self.states.add)
        self.bus.subscribe(keys.PLANNER_COMMAND.for_vehicle(V), PlannerCommand, self.commands.add)
        self.bus.queryable(keys.PLAN.for_vehicle(V), PlanRequest, self._plan)
        self.tokens = {peer: self.bus.declare_alive(keys.alive(V, peer)) for peer in peers}
        self.status_pub = self.bus.publisher(keys.PLANNER_STATUS.for_vehicle(V))
        self.ebrake_pub = self.bus.publisher(keys.EBRAKE.for_vehicle(V))
        self._state_pub = self.bus.publisher(keys.STATE.for_vehicle(V))
        self._stamp = Stamper(V)
        self._stop = threading.Event()
        self._localization = threading.Thread(target=self._publish_state, daemon=True)
        self._localization.start()

    def _plan(self, req: PlanRequest) -> PlanReply:
        self.plan_requests.append(req)
        path = GlobalPath(
            header=self._stamp.header(),
            route_id=req.route_id,
            revision=0,
            x=[req.start.x, 1.0, 2.0],
            y=[0.0, 0.0, 0.0],
            psi=[0.0, 0.0, 0.0],
            v_max=[1.0, 1.0, 1.0],
            kappa=[0.0, 0.0, 0.0],
            direction=[1, 1, 1],
            segment_id=[0, 0, 0],
        )
        return PlanReply(ok=True, path=path)

    def _publish_state(self) -> None:
        while not self._stop.wait(0.05):  # 20 Hz localization
            self._state_pub.put(VehicleState(header=self._stamp.header(), x=0.5, y=0.0, psi=0.0, v=0.0, delta=0.0))

    def command(self, request: MissionRequest) -> MissionReply:
        return self.bus.request(keys.MISSION_COMMAND.for_vehicle(V), request, MissionReply, timeout_s=5.0)

    def status(self, reason: str = "", completed: bool = False) -> None:
        c = 1.0 if completed else 0.0
        self.status_pub.put(
            PlannerStatus(
                header=self._stamp.header(),
                cycle_time_ns=0,
                active=True,
                reason=reason,
                source="optimizer",
                stage_ns=[0] * 7,
                chosen=0,
                n_feasible=1,
                completion=Completion(c, c, 0.0, c, c, c, c, c, False, completed),
                progress=0.96 if completed else 0.3,
                route_id=self.commands.items[-1].route_id if self.commands.items else "",  # the route it drives
            )
        )

    def kill(self, peer: str) -> None:
        """The peer's process is gone: its liveliness token vanishes."""
        self.tokens.pop(peer).undeclare()

    def revive(self, peer: str) -> None:
        self.tokens[peer] = self.bus.declare_alive(keys.alive(V, peer))

    def ebrake(self, active: bool) -> None:
        self.ebrake_pub.put(EmergencyBrake(header=self._stamp.header(), active=active, reason="pedestrian"))

    def close(self) -> None:
        self._stop.set()
        self._localization.join(timeout=2.0)
        self.bus.close()


def start_service(port: int, log_path: Path, *extra: str) -> subprocess.Popen:
    return service_process.start_service("services.mission_manager", V, port, log_path, *extra)


def wait_alive(peers: FakePeers, proc: subprocess.Popen, log_path: Path, vehicle: str = V) -> None:
    service_process.wait_alive(peers.bus, proc, log_path, vehicle, "mission_manager", WAIT_S)


@pytest.fixture(scope="module")
def system(tmp_path_factory):
    port = free_port()
    peers = FakePeers(port)
    log_path = tmp_path_factory.mktemp("mission_manager") / "stderr.jsonl"
    proc = start_service(port, log_path)
    try:
        wait_alive(peers, proc, log_path)
        yield peers, proc, log_path
    finally:
        try:
            stop_service(proc, log_path)
        finally:
            peers.close()


def executing(m: MissionState) -> bool:
    return m.state == "ACTIVE" and m.substate.startswith("EXECUTING")


def start_and_execute(peers: FakePeers) -> PlannerCommand:
    peers.command(MissionRequest(action="abort"))
    states, commands = peers.states.mark(), peers.commands.mark()
    reply = peers.command(START)
    assert reply.ok, reply
    peers.states.wait_for(executing, states)
    return peers.commands.wait_for(lambda c: c.active, commands)


def test_start_plans_a_route_and_activates_the_planner(system):
    peers, proc, _ = system
    peers.command(MissionRequest(action="abort"))
    states = peers.states.mark()
    requests = len(peers.plan_requests)
    reply = peers.command(MissionRequest(action="start", mission_id="c1", waypoints=[Pose2D(x=2.0, y=0.0)], context="precision_arrival"))
    assert reply == MissionReply(ok=True, state="ACTIVE", reason="planning")
    running = peers.states.wait_for(executing, states)
    assert running.substate == "EXECUTING/FORWARD" and running.mission_id == "c1"
    assert (running.task_index, running.task_count, running.task_kind, running.transition) == (0, 1, "route", "planned")
    order = [m.substate for m in peers.states.items[states:]]
    assert order.index("PLANNING") < order.index("EXECUTING/FORWARD")
    command = peers.commands.wait_for(lambda c: c.active)
    assert (command.context, command.mission_id) == ("precision_arrival", "c1")
    plan = peers.plan_requests[requests]
    assert plan.route_id == command.route_id
    assert (plan.vehicle, plan.start.x, plan.start.y, plan.waypoints) == (V, 0.5, 0.0, [Pose2D(x=2.0, y=0.0)])


def test_a_second_start_while_executing_is_rejected(system):
    peers, _, _ = system
    start_and_execute(peers)
    reply = peers.command(MissionRequest(action="start", mission_id="c2", waypoints=[Pose2D(x=1.0, y=0.0)]))
    assert not reply.ok and reply.state == "ACTIVE" and "abort it first" in reply.reason


def test_completion_status_completes_and_deactivates_the_planner(system):
    peers, _, _ = system
    start_and_execute(peers)
    states, commands = peers.states.mark(), peers.commands.mark()
    peers.status(completed=True)
    done = peers.states.wait_for(lambda m: m.state == "COMPLETED", states)
    assert done.progress == 1.0
    assert not peers.commands.wait_for(lambda c: True, commands).active


def test_ebrake_rising_edge_enters_emergency_stop_and_keeps_the_planner_active(system):
    peers, _, _ = system
    start_and_execute(peers)
    states, commands = peers.states.mark(), peers.commands.mark()
    peers.ebrake(True)
    stop = peers.states.wait_for(lambda m: m.state == "EMERGENCY_STOP", states)
    assert "pedestrian" in stop.reason
    assert peers.commands.wait_for(lambda c: True, commands).active  # the 2 Hz heartbeat still says active
    peers.ebrake(False)
    peers.states.wait_for(executing, states)


def test_a_lost_local_planner_is_an_emergency_stop_and_its_return_resumes(system):
    peers, _, _ = system
    start_and_execute(peers)
    states = peers.states.mark()
    peers.kill("local_planner")
    stop = peers.states.wait_for(lambda m: m.state == "EMERGENCY_STOP", states)
    assert (stop.transition, stop.reason) == ("peer_lost", "peer_lost: local_planner")
    peers.revive("local_planner")
    back = peers.states.wait_for(executing, states)
    assert back.transition == "released" and back.reason == "peer local_planner back"


@pytest.mark.parametrize("payload", [b"{not json", msgspec.json.encode({"action": "fly"})])
def test_a_malformed_request_gets_an_error_reply_and_the_service_keeps_running(system, payload):
    peers, proc, _ = system
    replies = list(peers.bus.session.get(keys.MISSION_COMMAND.for_vehicle(V), payload=payload, timeout=5.0))
    assert len(replies) == 1 and replies[0].ok is None
    assert "malformed MissionRequest" in replies[0].err.payload.to_bytes().decode()
    assert proc.poll() is None
    assert peers.command(MissionRequest(action="status")).ok


def test_a_malformed_status_is_dropped_with_a_log_line(system):
    peers, proc, log_path = system
    start_and_execute(peers)
    states = peers.states.mark()
    peers.status_pub.put_bytes(b'{"header": 42}')
    key = keys.PLANNER_STATUS.for_vehicle(V)
    deadline = time.monotonic() + WAIT_S
    while not any('"message_dropped"' in line and key in line for line in log_path.read_text().splitlines()):
        assert time.monotonic() < deadline, "no message_dropped log line"
        time.sleep(0.1)
    assert proc.poll() is None
    assert peers.command(MissionRequest(action="status")).state == "ACTIVE"
    assert all(executing(m) for m in peers.states.items[states:])



def test_inconsistent_inputs_are_dropped_with_a_log_line_and_the_mission_goes_on(system):
    peers, proc, log_path = system
    start_and_execute(peers)
    states = peers.states.mark()
    h = Header(vehicle=V, seq=10**9, stamp_ns=time.time_ns())
    costs = CandidateCosts(goal=[0.0] * 2, heading=[0.0] * 2, path=[0.0] * 2, obs=[0.0] * 2, total=[0.1, 0.2],
                           feasible=[True, True], steer_rate=[0.0] * 2)
    # Taken, the status would complete the mission and the e-brake would stop it.
    done = PlannerStatus(header=h, cycle_time_ns=0, active=True, reason="", source="optimizer", stage_ns=[0] * 7,
                         chosen=0, n_feasible=2, candidates=costs,
                         completion=Completion(1.0, 1.0, 0.0, 1.0, 1.0, 1.0, 1.0, 1.0, False, True), progress=0.96)
    bad = {
        keys.PLANNER_STATUS.for_vehicle(V): cases_for(done),
        keys.EBRAKE.for_vehicle(V): cases_for(EmergencyBrake(header=h, active=True, reason="bad", forward_distance_m=0.5)),
        keys.STATE.for_vehicle(V): cases_for(VehicleState(header=h, x=0.5, y=0.0, psi=0.0, v=0.0, delta=0.0)),
    }
    for key, cases in bad.items():
        send_raw(peers.bus, key, [c.payload for c in cases])
    for key, cases in bad.items():
        wait_dropped(log_path, key, cases, proc, timeout_s=WAIT_S)
    assert proc.poll() is None
    assert peers.command(MissionRequest(action="status")).state == "ACTIVE"
    assert all(executing(m) for m in peers.states.items[states:])
    peers.status(completed=True)  # a good status is still heard
    peers.states.wait_for(lambda m: m.state == "COMPLETED", states)


SCENARIO = """
name = "contract_yard"
vehicle = "warehouse_amr"
[world]
bounds = [-10.0, -10.0, 10.0, 10.0]
[start]
x = 0.5
y = 0.0
psi = 0.0
[mission]
waypoints = [[2.0, 0.0], [3.0, 1.0, 1.57]]
context = "precision_arrival"
"""


def test_autostart_starts_the_scenario_mission_and_fleet_mode_serves_each_vehicle(tmp_path):
    scenario = tmp_path / "contract_yard.toml"
    scenario.write_text(SCENARIO)
    port = free_port()
    peers = FakePeers(port, peers=("local_planner", "global_planner"))
    log_path = tmp_path / "stderr.jsonl"
    proc = start_service(port, log_path, "--vehicle", "v2", "--scenario", str(scenario), "--autostart")
    try:
        wait_alive(peers, proc, log_path, "v2")
        running = peers.states.wait_for(executing)
        assert running.mission_id == "contract_yard"
        assert peers.plan_requests[0].waypoints == [Pose2D(x=2.0, y=0.0), Pose2D(x=3.0, y=1.0, psi=1.57)]
        assert peers.commands.wait_for(lambda c: c.active).context == "precision_arrival"
        # v2 has no state and no global planner: its FSM waits in IDLE and still answers.
        v2 = peers.bus.request(keys.MISSION_COMMAND.for_vehicle("v2"), MissionRequest(action="status"), MissionReply, 5.0)
        assert v2 == MissionReply(ok=True, state="IDLE", reason="")
    finally:
        try:
            stop_service(proc, log_path)
        finally:
            peers.close()


def test_a_killed_mission_manager_restarted_on_its_state_dir_resumes_the_mission(tmp_path):
    port = free_port()
    peers = FakePeers(port, peers=("local_planner", "global_planner"))
    state_dir = tmp_path / "state"
    log_path = tmp_path / "first.jsonl"
    proc = start_service(port, log_path, "--state-dir", str(state_dir))
    try:
        wait_alive(peers, proc, log_path)
        start_and_execute(peers)
        proc.kill()  # no orderly stop: what a crash leaves is what it saved as it went
        proc.wait(timeout=10)
        assert (state_dir / f"mission-{V}.json").exists()
        states, requests = peers.states.mark(), len(peers.plan_requests)
        log_path = tmp_path / "second.jsonl"
        proc = start_service(port, log_path, "--state-dir", str(state_dir))
        wait_alive(peers, proc, log_path)
        resumed = peers.states.wait_for(lambda m: m.transition == "restored", states)
        assert resumed.mission_id == "c1" and "restored after a restart" in resumed.reason
        running = peers.states.wait_for(executing, states)
        assert running.mission_id == "c1"
        assert len(peers.plan_requests) > requests  # planned again from where the vehicle stands
        assert peers.command(MissionRequest(action="status")).state == "ACTIVE"
    finally:
        try:
            stop_service(proc, log_path)
        finally:
            peers.close()
