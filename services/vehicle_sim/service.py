"""Zenoh shell of the vehicle simulator: one `VehicleSim` core per vehicle, stepped at 50 Hz on wall time.

Subscribes `local_planner/trajectory`; publishes `localization/state` and
`vehicle_sim/ground_truth` every step and `perception/obstacles` at the
scenario's perception rate. Sim time is seconds since start() on
time.monotonic().
"""

from __future__ import annotations

import argparse
import threading
import time

from common import keys, logs
from common.bus import Bus
from common.clock import Stamper
from common.config import ConfigError
from common.runner import common_args
from common.scenario import load_scenario
from common.schemas import GroundTruth, PerceivedObstacles, Trajectory, VehicleState
from services.vehicle_sim.core import VehicleSim

NAME = "vehicle_sim"


class _Vehicle:
    """One vehicle's core, its lock (the trajectory callback runs on a Zenoh thread) and its publishers."""

    def __init__(self, bus: Bus, vehicle: str, sim: VehicleSim) -> None:
        self.vehicle = vehicle
        self.sim = sim
        self.lock = threading.Lock()
        self.log = logs.get(NAME, vehicle)
        self.state_pub = bus.publisher(keys.STATE.for_vehicle(vehicle))
        self.truth_pub = bus.publisher(keys.GROUND_TRUTH.for_vehicle(vehicle))
        self.obstacles_pub = bus.publisher(keys.OBSTACLES.for_vehicle(vehicle))
        self.state_stamp = Stamper(vehicle)
        self.truth_stamp = Stamper(vehicle)
        self.obstacles_stamp = Stamper(vehicle)
        self.watchdog = sim.watchdog
        self.collision = False


class VehicleSimService:
    def __init__(self, bus: Bus, sims: dict[str, VehicleSim], rate_hz: float) -> None:
        self.bus = bus
        self.period_s = 1.0 / rate_hz
        self.vehicles = [_Vehicle(bus, v, sim) for v, sim in sims.items()]
        perception_hz = next(iter(sims.values())).scenario.perception.rate_hz
        self.perception_every = max(1, round(rate_hz / perception_hz))
        self._stop = threading.Event()
        self._thread = threading.Thread(target=self._loop, name="vehicle_sim_loop", daemon=True)
        self._t0 = 0.0

    def start(self) -> None:
        self._t0 = time.monotonic()
        for veh in self.vehicles:
            self.bus.subscribe(
                keys.TRAJECTORY.for_vehicle(veh.vehicle), Trajectory, lambda msg, veh=veh: self._on_trajectory(veh, msg)
            )
        self._thread.start()

    def stop(self) -> None:
        self._stop.set()
        self._thread.join(timeout=2.0)

    def _sim_now(self) -> float:
        return time.monotonic() - self._t0

    def _on_trajectory(self, veh: _Vehicle, msg: Trajectory) -> None:
        if msg.header.vehicle != veh.vehicle:
            veh.log.warning("trajectory_rejected", reason=f"for vehicle {msg.header.vehicle!r}", seq=msg.header.seq)
            return
        with veh.lock:
            reason = veh.sim.apply_trajectory(msg, self._sim_now())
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
            for veh in self.vehicles:
                self._step(veh, tick)

    def _step(self, veh: _Vehicle, tick: int) -> None:
        with veh.lock:
            veh.sim.step(self.period_s, tick * self.period_s)
            pose = veh.sim.localization()
            truth = veh.sim.ground_truth()
            obstacles = veh.sim.perception() if tick % self.perception_every == 0 else None
        veh.state_pub.put(
            VehicleState(header=veh.state_stamp.header(), x=pose.x, y=pose.y, psi=pose.psi, v=pose.v, delta=pose.delta)
        )
        veh.truth_pub.put(
            GroundTruth(
                header=veh.truth_stamp.header(),
                x=truth.x,
                y=truth.y,
                psi=truth.psi,
                v=truth.v,
                delta=truth.delta,
                collision=truth.collision,
                min_clearance_m=truth.min_clearance_m,
                distance_travelled_m=truth.distance_travelled_m,
                sim_time_s=truth.sim_time_s,
            )
        )
        if obstacles is not None:
            veh.obstacles_pub.put(
                PerceivedObstacles(
                    header=veh.obstacles_stamp.header(),
                    obstacles=obstacles,
                    sensor_range_m=veh.sim.scenario.perception.range_m,
                )
            )
        self._log_changes(veh, truth)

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


def parser() -> argparse.ArgumentParser:
    p = common_args(NAME)
    p.add_argument("--seed", type=int, default=0, help="noise and actor-jitter seed; vehicle i uses seed + i")
    p.add_argument("--rate-hz", type=float, default=50.0, help="plant and localization rate (Hz)")
    return p


def build(bus: Bus, args: argparse.Namespace) -> VehicleSimService:
    if args.scenario is None:
        raise ConfigError("--scenario is required (a name in scenarios/ or a path to a .toml)")
    if not 1.0 <= args.rate_hz <= 500.0:
        raise ConfigError(f"--rate-hz={args.rate_hz} must be in [1, 500]")
    scenario = load_scenario(args.scenario)
    profile = scenario.vehicle_profile()
    sims = {v: VehicleSim(scenario, profile, seed=args.seed + i) for i, v in enumerate(args.vehicle)}
    logs.get(NAME).info(
        "scenario_loaded", scenario=scenario.name, vehicle_profile=profile.name, seed=args.seed, rate_hz=args.rate_hz
    )
    return VehicleSimService(bus, sims, args.rate_hz)
