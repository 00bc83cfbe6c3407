"""`steerstack bench planner`: the full seven-stage cycle on fixed cases, and a compiled reference.

Cases (`--case`, repeatable; default `paper`):

- `paper`: the paper's XII-A case. 25 candidates, L = 10 m, v = 1.0 m/s,
  dt = 0.1 s (100 steps), 0.2 m cells, a 1.2 m x 0.8 m body, a 200 x 200
  tile with shelving-like blocks and inflation gradients, some of them inside
  the candidate fan.
- `parking`: the parking robot (common/vehicles/parking_robot.toml, 4.0 m x
  1.7 m) down a lane between parked cars on a 200 x 200 tile of 0.1 m cells:
  0.4 m of clearance a side and a 0.5 m inflation ramp, so every pose reads
  ramp cells, the sweep's free-window shortcut never applies and the full
  sweep runs at every point.
- `dense`: the warehouse AMR (0.8 m x 0.6 m) down a lane of a field of 0.2 m
  posts on a 0.8 m lattice (0.6 m clear between neighbours, the AMR's
  width), 200 x 200 cells of 0.05 m, a 0.3 m inflation ramp.

`--frames N` gives each case a time-indexed tile of N frames 0.25 s apart, 0.1 s old at the cycle
(docs/wire-rules.md, "Time-indexed tiles"): frame k is the case's tile with every cell moved 2k cells east
(the obstacles drifting at 1.6-0.4 m/s, by resolution), so each frame has its own index and each rollout step
reads its own frame.

Prints p50/p99/max per stage and per cycle and the process's peak memory;
`--json` prints one JSON object per case (one line each). The tile is indexed
from scratch each cycle (its range-maximum tables and summed-area table are rebuilt
inside the cycle, as they would be for a fresh 10 Hz tile).

`--reference` also times, in the same run and interleaved cycle by cycle, a
plain compiled reference of stages 5-6 alone (`reference_stages_5_6`):
single-thread numba, no fastmath, no shortcut, 25 candidates x 100 Ackermann
steps, each pose swept with a 35-sample footprint over a 200 x 200 float32
tile free enough for every candidate to run its full length (87,500
lookups). It is a measuring stick, not product code. The ratios printed are
cycle p50 / reference p50 and cycle p99 / reference p50; the targets they are
read against are in benchmarks/README.md. The cycles this thread was
preempted in are also left out in a second line (on a shared machine the
tail is the scheduler's), and a third line gives each cycle's and each
reference run's CPU time on this thread (`time.thread_time_ns`, read outside
the wall-clock window: what the code cost, whatever else ran on the core).
Figures depend on the machine and its load; the tests assert none of them.
"""

from __future__ import annotations

import argparse
import dataclasses
import json
import math
import resource
import sys
import time
from dataclasses import dataclass

import numba as nb
import numpy as np

from common.vehicle import VehicleProfile, load_vehicle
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
from services.local_planner.core.params import PlannerParams

STAGES = ("track", "lookahead", "longitudinal", "reference", "rollout", "cost", "completion")
CASES = ("paper", "parking", "dense")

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

# The paper case's rollout settings, shared by every case: L = 10 m at 1 m/s in 0.1 s steps (the tile may cap L).
ROLLOUT_CONTEXT = dict(lookahead_min_m=10.0, lookahead_max_m=10.0, t_predict_s=10.0, v_max_mps=1.0,
                       curvature_alpha=0.0)


@dataclass(frozen=True)
class Case:
    name: str
    params: PlannerParams
    inputs: PlannerInputs


def _params(vehicle, n_candidates: int, sdf_shortcut: bool):
    """Every case's parameters: the rollout context, 0.1 s steps, the candidate count and shortcut asked for."""
    return load_params(vehicle, "open_area_following", context_overrides=ROLLOUT_CONTEXT,
                       optimizer_overrides=dict(n_candidates=n_candidates, dt_s=0.1, max_steps=200,
                                                sdf_shortcut=sdf_shortcut))


def cell_centres(rows: int, cols: int, res: float) -> tuple[np.ndarray, np.ndarray]:
    """(x, y) of every cell centre in metres from the tile centre; row 0 is north."""
    xs = (np.arange(cols) + 0.5) * res - cols * res / 2
    ys = rows * res / 2 - (np.arange(rows) + 0.5) * res
    return np.meshgrid(xs, ys)


def inflated(occ: np.ndarray, res: float, inflation_m: float) -> np.ndarray:
    """1.0 on occupied cells, a linear ramp 1 - d / inflation_m round them (d to the nearest occupied centre)."""
    rows, cols = occ.shape
    reach = int(np.ceil(inflation_m / res)) + 1
    dist = np.full((rows, cols), np.inf)
    padded = np.pad(occ, reach)
    for dr in range(-reach, reach + 1):
        for dc in range(-reach, reach + 1):
            shifted = padded[reach + dr : reach + dr + rows, reach + dc : reach + dc + cols]
            dist = np.where(shifted, np.minimum(dist, math.hypot(dr, dc) * res), dist)
    tile = np.clip(1.0 - dist / inflation_m, 0.0, 1.0).astype(np.float32)
    tile[occ] = 1.0
    return tile


def paper_case_tile(rows: int = 200, cols: int = 200, res: float = 0.2) -> np.ndarray:
    """Blocks of obstacles (1.0) with a 0.6 m linear inflation gradient; row 0 is north."""
    gx, gy = cell_centres(rows, cols, res)
    occ = np.zeros((rows, cols), bool)
    # (x0, y0, x1, y1) in tile metres relative to the centre
    blocks = [(4.0, 1.2, 6.0, 3.0), (7.0, -3.5, 9.0, -1.4), (-12.0, -12.0, -2.0, -10.0), (12.0, 5.0, 16.0, 14.0),
              (3.0, -12.0, 18.0, -10.5), (-18.0, 4.0, -14.0, 18.0)]
    for x0, y0, x1, y1 in blocks:
        occ |= (gx >= x0) & (gx <= x1) & (gy >= y0) & (gy <= y1)
    return inflated(occ, res, 0.6)


def _inputs(path_x: np.ndarray, path_y: np.ndarray, ds: float, state: VehicleStateIn, tile: np.ndarray,
            res: float) -> PlannerInputs:
    """A forward path through the points (ds apart along x), the tile centred on the state."""
    n = path_x.size
    psi = np.arctan2(np.gradient(path_y), np.gradient(path_x))
    kappa = np.gradient(psi) / ds
    path = path_from_lists("bench", 0, path_x, path_y, psi, np.full(n, 1.0), kappa, np.ones(n, int), np.zeros(n, int))
    return PlannerInputs(state=state, path=path, tile=TileIn(tile, center_x=state.x, center_y=state.y,
                                                             resolution_m=res), threat=ThreatIn(severity=0.0))


def paper_case(n_candidates: int = 25, sdf_shortcut: bool = True) -> Case:
    params = _params(BENCH_VEHICLE, n_candidates, sdf_shortcut)
    s = np.arange(240) * 0.25  # a 60 m gently curving path at 0.25 m spacing
    x, y = s, 1.5 * np.sin(s / 12.0)
    psi = np.arctan2(np.gradient(y), np.gradient(x))
    state = VehicleStateIn(x=2.0, y=float(y[8]) + 0.3, psi=float(psi[8]), v=1.0, delta=0.02)
    return Case("paper", params, _inputs(x, y, 0.25, state, paper_case_tile(), 0.2))


def parking_case(n_candidates: int = 25, sdf_shortcut: bool = True) -> Case:
    vehicle = load_vehicle("parking_robot")
    params = _params(vehicle, n_candidates, sdf_shortcut)
    res, rows, cols = 0.1, 200, 200
    gx, gy = cell_centres(rows, cols, res)
    # Parked cars 4.5 m x 1.8 m with 0.6 m between them, both sides of a lane that leaves 0.4 m a side.
    inner = vehicle.width_m / 2.0 + 0.4
    occ = np.zeros((rows, cols), bool)
    for x0 in np.arange(-10.0, 10.0, 5.1):
        along = (gx >= x0) & (gx <= x0 + 4.5)
        occ |= along & (np.abs(gy) >= inner) & (np.abs(gy) <= inner + 1.8)
    s = np.arange(240) * 0.25 - 5.0
    state = VehicleStateIn(x=0.0, y=0.05, psi=0.01, v=1.0, delta=0.0)
    return Case("parking", params, _inputs(s, np.zeros_like(s), 0.25, state, inflated(occ, res, 0.5), res))


def dense_case(n_candidates: int = 25, sdf_shortcut: bool = True) -> Case:
    vehicle = load_vehicle("warehouse_amr")
    params = _params(vehicle, n_candidates, sdf_shortcut)
    res, rows, cols = 0.05, 200, 200
    gx, gy = cell_centres(rows, cols, res)
    pitch, post = vehicle.width_m + 0.2, 0.2  # 0.6 m clear between neighbouring posts
    # Posts centred on the lattice (i + 1/2) pitch in y, so the route (y = 0) runs down a lane between them.
    near_x = np.abs(gx - pitch * np.round(gx / pitch)) <= post / 2
    near_y = np.abs(gy - pitch * (np.floor(gy / pitch) + 0.5)) <= post / 2
    s = np.arange(240) * 0.1 - 2.0
    state = VehicleStateIn(x=0.0, y=0.0, psi=0.0, v=1.0, delta=0.0)
    return Case("dense", params, _inputs(s, np.zeros_like(s), 0.1, state, inflated(near_x & near_y, res, 0.3),
                                    res))


BUILDERS = {"paper": paper_case, "parking": parking_case, "dense": dense_case}
FRAME_STEP_S, FRAME_AGE_S, FRAME_SHIFT_CELLS = 0.25, 0.1, 2


def with_frames(case: Case, n_frames: int) -> Case:
    """The case on a time-indexed tile of n_frames frames (see the module docstring); 1: the case itself."""
    if n_frames == 1:
        return case
    tile = case.inputs.tile
    stack = np.ascontiguousarray(np.stack([np.roll(tile.data, FRAME_SHIFT_CELLS * k, axis=1)
                                           for k in range(n_frames)]))
    framed = TileIn(stack[0], tile.center_x, tile.center_y, tile.resolution_m, frames=stack,
                    frame_step_s=FRAME_STEP_S, age_s=FRAME_AGE_S)
    return dataclasses.replace(case, inputs=dataclasses.replace(case.inputs, tile=framed))


# -- the reference --------------------------------------------------------------------------------------------

REFERENCE_CANDIDATES, REFERENCE_STEPS, REFERENCE_CELLS = 25, 100, 200
REFERENCE_RES = 0.2


@nb.njit(cache=True, nogil=True)
def reference_stages_5_6(  # pragma: no cover - compiled
    x0, y0, psi0, delta0, rates, v, n_steps, dt, wheelbase, delta_max,
    tile, tile_cx, tile_cy, res, fp_x, fp_y, out_cmax, out_steps,
):
    """Rollouts (IV-D) and the sampled footprint sweep (VI-B), one candidate after another, every sample of every
    pose read (no shortcut), hard cut at 1.0. out_steps: the points each candidate swept."""
    rows, cols = tile.shape
    half_w = cols * res / 2.0
    half_h = rows * res / 2.0
    for i in range(rates.shape[0]):
        x, y, psi, d = x0, y0, psi0, delta0
        c_max = 0.0
        swept = 0
        for k in range(n_steps):
            d = min(max(d + rates[i] * dt, -delta_max), delta_max)
            psi = psi + v / wheelbase * math.tan(d) * dt
            x = x + v * math.cos(psi) * dt
            y = y + v * math.sin(psi) * dt
            cpsi, spsi = math.cos(psi), math.sin(psi)
            c_k = 0.0
            for j in range(fp_x.shape[0]):
                xw = x + cpsi * fp_x[j] - spsi * fp_y[j]
                yw = y + spsi * fp_x[j] + cpsi * fp_y[j]
                col = int(math.floor((xw - tile_cx + half_w) / res))
                row = int(math.floor((half_h - (yw - tile_cy)) / res))
                if col < 0 or row < 0 or col >= cols or row >= rows:
                    val = 1.0
                else:
                    val = tile[row, col]
                    if val != val:
                        val = 1.0
                if val > c_k:
                    c_k = val
            swept += 1
            c_max = max(c_max, c_k)
            if c_k >= 1.0:
                break
        out_cmax[i] = c_max
        out_steps[i] = swept


class Reference:
    """The reference's fixed inputs: the paper case's vehicle at the centre of a light-haze tile (all < 0.5)."""

    def __init__(self) -> None:
        v = BENCH_VEHICLE
        self.rates = np.linspace(-v.max_steer_rate_radps, v.max_steer_rate_radps, REFERENCE_CANDIDATES)
        rng = np.random.default_rng(0)
        self.tile = (0.5 * rng.random((REFERENCE_CELLS, REFERENCE_CELLS))).astype(np.float32)
        xs = np.linspace(-v.rear_overhang_m, v.front_m, 7)
        ys = np.linspace(-v.width_m / 2, v.width_m / 2, 5)
        gx, gy = np.meshgrid(xs, ys, indexing="ij")
        self.fp_x, self.fp_y = np.ascontiguousarray(gx.ravel()), np.ascontiguousarray(gy.ravel())
        self.c_max = np.empty(REFERENCE_CANDIDATES)
        self.steps = np.empty(REFERENCE_CANDIDATES, np.int64)

    @property
    def lookups(self) -> int:
        return int(self.steps.sum()) * self.fp_x.size

    def run(self) -> None:
        v = BENCH_VEHICLE
        reference_stages_5_6(0.0, 0.0, 0.0, 0.0, self.rates, 1.0, REFERENCE_STEPS, 0.1, v.wheelbase_m,
                             v.max_steer_rad, self.tile, 0.0, 0.0, REFERENCE_RES, self.fp_x, self.fp_y,
                             self.c_max, self.steps)


# -- running ------------------------------------------------------------------------------------------------


def preemptions() -> int:
    """This thread's involuntary context switches so far: a cycle that saw one was preempted."""
    return resource.getrusage(resource.RUSAGE_THREAD).ru_nivcsw


def percentiles(samples_ns: np.ndarray) -> dict:
    ms = samples_ns / 1e6
    return {"p50_ms": float(np.percentile(ms, 50)), "p99_ms": float(np.percentile(ms, 99)), "max_ms": float(ms.max())}


def run(case: Case, cycles: int, reference: Reference | None = None) -> dict:
    """`cycles` timed cycles after 20 warm-up ones; with a reference, one reference run after each cycle."""
    planner = Planner(case.params)
    inputs = case.inputs
    _, state = planner.step(PlannerState(), inputs)  # steady state: pointer found, caches warm
    for _ in range(20):
        planner.step(state, inputs)
        if reference is not None:
            reference.run()
    stage = np.empty((cycles, 7), np.int64)
    total = np.empty(cycles, np.int64)
    cpu = np.empty(cycles, np.int64)
    ref = np.empty(cycles, np.int64)
    ref_cpu = np.empty(cycles, np.int64)
    preempted = np.zeros(cycles, bool)
    for i in range(cycles):
        switches = preemptions()
        c0 = time.thread_time_ns()
        t0 = time.perf_counter_ns()
        out, _ = planner.step(state, inputs)
        t1 = time.perf_counter_ns()
        c1 = time.thread_time_ns()
        preempted[i] = preemptions() != switches
        total[i] = t1 - t0
        cpu[i] = c1 - c0
        stage[i] = out.diagnostics.stage_ns
        if reference is not None:
            t1 = time.perf_counter_ns()
            reference.run()
            ref[i] = time.perf_counter_ns() - t1
            ref_cpu[i] = time.thread_time_ns() - c1
    d = out.diagnostics
    v, res = case.params.vehicle, inputs.tile.resolution_m
    result = {
        "case": case.name,
        "candidates": case.params.optimizer.n_candidates,
        "cycles": cycles,
        "sdf_shortcut": case.params.optimizer.sdf_shortcut,
        "steps": d.n_steps,
        "footprint": f"{v.length_m:.2f} m x {v.width_m:.2f} m body on {res:g} m cells",
        "tile_cells": list(inputs.tile.data.shape),
        "frames": inputs.tile.n_frames,
        "feasible": d.n_feasible,
        "chosen": d.chosen,
        "reason": out.trajectory.reason,
        **percentiles(total),
        # On a shared machine p99 is the scheduler's as much as the code's: the cycles without a preemption apart.
        "preempted_cycles": int(preempted.sum()),
        "cycle_unpreempted": percentiles(total[~preempted]) if not preempted.all() else None,
        "cycle_cpu": percentiles(cpu),  # this thread's CPU time per cycle
        "stages": {name: percentiles(stage[:, j]) for j, name in enumerate(STAGES)},
        "peak_rss_mib": resource.getrusage(resource.RUSAGE_SELF).ru_maxrss / 1024.0,
    }
    if reference is not None:
        r = percentiles(ref)
        rc = percentiles(ref_cpu)
        result["reference"] = {**r, "lookups": reference.lookups,
                               "all_full_length": bool(np.all(reference.steps == REFERENCE_STEPS)), "cpu": rc}
        result["ratios"] = {"cycle_p50_per_reference_p50": result["p50_ms"] / r["p50_ms"],
                            "cycle_p99_per_reference_p50": result["p99_ms"] / r["p50_ms"],
                            "cpu_p50_per_reference_cpu_p50": result["cycle_cpu"]["p50_ms"] / rc["p50_ms"],
                            "cpu_p99_per_reference_cpu_p50": result["cycle_cpu"]["p99_ms"] / rc["p50_ms"]}
        if result["cycle_unpreempted"] is not None:
            result["ratios"]["unpreempted_p99_per_reference_p50"] = result["cycle_unpreempted"]["p99_ms"] / r["p50_ms"]
    return result


def print_table(r: dict) -> None:
    print(f"planner cycle, {r['case']} case: {r['candidates']} candidates x {r['steps']} steps, {r['footprint']}, "
          f"{r['tile_cells'][0]} x {r['tile_cells'][1]} tile" + (f" x {r['frames']} frames" if r["frames"] > 1 else "")
          + f", {r['cycles']} cycles, "
          f"shortcut={'on' if r['sdf_shortcut'] else 'off'}")
    print(f"  feasible {r['feasible']}/{r['candidates']}, chosen {r['chosen']}"
          + (f", stop: {r['reason']}" if r["reason"] else ""))
    print(f"  {'stage':<14}{'p50 ms':>10}{'p99 ms':>10}{'max ms':>10}")
    for name, p in r["stages"].items():
        print(f"  {name:<14}{p['p50_ms']:>10.4f}{p['p99_ms']:>10.4f}{p['max_ms']:>10.4f}")
    print(f"  {'cycle':<14}{r['p50_ms']:>10.4f}{r['p99_ms']:>10.4f}{r['max_ms']:>10.4f}")
    u = r["cycle_unpreempted"]
    if u is not None:
        print(f"  {'unpreempted':<14}{u['p50_ms']:>10.4f}{u['p99_ms']:>10.4f}{u['max_ms']:>10.4f}"
              f"   ({r['cycles'] - r['preempted_cycles']} of {r['cycles']} cycles)")
    c = r["cycle_cpu"]
    print(f"  {'cycle cpu':<14}{c['p50_ms']:>10.4f}{c['p99_ms']:>10.4f}{c['max_ms']:>10.4f}   (this thread's CPU time)")
    if "reference" in r:
        ref = r["reference"]
        print(f"  {'reference':<14}{ref['p50_ms']:>10.4f}{ref['p99_ms']:>10.4f}{ref['max_ms']:>10.4f}"
              f"   ({ref['lookups']} lookups{'' if ref['all_full_length'] else ', NOT all full length'})")
        rc = ref["cpu"]
        print(f"  {'reference cpu':<14}{rc['p50_ms']:>10.4f}{rc['p99_ms']:>10.4f}{rc['max_ms']:>10.4f}")
        q = r["ratios"]
        print(f"  cycle p50 / reference p50 = {q['cycle_p50_per_reference_p50']:.3f}, "
              f"cycle p99 / reference p50 = {q['cycle_p99_per_reference_p50']:.3f}"
              + (f" (unpreempted {q['unpreempted_p99_per_reference_p50']:.3f})"
                 if "unpreempted_p99_per_reference_p50" in q else ""))
        print(f"  on CPU time: cycle p50 / reference p50 = {q['cpu_p50_per_reference_cpu_p50']:.3f}, "
              f"cycle p99 / reference p50 = {q['cpu_p99_per_reference_cpu_p50']:.3f}")
    print(f"  peak RSS {r['peak_rss_mib']:.1f} MiB")


def main(argv: list[str] | None = None) -> int:
    ap = argparse.ArgumentParser(prog="steerstack bench planner", description=__doc__.splitlines()[0])
    ap.add_argument("--case", action="append", choices=CASES + ("all",),
                    help="paper (default), parking, dense or all; repeat for several")
    ap.add_argument("--candidates", type=int, default=25)
    ap.add_argument("--cycles", type=int, default=2000)
    ap.add_argument("--reference", action="store_true", help="also time the compiled stages 5-6 reference")
    ap.add_argument("--compare-sweep", action="store_true", help="also run with the sweep shortcut off, side by side")
    ap.add_argument("--frames", type=int, default=1, help="a time-indexed tile of this many frames (default 1)")
    ap.add_argument("--json", action="store_true")
    args = ap.parse_args(argv)
    if not 1 <= args.frames <= 32:
        ap.error(f"--frames {args.frames} must be in [1, 32]")
    if not 1 <= args.candidates <= 4096:
        ap.error(f"--candidates {args.candidates} must be in [1, 4096]")
    if not 1 <= args.cycles <= 1_000_000:
        ap.error(f"--cycles {args.cycles} must be in [1, 1000000]")
    names = args.case or ["paper"]
    names = list(CASES) if "all" in names else list(dict.fromkeys(names))
    reference = Reference() if args.reference else None
    results = []
    for name in names:
        r = run(with_frames(BUILDERS[name](args.candidates, True), args.frames), args.cycles, reference)
        if args.compare_sweep:
            r["full_sweep"] = run(with_frames(BUILDERS[name](args.candidates, False), args.frames), args.cycles)
        results.append(r)
    by_case = {r["case"]: r for r in results}
    for r in results:
        if args.json:
            print(json.dumps(r))
            continue
        print_table(r)
        if "full_sweep" in r:
            print_table(r["full_sweep"])
            print(f"  full sweep / shortcut p50 ratio: {r['full_sweep']['p50_ms'] / r['p50_ms']:.2f}")
    if not args.json and "paper" in by_case and len(by_case) > 1:
        paper_p50 = by_case["paper"]["p50_ms"]
        for name, r in by_case.items():
            if name != "paper":
                print(f"{name} cycle p99 / paper cycle p50 = {r['p99_ms'] / paper_p50:.2f}")
    return 0


if __name__ == "__main__":
    sys.exit(main())
