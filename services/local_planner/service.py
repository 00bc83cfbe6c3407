"""Local planner shell: keep the latest inputs, run the node at 10 Hz, publish.

The cycle's logic is the node's (node.py); the shell only schedules it. Two
independent paths per vehicle (docs/design.md, "Emergency brake"):
- the planning loop (one thread for all vehicles: numba's default threading
  layer must not be entered from two threads at once) snapshots the inputs
  with their ages and publishes what `PlannerNode.cycle` returns;
- the e-brake subscriber, on a rising edge of `threat/ebrake`, publishes the
  node's zero-velocity trajectory at once from its own Zenoh callback thread.
  It takes no lock the loop holds and calls no kernel; the kernels release
  the GIL and the interpreter's switch interval is shortened so the callback
  gets the GIL within about a millisecond even while the loop runs Python.
"""

from __future__ import annotations

import functools
import sys
import threading
import time
from dataclasses import dataclass
from typing import Annotated, Callable

import msgspec
from msgspec import Meta

from common import keys, logs
from common.bus import Bus
from common.clock import now_ns
from common.config import ConfigError
from common.periodic import PeriodicLoop
from common.scenario import load_scenario
from common.schemas import (
    EmergencyBrake,
    GlobalPath,
    PlannerCommand,
    SdfTile,
    ThreatAssessment,
    VehicleState,
)
from common.vehicle import load_vehicle
from services.local_planner.node import PlannerNode, Planners, Snapshot, StalenessLimits


# The loop's inputs: (topic, schema, name in VehicleChannel.latest). The e-brake has its own path (on_ebrake).
INPUTS = ((keys.STATE, VehicleState, "state"), (keys.PATH, GlobalPath, "path"), (keys.SDF, SdfTile, "sdf"),
          (keys.THREAT, ThreatAssessment, "threat"), (keys.PLANNER_COMMAND, PlannerCommand, "command"))


@dataclass(frozen=True)
class Received:
    """One received input and when it arrived (monotonic s: another host's clock never matters)."""

    msg: object
    received_s: float


class VehicleChannel:
    """One vehicle's subscriptions and publishers around its PlannerNode."""

    def __init__(self, bus: Bus, node: PlannerNode, log, clock: Callable[[], float] = time.monotonic,
                 wall_ns: Callable[[], int] = now_ns, own_keys: bool = True) -> None:
        self.vehicle = vehicle = node.vehicle
        self.node = node
        self.log = log
        self.clock = clock  # receipt times and ages
        self.wall_ns = wall_ns  # cycle times
        self.latest: dict[str, Received | None] = dict(state=None, path=None, sdf=None, threat=None, command=None,
                                                       ebrake=None)
        self.pub_traj = bus.publisher(keys.TRAJECTORY.for_vehicle(vehicle), express=True)
        self.pub_status = bus.publisher(keys.PLANNER_STATUS.for_vehicle(vehicle))
        self.pub_config = bus.publisher(keys.PLANNER_CONFIG.for_vehicle(vehicle), control_loop=False)
        self._last_reason: str | None = None  # for one log line per change
        self._traj_lock = threading.Lock()  # serializes the two trajectory publishers, never held while planning
        if own_keys:
            for topic, typ, name in INPUTS:
                bus.subscribe(topic.for_vehicle(vehicle), typ, functools.partial(self.store, name))
            bus.subscribe(keys.EBRAKE.for_vehicle(vehicle), EmergencyBrake, self.on_ebrake)

    def publish_config(self, rate_hz: float) -> None:
        self.pub_config.put(self.node.config_msg(rate_hz))

    def store(self, name: str, msg) -> None:
        if name == "path":
            try:
                self.node.path_of(msg)  # converted once per route revision; the cycle reuses it
            except ValueError as exc:  # a path the core cannot take: keep the previous one
                self.log.warning("message_dropped", input=name, error=str(exc))
                return
        self.latest[name] = Received(msg, self.clock())

    def snapshot(self, now_s: float) -> Snapshot:
        snap = dict(self.latest)  # one consistent view: the subscriber threads replace entries whole
        msg = lambda k: snap[k].msg if snap[k] is not None else None  # noqa: E731
        age = lambda k: now_s - snap[k].received_s if snap[k] is not None else 0.0  # noqa: E731
        return Snapshot(state=msg("state"), path=msg("path"), sdf=msg("sdf"), threat=msg("threat"),
                        command=msg("command"), ebrake=msg("ebrake"), state_age_s=age("state"),
                        sdf_age_s=age("sdf"), threat_age_s=age("threat"), command_age_s=age("command"))

    # -- the e-brake bypass (Zenoh callback thread) ------------------------
    def on_ebrake(self, msg: EmergencyBrake) -> None:
        self.latest["ebrake"] = Received(msg, self.clock())
        st = self.latest["state"]
        # Under the publish lock: a cycle publishing right now either sees this edge (and is superseded)
        # or was published before the planner knew of it.
        with self._traj_lock:
            traj = self.node.on_ebrake(msg, st.msg if st is not None else None, self.wall_ns())
            if traj is not None:
                self.pub_traj.put(traj)
        if traj is not None:
            self.log.warning("emergency_brake", reason=msg.reason, forward_distance_m=msg.forward_distance_m)

    # -- one planning cycle (loop thread) ----------------------------------
    def cycle(self) -> None:
        edges = self.node.ebrake_edges
        snap = self.snapshot(self.clock())
        out = self.node.cycle(snap, self.wall_ns())
        if out.context_error is not None:
            self.log.error("unknown_context", context=snap.command.context, error=str(out.context_error))
        with self._traj_lock:
            out = self.node.guard(out, snap, edges)
            self.pub_traj.put(out.trajectory)
        self.pub_status.put(out.status)
        if out.trajectory.origin == "cycle_ebrake":
            self.log.warning("cycle_superseded_by_ebrake", ebrake_seq=out.trajectory.inputs.ebrake_seq)
        traj = out.plan.trajectory
        if traj.reason != self._last_reason:
            self.log.info("planner_reason", reason=traj.reason or "optimizing", source=traj.source)
            self._last_reason = traj.reason
        d = out.plan.diagnostics
        self.log.debug("cycle", source=traj.source, chosen=d.chosen, feasible=d.n_feasible,
                       stage_ns=list(d.stage_ns))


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


class LocalPlannerParams(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """The local planner service's `--params FILE.toml` (docs/configuration.md)."""

    rate_hz: Annotated[float, Meta(ge=0.5, le=100.0)] = 10.0  # planning loop
    staleness: StalenessLimits = StalenessLimits()
    # Overrides of the vehicle tuning's [optimizer] table (services/local_planner/README.md), e.g. n_candidates.
    optimizer: dict[str, int | float | bool] = {}


def add_args(p) -> None:
    p.add_argument("--vehicle-profile", help="vehicle profile name (default: the scenario's)")
    p.add_argument("--context", default=None, help="mission context until the mission manager names one")


def build(bus: Bus, args, params: LocalPlannerParams) -> LocalPlannerService:
    # The e-brake callback must get the GIL quickly even while the loop runs Python.
    sys.setswitchinterval(0.0005)
    if args.vehicle_profile:
        profile = load_vehicle(args.vehicle_profile)
        setups = dict.fromkeys(args.vehicle, (profile, args.context or "open_area_following"))
    elif args.scenario:
        sc = load_scenario(args.scenario)
        views = {v: sc.for_vehicle(v) for v in args.vehicle}  # a fleet scenario: each vehicle's own
        setups = {v: (view.vehicle_profile(), args.context or view.mission.context) for v, view in views.items()}
    else:
        raise ConfigError("local_planner needs --scenario or --vehicle-profile")
    try:
        planners = {v: Planners(profile, context, dict(params.optimizer)) for v, (profile, context) in setups.items()}
    except ConfigError as exc:  # an [optimizer] override the tuning does not take: name where it came from
        raise ConfigError(f"{args.params or 'defaults'} [optimizer]: {exc}") from None
    fleet = len(args.vehicle) > 1
    channels = [VehicleChannel(bus, PlannerNode(v, planners[v], params.staleness), logs.get("local_planner", v),
                               own_keys=not fleet) for v in args.vehicle]
    if fleet:
        subscribe_fleet(bus, channels)
    return LocalPlannerService(channels, params.rate_hz, logs.get("local_planner"))


def subscribe_fleet(bus: Bus, channels: list[VehicleChannel]) -> None:
    """Fleet mode: one subscriber per topic for every vehicle (`fleet/*/...`), handing each message to its
    vehicle's channel, instead of six per vehicle. Zenoh runs each callback subscriber on a thread of its own:
    at 20 vehicles that was 120 threads, woken together by each burst of the simulator's states to queue for
    the GIL beside the loop. The e-brake keeps a subscriber of its own, apart from the inputs (README.md,
    "Fleet mode"). Another process's vehicles are skipped before decoding (Bus.subscribe `vehicles`); the
    decode has checked that a header's vehicle is its key's (common/wire.py)."""
    by_vehicle = {ch.vehicle: ch for ch in channels}

    def to_channel(name: str, msg) -> None:
        ch = by_vehicle.get(msg.header.vehicle)
        if ch is not None:
            ch.store(name, msg)

    def ebrake_to_channel(msg: EmergencyBrake) -> None:
        ch = by_vehicle.get(msg.header.vehicle)
        if ch is not None:
            ch.on_ebrake(msg)

    for topic, typ, name in INPUTS:
        bus.subscribe(topic.for_every_vehicle(), typ, functools.partial(to_channel, name), vehicles=by_vehicle)
    bus.subscribe(keys.EBRAKE.for_every_vehicle(), EmergencyBrake, ebrake_to_channel, vehicles=by_vehicle)
