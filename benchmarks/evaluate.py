"""`steerstack evaluate SCENARIO... [--planner P] [--seeds N] [--jobs N] [--json]`: closed-loop evaluation.

Runs each (scenario, planner, seed) of the suite (`benchmarks.suite`) with a
progress bar, over `--jobs` worker processes, then shows a table with each
run's figures, its real-time factor and whether it met its scenario's pass
criteria (the scenario file's `[criteria]` table), and writes one PNG per
scenario (the driven paths of every seed and planner over the world).
`--json` prints one JSON object per run on stdout instead of the table.
A fleet file among the scenarios (`[[fleet]]`: no single mission) runs in the
fleet's lockstep loop (`benchmarks.fleet_closed_loop`), all its vehicles on
one clock, and gives one record per vehicle (`"fleet": true`, its own table).
`--generated N [--seed S]` runs N generated worlds (`steerstack generate`'s
families) instead of the suite. `--results` runs the suite (or the generated
worlds) on every planner and writes benchmarks/RESULTS.md (`benchmarks.results`).
`--crossings [--threat NAME ...] [--results]` compares threat implementations on
the crossing scenarios (and writes RESULTS.md's crossings section).
"""

from __future__ import annotations

import argparse
import sys
from pathlib import Path
from typing import Sequence

import msgspec

from benchmarks import results as results_md
from benchmarks.scenario_plot import plot_scenario
from benchmarks.suite import (PLANNERS, Result, generate_worlds, jobs, real_time_factor,
                              run_with_progress, worker_count)
from common.config import ConfigError
from common.scenario import load_scenario, suite
from services.threat import registry as threat_registry


def _fmt(value, digits: int = 2) -> str:
    if value is None:
        return "-"
    if isinstance(value, bool):
        return "yes" if value else "no"
    if isinstance(value, float):
        return f"{value:.{digits}f}"
    return str(value)


def results_table(results: Sequence[Result]):
    from rich.table import Table

    table = Table(title="closed-loop evaluation")
    threats = len({r.metrics.threat for r in results}) > 1
    for col in ("scenario", "planner", *(("threat",) if threats else ()), "seed", "outcome", "pass", "time s", "coll", "min clr m", "rms dev m",
                "max dev m", "final m", "final rad", "false compl", "ebrake", "p99 ms", "rt x", "why not"):
        table.add_column(col, justify="left" if col in ("scenario", "planner", "threat", "outcome", "why not")
                         else "right")
    for r in results:
        m = r.metrics
        table.add_row(m.scenario, m.planner, *((m.threat,) if threats else ()), str(m.seed), m.outcome, "[green]pass" if r.passed else "[red]FAIL",
                      _fmt(m.time_s, 1), str(m.collisions), _fmt(m.min_clearance_m), _fmt(m.rms_path_deviation_m),
                      _fmt(m.max_path_deviation_m), _fmt(m.final_position_error_m), _fmt(m.final_heading_error_rad),
                      _fmt(m.false_completion), str(m.ebrake_events), _fmt(m.planner_cycle_p99_ms),
                      _fmt(m.real_time_factor, 1), "; ".join(r.why))
    return table


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="steerstack evaluate", description=__doc__.split("\n\n")[0])
    p.add_argument("scenarios", nargs="*", metavar="SCENARIO",
                   help="scenario names or .toml paths (default: the suite, every scenario with [criteria])")
    p.add_argument("--planner", action="append", choices=PLANNERS,
                   help="local planner (repeat to compare; default steerstack)")
    p.add_argument("--threat", action="append", metavar="NAME",
                   help="threat implementation (repeat to compare; default baseline; docs/threat-models.md)")
    p.add_argument("--seeds", type=int, default=None,
                   help="seeds 0..N-1 per scenario (default 3; 1 on generated worlds)")
    p.add_argument("--jobs", type=int, default=1,
                   help="worker processes for the runs (default 1; 0: one per CPU); the records are the same")
    p.add_argument("--generated", type=int, metavar="N",
                   help="evaluate N generated worlds (steerstack generate's families, split evenly) instead")
    p.add_argument("--seed", type=int, default=0, help="the generated worlds' seed (default 0)")
    p.add_argument("--worlds", type=Path, default=None,
                   help="where the generated worlds' files go (default recordings/worlds/generated-<seed>)")
    p.add_argument("--json", action="store_true", help="one JSON object per run on stdout, no table")
    p.add_argument("--out", type=Path, default=Path("recordings/eval"), help="where the PNGs go")
    p.add_argument("--results", action="store_true",
                   help="run the suite (or --generated worlds) on all planners and write benchmarks/RESULTS.md")
    p.add_argument("--crossings", action="store_true",
                   help="compare the threat implementations (--threat, default every registered one) on the "
                        "crossing scenarios (or the SCENARIOs given): collisions, e-brakes, time lost against the "
                        "run without actors, minimum actor clearance; with --results also write that section of "
                        "benchmarks/RESULTS.md")
    return p


def _results_argv(args) -> list[str]:
    argv = ["--jobs", str(args.jobs)]
    if args.seeds is not None:
        argv += ["--seeds", str(args.seeds)]
    if args.generated is not None:
        argv += ["--generated", str(args.generated), "--seed", str(args.seed)]
    if args.worlds is not None:
        argv += ["--worlds", str(args.worlds)]
    return argv


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(sys.argv[1:] if argv is None else argv)
    if args.crossings:
        return results_md.crossings_command(args.threat, args.seeds, args.jobs,
                                            results_md.RESULTS_MD if args.results else None, args.scenarios)
    if args.results:
        return results_md.main(_results_argv(args))
    seeds = args.seeds if args.seeds is not None else (1 if args.generated is not None else 3)
    try:
        processes = worker_count(args.jobs)
        if seeds < 1:
            raise ValueError(f"--seeds {seeds} out of range: at least 1")
        for name in args.threat or []:
            threat_registry.get(name)  # an unknown name fails here, listing the known ones
        if args.generated is not None and args.scenarios:
            raise ValueError("give scenarios or --generated N, not both")
        if args.generated is not None:
            scenarios = generate_worlds(args.generated, args.seed,
                                        args.worlds or Path("recordings/worlds") / f"generated-{args.seed}")
        else:
            scenarios = [load_scenario(s) for s in (args.scenarios or suite())]
    except (ValueError, ConfigError) as exc:
        print(f"steerstack evaluate: {exc}", file=sys.stderr)
        return 2
    from rich.console import Console

    stream = sys.stderr if args.json else sys.stdout
    console = Console(stderr=args.json, width=None if stream.isatty() else 220)  # a log file gets the whole table
    planners = args.planner or ["steerstack"]
    threats = args.threat or [threat_registry.DEFAULT]
    # A fleet file ([[fleet]]: a shared world, a start and mission per vehicle) has no single mission: its
    # vehicles run together in the fleet's lockstep loop (benchmarks/fleet_closed_loop.py), one record each.
    fleets = [sc for sc in scenarios if sc.fleet]
    singles = [sc for sc in scenarios if not sc.fleet]
    done = run_with_progress(jobs(singles, planners, seeds, threats=threats), console, processes) if singles else []
    results = [r for r, _ in done]
    traces = [t for _, t in done]
    fleet_runs = run_fleets(fleets, planners, seeds, threats, console)
    if args.json:
        for r in results:
            row = msgspec.to_builtins(r.metrics)
            row.update(passed=r.passed, why=r.why)
            print(msgspec.json.encode(row).decode(), flush=True)
        for records in fleet_runs:
            for row in records:
                print(msgspec.json.encode(row).decode(), flush=True)
    else:
        if results:
            console.print(results_table(results))
        if fleet_runs:
            console.print(fleet_table(fleet_runs))
    if args.generated is None:  # one plot per world would be hundreds of files
        for sc in singles:
            png = plot_scenario(sc, [t for t in traces if t.scenario == sc.name], args.out / f"{sc.name}.png")
            console.print(f"plot: {png}")
    else:
        for row in results_md.generated_rows(results, by_family=True):
            console.print("  ".join(row))
    if results:
        passed = sum(r.passed for r in results)
        worst = min(results, key=lambda r: r.metrics.real_time_factor).metrics
        console.print(f"{passed}/{len(results)} runs passed; real-time factor {real_time_factor(traces):.1f}x "
                      f"({sum(t.sim_s for t in traces):.0f} s simulated in {sum(t.wall_s for t in traces):.1f} s "
                      f"of run wall time); slowest run {worst.real_time_factor:.1f}x ({worst.scenario} / "
                      f"{worst.planner} / seed {worst.seed})")
    if fleet_runs:
        passed = sum(records[0]["passed"] for records in fleet_runs)
        console.print(f"fleet: {passed}/{len(fleet_runs)} runs passed (every vehicle at its criteria's outcome, no "
                      f"collision, no contact); slowest fleet run "
                      f"{min(records[0]['real_time_factor'] for records in fleet_runs):.1f}x real time, all its "
                      "vehicles on one clock")
    return 0


def run_fleets(fleets: Sequence, planners: Sequence[str], seeds: int, threats: Sequence[str],
               console) -> list[list[dict]]:
    """Each fleet scenario's lockstep runs (every planner, threat and seed; vehicle i runs seed + i), in this
    process on one numba thread as a worker runs: per run the records of its vehicles
    (`fleet_closed_loop.vehicle_records`)."""
    from benchmarks.fleet_closed_loop import FleetClosedLoop, vehicle_records
    from benchmarks.suite import criteria_of, one_numba_thread

    out = []
    with one_numba_thread():
        for sc in fleets:
            for planner in planners:
                for threat in threats:
                    for seed in range(seeds):
                        console.print(f"fleet {sc.name} / {planner} / {threat} / seed {seed} "
                                      f"({len(sc.fleet)} vehicles)")
                        result = FleetClosedLoop(sc, planner, seed, threat=threat).run()
                        out.append(vehicle_records(result, criteria_of(sc), threat))
    return out


def fleet_table(fleet_runs: Sequence[list[dict]]):
    from rich.table import Table

    table = Table(title="fleet closed-loop evaluation (benchmarks/fleet_closed_loop.py)")
    for col in ("scenario", "planner", "threat", "seed", "vehicle", "outcome", "pass", "end s", "coll",
                "contacts", "min gap m", "yield s", "ebrake", "rt x", "why not"):
        table.add_column(col, justify="left" if col in ("scenario", "planner", "threat", "vehicle", "outcome",
                                                         "why not") else "right")
    for records in fleet_runs:
        for row in records:
            table.add_row(row["scenario"], row["planner"], row["threat"], str(row["seed"]), row["vehicle"],
                          row["outcome"], "[green]pass" if row["passed"] else "[red]FAIL", _fmt(row["time_s"], 1),
                          str(row["collisions"]), str(row["vehicle_contacts"]),
                          _fmt(row["min_vehicle_clearance_m"]), _fmt(row["yield_s"], 1), str(row["ebrake_events"]),
                          _fmt(row["real_time_factor"], 1), "; ".join(row["why"]))
    return table


if __name__ == "__main__":
    raise SystemExit(main())
