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

from common import keys, logs
from common.bus import Bus
from common.clock import Stamper, now_ns
from common.config import ConfigError
from common.periodic import PeriodicLoop
from common.scenario import load_scenario
from common.schemas import (
    EmergencyBrake,
    GlobalPath,
    InputRefs,
    PlannerCommand,
    SdfTile,
    ThreatAssessment,
    VehicleState,
)
from common.vehicle import VehicleProfile, load_vehicle
from services.local_planner.core import PlannerInputs, PlannerState, ThreatIn, emergency_trajectory
from services.local_planner.wire import (
    Planners,
    path_in,
    state_in,
    status_msg,
    threat_in,
    tile_in,
    trajectory_msg,
)

STATE_MAX_AGE_S = 0.2
SDF_MAX_AGE_S = 0.3
THREAT_MAX_AGE_S = 0.5


@dataclass(frozen=True)
class Latest:
    """One received input: the message, its decoded core form, and when it arrived (monotonic s)."""

    msg: object
    core: object
    received_s: float


class VehicleChannel:
    """Inputs, planner state and publishers of one vehicle."""

    def __init__(self, bus: Bus, vehicle: str, profile: VehicleProfile, context: str, overrides: dict, log) -> None:
        self.vehicle = vehicle
        self.log = log
        self.planners = Planners(profile, context, overrides)
        self.state_planner = PlannerState()
        self.latest: dict[str, Latest | None] = dict(state=None, path=None, sdf=None, threat=None, command=None)
        self.ebrake: Latest | None = None
        self.ebrake_active = False
        self.stamp_traj = Stamper(vehicle)
        self.stamp_status = Stamper(vehicle)
        self.pub_traj = bus.publisher(keys.TRAJECTORY.for_vehicle(vehicle), express=True)
        self.pub_status = bus.publisher(keys.PLANNER_STATUS.for_vehicle(vehicle))
        self.stamp_config = Stamper(vehicle)
        self.pub_config = bus.publisher(keys.PLANNER_CONFIG.for_vehicle(vehicle), control_loop=False)
        self._last_reason: str | None = None  # for one log line per change
        self._traj_lock = threading.Lock()  # serializes the two trajectory publishers, never held while planning
        sub = lambda topic, typ, name, conv: bus.subscribe(  # noqa: E731
            topic.for_vehicle(vehicle), typ, lambda m: self._store(name, m, conv))
        sub(keys.STATE, VehicleState, "state", state_in)
        sub(keys.PATH, GlobalPath, "path", path_in)
        sub(keys.SDF, SdfTile, "sdf", tile_in)
        sub(keys.THREAT, ThreatAssessment, "threat", threat_in)
        sub(keys.PLANNER_COMMAND, PlannerCommand, "command", lambda m: m)
        bus.subscribe(keys.EBRAKE.for_vehicle(vehicle), EmergencyBrake, self._on_ebrake)

    def publish_config(self, rate_hz: float) -> None:
        self.pub_config.put(self.planners.config_msg(self.stamp_config, rate_hz))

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
        params = self.planners.get(self.planners.default_context).params
        traj = emergency_trajectory(st.core if st else None, params)
        refs = InputRefs(state_seq=st.msg.header.seq if st else -1, ebrake_seq=msg.header.seq, emergency=True)
        with self._traj_lock:
            self.pub_traj.put(trajectory_msg(self.stamp_traj, traj, now_ns(), refs, origin="ebrake"))
        self.log.warning("emergency_brake", reason=msg.reason, forward_distance_m=msg.forward_distance_m)

    # -- one planning cycle (loop thread) ----------------------------------
    def cycle(self) -> None:
        now = time.monotonic()
        cycle_ns = now_ns()
        snap = dict(self.latest)
        st, path, sdf, threat, cmd = (snap[k] for k in ("state", "path", "sdf", "threat", "command"))
        planner, active, error = self.planners.for_command(cmd.msg if cmd else None)
        if error is not None:
            self.log.error("unknown_context", context=cmd.msg.context, error=str(error))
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
            unavailable=unavailable, emergency=emergency,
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
        self.rate_hz = rate_hz
        self._loop = PeriodicLoop("planning-loop", 1.0 / rate_hz, self._tick, log)
        # The configuration at start and at 1 Hz, so a recorder that joins late still gets it (replay).
        self._config_loop = PeriodicLoop("config-loop", 1.0, self._publish_config, log)

    def start(self) -> None:
        self._config_loop.start()
        self._loop.start()

    def stop(self) -> None:
        self._loop.stop()
        self._config_loop.stop()

    def _publish_config(self, _i: int) -> None:
        for ch in self.channels:
            ch.publish_config(self.rate_hz)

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
