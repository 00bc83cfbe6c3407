"""Mission manager shell: Zenoh in, the node (node.py: the FSM and its messages) in the middle, Zenoh out.

Per vehicle (fleet mode: one FSM each) it serves `mission_manager/command`,
subscribes `local_planner/status`, `threat/ebrake`, `localization/state` and
the liveliness of `fleet/{v}/alive/*`, and publishes
`mission_manager/planner_command` and `mission_manager/state` on change and
at 2 Hz. Plan requests run on a per-vehicle worker thread: a blocking query
inside a Zenoh callback can deadlock the session. With a fleet scenario the
process also gives right of way (right_of_way.py): every tick, before the
FSMs' Tick, one reservation table decides for all its vehicles.
"""

from __future__ import annotations

import argparse
import os
import queue
import threading
import time
from pathlib import Path

import msgspec

from common import keys, logs
from common.bus import Bus
from common.config import ConfigError
from common.periodic import PeriodicLoop
from common.scenario import Scenario, load_scenario
from common.schemas import (
    EmergencyBrake,
    MissionReply,
    MissionRequest,
    MissionState,
    PlannerCommand,
    PlannerStatus,
    PlanReply,
    VehicleState,
)
from services.mission_manager.core import (
    Event,
    MissionParams,
    MissionFsm,
    PeerChange,
    PlanResult,
    RequestPlan,
    Restored,
    Tick,
)
from services.mission_manager.core.reservations import Footprint
from services.mission_manager.node import MissionNode, plan_request, plan_result, scenario_mission
from services.mission_manager.right_of_way import FleetRightOfWay

NAME = "mission_manager"
TICK_HZ = 10.0  # timeout resolution
HEARTBEAT_EVERY_TICKS = 5  # 2 Hz planner command and mission state


def add_args(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    parser.add_argument(
        "--autostart",
        action="store_true",
        help="start the scenario's mission once the vehicle state and the global planner are seen",
    )
    run_dir = os.environ.get("STEERSTACK_RUN_DIR")  # set by steerstack launch for its children
    parser.add_argument(
        "--state-dir", type=Path, default=Path(run_dir) / "state" if run_dir else None,
        help="keep each vehicle's mission state here; a restarted mission manager resumes from it "
             "(default under steerstack launch: the run's state/ directory)",
    )
    return parser


class Snapshot(msgspec.Struct, frozen=True):
    """What a mission manager keeps on disk to resume after a restart (README, "Restarts")."""

    vehicle: str
    saved_at_s: float  # time.monotonic() of the process that saved it
    fsm: MissionFsm


class SnapshotFile:
    """One vehicle's snapshot file: written atomically on a change of state (at most 1 Hz for progress)."""

    MIN_INTERVAL_S = 1.0

    def __init__(self, path: Path, vehicle: str, log) -> None:
        self.path, self.vehicle, self.log = path, vehicle, log
        self._last: tuple | None = None
        self._last_s = -float("inf")

    def load(self) -> Snapshot | None:
        if not self.path.exists():
            return None
        try:
            snap = msgspec.json.decode(self.path.read_bytes(), type=Snapshot)
        except (OSError, msgspec.DecodeError, msgspec.ValidationError) as exc:
            self.log.warning("snapshot_unreadable", path=str(self.path), error=str(exc))  # start fresh
            return None
        if snap.vehicle != self.vehicle:
            self.log.warning("snapshot_other_vehicle", path=str(self.path), vehicle=snap.vehicle)
            return None
        return snap

    def save(self, fsm: MissionFsm, now_s: float) -> None:
        key = (fsm.state, fsm.phase, fsm.direction, fsm.transitions_taken, fsm.task_index, fsm.loaded,
               fsm.route.route_id if fsm.route else "")
        if key == self._last and now_s - self._last_s < self.MIN_INTERVAL_S:
            return
        tmp = self.path.with_suffix(".tmp")
        try:
            tmp.write_bytes(msgspec.json.encode(Snapshot(self.vehicle, now_s, fsm)))
            tmp.replace(self.path)  # atomic: a crash mid-write leaves the previous snapshot
        except OSError as exc:
            self.log.warning("snapshot_not_saved", path=str(self.path), error=str(exc))
            return
        self._last, self._last_s = key, now_s


class VehicleMission:
    """One vehicle's MissionNode, its publishers and its plan worker. `handle` is the only way in."""

    def __init__(self, bus: Bus, vehicle: str, params: MissionParams, autostart: MissionRequest | None,
                 state_dir: Path | None = None) -> None:
        self.bus = bus
        self.vehicle = vehicle
        self.params = params
        self.log = logs.get(NAME, vehicle)
        self.autostart = autostart
        self.node = MissionNode(vehicle, params)
        self.latest_state: VehicleState | None = None
        self._have_state = threading.Event()
        self._lock = threading.Lock()  # Zenoh callbacks, the tick loop and the worker all step the FSM
        self._plans: queue.Queue[RequestPlan | None] = queue.Queue()
        self._worker = threading.Thread(target=self._plan_worker, name=f"{NAME}-plan-{vehicle}", daemon=True)
        self._pubs = {PlannerCommand: bus.publisher(keys.PLANNER_COMMAND.for_vehicle(vehicle)),
                      MissionState: bus.publisher(keys.MISSION_STATE.for_vehicle(vehicle))}
        self.snapshots = SnapshotFile(state_dir / f"mission-{vehicle}.json", vehicle, self.log) if state_dir else None
        self.on_plan = None  # a fleet's right of way: shown every plan result before the FSM

    @property
    def fsm(self):
        return self.node.fsm

    # -- lifetime ------------------------------------------------------------
    def start(self) -> None:
        v = self.vehicle
        self._worker.start()
        snap = self.snapshots.load() if self.snapshots is not None else None
        if snap is not None:
            self.handle(Restored(snapshot=snap.fsm, saved_at_s=snap.saved_at_s))
            self.log.info("restored", state=self.fsm.state, mission_id=snap.fsm.mission.mission_id
                          if snap.fsm.mission else "", saved_state=snap.fsm.state)
            if self.fsm.mission is not None:
                self.autostart = None  # the resumed mission wins over the scenario's
        self.bus.subscribe(keys.PLANNER_STATUS.for_vehicle(v), PlannerStatus, self.handle)
        self.bus.subscribe(keys.EBRAKE.for_vehicle(v), EmergencyBrake, self.handle)
        self.bus.subscribe(keys.STATE.for_vehicle(v), VehicleState, self._on_vehicle_state)
        self.bus.watch_alive(keys.alive_any(v), self._on_alive)
        self.bus.queryable(keys.MISSION_COMMAND.for_vehicle(v), MissionRequest, self._on_command)
        self.publish_heartbeat()

    def stop(self) -> None:
        self._plans.put(None)
        self._worker.join(timeout=self.params.plan_timeout_s + 1.0)

    # -- the FSM ---------------------------------------------------------------
    def handle(self, event: Event) -> MissionReply | None:
        with self._lock:  # publishing under the lock: on-change and heartbeat messages never interleave
            out = self.node.handle(event, time.monotonic())
            for c in out.changes:
                self.log.info("state_changed", from_state=c.from_state, to_state=c.to_state,
                              transition=c.transition, reason=c.reason, mission_id=c.mission_id, task=c.task_index)
            self._publish(out.messages)
            for job in out.plans:
                self._plans.put(job)
            if self.snapshots is not None:
                self.snapshots.save(self.node.fsm, time.monotonic())
        return out.reply

    def tick(self) -> None:
        self.handle(Tick())
        if self.autostart is not None and self.latest_state is not None and "global_planner" in self.fsm.peers_alive:
            request, self.autostart = self.autostart, None
            reply = self.handle(request)
            assert reply is not None
            self.log.info("autostart", mission_id=request.mission_id, ok=reply.ok, reason=reply.reason)

    def publish_heartbeat(self) -> None:
        with self._lock:
            self._publish(self.node.heartbeat())

    def _publish(self, messages) -> None:
        for msg in messages:
            self._pubs[type(msg)].put(msg)

    # -- callbacks -------------------------------------------------------------
    def _on_command(self, request: MissionRequest) -> MissionReply:
        reply = self.handle(request)
        assert reply is not None  # step answers every MissionRequest
        self.log.info("command", action=request.action, ok=reply.ok, state=reply.state, reason=reply.reason)
        return reply

    def _on_vehicle_state(self, state: VehicleState) -> None:
        self.latest_state = state  # read by the plan worker for the start pose
        self._have_state.set()

    def _on_alive(self, key_expr: str, alive: bool) -> None:
        parsed = keys.parse(key_expr)
        if parsed is None or parsed[2] == NAME:
            return
        self.log.info("peer_liveliness", peer=parsed[2], alive=alive)
        self.handle(PeerChange(peer=parsed[2], alive=alive))

    # -- plan requests, off the Zenoh callback threads -------------------------
    def _plan_worker(self) -> None:
        while (job := self._plans.get()) is not None:
            result = self._fetch_plan(job)
            if self.on_plan is not None:
                self.on_plan(self.vehicle, result)
            self.handle(result)

    def _fetch_plan(self, job: RequestPlan) -> PlanResult:
        # One budget of plan_timeout_s: a mission started right after launch may wait for the first state.
        deadline_s = time.monotonic() + self.params.plan_timeout_s
        if not self._have_state.wait(self.params.plan_timeout_s):
            return plan_result(job, None, f"no vehicle state on {keys.STATE.for_vehicle(self.vehicle)}")
        state = self.latest_state
        request = plan_request(self.vehicle, job, state)
        self.log.info("plan_requested", route_id=job.route_id, waypoints=len(job.waypoints), x=state.x, y=state.y)
        try:
            reply = self.bus.request(
                keys.PLAN.for_vehicle(self.vehicle), request, PlanReply, max(deadline_s - time.monotonic(), 0.1)
            )
        except Exception as exc:  # no answer, an error answer or a malformed one: all are a failed plan
            return plan_result(job, None, str(exc))
        return plan_result(job, reply)


class MissionManager:
    """All vehicles' missions and the fixed-rate tick / heartbeat loop."""

    def __init__(self, missions: list[VehicleMission], right_of_way: FleetRightOfWay | None = None) -> None:
        self.missions = missions
        self.right_of_way = right_of_way
        self._row_lock = threading.Lock()  # plan workers add paths while the tick loop decides
        if right_of_way is not None:
            for m in missions:
                m.on_plan = self._on_plan
        self._loop = PeriodicLoop(f"{NAME}-tick", 1.0 / TICK_HZ, self._tick, logs.get(NAME))

    def start(self) -> None:
        for m in self.missions:
            m.start()
        self._loop.start()

    def stop(self) -> None:
        self._loop.stop()
        for m in self.missions:
            m.stop()

    def _on_plan(self, vehicle: str, result: PlanResult) -> None:
        with self._row_lock:
            self.right_of_way.on_plan(vehicle, result)

    def _tick(self, i: int) -> None:
        if self.right_of_way is not None:
            with self._row_lock:
                events = self.right_of_way.tick({m.vehicle: m.fsm for m in self.missions},
                                                {m.vehicle: m.latest_state for m in self.missions})
            for m in self.missions:
                m.handle(events[m.vehicle])
        for m in self.missions:
            m.tick()
            if i % HEARTBEAT_EVERY_TICKS == 0:
                m.publish_heartbeat()


def build(bus: Bus, args: argparse.Namespace, params: MissionParams) -> MissionManager:
    scenario = load_scenario(args.scenario) if args.scenario is not None else None
    if args.autostart and scenario is None:
        raise ConfigError("--autostart needs --scenario")
    if args.state_dir is not None:
        try:
            args.state_dir.mkdir(parents=True, exist_ok=True)
        except OSError as exc:
            raise ConfigError(f"--state-dir {args.state_dir}: {exc}") from None
    missions = [VehicleMission(bus, v, params, _autostart(scenario, v) if args.autostart else None, args.state_dir)
                for v in args.vehicle]
    return MissionManager(missions, fleet_right_of_way(scenario, args.vehicle) if scenario is not None else None)


def _autostart(scenario: Scenario, vehicle: str) -> MissionRequest:
    """The vehicle's own mission of a fleet scenario (mission id `{scenario}-{vehicle}`), else the scenario's."""
    if not scenario.fleet:
        return scenario_mission(scenario)
    return scenario_mission(scenario.for_vehicle(vehicle), f"{scenario.name}-{vehicle}")


def fleet_right_of_way(scenario: Scenario, vehicles: list[str]) -> FleetRightOfWay | None:
    """A fleet scenario's reservation table for the vehicles served here (None: not a fleet scenario)."""
    if not scenario.fleet:
        return None
    return FleetRightOfWay({v: Footprint.of(scenario.for_vehicle(v).vehicle_profile()) for v in vehicles})
