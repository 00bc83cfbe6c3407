"""`steerstack bench planner`: the full seven-stage cycle on the paper's XII-A case.

Fixed, realistic input: 25 candidates, L = 10 m, v = 1.0 m/s, dt = 0.1 s
(so 100 steps), 0.2 m cells, a 1.2 m x 0.8 m footprint (7 x 5 = 35 cells), a
200 x 200 tile with shelving-like blocks and inflation gradients, some of them
inside the candidate fan. Prints p50/p99/max per stage and per cycle and the
process's peak memory; `--json` prints one JSON object.

The tile is rebuilt from scratch each cycle work-wise (its summed-area table
is recomputed inside the cycle, as it would be for a fresh 10 Hz tile).
"""

from __future__ import annotations

import argparse
import json
import resource
import sys
import time

import numpy as np

from common.vehicle import VehicleProfile
from services.local_planner.core import (
    Planner,
    PlannerInputs,
    PlannerState,
    ThreatIn,
    TileIn,
    VehicleStateIn,
    load_params,
    path_from_lists,
)

STAGES = ("track", "lookahead", "longitudinal", "reference", "rollout", "cost", "completion")

BENCH_VEHICLE = VehicleProfile(
    name="bench_paper_case",
    wheelbase_m=0.9,
    length_m=1.2,
    width_m=0.8,
    rear_overhang_m=0.15,
    track_m=0.7,
    max_steer_rad=0.6,
    max_steer_rate_radps=0.5,
    max_speed_mps=2.0,
    max_reverse_speed_mps=0.5,
    max_accel_mps2=0.5,
    comfort_decel_mps2=0.6,
    hard_decel_mps2=2.0,
)


def paper_case_tile(rows: int = 200, cols: int = 200, res: float = 0.2) -> np.ndarray:
    """Blocks of obstacles (1.0) with a 0.6 m linear inflation gradient; row 0 is north."""
    occ = np.zeros((rows, cols), bool)
    # (x0, y0, x1, y1) in tile metres relative to the centre
    blocks = [(4.0, 1.2, 6.0, 3.0), (7.0, -3.5, 9.0, -1.4), (-12.0, -12.0, -2.0, -10.0), (12.0, 5.0, 16.0, 14.0),
              (3.0, -12.0, 18.0, -10.5), (-18.0, 4.0, -14.0, 18.0)]
    xs = (np.arange(cols) + 0.5) * res - cols * res / 2
    ys = rows * res / 2 - (np.arange(rows) + 0.5) * res
    gx, gy = np.meshgrid(xs, ys)
    for x0, y0, x1, y1 in blocks:
        occ |= (gx >= x0) & (gx <= x1) & (gy >= y0) & (gy <= y1)
    # Distance to the nearest occupied cell centre (brute force is fine offline).
    pts = np.argwhere(occ)
    tile = np.zeros((rows, cols), np.float32)
    inflation = 0.6
    reach = int(np.ceil(inflation / res)) + 1
    dist = np.full((rows, cols), np.inf)
    for r, c in pts:
        r0, r1, c0, c1 = max(r - reach, 0), min(r + reach + 1, rows), max(c - reach, 0), min(c + reach + 1, cols)
        rr, cc = np.mgrid[r0:r1, c0:c1]
        d = np.hypot(rr - r, cc - c) * res
        dist[r0:r1, c0:c1] = np.minimum(dist[r0:r1, c0:c1], d)
    tile[:] = np.clip(1.0 - dist / inflation, 0.0, 1.0)
    tile[occ] = 1.0
    return tile


def paper_case(n_candidates: int = 25, sdf_shortcut: bool = True):
    params = load_params(
        BENCH_VEHICLE,
        "open_area_following",
        context_overrides=dict(lookahead_min_m=10.0, lookahead_max_m=10.0, t_predict_s=10.0, v_max_mps=1.0,
                               curvature_alpha=0.0),
        optimizer_overrides=dict(n_candidates=n_candidates, dt_s=0.1, max_steps=200, sdf_shortcut=sdf_shortcut),
    )
    n = 240  # a 60 m gently curving path at 0.25 m spacing
    s = np.arange(n) * 0.25
    x, y = s, 1.5 * np.sin(s / 12.0)
    psi = np.arctan2(np.gradient(y), np.gradient(x))
    kappa = np.gradient(psi) / 0.25
    path = path_from_lists("bench", 0, x, y, psi, np.full(n, 1.0), kappa, np.ones(n, int), np.zeros(n, int))
    state = VehicleStateIn(x=2.0, y=float(y[8]) + 0.3, psi=float(psi[8]), v=1.0, delta=0.02)
    tile = TileIn(paper_case_tile(), center_x=state.x, center_y=state.y, resolution_m=0.2)
    inputs = PlannerInputs(state=state, path=path, tile=tile, threat=ThreatIn(severity=0.0))
    return params, inputs


def percentiles(samples_ns: np.ndarray) -> dict:
    ms = samples_ns / 1e6
    return {"p50_ms": float(np.percentile(ms, 50)), "p99_ms": float(np.percentile(ms, 99)), "max_ms": float(ms.max())}


def run(n_candidates: int, cycles: int, sdf_shortcut: bool = True) -> dict:
    params, inputs = paper_case(n_candidates, sdf_shortcut)
    planner = Planner(params)
    _, state = planner.step(PlannerState(), inputs)  # steady state: pointer found, caches warm
    for _ in range(20):
        planner.step(state, inputs)
    stage = np.empty((cycles, 7), np.int64)
    total = np.empty(cycles, np.int64)
    for i in range(cycles):
        t0 = time.perf_counter_ns()
        out, _ = planner.step(state, inputs)
        total[i] = time.perf_counter_ns() - t0
        stage[i] = out.diagnostics.stage_ns
    d = out.diagnostics
    fp = planner.footprint(inputs.tile.resolution_m)
    result = {
        "candidates": n_candidates,
        "cycles": cycles,
        "sdf_shortcut": sdf_shortcut,
        "steps": d.n_steps,
        "footprint_cells": fp.n,
        "feasible": d.n_feasible,
        "chosen": d.chosen,
        **percentiles(total),
        "stages": {name: percentiles(stage[:, j]) for j, name in enumerate(STAGES)},
        "peak_rss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
    }
    return result


def print_table(r: dict) -> None:
    print(f"planner cycle, paper XII-A case: {r['candidates']} candidates x {r['steps']} steps x "
          f"{r['footprint_cells']} footprint cells, {r['cycles']} cycles, shortcut={'on' if r['sdf_shortcut'] else 'off'}")
    print(f"  feasible {r['feasible']}/{r['candidates']}, chosen {r['chosen']}")
    print(f"  {'stage':<14}{'p50 ms':>10}{'p99 ms':>10}{'max ms':>10}")
    for name, p in r["stages"].items():
        print(f"  {name:<14}{p['p50_ms']:>10.4f}{p['p99_ms']:>10.4f}{p['max_ms']:>10.4f}")
    print(f"  {'cycle':<14}{r['p50_ms']:>10.4f}{r['p99_ms']:>10.4f}{r['max_ms']:>10.4f}")
    print(f"  peak RSS {r['peak_rss_mib']:.1f} MiB")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="steerstack bench planner", description=__doc__.splitlines()[0])
    ap.add_argument("--candidates", type=int, default=25)
    ap.add_argument("--cycles", type=int, default=2000)
    ap.add_argument("--compare-sweep", action="store_true", help="also run with the sweep shortcut off, side by side")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    if not 1 <= args.candidates <= 4096:
        ap.error(f"--candidates {args.candidates} must be in [1, 4096]")
    results = [run(args.candidates, args.cycles, True)]
    if args.compare_sweep:
        results.append(run(args.candidates, args.cycles, False))
    if args.json:
        out = results[0] if len(results) == 1 else {**results[0], "full_sweep": results[1]}
        print(json.dumps(out))
    else:
        for r in results:
            print_table(r)
        if len(results) == 2:
            print(f"  full sweep / shortcut p50 ratio: {results[1]['p50_ms'] / results[0]['p50_ms']:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
