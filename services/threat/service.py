"""Threat shell: state + perception in; SDF tile, assessment and e-brake flag out.

The logic is the node's (node.py); the shell keeps the latest VehicleState
with its receipt time (monotonic, so clocks of other hosts do not matter),
hands perception messages to the node as they arrive, runs the node's cycle
at 10 Hz and publishes what it returns. The e-brake flag has its own express
publisher, fed by the node the moment the latched flag changes.

Zenoh runs each callback subscriber on a thread of its own. Serving one vehicle
the shell subscribes to that vehicle's two keys; serving several (fleet mode) it
subscribes once per topic for every vehicle (`fleet/*/localization/state`,
`fleet/*/perception/obstacles`) and hands each message to its vehicle: two
threads, not two per vehicle woken together by every burst of the simulator's
20 states (README.md, "Fleet mode"). The loop shares the interpreter with them,
about 1,200 messages a second at 20 vehicles, so the switch interval is shortened
to SWITCH_INTERVAL_S as the local planner's is (docs/design.md, "Emergency
brake"): the loop waits for the GIL at most that long behind a callback, not the
interpreter's default 5 ms, each time it hands it over.
"""

from __future__ import annotations

import argparse
import sys
import time

from common import keys, logs
from common.bus import Bus
from common.config import ConfigError
from common.periodic import PeriodicLoop
from common.scenario import load_grid, load_scenario, load_world
from common.schemas import EmergencyBrake, PerceivedObstacles, VehicleState
from common.vehicle import load_vehicle
from common.world import rasterize
from services.threat import registry
from services.threat.core import ThreatParams, TileSpec
from services.threat.core.model import ThreatModel
from services.threat.node import ThreatNode

NAME = "threat"
SWITCH_INTERVAL_S = 0.0005  # the interpreter's GIL switch interval in this process (default 0.005)


class VehicleThreat:
    """One vehicle's latest state, its node and its publishers."""

    def __init__(self, bus: Bus, vehicle: str, model: ThreatModel) -> None:
        self.vehicle = vehicle
        self.log = logs.get(NAME, vehicle)
        self.sdf_pub = bus.publisher(keys.SDF.for_vehicle(vehicle))
        self.threat_pub = bus.publisher(keys.THREAT.for_vehicle(vehicle))
        self.ebrake_pub = bus.publisher(keys.EBRAKE.for_vehicle(vehicle), express=True)
        self.config_pub = bus.publisher(keys.THREAT_CONFIG.for_vehicle(vehicle))
        self._flag = False  # the last e-brake flag sent (one log line per change)
        self.node = ThreatNode(vehicle, model, self._send_ebrake)
        self._state: tuple[VehicleState, float] | None = None  # (message, time.monotonic() at receipt)
        self.stale = False

    # -- inputs (subscriber threads) ----------------------------------------
    def on_state(self, msg: VehicleState) -> None:  # finite and for this vehicle: checked in the decode path
        first = self._state is None
        self._state = (msg, time.monotonic())
        if first:
            self.log.info("state_received", seq=msg.header.seq)

    def on_obstacles(self, msg: PerceivedObstacles) -> None:
        self.node.on_obstacles(msg, *self._latest_state())

    def _latest_state(self) -> tuple[VehicleState | None, float]:
        held = self._state
        return (None, 0.0) if held is None else (held[0], time.monotonic() - held[1])

    def _send_ebrake(self, msg: EmergencyBrake) -> None:  # called under the node's lock, in decision order
        self.ebrake_pub.put(msg)
        if msg.active != self._flag:
            self._flag = msg.active
            self.log.info("emergency_on" if msg.active else "emergency_off", reason=msg.reason,
                          forward_distance_m=msg.forward_distance_m)

    # -- cycle (loop thread) -------------------------------------------------
    def cycle(self) -> None:
        state, age_s = self._latest_state()
        out = self.node.cycle(state, age_s)
        if state is not None and out.fresh == self.stale:
            self.stale = not out.fresh
            self.log.info("state_stale" if self.stale else "state_fresh",
                          max_age_s=self.node.model.params.max_state_age_s)
        if out.sdf is not None:
            self.sdf_pub.put(out.sdf)
            self.threat_pub.put(out.assessment)


class ThreatService:
    def __init__(self, bus: Bus, vehicles: dict[str, VehicleThreat], rate_hz: float) -> None:
        self.bus = bus
        self.vehicles = vehicles
        self.log = logs.get(NAME)
        self._rate_hz = rate_hz
        self._loop = PeriodicLoop("threat-loop", 1.0 / rate_hz, self._tick, self.log)

    def start(self) -> None:
        for vt in self.vehicles.values():
            vt.config_pub.put(vt.node.config_msg())
            model = vt.node.model
            vt.log.info("threat_model", implementation=model.name, version=model.version, frames=model.frames,
                        model_sha256=model.model_sha256[:12])
        if len(self.vehicles) == 1:  # one vehicle (a vehicle's own computer): its keys, nothing else crosses a link
            (vid, vt), = self.vehicles.items()
            self.bus.subscribe(keys.STATE.for_vehicle(vid), VehicleState, vt.on_state)
            self.bus.subscribe(keys.OBSTACLES.for_vehicle(vid), PerceivedObstacles, vt.on_obstacles)
        else:  # fleet mode: one subscriber (one thread) per topic for every vehicle, not two per vehicle
            self.bus.subscribe(keys.STATE.for_every_vehicle(), VehicleState, self._on_state, vehicles=self.vehicles)
            self.bus.subscribe(keys.OBSTACLES.for_every_vehicle(), PerceivedObstacles, self._on_obstacles,
                               vehicles=self.vehicles)
        self._loop.start()

    def stop(self) -> None:
        self._loop.stop()

    # The decode has checked that the header's vehicle is the key's (common/wire.py); another process's vehicle
    # is not ours to assess.
    def _on_state(self, msg: VehicleState) -> None:
        vt = self.vehicles.get(msg.header.vehicle)
        if vt is not None:
            vt.on_state(msg)

    def _on_obstacles(self, msg: PerceivedObstacles) -> None:
        vt = self.vehicles.get(msg.header.vehicle)
        if vt is not None:
            vt.on_obstacles(msg)

    def _tick(self, i: int) -> None:
        config_due = (i + 1) % max(1, round(self._rate_hz)) == 0  # 1 Hz after the one at start (late joiners)
        for vt in self.vehicles.values():
            try:
                if config_due:
                    vt.config_pub.put(vt.node.config_msg())
                vt.cycle()
            except Exception:  # one bad cycle must not end the loop or starve another vehicle
                vt.log.exception("cycle_failed")


def build(bus: Bus, args: argparse.Namespace, params: ThreatParams) -> ThreatService:
    """The world, the tile and the vehicle: the params' [tile] and map, else (simulation) the scenario's."""
    sys.setswitchinterval(SWITCH_INTERVAL_S)
    scenario = load_scenario(args.scenario) if args.scenario is not None else None
    if args.vehicle_profile:
        profiles = dict.fromkeys(args.vehicle, load_vehicle(args.vehicle_profile))
    elif scenario is not None:  # a fleet scenario: each vehicle's own profile
        profiles = {vid: scenario.for_vehicle(vid).vehicle_profile() for vid in args.vehicle}
    else:
        raise ConfigError("give --vehicle-profile (the corridor is the vehicle's width) or --scenario")
    spec = params.tile or (TileSpec.from_scenario(scenario) if scenario is not None else None)
    if spec is None:
        raise ConfigError("no SDF tile settings: give a [tile] table in --params (rows, cols, resolution_m, "
                          "inflation_m) or --scenario")
    if params.map:
        world, grid = load_world(params.map)
    elif scenario is not None:
        world, grid = scenario.world, load_grid(scenario)
    else:
        raise ConfigError("no static map: give map = 'FILE.toml' (a [world] table) in --params or --scenario")
    # The static raster is immutable: rasterize once, share it between the fleet's cores.
    static = rasterize(world, spec.resolution_m, grid)
    vehicles = {vid: VehicleThreat(bus, vid, registry.build(args.threat, static, profiles[vid], spec, params))
                for vid in args.vehicle}
    return ThreatService(bus, vehicles, params.rate_hz)


def add_args(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    parser.add_argument("--vehicle-profile", help="vehicle profile name or TOML (default: the scenario's)")
    parser.add_argument("--threat", default=registry.DEFAULT,
                        help=f"the threat implementation (entry-point group {registry.GROUP!r}; "
                             f"default {registry.DEFAULT}; see docs/threat-models.md)")
    return parser
