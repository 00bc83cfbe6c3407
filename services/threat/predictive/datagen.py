"""Seeded training recordings for the motion model: the simulator's perception of its scripted actors.

Each episode is a scenario with a parked vehicle at the origin (it never moves:
no trajectory, so the simulator's watchdog holds it) and a few actors around
it, run through `VehicleSim` at the perception rate; every perception output
(`PerceivedObstacles`, the simulator's noise and range) is written to an MCAP
recording under its own vehicle id (`gen000`, `gen001`, ...), the keys and
schemas a recorder of a live run writes, so `steerstack train threat` reads
both the same way.

The actors are the scenario's own `[[actors]]` (services/vehicle_sim/actors.py:
a speed per leg, smooth acceleration and deceleration, stops with a pause),
drawn from the seed (README.md, "Training data"): pedestrians walking across
with or without a speed change, slowing to a stop at a kerb then crossing,
turning along it or staying, turning (a corner rounded in short legs),
starting from standstill; vehicles changing speed, stopping at a line then
going on or not, turning.

    python -m services.threat.predictive.datagen --out models/threat-motion-data.mcap
"""

from __future__ import annotations

import argparse
import math
import os
import sys
from pathlib import Path

import msgspec
import numpy as np

from common import keys
from common.scenario import Actor, ActorStop, Noise, Perception, Start, World, load_scenario
from common.schemas import Header, PerceivedObstacles, encode
from services.recorder.core import Recorder, RecordingInfo
from services.vehicle_sim.core import VehicleSim

DEFAULT_EPISODES = 48
DEFAULT_SEED = 12
EPISODE_S = 20.0
RATE_HZ = 10.0
RANGE_M = 30.0
FAR_M = 40.0  # the last leg: longer than any actor walks or drives in an episode
ARC_LEGS = 4  # a turn is rounded over this many short legs


def polyline(x: float, y: float, heading: float, pieces: list[tuple[float, float]]) -> list[list[float]]:
    """Path points from (x, y) along `heading`: each piece is (length, turn after it) [m, rad]."""
    points = [[x, y]]
    for length, turn in pieces:
        x, y = x + length * math.cos(heading), y + length * math.sin(heading)
        points.append([x, y])
        heading += turn
    return points


def arc(radius_m: float, angle: float) -> list[tuple[float, float]]:
    """The pieces of a rounded turn: ARC_LEGS chords, the heading turned by angle / ARC_LEGS between them."""
    step = angle / ARC_LEGS
    chord = 2.0 * radius_m * math.sin(abs(step) / 2.0)
    return [(chord, step) for _ in range(ARC_LEGS)]


def pedestrian(rng: np.random.Generator, aid: str, x0: float, y0: float, heading: float) -> Actor:
    v0, v1 = float(rng.uniform(0.8, 1.8)), float(rng.uniform(0.5, 2.0))
    accel, decel = float(rng.uniform(0.5, 1.5)), float(rng.uniform(0.6, 2.0))
    kind = rng.choice(["cross", "kerb", "turn", "start"], p=[0.25, 0.35, 0.25, 0.15])
    stops, start_s = [], 0.0
    if kind == "cross":  # a speed change on the way, or none
        pieces = [(float(rng.uniform(3.0, 12.0)), 0.0), (FAR_M, 0.0)]
        speeds = [v0, v1 if rng.random() < 0.6 else v0]
    elif kind == "kerb":
        then = rng.choice(["cross", "turn", "stay"], p=[0.45, 0.25, 0.30])
        to_kerb = float(rng.uniform(2.0, 9.0))
        if then == "stay":  # the path ends at the kerb: a smooth stop there
            pieces, speeds = [(to_kerb, 0.0)], [v0]
        else:
            turn = 0.0 if then == "cross" else float(rng.choice([-1.0, 1.0])) * math.pi / 2
            pieces, speeds = [(to_kerb, turn), (FAR_M, 0.0)], [v0, v1]
            stops = [ActorStop(at=1, pause_s=float(rng.uniform(0.5, 4.0)))]
    elif kind == "turn":
        angle = float(rng.choice([-1.0, 1.0]) * rng.uniform(math.pi / 6, 2 * math.pi / 3))
        pieces = [(float(rng.uniform(2.0, 8.0)), 0.0), *arc(float(rng.uniform(1.0, 3.0)), angle), (FAR_M, 0.0)]
        speeds = [v0] * len(pieces)
    else:  # standing, then off
        start_s = float(rng.uniform(0.5, 4.0))
        pieces, speeds = [(FAR_M, 0.0)], [v0]
    return Actor(id=aid, kind="pedestrian", radius_m=0.3, path=polyline(x0, y0, heading, pieces), speed_mps=v0,
                 start_time_s=start_s, speeds_mps=speeds, accel_mps2=accel, decel_mps2=decel,
                 stops=stops)


def vehicle(rng: np.random.Generator, aid: str, x0: float, y0: float, heading: float) -> Actor:
    v0, v1 = float(rng.uniform(2.0, 7.0)), float(rng.uniform(1.5, 7.0))
    accel, decel = float(rng.uniform(0.8, 2.0)), float(rng.uniform(1.0, 3.5))
    kind = rng.choice(["straight", "stop_line", "turn"], p=[0.3, 0.4, 0.3])
    lead = float(rng.uniform(5.0, 20.0))
    stops = []
    if kind == "straight":
        pieces, speeds = [(lead, 0.0), (FAR_M, 0.0)], [v0, v1]
    elif kind == "stop_line":
        if rng.random() < 0.6:  # stops, waits, goes on
            pieces, speeds = [(lead, 0.0), (FAR_M, 0.0)], [v0, v1]
            stops = [ActorStop(at=1, pause_s=float(rng.uniform(0.5, 3.0)))]
        else:
            pieces, speeds = [(lead, 0.0)], [v0]
    else:
        angle = float(rng.choice([-1.0, 1.0]) * rng.uniform(math.pi / 6, math.pi / 2))
        turn = arc(float(rng.uniform(6.0, 12.0)), angle)
        pieces = [(lead, 0.0), *turn, (FAR_M, 0.0)]
        speeds = [v0] + [min(v0, 4.0)] * len(turn) + [v0]
    return Actor(id=aid, kind="vehicle", radius_m=1.2, path=polyline(x0, y0, heading, pieces), speed_mps=v0,
                 speeds_mps=speeds, accel_mps2=accel, decel_mps2=decel, stops=stops)


def episode_actors(rng: np.random.Generator, pedestrians: int = 3, vehicles: int = 1) -> list[Actor]:
    out = []
    for i in range(pedestrians + vehicles):
        # Start 6-22 m out, heading within 60 deg of the parked vehicle: most pass through its sensor range.
        r, bearing = float(rng.uniform(6.0, 22.0)), float(rng.uniform(-math.pi, math.pi))
        x0, y0 = r * math.cos(bearing), r * math.sin(bearing)
        heading = bearing + math.pi + float(rng.uniform(-math.pi / 3, math.pi / 3))
        make = vehicle if i >= pedestrians else pedestrian
        out.append(make(rng, f"{'veh' if i >= pedestrians else 'ped'}{i}", x0, y0, heading))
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
    out = Path(out)
    part = out.with_name(out.name + ".part")  # the recorder never overwrites: write aside, then replace
    part.unlink(missing_ok=True)
    rec = Recorder(part, info)
    steps = int(round(EPISODE_S * RATE_HZ))
    try:
        for e in range(episodes):
            vid = f"gen{e:03d}"
            actors = episode_actors(rng)
            sim = VehicleSim(msgspec.structs.replace(scenario, actors=actors), seed=int(rng.integers(2**31)))
            key = keys.key(vid, "perception", "obstacles")
            for i in range(1, steps + 1):
                now_s = i / RATE_HZ
                sim.step(1.0 / RATE_HZ, now_s)
                stamp = int(round(now_s * 1e9))
                msg = PerceivedObstacles(header=Header(vehicle=vid, seq=i, stamp_ns=stamp),
                                         obstacles=sim.perception(), sensor_range_m=RANGE_M)
                rec.write(key, encode(msg), stamp)
    finally:
        rec.finish()
    os.replace(part, out)
    return out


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
