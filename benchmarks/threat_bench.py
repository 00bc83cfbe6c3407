"""`steerstack bench threat`: the threat core's work per cycle on a 200 x 200 tile, against the planner's.

The threat service's 10 Hz cycle is `ThreatCore.tile` (static crop, perceived
obstacles stamped as inflated disks) then `ThreatCore.assess` (forward
corridor, time to contact, emergency latch). The bench runs both on a
scenario's static world (default `warehouse_aisle`, whose tile is 200 x 200
cells) from its start pose at 1 m/s, with `--obstacles N` perceived obstacles
spread over the tile (`perceived_obstacles`): a third on the centre line ahead
(in the corridor), the others to either side; every other one walks across
the route, the rest stand. Prints p50/p99/max of each and of the pair.

In the same run it times the local planner's cycle on the paper's XII-A case
(`benchmarks/planner_bench.py`, `paper_case`) and prints the ratio threat
cycle p99 / planner cycle p50: the threat tile must come well within a
planner cycle. On a shared machine the scheduler's time slices make the
tail: the cycles this thread was preempted in (involuntary context switches)
are counted, and the cycle's figures are printed without them as well.
`--json` prints one JSON object.
"""

from __future__ import annotations

import argparse
import json
import math
import resource
import sys
import time

import numpy as np

from benchmarks.planner_bench import paper_case
from common.config import ConfigError
from common.scenario import load_scenario
from common.schemas import Header, Obstacle, VehicleState
from services.local_planner.core import Planner, PlannerState
from services.threat.core import ThreatCore, ThreatState

WARMUP_CYCLES = 20
CYCLE_NS = 100_000_000  # the service's 10 Hz stamps: the latch's hold time runs as in service
GOLDEN = (math.sqrt(5.0) - 1.0) / 2.0  # spreads the obstacles without clustering (Weyl sequence)


def perceived_obstacles(x: float, y: float, psi: float, n: int, half_extent_m: float) -> list[Obstacle]:
    """`n` obstacles (0.3 m disks) ahead of the pose, all on a tile reaching `half_extent_m` from it.

    Obstacle i is 1.5 m .. (half_extent_m - 0.5) m ahead (the first 3 m when the tile reaches 5 m); i % 3 == 0
    on the centre line (in the corridor), the others 1.5 m or more to the left (i % 3 == 1) or the right.
    Even i walk across the route at 0.5 m/s, odd i stand (kind "static").
    """
    far = max(half_extent_m - 0.5, 1.5)
    beside = max(half_extent_m - 2.0, 0.0)
    cos, sin = math.cos(psi), math.sin(psi)
    out = []
    for i in range(n):
        ahead = 1.5 + ((0.5 + i * GOLDEN) % 1.0) * (far - 1.5)
        side = 0.0 if i % 3 == 0 else (1.0 if i % 3 == 1 else -1.0) * (1.5 + ((i * GOLDEN * GOLDEN) % 1.0) * beside)
        walking = i % 2 == 0
        out.append(Obstacle(
            id=f"ob{i}", kind="pedestrian" if walking else "static", radius_m=0.3,
            x=x + ahead * cos - side * sin, y=y + ahead * sin + side * cos,
            vx=-0.5 * sin if walking else 0.0, vy=0.5 * cos if walking else 0.0,
        ))
    return out


def preemptions() -> int:
    """Involuntary context switches of this thread so far (Linux; 0 where the count is not kept)."""
    if not hasattr(resource, "RUSAGE_THREAD"):
        return 0
    return resource.getrusage(resource.RUSAGE_THREAD).ru_nivcsw


def percentiles(samples_ns: np.ndarray) -> dict:
    ms = samples_ns / 1e6
    return {"p50_ms": float(np.percentile(ms, 50)), "p99_ms": float(np.percentile(ms, 99)), "max_ms": float(ms.max())}


def time_threat(scenario_name: str, n_obstacles: int, cycles: int) -> dict:
    scenario = load_scenario(scenario_name)
    core = ThreatCore.from_scenario(scenario)
    spec = core.spec
    start = scenario.start
    state = VehicleState(header=Header(vehicle="bench", seq=0, stamp_ns=0),
                         x=start.x, y=start.y, psi=start.psi, v=1.0, delta=0.0)
    half_extent = min(spec.rows, spec.cols) * spec.resolution_m / 2
    obstacles = perceived_obstacles(start.x, start.y, start.psi, n_obstacles, half_extent)
    tstate = ThreatState()
    for i in range(WARMUP_CYCLES):
        core.tile(state, obstacles)
        _, tstate = core.assess(tstate, state, obstacles, i * CYCLE_NS)
    tile_ns = np.empty(cycles, np.int64)
    assess_ns = np.empty(cycles, np.int64)
    preempted = np.zeros(cycles, bool)
    for i in range(cycles):
        switches = preemptions()
        t0 = time.perf_counter_ns()
        tile = core.tile(state, obstacles)
        t1 = time.perf_counter_ns()
        result, tstate = core.assess(tstate, state, obstacles, (WARMUP_CYCLES + i) * CYCLE_NS)
        t2 = time.perf_counter_ns()
        tile_ns[i], assess_ns[i] = t1 - t0, t2 - t1
        preempted[i] = preemptions() != switches
    cycle_ns = tile_ns + assess_ns
    return {
        "scenario": scenario.name,
        "tile_cells": list(tile.shape),
        "resolution_m": spec.resolution_m,
        "inflation_m": spec.inflation_m,
        "obstacles": n_obstacles,
        "moving": sum(1 for ob in obstacles if ob.vx or ob.vy),
        "cycles": cycles,
        # What the assessment found, so a figure is read against the work it did.
        "severity": result.severity,
        "danger": result.danger,
        "emergency": result.emergency,
        "tile": percentiles(tile_ns),
        "assess": percentiles(assess_ns),
        "cycle": percentiles(cycle_ns),
        # On a shared machine the scheduler's time slice (ms) dominates the tail: the cycles the kernel
        # preempted, and the cycle's figures without them.
        "preempted_cycles": int(preempted.sum()),
        "cycle_unpreempted": percentiles(cycle_ns[~preempted]) if not preempted.all() else None,
    }


def time_planner(cycles: int) -> dict:
    """The local planner's full cycle on the paper's case, timed as `steerstack bench planner` does."""
    case = paper_case()
    inputs = case.inputs
    planner = Planner(case.params)
    _, state = planner.step(PlannerState(), inputs)  # steady state: pointer found, caches warm
    for _ in range(WARMUP_CYCLES):
        planner.step(state, inputs)
    total = np.empty(cycles, np.int64)
    for i in range(cycles):
        t0 = time.perf_counter_ns()
        planner.step(state, inputs)
        total[i] = time.perf_counter_ns() - t0
    return {"case": "paper XII-A", "cycles": cycles, **percentiles(total)}


def run(scenario_name: str, n_obstacles: int, cycles: int, planner_cycles: int) -> dict:
    result = time_threat(scenario_name, n_obstacles, cycles)
    result["planner"] = time_planner(planner_cycles)
    result["threat_p99_over_planner_p50"] = result["cycle"]["p99_ms"] / result["planner"]["p50_ms"]
    return result


def print_table(r: dict) -> None:
    rows, cols = r["tile_cells"]
    print(f"threat cycle, {r['scenario']}: {rows} x {cols} tile at {r['resolution_m']:g} m "
          f"(inflation {r['inflation_m']:g} m), {r['obstacles']} perceived obstacles ({r['moving']} moving), "
          f"{r['cycles']} cycles")
    print(f"  assessment: severity {r['severity']:.2f}, danger {r['danger']}, emergency {r['emergency']}")
    print(f"  {'part':<14}{'p50 ms':>10}{'p99 ms':>10}{'max ms':>10}")
    p = r["planner"]
    for name, q in (("tile", r["tile"]), ("assess", r["assess"]), ("cycle", r["cycle"]), ("planner", p)):
        print(f"  {name:<14}{q['p50_ms']:>10.4f}{q['p99_ms']:>10.4f}{q['max_ms']:>10.4f}")
    print(f"  planner: the local planner's cycle on the {p['case']} case, {p['cycles']} cycles")
    print(f"  threat cycle p99 / planner cycle p50: {r['threat_p99_over_planner_p50']:.3f}")
    u = r["cycle_unpreempted"]
    if r["preempted_cycles"] and u is not None:
        print(f"  {r['preempted_cycles']} threat cycles preempted (a shared machine); without them the cycle's "
              f"p50/p99/max {u['p50_ms']:.4f}/{u['p99_ms']:.4f}/{u['max_ms']:.4f} ms, "
              f"p99 / planner p50 {u['p99_ms'] / p['p50_ms']:.3f}")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="steerstack bench threat", description=__doc__.splitlines()[0])
    ap.add_argument("--scenario", default="warehouse_aisle", help="scenario name or path (its world and tile)")
    ap.add_argument("--obstacles", type=int, default=5, help="perceived obstacles on the tile, 0..100")
    ap.add_argument("--cycles", type=int, default=2000)
    ap.add_argument("--planner-cycles", type=int, default=500, help="planner cycles timed for the ratio")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    if not 1 <= args.cycles <= 1_000_000:
        ap.error(f"--cycles {args.cycles} must be in [1, 1000000]")
    if not 1 <= args.planner_cycles <= 100_000:
        ap.error(f"--planner-cycles {args.planner_cycles} must be in [1, 100000]")
    if not 0 <= args.obstacles <= 100:
        ap.error(f"--obstacles {args.obstacles} must be in [0, 100]")
    try:
        result = run(args.scenario, args.obstacles, args.cycles, args.planner_cycles)
    except ConfigError as exc:
        print(f"bench threat: {exc}", file=sys.stderr)
        return 2
    if args.json:
        print(json.dumps(result))
    else:
        print_table(result)
    return 0


if __name__ == "__main__":
    sys.exit(main())
