"""The lockstep closed loop: every service's node in one process, on simulated time.

One run is one scenario, one local planner (steerstack's node or a baseline,
`benchmarks.planners`) and one seed. The nodes are the ones the services run
(services/<svc>/node.py); only their scheduling is here, in the order the
shells would deliver their messages:

- 50 Hz: the vehicle node's step (a localization state; on perception steps
  the perceived obstacles, which the threat node assesses at once, as its
  shell does on arrival);
- 10 Hz: the threat node's cycle (tile, assessment, e-brake heartbeat), then
  the local planner cycle, whose trajectory goes to the vehicle and whose
  status to the mission node, then the mission node's Tick;
- every e-brake message goes first to the vehicle (its drive-by-wire input
  brakes on a rising edge and refuses trajectories planned before it while the
  flag stands), then to the local planner's bypass (on a rising edge its
  zero-velocity trajectory reaches the vehicle at once), then to the mission
  node;
- a plan request is answered at once by the global planner node, planned from
  the latest localization (as the mission shell's plan worker does); the path
  reaches the local planner the moment it is planned (the global planner
  publishes it at once).

Inputs are never stale here: every node sees the newest message, with age 0.
Every header is stamped on simulated time; no wall clock enters the loop. The
planner cycle is timed only as a diagnostic, and the run's wall time gives the
real-time factor.
"""

from __future__ import annotations

import time
from dataclasses import dataclass, field
from typing import Callable

import msgspec

from benchmarks.interfaces import CycleInputs, LocalPlanner
from benchmarks.planners import make_planner
from common.scenario import Scenario
from common.schemas import EmergencyBrake, GlobalPath, PlannerCommand, PlannerStatus
from services.global_planner.node import GlobalPlannerNode
from services.global_planner.world_view import planner_world
from services.local_planner.core import PathIn
from services.local_planner.node import Snapshot
from services.local_planner.wire import path_in
from services.mission_manager.core import COMPLETED, FAILED, MissionParams, Tick
from services.mission_manager.node import MissionNode, plan_request, plan_result, scenario_mission
from services.threat import registry as threats
from services.threat.core.model import ThreatModel
from services.threat.node import ThreatNode
from services.vehicle_sim.core import VehicleSim
from services.vehicle_sim.node import SimNode

SIM_RATE_HZ = 50.0  # vehicle_sim rate
SIM_DT_S = 1.0 / SIM_RATE_HZ
CYCLE_EVERY = 5  # threat, mission manager and local planner run every 5th step: 10 Hz
SETTLE_S = 5.0  # after the mission ends, let the vehicle come to rest for at most this long
AT_REST_MPS = 0.01
VEHICLE_ID = "eval"


@dataclass
class RunTrace:
    """Everything a run produced that the metrics read (truth at 50 Hz, events, timings)."""

    scenario: str
    planner: str
    seed: int
    threat: str = threats.DEFAULT  # the threat implementation that ran
    t_s: list[float] = field(default_factory=list)
    x: list[float] = field(default_factory=list)
    y: list[float] = field(default_factory=list)
    psi: list[float] = field(default_factory=list)
    v: list[float] = field(default_factory=list)
    delta: list[float] = field(default_factory=list)
    clearance_m: list[float] = field(default_factory=list)
    # The localization the planner saw (VehicleState) at each sample: the planner's own frame.
    est_x: list[float] = field(default_factory=list)
    est_y: list[float] = field(default_factory=list)
    est_v: list[float] = field(default_factory=list)
    route_id: list[str] = field(default_factory=list)  # route driven at each sample ("" before the first plan)
    paths: dict[str, GlobalPath] = field(default_factory=dict)
    final_route_id: str = ""
    mission_state: str = ""
    mission_reason: str = ""
    end_s: float = 0.0  # mission end (completed / failed) or the time limit
    completion_s: float | None = None  # when the mission manager took the planner's completion
    completion_sample: int | None = None  # truth sample index at that moment
    collisions: int = 0
    ebrake_events: int = 0
    planner_cycle_ns: list[int] = field(default_factory=list)
    wall_s: float = 0.0
    sim_s: float = 0.0
    actors: dict[str, list[tuple[float, float]]] = field(default_factory=dict)  # true actor tracks (plots)


_THREAT_MODELS: dict[tuple[bytes, str], ThreatModel] = {}


def _threat_model(scenario: Scenario, threat: str) -> ThreatModel:
    # The static raster and its distance field are built once per scenario and implementation and shared by
    # its runs (a model holds only what never changes; the latch and tracks live in the node's state).
    key = (msgspec.json.encode(scenario), threat)
    if key not in _THREAT_MODELS:
        _THREAT_MODELS[key] = threats.from_scenario(threat, scenario)
    return _THREAT_MODELS[key]


class ClosedLoop:
    """One run's nodes and their schedule; `run()` drives it to the end."""

    def __init__(self, scenario: Scenario, planner: str | LocalPlanner, seed: int,
                 mission_params: MissionParams = MissionParams(), time_limit_s: float | None = None,
                 threat: str = threats.DEFAULT, member: str = "") -> None:
        """`member`: the fleet vehicle this loop is (fleet_closed_loop.py; "" alone): its own local planner."""
        self.scenario = scenario
        self.profile = scenario.vehicle_profile()
        self.now_s = 0.0
        self.now_ns = 0
        clock = lambda: self.now_ns  # noqa: E731  (every header on simulated time)
        self.local = make_planner(planner, scenario, VEHICLE_ID, clock, member) if isinstance(planner, str) else planner
        self.vehicle = SimNode(VEHICLE_ID, VehicleSim(scenario, self.profile, seed=seed), SIM_RATE_HZ, clock)
        self.threat = ThreatNode(VEHICLE_ID, _threat_model(scenario, threat), self._on_ebrake, clock)
        self.mission = MissionNode(VEHICLE_ID, mission_params, clock)
        # The world the live service loads, so a replan routes round a blockage here as it does live; no
        # time budget (monotonic=None): a search bounded by wall time would not be deterministic.
        self.global_planner = GlobalPlannerNode(VEHICLE_ID, self.profile, clock=clock,
                                                world=planner_world(scenario), monotonic=None)
        self.limit_s = scenario.time_limit_s if time_limit_s is None else time_limit_s
        self.trace = RunTrace(scenario=scenario.name, planner=self.local.name, seed=seed, threat=threat)
        self.path_msg: GlobalPath | None = None
        self.path_core: PathIn | None = None
        self.ebrake_msg: EmergencyBrake | None = None
        self.ebrake_active = False
        self.command: PlannerCommand = next(m for m in self.mission.heartbeat() if isinstance(m, PlannerCommand))
        self.state_msg = self.vehicle.localization()

    # -- the mission manager and the global planner ------------------------------
    def handle(self, event) -> None:
        """Step the mission node; a plan request is answered at once by the global planner node."""
        out = self.mission.handle(event, self.now_s)
        for msg in out.messages:
            if isinstance(msg, PlannerCommand):
                self.command = msg
        for job in out.plans:
            reply = self.global_planner.answer(plan_request(VEHICLE_ID, job, self.state_msg))
            if reply.ok:
                self.trace.paths[job.route_id] = reply.path
                self.path_msg, self.path_core = reply.path, path_in(reply.path)
            self.handle(plan_result(job, reply))

    # -- the threat service's e-brake flag --------------------------------------------
    def _on_ebrake(self, msg: EmergencyBrake) -> None:
        if msg.active and not self.ebrake_active:
            self.trace.ebrake_events += 1
        self.ebrake_msg, self.ebrake_active = msg, msg.active
        self.vehicle.on_ebrake(msg)  # the drive-by-wire input: brakes on a rising edge by itself
        bypass = self.local.on_ebrake(msg, self.state_msg, self.now_ns)  # the planner's own subscriber: at once
        if bypass is not None:
            self.vehicle.on_trajectory(bypass, self.now_s)
        self.handle(msg)

    # -- the 10 Hz cycle -------------------------------------------------------------
    def _cycle(self) -> None:
        threat = self.threat.cycle(self.state_msg, 0.0)
        command, path, sdf = self.command, self.path_msg, threat.sdf
        snap = Snapshot(state=self.state_msg, path=path, sdf=sdf, threat=threat.assessment, command=command,
                        ebrake=self.ebrake_msg)
        inp = CycleInputs(
            snapshot=snap, cycle_ns=self.now_ns, path=self.path_core,
            route_id=path.route_id if path is not None else "", emergency=self.ebrake_active, active=command.active,
            context=command.context,
        )
        t0 = time.perf_counter_ns()
        trajectory, status = self.local.cycle(inp)
        if command.active:  # an idle planner's cycle is not a planning cycle
            self.trace.planner_cycle_ns.append(time.perf_counter_ns() - t0)
        self.vehicle.on_trajectory(trajectory, self.now_s)
        self.handle(status)

    # -- the run -------------------------------------------------------------------
    def _record(self) -> None:
        tr, truth, fsm = self.trace, self.vehicle.sim.ground_truth(), self.mission.fsm
        tr.t_s.append(self.now_s)
        tr.x.append(truth.x)
        tr.y.append(truth.y)
        tr.psi.append(truth.psi)
        tr.v.append(truth.v)
        tr.delta.append(truth.delta)
        tr.clearance_m.append(truth.min_clearance_m)
        tr.est_x.append(self.state_msg.x)
        tr.est_y.append(self.state_msg.y)
        tr.est_v.append(self.state_msg.v)
        executing = fsm.route is not None and fsm.state not in (COMPLETED, FAILED)
        tr.route_id.append(fsm.route.route_id if executing else "")
        for actor_id, (ax, ay, _r) in self.vehicle.sim.actor_poses().items():
            tr.actors.setdefault(actor_id, []).append((ax, ay))

    def run(self, on_cycle: Callable[[float], None] | None = None) -> RunTrace:
        """Drive the mission to its end (then let the vehicle come to rest) or to the time limit."""
        tr = self.trace
        wall0 = time.perf_counter()
        self.handle(scenario_mission(self.scenario))
        settle_until: float | None = None
        k = 0
        while True:
            k += 1
            self.now_s = k * SIM_DT_S
            self.now_ns = round(self.now_s * 1e9)
            step = self.vehicle.step(k, SIM_DT_S)
            self.state_msg = step.state
            if step.obstacles is not None:
                self.threat.on_obstacles(step.obstacles, self.state_msg, 0.0)
            if k % CYCLE_EVERY == 0:
                ended_before = self.mission.fsm.state in (COMPLETED, FAILED)
                self._cycle()
                self.handle(Tick())
                if not ended_before and self.mission.fsm.state in (COMPLETED, FAILED):
                    tr.end_s = self.now_s
                    settle_until = self.now_s + SETTLE_S
                    if self.mission.fsm.state == COMPLETED:
                        tr.completion_s = self.now_s
                        tr.completion_sample = len(tr.t_s)  # the sample recorded just below
                if on_cycle is not None:
                    on_cycle(self.now_s)
            self._record()
            if settle_until is not None:
                if abs(tr.v[-1]) < AT_REST_MPS or self.now_s >= settle_until:
                    break
            elif self.now_s >= self.limit_s:
                tr.end_s = self.now_s
                break
        tr.wall_s = time.perf_counter() - wall0
        tr.sim_s = self.now_s
        tr.collisions = self.vehicle.sim.ground_truth().collision_count
        tr.mission_state, tr.mission_reason = self.mission.fsm.state, self.mission.fsm.reason
        tr.final_route_id = self.path_msg.route_id if self.path_msg is not None else ""
        return tr


def run(scenario: Scenario, planner: str | LocalPlanner, seed: int, **kwargs) -> RunTrace:
    """One closed-loop run (see `ClosedLoop`)."""
    return ClosedLoop(scenario, planner, seed, **kwargs).run()
