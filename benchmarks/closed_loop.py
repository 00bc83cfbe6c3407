"""The lockstep closed loop: every service's core in one process, on simulated time.

One run is one scenario, one local planner (steerstack's or a baseline) and one
seed. The cores are the ones the services run; only the wiring between them is
here, in the order the shells would deliver their messages:

- 50 Hz: `VehicleSim.step`, then one localization draw (the sim shell publishes
  a state every step);
- 10 Hz: perception (at the scenario's rate), the threat tile and assessment
  (the e-brake latch; on a rising edge the local planner's bypass sends its
  zero-velocity trajectory at once), the mission FSM (EmergencyBrake edges,
  then the planner's status, then a Tick), the local planner cycle, whose
  trajectory goes to the vehicle;
- on a `RequestPlan` action the global planner core answers at once, planned
  from the latest localization (as the mission shell's plan worker does).

Messages keep their wire form where a shell converts them (VehicleState,
SdfTile, GlobalPath go through the local planner shell's `state_in`,
`tile_in`, `path_in`). Inputs are never stale here: every service sees the
newest sample. No wall clock enters the loop; the planner cycle is timed only
as a diagnostic, and the run's wall time gives the real-time factor.
"""

from __future__ import annotations

import functools
import time
from dataclasses import dataclass, field
from typing import Callable, Protocol

import msgspec

from common.scenario import Scenario
from common.schemas import (
    EmergencyBrake,
    GlobalPath,
    Header,
    InputRefs,
    PlannerStatus,
    PlanRequest,
    Pose2D,
    SdfTile,
    VehicleState,
)
from common.vehicle import VehicleProfile
from services.global_planner.core import RouteRevisions, plan, to_global_path
from services.local_planner.core import (
    PathIn,
    Planner,
    PlannerInputs,
    PlannerState,
    ThreatIn,
    TileIn,
    VehicleStateIn,
    emergency_trajectory,
    load_params,
)
from services.local_planner.service import path_in, state_in, status_msg, tile_in
from services.mission_manager.core import (
    COMPLETED,
    FAILED,
    MissionFsm,
    MissionParams,
    PlanResult,
    RequestPlan,
    Tick,
    planner_command,
    step,
)
from services.mission_manager.service import scenario_mission
from services.threat.core import ThreatCore, ThreatState
from services.vehicle_sim.core import TrajectoryLike, VehicleSim

SIM_DT_S = 0.02  # vehicle_sim rate, 50 Hz
CYCLE_EVERY = 5  # threat, mission manager and local planner run every 5th step: 10 Hz
SETTLE_S = 5.0  # after the mission ends, let the vehicle come to rest for at most this long
AT_REST_MPS = 0.01
VEHICLE_ID = "eval"


@dataclass(frozen=True)
class CycleInputs:
    """What a local planner sees in one 10 Hz cycle (the shell's snapshot, core form)."""

    state: VehicleStateIn
    path: PathIn | None
    route_id: str
    tile: TileIn
    threat: ThreatIn
    emergency: bool  # the e-brake flag (threat service)
    active: bool  # mission manager's planner command
    context: str
    cycle_ns: int


class LocalPlanner(Protocol):
    """The seam the baselines plug into: one cycle, plus the e-brake bypass."""

    name: str

    def cycle(self, inp: CycleInputs) -> tuple[TrajectoryLike, PlannerStatus]: ...

    def ebrake(self, state: VehicleStateIn) -> TrajectoryLike | None:
        """The trajectory sent at once on an e-brake rising edge, or None without such a bypass."""


@functools.lru_cache(maxsize=None)
def _planner(profile: VehicleProfile, context: str) -> Planner:
    # Planner objects hold only deterministic caches (footprints, prepared path), so runs may share them.
    return Planner(load_params(profile, context))


class SteerstackPlanner:
    """The local planner shell's cycle and e-brake bypass, without the bus."""

    name = "steerstack"

    def __init__(self, profile: VehicleProfile, default_context: str) -> None:
        self.profile = profile
        self.default_context = default_context
        self.state = PlannerState()
        self._stamps = _Stamps()

    def cycle(self, inp: CycleInputs) -> tuple[TrajectoryLike, PlannerStatus]:
        planner = _planner(self.profile, inp.context)
        inputs = PlannerInputs(state=inp.state, path=inp.path, tile=inp.tile, threat=inp.threat,
                               active=inp.active, emergency=inp.emergency)
        out, self.state = planner.step(self.state, inputs, inp.cycle_ns)
        self._stamps.now_ns = inp.cycle_ns
        status = status_msg(self._stamps, out, inp.cycle_ns, inp.active, InputRefs(), self.state.route_id)
        return out.trajectory, status

    def ebrake(self, state: VehicleStateIn) -> TrajectoryLike:
        return emergency_trajectory(state, _planner(self.profile, self.default_context).params)


class _Stamps:
    """Headers on simulated time (the shells stamp with the wall clock; a run must not)."""

    def __init__(self) -> None:
        self.seq = -1
        self.now_ns = 0

    def header(self, stamp_ns: int | None = None) -> Header:
        self.seq += 1
        return Header(vehicle=VEHICLE_ID, seq=self.seq, stamp_ns=self.now_ns if stamp_ns is None else stamp_ns)


@dataclass
class RunTrace:
    """Everything a run produced that the metrics read (truth at 50 Hz, events, timings)."""

    scenario: str
    planner: str
    seed: int
    t_s: list[float] = field(default_factory=list)
    x: list[float] = field(default_factory=list)
    y: list[float] = field(default_factory=list)
    psi: list[float] = field(default_factory=list)
    v: list[float] = field(default_factory=list)
    delta: list[float] = field(default_factory=list)
    clearance_m: list[float] = field(default_factory=list)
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


_THREAT_CORES: dict[bytes, ThreatCore] = {}


def _threat_core(scenario: Scenario) -> ThreatCore:
    # The static raster and its distance field are built once per scenario and shared by its runs
    # (ThreatCore holds only what never changes; the latch lives in ThreatState).
    key = msgspec.json.encode(scenario)
    if key not in _THREAT_CORES:
        _THREAT_CORES[key] = ThreatCore.from_scenario(scenario)
    return _THREAT_CORES[key]


def make_planner(kind: str, scenario: Scenario) -> LocalPlanner:
    profile = scenario.vehicle_profile()
    if kind == "steerstack":
        return SteerstackPlanner(profile, scenario.mission.context)
    if kind == "dwa":
        from benchmarks.baselines.dwa import DwaPlanner

        return DwaPlanner(profile, scenario.mission.context, scenario.inflation_m)
    if kind == "pure_pursuit":
        from benchmarks.baselines.pure_pursuit import PurePursuitPlanner

        return PurePursuitPlanner(profile, scenario.mission.context, scenario.inflation_m)
    raise ValueError(f"unknown planner {kind!r}; known: steerstack, dwa, pure_pursuit")


class ClosedLoop:
    """One run's cores and the wiring between them; `run()` drives it to the end."""

    def __init__(self, scenario: Scenario, planner: str | LocalPlanner, seed: int,
                 mission_params: MissionParams = MissionParams(), time_limit_s: float | None = None) -> None:
        self.scenario = scenario
        self.profile = scenario.vehicle_profile()
        self.local = make_planner(planner, scenario) if isinstance(planner, str) else planner
        self.sim = VehicleSim(scenario, self.profile, seed=seed)
        self.threat = _threat_core(scenario)
        self.tstate = ThreatState()
        self.mission_params = mission_params
        self.fsm = MissionFsm()
        self.limit_s = scenario.time_limit_s if time_limit_s is None else time_limit_s
        self.trace = RunTrace(scenario=scenario.name, planner=self.local.name, seed=seed)
        self.stamps = _Stamps()
        self.revisions = RouteRevisions()
        self.perception_every = max(1, round(1.0 / (scenario.perception.rate_hz * SIM_DT_S)))
        self.path_msg: GlobalPath | None = None
        self.path_core: PathIn | None = None
        self.obstacles: list = []
        self.ebrake_active = False
        self.state_msg = self._localize()
        self.now_s = 0.0

    # -- the mission manager and the global planner ------------------------------
    def handle(self, event) -> None:
        """Step the FSM; a plan request is answered at once by the global planner core."""
        self.fsm, actions = step(self.fsm, event, self.now_s, self.mission_params)
        for action in actions:
            if isinstance(action, RequestPlan):
                self.handle(self._plan(action))
        route = self.fsm.route
        if route is not None and (self.path_msg is None or self.path_msg.route_id != route.route_id):
            self.path_msg = self.trace.paths[route.route_id]
            self.path_core = path_in(self.path_msg)

    def _plan(self, job: RequestPlan) -> PlanResult:
        s = self.state_msg
        request = PlanRequest(vehicle=VEHICLE_ID, route_id=job.route_id, start=Pose2D(x=s.x, y=s.y, psi=s.psi),
                              waypoints=list(job.waypoints), strategy=job.strategy, directions=list(job.directions))
        outcome = plan(request, self.profile)
        if not outcome.ok:
            return PlanResult(job.route_id, ok=False, reason=outcome.reason)
        path = to_global_path(outcome.path, self.stamps.header(), job.route_id, self.revisions.next(job.route_id),
                              job.strategy)
        self.trace.paths[job.route_id] = path
        return PlanResult(job.route_id, ok=True, reason=outcome.reason, path=path)

    # -- the vehicle and the threat service --------------------------------------
    def _localize(self) -> VehicleState:
        p = self.sim.localization()
        return VehicleState(header=self.stamps.header(), x=p.x, y=p.y, psi=p.psi, v=p.v, delta=p.delta)

    def _threat_cycle(self) -> tuple[SdfTile, ThreatIn]:
        state, spec = self.state_msg, self.threat.spec
        tile = self.threat.tile(state, self.obstacles)
        result, self.tstate = self.threat.assess(self.tstate, state, self.obstacles, self.stamps.now_ns)
        if result.emergency != self.ebrake_active or result.emergency:  # on change, and while set (heartbeat)
            if result.emergency and not self.ebrake_active:
                self.trace.ebrake_events += 1
                bypass = self.local.ebrake(state_in(state))  # the planner's own subscriber: at once
                if bypass is not None:
                    self.sim.apply_trajectory(bypass, self.now_s)
            self.ebrake_active = result.emergency
            self.handle(EmergencyBrake(header=self.stamps.header(), active=result.emergency, reason=result.reason,
                                       forward_distance_m=result.forward_distance_m))
        sdf = SdfTile(header=self.stamps.header(), center_x=state.x, center_y=state.y,
                      resolution_m=spec.resolution_m, rows=spec.rows, cols=spec.cols, data=tile.tobytes(),
                      state_seq=state.header.seq)
        return sdf, ThreatIn(result.severity, result.danger, result.forward_distance_m)

    def _planner_cycle(self, sdf: SdfTile, threat: ThreatIn) -> None:
        command = planner_command(self.fsm)
        inp = CycleInputs(
            state=state_in(self.state_msg), path=self.path_core,
            route_id=self.path_msg.route_id if self.path_msg is not None else "", tile=tile_in(sdf), threat=threat,
            emergency=self.ebrake_active, active=command.active, context=command.context,
            cycle_ns=self.stamps.now_ns,
        )
        t0 = time.perf_counter_ns()
        trajectory, status = self.local.cycle(inp)
        if command.active:  # an idle planner's cycle is not a planning cycle
            self.trace.planner_cycle_ns.append(time.perf_counter_ns() - t0)
        self.sim.apply_trajectory(trajectory, self.now_s)
        self.handle(status)

    # -- the run -------------------------------------------------------------------
    def _record(self) -> None:
        tr, truth = self.trace, self.sim.ground_truth()
        tr.t_s.append(self.now_s)
        tr.x.append(truth.x)
        tr.y.append(truth.y)
        tr.psi.append(truth.psi)
        tr.v.append(truth.v)
        tr.delta.append(truth.delta)
        tr.clearance_m.append(truth.min_clearance_m)
        executing = self.fsm.route is not None and self.fsm.state not in (COMPLETED, FAILED)
        tr.route_id.append(self.fsm.route.route_id if executing else "")
        for actor_id, (ax, ay, _r) in self.sim.actor_poses().items():
            tr.actors.setdefault(actor_id, []).append((ax, ay))

    def run(self, on_cycle: Callable[[float], None] | None = None) -> RunTrace:
        """Drive the mission to its end (then let the vehicle come to rest) or to the time limit."""
        tr = self.trace
        wall0 = time.perf_counter()
        self.handle(scenario_mission(self.scenario.source))
        settle_until: float | None = None
        k = 0
        while True:
            k += 1
            self.now_s = k * SIM_DT_S
            self.stamps.now_ns = round(self.now_s * 1e9)
            self.sim.step(SIM_DT_S, self.now_s)
            self.state_msg = self._localize()
            if k % self.perception_every == 0:
                self.obstacles = self.sim.perception()
            if k % CYCLE_EVERY == 0:
                ended_before = self.fsm.state in (COMPLETED, FAILED)
                sdf, threat = self._threat_cycle()
                self._planner_cycle(sdf, threat)
                self.handle(Tick())
                if not ended_before and self.fsm.state in (COMPLETED, FAILED):
                    tr.end_s = self.now_s
                    settle_until = self.now_s + SETTLE_S
                    if self.fsm.state == COMPLETED:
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
        tr.collisions = self.sim.ground_truth().collision_count
        tr.mission_state, tr.mission_reason = self.fsm.state, self.fsm.reason
        tr.final_route_id = self.path_msg.route_id if self.path_msg is not None else ""
        return tr


def run(scenario: Scenario, planner: str | LocalPlanner, seed: int, **kwargs) -> RunTrace:
    """One closed-loop run (see `ClosedLoop`)."""
    return ClosedLoop(scenario, planner, seed, **kwargs).run()
