"""The local planner node: the newest inputs in, the cycle's messages out, written once.

Three schedulers call it and do nothing else but schedule it (docs/design.md, "One node per
service"):
- the Zenoh shell (service.py) on a 10 Hz clock, with the latest received messages;
- replay (replay/planner.py), with the messages each recorded trajectory names;
- the closed-loop evaluator (benchmarks/closed_loop.py), in lockstep on simulated time.

The node owns what a cycle carries over: the planner per mission context (the PlannerCommand
picks one), the PlannerState, the converted path (the 1 Hz re-publication of the same route
revision reuses it), the latched e-brake flag, and the staleness decision with the InputRefs
every output names. No Zenoh and no clock of its own: input ages and times are given.
"""

from __future__ import annotations

from dataclasses import dataclass
from typing import Annotated, Callable, NamedTuple

import msgspec
from msgspec import Meta

from common.clock import Stamper, now_ns
from common.config import ConfigError
from common.schemas import (
    EmergencyBrake,
    GlobalPath,
    InputRefs,
    PlannerCommand,
    PlannerConfig,
    PlannerStatus,
    SdfTile,
    ThreatAssessment,
    Trajectory,
    VehicleState,
)
from common.vehicle import VehicleProfile
from services.local_planner.core import (
    PathIn,
    Planner,
    PlannerInputs,
    PlannerState,
    PlanOutput,
    ThreatIn,
    emergency_trajectory,
    load_params,
)
from services.local_planner.wire import path_in, state_in, status_msg, threat_in, tile_frames_in, trajectory_msg

AgeS = Annotated[float, Meta(gt=0.0, le=10.0)]
STALE_COMMAND = "stale_command"


class StalenessLimits(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """How old (by receipt) an input may be at cycle time (docs/design.md, "Staleness")."""

    state_max_age_s: AgeS = 0.2  # older: stop ("stale_state"), the pose is unknown
    sdf_max_age_s: AgeS = 0.3  # older: stop ("stale_sdf"), stale safety input is never free space
    threat_max_age_s: AgeS = 0.5  # older: severity and danger unknown (the SDF still gates)
    # Older: stop ("stale_command"), the route kept; the mission manager heartbeats its command at 2 Hz, so this
    # is ten heartbeats missed: a mission manager gone (or cut off) for good, not a late message or two.
    command_timeout_s: Annotated[float, Meta(gt=0.0, le=60.0)] = 5.0


@dataclass(frozen=True)
class Snapshot:
    """The newest message of each input at cycle time (None: none yet) and the ages the decision reads."""

    state: VehicleState | None = None
    path: GlobalPath | None = None
    sdf: SdfTile | None = None
    threat: ThreatAssessment | None = None
    command: PlannerCommand | None = None
    ebrake: EmergencyBrake | None = None  # the newest e-brake message (only its seq is named)
    state_age_s: float = 0.0
    sdf_age_s: float = 0.0
    threat_age_s: float = 0.0
    command_age_s: float = 0.0


@dataclass(frozen=True)
class Decision:
    """What the node decided about its inputs before planning; every output records it (InputRefs)."""

    # "" or the stale input that stops the vehicle: "stale_state" | "stale_sdf" | "stale_command"
    unavailable: str = ""
    emergency: bool = False  # the latched e-brake flag or the assessment's own flag
    use_threat: bool = True  # False: the assessment is too old to use


def decide(snap: Snapshot, ebrake_active: bool, limits: StalenessLimits) -> Decision:
    unavailable = ""
    if snap.state is not None and snap.state_age_s > limits.state_max_age_s:
        unavailable = "stale_state"
    elif snap.sdf is not None and snap.sdf_age_s > limits.sdf_max_age_s:
        unavailable = "stale_sdf"
    elif snap.command is not None and snap.command_age_s > limits.command_timeout_s:
        # Stopped as any unavailable input stops it: the planner state, and with it the route, is kept, so the
        # next fresh command drives on from where it stopped (an inactive command still reads "inactive").
        unavailable = STALE_COMMAND
    # An old assessment's emergency flag still counts: dropping it could only make the vehicle less careful.
    emergency = ebrake_active or (snap.threat is not None and snap.threat.emergency)
    use_threat = snap.threat is not None and snap.threat_age_s <= limits.threat_max_age_s
    return Decision(unavailable, emergency, use_threat)


def refs_of(snap: Snapshot, decision: Decision) -> InputRefs:
    """The inputs a cycle used, by header.seq (-1: none), and its decision: what replay looks up."""
    seq = lambda m: m.header.seq if m is not None else -1  # noqa: E731
    return InputRefs(
        state_seq=seq(snap.state), path_seq=seq(snap.path), sdf_seq=seq(snap.sdf),
        threat_seq=seq(snap.threat) if decision.use_threat else -1, command_seq=seq(snap.command),
        ebrake_seq=seq(snap.ebrake), unavailable=decision.unavailable, emergency=decision.emergency,
    )


class Planners:
    """One Planner per mission context, built on first use; the PlannerCommand picks one."""

    def __init__(self, profile: VehicleProfile, default_context: str, overrides: dict,
                 make: Callable[[VehicleProfile, str, dict], Planner] | None = None) -> None:
        self.profile = profile
        self.default_context = default_context
        self.overrides = overrides
        self._make = make or (lambda prof, ctx, over: Planner(load_params(prof, ctx, optimizer_overrides=over)))
        self._by_context: dict[str, Planner] = {}
        self.get(default_context)  # a bad default context fails at start

    def get(self, context: str) -> Planner:
        planner = self._by_context.get(context)
        if planner is None:
            planner = self._by_context[context] = self._make(self.profile, context, self.overrides)
        return planner

    def for_command(self, cmd: PlannerCommand | None) -> tuple[Planner, bool, ConfigError | None]:
        """(planner, active, error): an unknown context plans inactive with the default context."""
        active = cmd is not None and cmd.active
        try:
            return self.get(cmd.context if cmd is not None else self.default_context), active, None
        except ConfigError as exc:
            return self.get(self.default_context), False, exc

    def config_msg(self, stamper: Stamper, rate_hz: float) -> PlannerConfig:
        return PlannerConfig(header=stamper.header(), vehicle_profile=msgspec.structs.asdict(self.profile),
                             default_context=self.default_context, optimizer_overrides=dict(self.overrides),
                             rate_hz=rate_hz)

    @classmethod
    def from_config(cls, cfg: PlannerConfig) -> Planners:
        """The planners a recorded configuration describes (raises ConfigError on a bad one)."""
        try:
            profile = msgspec.convert(cfg.vehicle_profile, VehicleProfile)
        except (msgspec.ValidationError, ValueError) as exc:
            raise ConfigError(f"PlannerConfig.vehicle_profile: {exc}") from exc
        return cls(profile, cfg.default_context, dict(cfg.optimizer_overrides))


class CycleOutput(NamedTuple):
    trajectory: Trajectory
    status: PlannerStatus
    plan: PlanOutput  # the core's output (diagnostics for logs and the evaluator)
    active: bool
    context_error: ConfigError | None  # the PlannerCommand named a context that does not load


class PlannerNode:
    """One vehicle's local planner logic (see the module docstring)."""

    def __init__(self, vehicle: str, planners: Planners, limits: StalenessLimits = StalenessLimits(),
                 clock: Callable[[], int] = now_ns) -> None:
        self.vehicle = vehicle
        self.planners = planners
        self.limits = limits
        self.state = PlannerState()
        self.ebrake_active = False
        self.ebrake_edges = 0  # rising edges seen: a cycle compares it across its planning
        self.ebrake_newest_seq = -1  # header.seq of the newest e-brake message seen
        self._path: tuple[str, int, PathIn] | None = None
        self.stamp_trajectory = Stamper(vehicle, clock)
        self.stamp_status = Stamper(vehicle, clock)
        self.stamp_config = Stamper(vehicle, clock)

    def path_of(self, msg: GlobalPath) -> PathIn:
        """The core form of a path; the same route revision (its 1 Hz re-publication) is converted once.
        Raises ValueError on a path the core cannot take: the shell calls it on receipt to drop such a path."""
        cached = self._path
        if cached is not None and cached[:2] == (msg.route_id, msg.revision):
            return cached[2]
        core = path_in(msg)
        self._path = (msg.route_id, msg.revision, core)
        return core

    # -- the e-brake bypass: no optimization, no planner state ------------------
    def on_ebrake(self, msg: EmergencyBrake, state: VehicleState | None, now_ns_: int) -> Trajectory | None:
        """Latch the flag; on a rising edge, the zero-velocity trajectory to send at once."""
        rising = msg.active and not self.ebrake_active
        self.ebrake_active = msg.active
        self.ebrake_newest_seq = msg.header.seq
        if not rising:
            return None
        self.ebrake_edges += 1
        return self.ebrake_trajectory(msg.header.seq, state, now_ns_)

    def guard(self, out: CycleOutput, snap: Snapshot, edges_at_snapshot: int) -> CycleOutput:
        """At publication (the shell holds its publish lock, which the e-brake callback also takes): a cycle
        that planned while a rising edge arrived, or that planned moving under a flag it did not see, publishes
        the e-brake trajectory of its state instead (docs/design.md, "Emergency brake")."""
        if self.ebrake_edges != edges_at_snapshot or (self.ebrake_active and not out.trajectory.inputs.emergency):
            return self.supersede(out, snap, self.ebrake_newest_seq)
        return out

    def supersede(self, out: CycleOutput, snap: Snapshot, ebrake_seq: int) -> CycleOutput:
        """The cycle's output with its trajectory replaced by the e-brake trajectory of the cycle's state
        (same header: the publisher's sequence stays gap-free); replay applies the same replacement."""
        params = self.planners.get(self.planners.default_context).params
        hold = emergency_trajectory(state_in(snap.state) if snap.state is not None else None, params)
        refs = msgspec.structs.replace(out.trajectory.inputs, ebrake_seq=ebrake_seq)
        trajectory = msgspec.structs.replace(
            out.trajectory, x=hold.x.tolist(), y=hold.y.tolist(), psi=hold.psi.tolist(), v=hold.v.tolist(),
            delta=hold.delta.tolist(), t=hold.t.tolist(), source=hold.source, reason=hold.reason, inputs=refs,
            origin="cycle_ebrake")
        status = msgspec.structs.replace(out.status, inputs=refs, reason=hold.reason, source=hold.source)
        return out._replace(trajectory=trajectory, status=status)

    def ebrake_trajectory(self, ebrake_seq: int, state: VehicleState | None, cycle_ns: int) -> Trajectory:
        params = self.planners.get(self.planners.default_context).params
        traj = emergency_trajectory(state_in(state) if state is not None else None, params)
        refs = InputRefs(state_seq=state.header.seq if state is not None else -1, ebrake_seq=ebrake_seq,
                         emergency=True)
        return trajectory_msg(self.stamp_trajectory, traj, cycle_ns, refs, origin="ebrake")

    # -- one planning cycle ------------------------------------------------------
    def cycle(self, snap: Snapshot, cycle_ns: int) -> CycleOutput:
        return self.plan(snap, decide(snap, self.ebrake_active, self.limits), cycle_ns)

    def plan(self, snap: Snapshot, decision: Decision, cycle_ns: int) -> CycleOutput:
        """The cycle under a given decision (replay passes the recorded one)."""
        planner, active, error = self.planners.for_command(snap.command)
        threat = snap.threat if decision.use_threat else None
        inputs = PlannerInputs(
            state=state_in(snap.state) if snap.state is not None else None,
            path=self.path_of(snap.path) if snap.path is not None else None,
            tile=tile_frames_in(snap.sdf, cycle_ns) if snap.sdf is not None else None,
            threat=threat_in(threat) if threat is not None else ThreatIn(),
            active=active, emergency=decision.emergency, unavailable=decision.unavailable,
        )
        refs = refs_of(snap, decision)
        out, self.state = planner.step(self.state, inputs, cycle_ns)
        trajectory = trajectory_msg(self.stamp_trajectory, out.trajectory, cycle_ns, refs)
        status = status_msg(self.stamp_status, out, cycle_ns, active, refs, self.state.route_id)
        return CycleOutput(trajectory, status, out, active, error)

    def config_msg(self, rate_hz: float) -> PlannerConfig:
        return self.planners.config_msg(self.stamp_config, rate_hz)
