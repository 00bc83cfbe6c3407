"""Threat shell: state + perception in; SDF tile, assessment and e-brake flag out.

Per vehicle: the latest VehicleState (with its receipt time) and the latest
PerceivedObstacles are kept; a 10 Hz loop builds the tile and the assessment
from that snapshot. A new perception message is assessed at once as well, so
a rising emergency goes out without waiting for the loop. The e-brake flag
has its own express publisher: it is sent the moment the latched flag changes
and on every loop cycle while it is set.

A state older than max_state_age_s (by receipt, so clocks of other hosts do
not matter) gives no tile and no assessment that cycle: the planner then sees
the SDF go stale and stops (DESIGN.md: stale safety input is never free space).
"""

from __future__ import annotations

import argparse
import math
import threading
import time
from pathlib import Path

from common import keys, logs
from common.bus import Bus
from common.clock import Stamper, now_ns
from common.config import ConfigError, load_toml
from common.periodic import PeriodicLoop
from common.scenario import load_scenario
from common.schemas import EmergencyBrake, Obstacle, PerceivedObstacles, SdfTile, ThreatAssessment, VehicleState
from common.vehicle import load_vehicle
from services.threat.core import Assessment, ThreatCore, ThreatParams, ThreatState

NAME = "threat"


class VehicleThreat:
    """One vehicle's inputs, core state and publishers."""

    def __init__(self, bus: Bus, vehicle: str, core: ThreatCore) -> None:
        self.vehicle = vehicle
        self.core = core
        self.log = logs.get(NAME, vehicle)
        self.lock = threading.Lock()  # guards the core state and the e-brake publisher
        self.tstate = ThreatState()
        self.state: VehicleState | None = None
        self.state_rx = 0.0  # time.monotonic() at receipt
        self.obstacles: list[Obstacle] = []
        self.obstacles_seq = -1  # header.seq of the PerceivedObstacles held (replay names it)
        self.stale = False
        self.last: Assessment | None = None  # the latest assessment (e-brake heartbeat text)
        self.sdf_pub = bus.publisher(keys.SDF.for_vehicle(vehicle))
        self.threat_pub = bus.publisher(keys.THREAT.for_vehicle(vehicle))
        self.ebrake_pub = bus.publisher(keys.EBRAKE.for_vehicle(vehicle), express=True)
        self.sdf_stamp = Stamper(vehicle)
        self.threat_stamp = Stamper(vehicle)
        self.ebrake_stamp = Stamper(vehicle)

    # -- inputs (subscriber threads) ----------------------------------------
    def on_state(self, msg: VehicleState) -> None:
        if not all(math.isfinite(v) for v in (msg.x, msg.y, msg.psi, msg.v, msg.delta)):
            self.log.warning("state_dropped", reason="non-finite value", seq=msg.header.seq)
            return
        with self.lock:
            first = self.state is None
            self.state, self.state_rx = msg, time.monotonic()
        if first:
            self.log.info("state_received", seq=msg.header.seq)

    def on_obstacles(self, msg: PerceivedObstacles) -> None:
        with self.lock:
            self.obstacles, self.obstacles_seq = list(msg.obstacles), msg.header.seq
            state, fresh = self._fresh_state()
            if state is not None and fresh:
                self._assess(state, self.obstacles, now_ns())

    # -- cycle (loop thread) -------------------------------------------------
    def cycle(self) -> None:
        with self.lock:
            state, fresh = self._fresh_state()
            obstacles, obstacles_seq = self.obstacles, self.obstacles_seq
            if state is not None and not fresh:
                self._heartbeat(now_ns())
        if state is None:
            return
        if fresh == self.stale:
            self.stale = not fresh
            self.log.info("state_stale" if self.stale else "state_fresh", max_age_s=self.core.params.max_state_age_s)
        if not fresh:
            return
        stamp = now_ns()
        tile = self.core.tile(state, obstacles)
        with self.lock:
            result, sent = self._assess(state, obstacles, stamp)
            direction = self.tstate.direction  # the corridor's, before another assessment can change it
            if not sent:
                self._heartbeat(stamp)
        spec = self.core.spec
        self.sdf_pub.put(SdfTile(
            header=self.sdf_stamp.header(stamp), center_x=state.x, center_y=state.y,
            resolution_m=spec.resolution_m, rows=spec.rows, cols=spec.cols,
            data=tile.tobytes(), state_seq=state.header.seq, obstacles_seq=obstacles_seq,
        ))
        self.threat_pub.put(ThreatAssessment(
            header=self.threat_stamp.header(stamp), severity=result.severity, danger=result.danger,
            forward_distance_m=result.forward_distance_m, emergency=result.emergency,
            obstacle_id=result.obstacle_id, state_seq=state.header.seq, obstacles_seq=obstacles_seq,
            direction=direction,
        ))

    # -- helpers (caller holds self.lock) --------------------------------------
    def _fresh_state(self) -> tuple[VehicleState | None, bool]:
        if self.state is None:
            return None, False
        return self.state, time.monotonic() - self.state_rx <= self.core.params.max_state_age_s

    def _assess(self, state: VehicleState, obstacles: list[Obstacle], stamp: int) -> tuple[Assessment, bool]:
        """Run the core; on a flag change send the e-brake at once. Returns (result, sent)."""
        was = self.tstate.latch.active
        result, self.tstate = self.core.assess(self.tstate, state, obstacles, stamp)
        if result.emergency != was:
            self.log.info("emergency_on" if result.emergency else "emergency_off",
                          reason=result.reason, forward_distance_m=result.forward_distance_m)
            self._send_ebrake(stamp, result.reason, result.forward_distance_m)
        self.last = result
        return result, result.emergency != was

    def _heartbeat(self, stamp: int) -> None:
        if self.tstate.latch.active and self.last is not None:
            self._send_ebrake(stamp, self.last.reason, self.last.forward_distance_m)

    def _send_ebrake(self, stamp: int, reason: str, forward_distance_m: float | None) -> None:
        self.ebrake_pub.put(EmergencyBrake(
            header=self.ebrake_stamp.header(stamp), active=self.tstate.latch.active,
            reason=reason, forward_distance_m=forward_distance_m,
        ))


class ThreatService:
    def __init__(self, bus: Bus, vehicles: dict[str, VehicleThreat], rate_hz: float) -> None:
        self.bus = bus
        self.vehicles = vehicles
        self.log = logs.get(NAME)
        self._loop = PeriodicLoop("threat-loop", 1.0 / rate_hz, self._tick, self.log)

    def start(self) -> None:
        for vid, vt in self.vehicles.items():
            self.bus.subscribe(keys.STATE.for_vehicle(vid), VehicleState, vt.on_state)
            self.bus.subscribe(keys.OBSTACLES.for_vehicle(vid), PerceivedObstacles, vt.on_obstacles)
        self._loop.start()

    def stop(self) -> None:
        self._loop.stop()

    def _tick(self, _i: int) -> None:
        for vt in self.vehicles.values():
            try:
                vt.cycle()
            except Exception:  # one bad cycle must not end the loop or starve another vehicle
                vt.log.exception("cycle_failed")


def build(bus: Bus, args: argparse.Namespace) -> ThreatService:
    if args.scenario is None:
        raise ConfigError("--scenario is required (static world, SDF tile size, resolution, inflation)")
    scenario = load_scenario(args.scenario)
    vehicle = load_vehicle(args.vehicle_profile) if args.vehicle_profile else scenario.vehicle_profile()
    params = load_toml(args.params, ThreatParams) if args.params else ThreatParams()
    first: ThreatCore | None = None
    vehicles: dict[str, VehicleThreat] = {}
    for vid in args.vehicle:
        # The static raster is immutable: rasterize once, share it between the fleet's cores.
        core = ThreatCore.from_scenario(scenario, params, vehicle, static=first.static if first else None)
        first = first or core
        vehicles[vid] = VehicleThreat(bus, vid, core)
    return ThreatService(bus, vehicles, params.rate_hz)


def add_args(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    parser.add_argument("--vehicle-profile", help="vehicle profile name or TOML (default: the scenario's)")
    parser.add_argument("--params", type=Path, help="ThreatParams TOML (default: built-in defaults)")
    return parser
