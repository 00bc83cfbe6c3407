"""Zenoh shell of the vehicle simulator: one `SimNode` per vehicle (node.py), stepped at 50 Hz on wall time.

Subscribes `local_planner/trajectory` and `threat/ebrake` (the drive-by-wire
e-brake input, node.py); publishes `localization/state` and
`vehicle_sim/ground_truth` every step and `perception/obstacles` at the
scenario's perception rate. Sim time is seconds since start() on
time.monotonic(). With a fleet scenario each vehicle runs its own view (start,
profile, actors) and the vehicles see each other (fleet.py): the plants step
together, then each one's truth and perception take the others' footprints.
"""

from __future__ import annotations

import argparse
import contextlib
import threading
import time
from typing import Annotated

import msgspec
from msgspec import Meta

from common import keys, logs
from common.bus import Bus
from common.config import ConfigError
from common.runner import common_args
from common.scenario import load_scenario
from common.schemas import EmergencyBrake, Trajectory
from services.vehicle_sim.core import SimParams, VehicleSim
from services.vehicle_sim.node import step_nodes
from services.vehicle_sim.node import SimNode

NAME = "vehicle_sim"


class _Vehicle:
    """One vehicle's node, its lock (the trajectory callback runs on a Zenoh thread) and its publishers."""

    def __init__(self, bus: Bus, node: SimNode) -> None:
        self.vehicle = vehicle = node.vehicle
        self.node = node
        self.lock = threading.Lock()
        self.log = logs.get(NAME, vehicle)
        self.state_pub = bus.publisher(keys.STATE.for_vehicle(vehicle))
        self.truth_pub = bus.publisher(keys.GROUND_TRUTH.for_vehicle(vehicle))
        self.obstacles_pub = bus.publisher(keys.OBSTACLES.for_vehicle(vehicle))
        self.watchdog = node.sim.watchdog
        self.collision = False


class VehicleSimService:
    def __init__(self, bus: Bus, sims: dict[str, VehicleSim], rate_hz: float, fleet: bool = False) -> None:
        self.bus = bus
        self.fleet = fleet  # the vehicles share one world and see each other
        self.period_s = 1.0 / rate_hz
        self.vehicles = [_Vehicle(bus, SimNode(v, sim, rate_hz)) for v, sim in sims.items()]
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, name="vehicle_sim_loop", daemon=True)
        self._t0 = 0.0

    def start(self) -> None:
        self._t0 = time.monotonic()
        for veh in self.vehicles:
            self.bus.subscribe(
                keys.TRAJECTORY.for_vehicle(veh.vehicle), Trajectory, lambda msg, veh=veh: self._on_trajectory(veh, msg)
            )
            self.bus.subscribe(
                keys.EBRAKE.for_vehicle(veh.vehicle), EmergencyBrake, lambda msg, veh=veh: self._on_ebrake(veh, msg)
            )
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)

    def _sim_now(self) -> float:
        return time.monotonic() - self._t0

    def _on_ebrake(self, veh: _Vehicle, msg: EmergencyBrake) -> None:
        with veh.lock:
            rising = veh.node.on_ebrake(msg)
        if rising:
            veh.log.warning("ebrake_braking", seq=msg.header.seq, reason=msg.reason)

    def _on_trajectory(self, veh: _Vehicle, msg: Trajectory) -> None:
        with veh.lock:
            reason = veh.node.on_trajectory(msg, self._sim_now())
        if reason:
            veh.log.warning("trajectory_rejected", reason=reason, seq=msg.header.seq)

    def _loop(self) -> None:
        tick = 0
        while not self._stop.is_set():
            tick += 1
            deadline = self._t0 + tick * self.period_s
            delay = deadline - time.monotonic()
            if delay > 0.0 and self._stop.wait(delay):
                break
            if self.fleet:
                with contextlib.ExitStack() as held:  # one vehicle's lock at a time elsewhere: no deadlock
                    for veh in self.vehicles:
                        held.enter_context(veh.lock)
                    outs = step_nodes([veh.node for veh in self.vehicles], tick, self.period_s)
                for veh, out in zip(self.vehicles, outs):
                    self._publish(veh, out)
                continue
            for veh in self.vehicles:
                with veh.lock:
                    out = veh.node.step(tick, self.period_s)
                self._publish(veh, out)

    def _publish(self, veh: _Vehicle, out) -> None:
        veh.state_pub.put(out.state)
        veh.truth_pub.put(out.truth)
        if out.obstacles is not None:
            veh.obstacles_pub.put(out.obstacles)
        self._log_changes(veh, out.true)

    @staticmethod
    def _log_changes(veh: _Vehicle, truth) -> None:
        if truth.watchdog != veh.watchdog:
            veh.watchdog = truth.watchdog
            event = "watchdog_braking" if truth.watchdog else "watchdog_cleared"
            veh.log.info(event, sim_time_s=round(truth.sim_time_s, 3))
        if truth.collision != veh.collision:
            veh.collision = truth.collision
            if truth.collision:
                veh.log.warning("collision", sim_time_s=round(truth.sim_time_s, 3), x=truth.x, y=truth.y)
            else:
                veh.log.info("collision_cleared", sim_time_s=round(truth.sim_time_s, 3))


class VehicleSimParams(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """The vehicle simulator service's `--params FILE.toml` (docs/configuration.md)."""

    rate_hz: Annotated[float, Meta(ge=1.0, le=500.0)] = 50.0  # plant step and state / ground-truth rate
    controller: SimParams = SimParams()  # watchdog and steering preview


def parser() -> argparse.ArgumentParser:
    p = common_args(NAME)
    p.add_argument("--seed", type=int, default=0, help="noise and actor-jitter seed; vehicle i uses seed + i")
    return p


def build(bus: Bus, args: argparse.Namespace, params: VehicleSimParams) -> VehicleSimService:
    if args.scenario is None:
        raise ConfigError("--scenario is required (a name in scenarios/ or a path to a .toml)")
    scenario = load_scenario(args.scenario)
    views = {v: scenario.for_vehicle(v) for v in args.vehicle}  # a fleet scenario: each vehicle's own
    sims = {v: VehicleSim(view, view.vehicle_profile(), seed=args.seed + i, params=params.controller)
            for i, (v, view) in enumerate(views.items())}
    logs.get(NAME).info(
        "scenario_loaded", scenario=scenario.name, vehicle_profiles=sorted({s.profile.name for s in sims.values()}),
        fleet=bool(scenario.fleet), seed=args.seed, rate_hz=params.rate_hz,
    )
    return VehicleSimService(bus, sims, params.rate_hz, fleet=bool(scenario.fleet))
