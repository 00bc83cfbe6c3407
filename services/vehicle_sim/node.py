"""The vehicle simulator node: one step of the plant in, the messages it publishes out, written once.

The Zenoh shell (service.py) steps it at 50 Hz on wall time; the closed-loop
evaluator steps it in lockstep on simulated time (docs/design.md, "One node
per service"). Each step publishes a localization state and the ground
truth; every `perception_every`-th step also the perceived obstacles.

The vehicle listens to the e-brake flag itself, as a drive-by-wire input
would (docs/design.md, "Emergency brake"): on a rising edge it brakes at once,
without waiting for a trajectory, and while the flag stands it takes only
trajectories planned with that edge seen (`inputs.ebrake_seq` at least the
edge's seq), so a cycle already in flight when the flag rose cannot drive it.
"""

from __future__ import annotations

import math
from typing import Callable, NamedTuple, Sequence

from common.clock import Stamper, now_ns
from common.schemas import EmergencyBrake, GroundTruth, PerceivedObstacles, Trajectory, VehicleState
from services.vehicle_sim.core import TrajectoryLike, Truth, VehicleSim
from services.vehicle_sim.fleet import OtherVehicle, footprint_disks


class SimStep(NamedTuple):
    state: VehicleState
    truth: GroundTruth
    obstacles: PerceivedObstacles | None  # only on perception steps
    true: Truth  # the core's ground truth (watchdog and collision flags for the log)


def perception_every(sim_rate_hz: float, perception_hz: float) -> int:
    """Every how many plant steps a perception message goes out."""
    return max(1, round(sim_rate_hz / perception_hz))


class SimNode:
    """One vehicle's simulator and its publishers' headers."""

    def __init__(self, vehicle: str, sim: VehicleSim, rate_hz: float, clock: Callable[[], int] = now_ns) -> None:
        self.vehicle = vehicle
        self.sim = sim
        self.perception_every = perception_every(rate_hz, sim.scenario.perception.rate_hz)
        self.stamp_state = Stamper(vehicle, clock)
        self.stamp_truth = Stamper(vehicle, clock)
        self.stamp_obstacles = Stamper(vehicle, clock)
        self.ebrake_active = False
        self.ebrake_edge_seq = -1  # header.seq of the newest rising edge

    def localization(self) -> VehicleState:
        p = self.sim.localization()
        return VehicleState(header=self.stamp_state.header(), x=p.x, y=p.y, psi=p.psi, v=p.v, delta=p.delta)

    def step(self, tick: int, dt_s: float) -> SimStep:
        """Advance to tick * dt_s (sim time) and say what the vehicle's sensors and the truth show."""
        self.sim.step(dt_s, tick * dt_s)
        return self.outputs(tick)

    def outputs(self, tick: int) -> SimStep:
        """What the sensors and the truth show after the step to `tick` (a fleet steps its plants together:
        services/vehicle_sim/fleet.py)."""
        sim = self.sim
        state = self.localization()
        t = sim.ground_truth()
        truth = GroundTruth(header=self.stamp_truth.header(), x=t.x, y=t.y, psi=t.psi, v=t.v, delta=t.delta,
                            collision=t.collision, min_clearance_m=t.min_clearance_m,
                            distance_travelled_m=t.distance_travelled_m, sim_time_s=t.sim_time_s)
        obstacles = None
        if tick % self.perception_every == 0:
            obstacles = PerceivedObstacles(header=self.stamp_obstacles.header(), obstacles=sim.perception(),
                                           sensor_range_m=sim.scenario.perception.range_m)
        return SimStep(state, truth, obstacles, t)

    def on_ebrake(self, msg: EmergencyBrake) -> bool:
        """Latch the flag; True on a rising edge, when the vehicle has begun to brake."""
        rising = msg.active and not self.ebrake_active
        self.ebrake_active = msg.active
        if rising:
            self.ebrake_edge_seq = msg.header.seq
            self.sim.brake()
        return rising

    def on_trajectory(self, msg: Trajectory | TrajectoryLike, now_s: float) -> str:
        """Take a trajectory as the command; '' or why it was rejected (its vehicle and shape are checked where
        it is decoded, docs/wire-rules.md). A command that names no inputs (an evaluator baseline's) has seen no
        e-brake message."""
        inputs = getattr(msg, "inputs", None)
        seen = inputs.ebrake_seq if inputs is not None else -1
        if self.ebrake_active and seen < self.ebrake_edge_seq:
            return (f"planned before the e-brake edge (EmergencyBrake seq {self.ebrake_edge_seq}, the trajectory "
                    f"saw {seen}) while the flag stands")
        return self.sim.apply_trajectory(msg, now_s)


# --- a fleet on one clock ---------------------------------------------------------


def as_other(vehicle: str, sim: VehicleSim) -> OtherVehicle:
    s = sim.state
    return OtherVehicle(id=vehicle, footprint=sim.footprint(), disks=footprint_disks(sim.profile, s.x, s.y, s.psi),
                        vx=s.v * math.cos(s.psi), vy=s.v * math.sin(s.psi))


def see_each_other(sims: Sequence[tuple[str, VehicleSim]], now_s: float) -> None:
    """Give every simulator the others as they truly are at now_s (every plant already advanced to it)."""
    everyone = [as_other(v, sim) for v, sim in sims]
    for i, (_, sim) in enumerate(sims):
        sim.see_fleet(everyone[:i] + everyone[i + 1:], now_s)


def step_nodes(nodes: Sequence[SimNode], tick: int, dt_s: float, ids: Sequence[str] | None = None) -> list[SimStep]:
    """One step of a fleet's simulator nodes on one clock: every plant, then the truth, then each one's messages.
    `ids`: the vehicles' fleet ids (default: each node's vehicle), which name their disks in the others' perception."""
    now_s = tick * dt_s
    for node in nodes:
        node.sim.advance(dt_s, now_s)
    see_each_other([(v, node.sim) for v, node in zip(ids or [n.vehicle for n in nodes], nodes)], now_s)
    return [node.outputs(tick) for node in nodes]
