"""Local planner shell: snapshot the latest inputs, run the core at 10 Hz, publish.

Two independent paths per vehicle (DESIGN.md, Emergency brake):
- the planning loop (one thread for all vehicles: numba's default threading
  layer must not be entered from two threads at once) snapshots the inputs,
  decides staleness, calls `Planner.step` and publishes trajectory + status;
- the e-brake subscriber, on a rising edge of `threat/ebrake`, publishes a
  zero-velocity trajectory at once from its own Zenoh callback thread. It
  takes no lock the loop holds and calls no kernel; the kernels release the
  GIL and the interpreter's switch interval is shortened so the callback
  gets the GIL within about a millisecond even while the loop runs Python.
"""

from __future__ import annotations

import sys
import threading
import time
from dataclasses import dataclass

import numpy as np

from common import keys, logs
from common.bus import Bus
from common.clock import Stamper, now_ns
from common.config import ConfigError
from common.periodic import PeriodicLoop
from common.scenario import load_scenario
from common.schemas import (
    CandidateCosts,
    Completion,
    EmergencyBrake,
    GlobalPath,
    InputRefs,
    PlannerCommand,
    PlannerStatus,
    SdfTile,
    ThreatAssessment,
    Trajectory,
    VehicleState,
)
from common.vehicle import VehicleProfile, load_vehicle
from services.local_planner.core import (
    Planner,
    PlannerInputs,
    PlannerState,
    ThreatIn,
    TileIn,
    VehicleStateIn,
    emergency_trajectory,
    load_params,
    path_from_lists,
)
from services.local_planner.core.planner import PlanOutput, TrajectoryOut

STATE_MAX_AGE_S = 0.2
SDF_MAX_AGE_S = 0.3
THREAT_MAX_AGE_S = 0.5


@dataclass(frozen=True)
class Latest:
    """One received input: the message, its decoded core form, and when it arrived (monotonic s)."""

    msg: object
    core: object
    received_s: float


def state_in(m: VehicleState) -> VehicleStateIn:
    return VehicleStateIn(m.x, m.y, m.psi, m.v, m.delta)


def tile_in(m: SdfTile) -> TileIn:
    expected = m.rows * m.cols * 4
    if len(m.data) != expected:
        raise ValueError(f"SdfTile data has {len(m.data)} bytes, rows*cols*4 = {expected}")
    data = np.frombuffer(m.data, dtype=np.float32).reshape(m.rows, m.cols)
    return TileIn(data, m.center_x, m.center_y, m.resolution_m)


def path_in(m: GlobalPath):
    return path_from_lists(m.route_id, m.revision, m.x, m.y, m.psi, m.v_max, m.kappa, m.direction, m.segment_id)


def trajectory_msg(stamper: Stamper, traj: TrajectoryOut, cycle_ns: int, refs: InputRefs) -> Trajectory:
    return Trajectory(
        header=stamper.header(), cycle_time_ns=cycle_ns, x=traj.x.tolist(), y=traj.y.tolist(),
        psi=traj.psi.tolist(), v=traj.v.tolist(), delta=traj.delta.tolist(), t=traj.t.tolist(),
        source=traj.source, reason=traj.reason, inputs=refs,
    )


def status_msg(stamper: Stamper, out: PlanOutput, cycle_ns: int, active: bool, refs: InputRefs,
               route_id: str = "") -> PlannerStatus:
    d = out.diagnostics
    cands = None
    if d.candidates is not None:
        c = d.candidates.costs
        cands = CandidateCosts(
            goal=c.goal.tolist(), heading=c.heading.tolist(), path=c.path.tolist(), obs=c.obs.tolist(),
            total=[float(t) if np.isfinite(t) else -1.0 for t in c.total], feasible=c.feasible.tolist(),
            steer_rate=d.candidates.rates.tolist(),
        )
    comp = None
    if d.completion is not None:
        r = d.completion
        comp = Completion(*(float(a) for a in (r.score, r.rule_stopped_near, r.rule_passed_goal, r.rule_very_near,
                                               r.near_goal, r.very_near_goal, r.stopped, r.high_progress)),
                          bool(r.passed_goal), bool(r.completed))
    return PlannerStatus(
        header=stamper.header(), cycle_time_ns=cycle_ns, active=active, reason=out.trajectory.reason,
        source=out.trajectory.source, stage_ns=list(d.stage_ns), chosen=d.chosen, n_feasible=d.n_feasible,
        candidates=cands, completion=comp, progress=float(d.progress), pointer=int(d.pointer),
        lateral_deviation_m=float(d.lateral_deviation_m), lookahead_m=float(d.lookahead_m), d_eff_m=float(d.d_eff_m),
        zone=d.zone, v_target_mps=float(d.v_target_mps), direction=int(d.direction),
        sigma=float(d.candidates.costs.sigma) if d.candidates is not None else 0.0, inputs=refs, route_id=route_id,
    )


class VehicleChannel:
    """Inputs, planner state and publishers of one vehicle."""

    def __init__(self, bus: Bus, vehicle: str, profile: VehicleProfile, context: str, overrides: dict, log) -> None:
        self.vehicle = vehicle
        self.profile = profile
        self.overrides = overrides
        self.log = log
        self.planners: dict[str, Planner] = {}
        self.default_context = context
        self.state_planner = PlannerState()
        self.latest: dict[str, Latest | None] = dict(state=None, path=None, sdf=None, threat=None, command=None)
        self.ebrake: Latest | None = None
        self.ebrake_active = False
        self.stamp_traj = Stamper(vehicle)
        self.stamp_status = Stamper(vehicle)
        self.pub_traj = bus.publisher(keys.TRAJECTORY.for_vehicle(vehicle), express=True)
        self.pub_status = bus.publisher(keys.PLANNER_STATUS.for_vehicle(vehicle))
        self._last_reason: str | None = None  # for one log line per change
        self._traj_lock = threading.Lock()  # serializes the two trajectory publishers, never held while planning
        self.planner_for(context)
        sub = lambda topic, typ, name, conv: bus.subscribe(  # noqa: E731
            topic.for_vehicle(vehicle), typ, lambda m: self._store(name, m, conv))
        sub(keys.STATE, VehicleState, "state", state_in)
        sub(keys.PATH, GlobalPath, "path", path_in)
        sub(keys.SDF, SdfTile, "sdf", tile_in)
        sub(keys.THREAT, ThreatAssessment, "threat", lambda m: ThreatIn(m.severity, m.danger, m.forward_distance_m))
        sub(keys.PLANNER_COMMAND, PlannerCommand, "command", lambda m: m)
        bus.subscribe(keys.EBRAKE.for_vehicle(vehicle), EmergencyBrake, self._on_ebrake)

    def planner_for(self, context: str) -> Planner:
        planner = self.planners.get(context)
        if planner is None:
            params = load_params(self.profile, context, optimizer_overrides=self.overrides)
            planner = self.planners[context] = Planner(params)
        return planner

    def _store(self, name: str, msg, conv) -> None:
        if msg.header.vehicle != self.vehicle:
            self.log.warning("message_dropped", input=name, error=f"header.vehicle={msg.header.vehicle!r}")
            return
        prev = self.latest[name]
        if name == "path" and prev is not None and (prev.msg.route_id, prev.msg.revision) == (msg.route_id, msg.revision):
            # The 1 Hz re-publication of the same path: keep the converted (and prepared) one.
            self.latest[name] = Latest(msg, prev.core, time.monotonic())
            return
        try:
            core = conv(msg)
        except Exception as exc:  # shape/length mismatch the schema cannot express
            self.log.warning("message_dropped", input=name, error=str(exc))
            return
        self.latest[name] = Latest(msg, core, time.monotonic())

    # -- the e-brake bypass (Zenoh callback thread) ------------------------
    def _on_ebrake(self, msg: EmergencyBrake) -> None:
        rising = msg.active and not self.ebrake_active
        self.ebrake = Latest(msg, None, time.monotonic())
        self.ebrake_active = msg.active
        if not rising:
            return
        st = self.latest["state"]
        traj = emergency_trajectory(st.core if st else None, self.planner_for(self.default_context).params)
        refs = InputRefs(state_seq=st.msg.header.seq if st else -1, ebrake_seq=msg.header.seq)
        with self._traj_lock:
            self.pub_traj.put(trajectory_msg(self.stamp_traj, traj, now_ns(), refs))
        self.log.warning("emergency_brake", reason=msg.reason, forward_distance_m=msg.forward_distance_m)

    # -- one planning cycle (loop thread) ----------------------------------
    def cycle(self) -> None:
        now = time.monotonic()
        cycle_ns = now_ns()
        snap = dict(self.latest)
        st, path, sdf, threat, cmd = (snap[k] for k in ("state", "path", "sdf", "threat", "command"))
        active = cmd is not None and cmd.msg.active
        context = cmd.msg.context if cmd is not None else self.default_context
        try:
            planner = self.planner_for(context)
        except ConfigError as exc:
            self.log.error("unknown_context", context=context, error=str(exc))
            planner, active = self.planner_for(self.default_context), False
        unavailable = ""
        if st is not None and now - st.received_s > STATE_MAX_AGE_S:
            unavailable = "stale_state"
        elif sdf is not None and now - sdf.received_s > SDF_MAX_AGE_S:
            unavailable = "stale_sdf"
        eb = self.ebrake
        emergency = self.ebrake_active or (threat is not None and threat.msg.emergency)
        if threat is not None and now - threat.received_s > THREAT_MAX_AGE_S:
            threat = None  # no fresh assessment: severity/danger unknown; the SDF still gates
        inputs = PlannerInputs(
            state=st.core if st else None, path=path.core if path else None, tile=sdf.core if sdf else None,
            threat=threat.core if threat else ThreatIn(), active=active, emergency=emergency, unavailable=unavailable,
        )
        refs = InputRefs(
            state_seq=st.msg.header.seq if st else -1, path_seq=path.msg.header.seq if path else -1,
            sdf_seq=sdf.msg.header.seq if sdf else -1, threat_seq=threat.msg.header.seq if threat else -1,
            command_seq=cmd.msg.header.seq if cmd else -1, ebrake_seq=eb.msg.header.seq if eb else -1,
        )
        out, self.state_planner = planner.step(self.state_planner, inputs, cycle_ns)
        with self._traj_lock:
            self.pub_traj.put(trajectory_msg(self.stamp_traj, out.trajectory, cycle_ns, refs))
        self.pub_status.put(status_msg(self.stamp_status, out, cycle_ns, active, refs, self.state_planner.route_id))
        if out.trajectory.reason != self._last_reason:
            self.log.info("planner_reason", reason=out.trajectory.reason or "optimizing", source=out.trajectory.source)
            self._last_reason = out.trajectory.reason
        self.log.debug("cycle", source=out.trajectory.source, chosen=out.diagnostics.chosen,
                       feasible=out.diagnostics.n_feasible, stage_ns=list(out.diagnostics.stage_ns))


class LocalPlannerService:
    def __init__(self, channels: list[VehicleChannel], rate_hz: float, log) -> None:
        self.channels = channels
        self.log = log
        self._loop = PeriodicLoop("planning-loop", 1.0 / rate_hz, self._tick, log)

    def start(self) -> None:
        self._loop.start()

    def stop(self) -> None:
        self._loop.stop()

    def _tick(self, _i: int) -> None:
        for ch in self.channels:  # one vehicle's failure must not starve the others
            try:
                ch.cycle()
            except Exception:
                self.log.exception("cycle_failed", vehicle=ch.vehicle)


def add_args(p) -> None:
    p.add_argument("--vehicle-profile", help="vehicle profile name (default: the scenario's)")
    p.add_argument("--context", default=None, help="mission context until the mission manager names one")
    p.add_argument("--rate-hz", type=float, default=10.0)
    p.add_argument("--candidates", type=int, default=None, help="override n_candidates")


def build(bus: Bus, args) -> LocalPlannerService:
    # The e-brake callback must get the GIL quickly even while the loop runs Python.
    sys.setswitchinterval(0.0005)
    if args.vehicle_profile:
        profile = load_vehicle(args.vehicle_profile)
        context = args.context or "open_area_following"
    elif args.scenario:
        sc = load_scenario(args.scenario)
        profile = sc.vehicle_profile()
        context = args.context or sc.mission.context
    else:
        raise ConfigError("local_planner needs --scenario or --vehicle-profile")
    if not 0.5 <= args.rate_hz <= 100.0:
        raise ConfigError(f"--rate-hz={args.rate_hz} must be in [0.5, 100]")
    overrides = {} if args.candidates is None else {"n_candidates": args.candidates}
    channels = [VehicleChannel(bus, v, profile, context, overrides, logs.get("local_planner", v)) for v in args.vehicle]
    return LocalPlannerService(channels, args.rate_hz, logs.get("local_planner"))
