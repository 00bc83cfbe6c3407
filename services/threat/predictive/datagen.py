"""Seeded training recordings for the motion model: the simulator's perception of scripted actors.

Each episode is a scenario with a parked vehicle at the origin (it never moves:
no trajectory, so the simulator's watchdog holds it) and a few actors around
it, run through `VehicleSim` at the perception rate; every perception output
(`PerceivedObstacles`, the simulator's noise and range) is written to an MCAP
recording under its own vehicle id (`gen000`, `gen001`, ...), the keys and
schemas a recorder of a live run writes, so `steerstack train threat` reads
both the same way.

The actors' motions are richer than a polyline at one speed: each follows a
plan of segments (target speed, acceleration limit, turn rate) drawn from the
seed (README.md, "Training data"): walking across, slowing to a stop at a
kerb, pausing, then crossing or turning away or staying; speed changes;
turns; starting from standstill; vehicles stopping at a line and turning.
The plan is integrated on a 0.02 s grid and handed to the simulator as an
actor track (the interface of services/vehicle_sim/actors.py's ActorTrack:
`actor`, `release_s`, `pose`, `hold`, `maybe_trigger`).

    python -m services.threat.predictive.datagen --out models/threat-motion-data.mcap
"""

from __future__ import annotations

import argparse
import math
import sys
from pathlib import Path
from typing import NamedTuple

import msgspec
import numpy as np

from common import keys
from common.scenario import Actor, Noise, Perception, Start, World, load_scenario
from common.schemas import Header, PerceivedObstacles, encode
from services.recorder.core import Recorder, RecordingInfo
from services.vehicle_sim.actors import ActorPose
from services.vehicle_sim.core import VehicleSim

DEFAULT_EPISODES = 48
DEFAULT_SEED = 12
EPISODE_S = 20.0
RATE_HZ = 10.0
INTEGRATION_S = 0.02
RANGE_M = 30.0


class Segment(NamedTuple):
    duration_s: float
    speed_mps: float  # target
    accel_mps2: float  # |dv/dt| limit towards the target
    turn_rate: float  # rad/s


class PlannedActor:
    """An actor following a precomputed motion (ActorTrack's interface, as VehicleSim calls it)."""

    def __init__(self, actor: Actor, t: np.ndarray, xy: np.ndarray, vxy: np.ndarray) -> None:
        self.actor = actor
        self.release_s = 0.0
        self.held_s = 0.0
        self._t, self._xy, self._vxy = t, xy, vxy

    def pose(self, now_s: float) -> ActorPose:
        i = int(min(max(round(now_s / INTEGRATION_S), 0), len(self._t) - 1))
        return ActorPose(x=float(self._xy[i, 0]), y=float(self._xy[i, 1]), vx=float(self._vxy[i, 0]),
                         vy=float(self._vxy[i, 1]))

    def hold(self, dt: float) -> None:
        """Planned actors do not yield: the vehicle is parked, and an actor near it is data all the same."""

    def maybe_trigger(self, now_s: float, gap_to_vehicle_m: float) -> None:
        """Released from the start."""


def integrate(plan: list[Segment], x: float, y: float, heading: float, speed: float,
              duration_s: float) -> tuple[np.ndarray, np.ndarray, np.ndarray]:
    n = int(round(duration_s / INTEGRATION_S)) + 1
    t = np.arange(n) * INTEGRATION_S
    xy, vxy = np.empty((n, 2)), np.empty((n, 2))
    seg, seg_end = 0, plan[0].duration_s
    for i in range(n):
        while t[i] >= seg_end and seg < len(plan) - 1:
            seg += 1
            seg_end += plan[seg].duration_s
        target, accel, rate = plan[seg].speed_mps, plan[seg].accel_mps2, plan[seg].turn_rate
        xy[i] = (x, y)
        vxy[i] = (speed * math.cos(heading), speed * math.sin(heading))
        dv = max(min(target - speed, accel * INTEGRATION_S), -accel * INTEGRATION_S)
        speed_next = speed + dv
        x += 0.5 * (speed + speed_next) * math.cos(heading) * INTEGRATION_S
        y += 0.5 * (speed + speed_next) * math.sin(heading) * INTEGRATION_S
        speed = speed_next
        if speed > 0.05:
            heading += rate * INTEGRATION_S
    return t, xy, vxy


def pedestrian_plan(rng: np.random.Generator) -> tuple[list[Segment], float]:
    """(segments, initial speed) of one pedestrian."""
    v0 = float(rng.uniform(0.8, 1.8))
    kind = rng.choice(["cross", "kerb", "turn", "start"], p=[0.25, 0.35, 0.25, 0.15])
    if kind == "cross":
        v1 = float(rng.uniform(0.5, 2.0)) if rng.random() < 0.6 else v0  # a speed change, or none
        return [Segment(float(rng.uniform(2.0, 8.0)), v0, 1.0, 0.0),
                Segment(EPISODE_S, v1, float(rng.uniform(0.4, 1.5)), 0.0)], v0
    if kind == "kerb":
        decel = float(rng.uniform(0.6, 2.0))
        plan = [Segment(float(rng.uniform(1.0, 6.0)), v0, 1.0, 0.0),
                Segment(v0 / decel + float(rng.uniform(0.5, 4.0)), 0.0, decel, 0.0)]
        then = rng.choice(["cross", "turn", "stay"], p=[0.45, 0.25, 0.30])
        v1, a1 = float(rng.uniform(0.8, 1.8)), float(rng.uniform(0.5, 1.5))
        if then == "cross":
            plan.append(Segment(EPISODE_S, v1, a1, 0.0))
        elif then == "turn":
            turn = float(rng.choice([-1.0, 1.0])) * math.pi / 2
            plan += [Segment(1.0, v1, a1, turn), Segment(EPISODE_S, v1, a1, 0.0)]
        else:
            plan.append(Segment(EPISODE_S, 0.0, 1.0, 0.0))
        return plan, v0
    if kind == "turn":
        plan = []
        for _ in range(int(rng.integers(1, 3))):
            angle = float(rng.choice([-1.0, 1.0]) * rng.uniform(math.pi / 6, 2 * math.pi / 3))
            dur = float(rng.uniform(0.6, 2.0))
            plan += [Segment(float(rng.uniform(1.0, 5.0)), v0, 1.0, 0.0), Segment(dur, v0, 1.0, angle / dur)]
        return plan + [Segment(EPISODE_S, v0, 1.0, 0.0)], v0
    return [Segment(float(rng.uniform(0.5, 4.0)), 0.0, 1.0, 0.0),
            Segment(EPISODE_S, v0, float(rng.uniform(0.5, 1.5)), 0.0)], 0.0


def vehicle_plan(rng: np.random.Generator) -> tuple[list[Segment], float]:
    v0 = float(rng.uniform(2.0, 7.0))
    kind = rng.choice(["straight", "stop_line", "turn"], p=[0.3, 0.4, 0.3])
    lead = Segment(float(rng.uniform(1.0, 5.0)), v0, 1.5, 0.0)
    if kind == "straight":
        v1 = float(rng.uniform(1.5, 7.0))
        return [lead, Segment(EPISODE_S, v1, float(rng.uniform(0.8, 2.0)), 0.0)], v0
    if kind == "stop_line":
        decel = float(rng.uniform(1.0, 3.5))
        plan = [lead, Segment(v0 / decel + float(rng.uniform(0.5, 3.0)), 0.0, decel, 0.0)]
        go = rng.random() < 0.6
        return plan + [Segment(EPISODE_S, float(rng.uniform(2.0, 6.0)) if go else 0.0, 1.5, 0.0)], v0
    angle = float(rng.choice([-1.0, 1.0]) * rng.uniform(math.pi / 6, math.pi / 2))
    dur = float(rng.uniform(1.5, 3.0))
    return [lead, Segment(dur, min(v0, 4.0), 2.0, angle / dur), Segment(EPISODE_S, v0, 1.5, 0.0)], v0


def episode_actors(rng: np.random.Generator, pedestrians: int = 3, vehicles: int = 1) -> list[PlannedActor]:
    out = []
    for i in range(pedestrians + vehicles):
        is_vehicle = i >= pedestrians
        plan, v0 = vehicle_plan(rng) if is_vehicle else pedestrian_plan(rng)
        # Start 6-22 m out, heading roughly across the vehicle's surroundings (within 60 deg of the centre).
        r, bearing = float(rng.uniform(6.0, 22.0)), float(rng.uniform(-math.pi, math.pi))
        x0, y0 = r * math.cos(bearing), r * math.sin(bearing)
        heading = bearing + math.pi + float(rng.uniform(-math.pi / 3, math.pi / 3))
        t, xy, vxy = integrate(plan, x0, y0, heading, v0, EPISODE_S)
        kind = "vehicle" if is_vehicle else "pedestrian"
        actor = Actor(id=f"{kind[:3]}{i}", kind=kind, radius_m=1.2 if is_vehicle else 0.3,
                      path=[[x0, y0]], speed_mps=0.0)
        out.append(PlannedActor(actor, t, xy, vxy))
    return out


def generate(out: Path, episodes: int = DEFAULT_EPISODES, seed: int = DEFAULT_SEED) -> Path:
    """Write `episodes` seeded episodes to the MCAP file `out`."""
    base = load_scenario("construction_pedestrian")
    scenario = msgspec.structs.replace(
        base, name="threat_motion_datagen", world=World(bounds=(-60.0, -60.0, 60.0, 60.0)),
        start=Start(x=0.0, y=0.0, psi=0.0), actors=[],
        noise=Noise(profile="custom", sigma_xy_m=0.03, sigma_psi_rad=0.01, sigma_v_mps=0.01, bias_xy_m=0.05,
                    perception_sigma_m=0.05),
        perception=Perception(range_m=RANGE_M, rate_hz=RATE_HZ))
    rng = np.random.default_rng(seed)
    info = RecordingInfo(start_time_ns=0, software_version="datagen",
                         command_line=f"python -m services.threat.predictive.datagen --episodes {episodes} "
                                      f"--seed {seed}", scenario=scenario.name)
    rec = Recorder(Path(out), info)
    steps = int(round(EPISODE_S * RATE_HZ))
    try:
        for e in range(episodes):
            vehicle = f"gen{e:03d}"
            sim = VehicleSim(scenario, seed=int(rng.integers(2**31)))
            sim.tracks = episode_actors(rng)
            key = keys.key(vehicle, "perception", "obstacles")
            for i in range(1, steps + 1):
                now_s = i / RATE_HZ
                sim.step(1.0 / RATE_HZ, now_s)
                stamp = int(round(now_s * 1e9))
                msg = PerceivedObstacles(header=Header(vehicle=vehicle, seq=i, stamp_ns=stamp),
                                         obstacles=sim.perception(), sensor_range_m=RANGE_M)
                rec.write(key, encode(msg), stamp)
    finally:
        rec.finish()
    return Path(out)


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m services.threat.predictive.datagen", description=__doc__.split("\n")[0])
    p.add_argument("--out", type=Path, required=True, help="the MCAP file to write")
    p.add_argument("--episodes", type=int, default=DEFAULT_EPISODES)
    p.add_argument("--seed", type=int, default=DEFAULT_SEED)
    args = p.parse_args(argv)
    generate(args.out, args.episodes, args.seed)
    print(f"wrote {args.out} ({args.out.stat().st_size} bytes, {args.episodes} episodes, seed {args.seed})")
    return 0


if __name__ == "__main__":
    sys.exit(main())
