"""`python -m benchmarks.results` (or `steerstack evaluate --results`): the suite on all planners -> RESULTS.md.

Runs every suite scenario (`common.scenario.suite`) with steerstack, DWA
and pure pursuit over the same seeds, then writes `benchmarks/RESULTS.md`:
the headline table per planner, the table per scenario, the planner cycle
times on this machine, the evaluator's real-time factor, and every run.
With `--generated N` it runs N generated worlds (`steerstack generate`'s
families) instead and writes the file's "Generated worlds" section: per
family and planner the runs, passes, collisions, blocked worlds stopped
safely and timeouts, and every failing run. With `--crossings` it compares
the threat implementations on the crossing scenarios (every suite scenario
with actors) and writes the "Crossings" section: collisions, e-brakes, time
lost against the same run without actors, minimum clearance to the actors.
On the suite it also runs the planner and threat benches and writes the
"Benchmarks" section: each figure with its command and its ratio against the
targets, beside the suite's planner cycles and real-time factors per scenario
(`benchmarks.bench_figures`; `--no-benches` leaves it out).
Each writer replaces only its own part of the file (the generated, the
crossings and the benchmarks sections sit between their markers). The file is generated; edit
this module, not the file.
"""

from __future__ import annotations

import argparse
import dataclasses
import datetime
import math
import os
import platform
import sys
from pathlib import Path
from typing import Sequence

import msgspec
import numpy as np

from benchmarks import bench_figures
from benchmarks.markdown import table
from benchmarks.closed_loop import RunTrace
from benchmarks.scenario_plot import plot_scenario
from benchmarks.suite import (PLANNERS, Result, criteria_of, family_counts, family_of, generate_worlds,
                              jobs, real_time_factor, run_with_progress, worker_count)
from common.config import ConfigError
from common.scenario import Scenario, load_scenario, suite
from services.threat import registry as threat_registry
from services.vehicle_sim import collision

RESULTS_MD = Path(__file__).resolve().parent / "RESULTS.md"
GENERATED_BEGIN = "<!-- generated worlds: begin (steerstack evaluate --generated N --results) -->"
GENERATED_END = "<!-- generated worlds: end -->"
CROSSINGS_BEGIN = "<!-- crossings: begin (steerstack evaluate --crossings --results) -->"
CROSSINGS_END = "<!-- crossings: end -->"
CROSSINGS_PLANNER = "steerstack"  # the threat implementations are compared under steerstack's own planner


def _mean(values) -> float | None:
    vals = [v for v in values if v is not None]
    return float(np.mean(vals)) if vals else None


def _f(value, digits: int = 2) -> str:
    return "-" if value is None else f"{value:.{digits}f}"


def headline_rows(results: Sequence[Result], traces: Sequence[RunTrace]) -> list[list[str]]:
    rows = []
    for planner in PLANNERS:
        rs = [r for r in results if r.metrics.planner == planner]
        if not rs:
            continue
        ms = [r.metrics for r in rs]
        completed = [m for m in ms if m.outcome == "completed"]
        cycles = np.concatenate([np.asarray(t.planner_cycle_ns, float) for t in traces if t.planner == planner]) / 1e6
        rows.append([
            planner,
            f"{sum(r.passed for r in rs)}/{len(rs)} ({100 * sum(r.passed for r in rs) / len(rs):.0f}%)",
            f"{len(completed)}/{len(ms)}",
            str(sum(m.collisions > 0 for m in ms)),
            _f(min(m.min_clearance_m for m in ms)),
            _f(_mean(m.rms_path_deviation_m for m in ms)),
            _f(_mean(m.final_position_error_m for m in completed)),
            _f(_mean(m.final_estimate_error_m for m in completed)),
            _f(_mean(m.localization_error_m for m in completed)),
            _f(_mean(m.final_heading_error_rad for m in completed)),
            str(sum(m.false_completion for m in ms)),
            _f(_mean(m.time_s for m in completed), 1),
            _f(float(np.percentile(cycles, 50)) if cycles.size else None),
            _f(float(np.percentile(cycles, 99)) if cycles.size else None),
            _slowest(rs),
        ])
    return rows


def _slowest(rs: Sequence[Result]) -> str:
    m = min(rs, key=lambda r: r.metrics.real_time_factor).metrics
    return f"{m.real_time_factor:.1f}x ({m.scenario} seed {m.seed})"


def scenario_rows(results: Sequence[Result]) -> list[list[str]]:
    rows = []
    for name in dict.fromkeys(r.metrics.scenario for r in results):
        for planner in PLANNERS:
            rs = [r for r in results if r.metrics.scenario == name and r.metrics.planner == planner]
            if not rs:
                continue
            ms = [r.metrics for r in rs]
            outcomes = ", ".join(f"{o} {n}" for o, n in sorted(_count(m.outcome for m in ms).items()))
            why = sorted({w for r in rs for w in r.why})
            rows.append([
                name, planner, f"{sum(r.passed for r in rs)}/{len(rs)}", outcomes,
                _f(min(m.min_clearance_m for m in ms)), _f(_mean(m.rms_path_deviation_m for m in ms)),
                _f(_mean(m.final_position_error_m for m in ms)), _f(_mean(m.final_estimate_error_m for m in ms)),
                str(sum(m.false_completion for m in ms)),
                str(sum(m.ebrake_events for m in ms)), _f(_mean(m.time_s for m in ms), 1), "; ".join(why)[:120],
            ])
    return rows


def _count(items) -> dict[str, int]:
    out: dict[str, int] = {}
    for i in items:
        out[i] = out.get(i, 0) + 1
    return out


def render(results: Sequence[Result], traces: Sequence[RunTrace], seeds: int, command: str,
           scenarios: Sequence[Scenario]) -> str:
    sim_s, wall_s = sum(t.sim_s for t in traces), sum(t.wall_s for t in traces)
    stamp = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    machine = f"{platform.machine()}, {os.cpu_count()} cores, Python {platform.python_version()}, {platform.system()}"
    extra = ", ".join(f"{sc.name} +{criteria_of(sc).extra_seeds}" for sc in scenarios if criteria_of(sc).extra_seeds)
    parts = [
        "# Closed-loop results: steerstack vs classical DWA vs pure pursuit",
        "",
        f"Generated by `{command}` on {stamp} ({machine}); do not edit by hand "
        "(`benchmarks/results.py` writes it). Method, baselines and their tuning: `benchmarks/README.md`.",
        "",
        f"{len(results)} runs: {len(set(r.metrics.scenario for r in results))} scenarios x {len(PLANNERS)} planners "
        f"x seeds 0..{seeds - 1} ({extra}). Each run steps the services' cores in lockstep on simulated time "
        "(vehicle sim 50 Hz; threat, mission manager, local planner 10 Hz); the seed drives localization noise, "
        "perception noise and actor timing. A run *passes* when it meets its scenario's criterion (below); "
        "every criterion includes: expected outcome, no collision, no false completion (completion declared while "
        "the planner's own localization estimate was beyond the context's near-goal or stopped limits).",
        "",
        "## Headline",
        "",
        table(["planner", "success (pass)", "completed", "runs with collision", "min clearance m",
                "mean RMS deviation m", "mean terminal error m (truth)", "mean terminal error m (estimate)",
                "mean localization error at rest m", "mean terminal heading rad", "false completions",
                "mean time s (completed)", "cycle p50 ms", "cycle p99 ms", "slowest run (real time)"],
               headline_rows(results, traces)),
        "",
        "Terminal error and time are over completed runs; RMS deviation over every run that drove a route. "
        "The terminal error is in two frames: the true rear axle (the planner's error plus the localization's) "
        "and the localization estimate the planner saw (its own error); the localization error at rest is the "
        "distance between them. "
        "Cycle times are wall-clock times of the local planner's active cycles (`Planner.step` for steerstack, "
        "the baseline's cycle otherwise), measured in the same process on the same machine while the evaluator "
        "ran (two shared cores; other work may inflate the tails).",
        "",
        f"Evaluator real-time factor: **{real_time_factor(traces):.1f}x** ({sim_s:.0f} s simulated in {wall_s:.0f} s "
        "wall summed over runs, including the threat tiles, the vehicle's exact collision geometry and the "
        "metrics' trace recording). Per run (its simulated over its own wall time): every run in the last table, "
        "the slowest per planner in the headline.",
        "",
        "## Per scenario",
        "",
        table(["scenario", "planner", "pass", "outcomes", "min clearance m", "RMS dev m", "final error m (truth)",
                "final error m (estimate)", "false compl.", "e-brakes", "time s", "why not (any seed)"],
               scenario_rows(results)),
        "",
        "## Pass criteria",
        "",
        table(["scenario", "tests", "criterion beyond outcome / collision / false completion"],
               [[sc.name, c.what, _criterion_text(c)] for sc in scenarios for c in [criteria_of(sc)]]),
        "",
        "## Every run",
        "",
        table(["scenario", "planner", "seed", "outcome", "pass", "time s", "min clr m", "RMS dev m", "max dev m",
                "final m (truth)", "final m (est.)", "loc. err. m", "final rad", "false compl.", "e-brakes",
                "overshoot m", "steer rev.", "p99 ms", "real time x"],
               [[m.scenario, m.planner, str(m.seed), m.outcome, "yes" if r.passed else "no", _f(m.time_s, 1),
                 _f(m.min_clearance_m), _f(m.rms_path_deviation_m), _f(m.max_path_deviation_m),
                 _f(m.final_position_error_m), _f(m.final_estimate_error_m), _f(m.localization_error_m),
                 _f(m.final_heading_error_rad), "yes" if m.false_completion else "no",
                 str(m.ebrake_events), _f(m.overshoot_m), str(m.terminal_steer_reversals),
                 _f(m.planner_cycle_p99_ms), _f(m.real_time_factor, 1)] for r in results for m in [r.metrics]]),
        "",
    ]
    return "\n".join(parts)


def _criterion_text(c) -> str:
    bits = [f"outcome {c.outcome}"] if c.outcome != "completed" else []
    for label, value in (("final position (truth) <=", c.max_final_position_error_m),
                         ("final position (estimate) <=", c.max_estimate_position_error_m),
                         ("final heading <=", c.max_final_heading_error_rad),
                         ("RMS deviation <=", c.max_rms_deviation_m), ("max deviation <=", c.max_path_deviation_m),
                         ("overshoot <=", c.max_overshoot_m), ("terminal steer reversals <=",
                                                                c.max_terminal_steer_reversals)):
        if value is not None:
            bits.append(f"{label} {value:g}")
    if c.expect_ebrake:
        bits.append("e-brake raised")
    return "; ".join(bits) or "-"


def _pct(n: int, total: int) -> str:
    return f"{n}/{total} ({100 * n / total:.1f}%)" if total else "-"


def generated_rows(results: Sequence[Result], by_family: bool) -> list[list[str]]:
    """Per planner (and family): runs, passes where a route exists, collisions, blocked stopped safely, timeouts."""
    rows = []
    groups = dict.fromkeys((family_of(r.metrics.scenario) if by_family else "", r.metrics.planner) for r in results)
    for family in dict.fromkeys(f for f, _ in groups):
        for planner in PLANNERS:
            rs = [r for r in results if r.metrics.planner == planner
                  and (not by_family or family_of(r.metrics.scenario) == family)]
            if not rs:
                continue
            route = [r for r in rs if r.expected_outcome != "failed"]
            blocked = [r for r in rs if r.expected_outcome == "failed"]
            rows.append(([family] if by_family else []) + [
                planner, str(len(rs)), _pct(sum(r.passed for r in route), len(route)),
                str(sum(r.metrics.collisions > 0 for r in rs)), _pct(sum(r.passed for r in blocked), len(blocked)),
                str(sum(r.metrics.outcome == "timeout" for r in rs)), _slowest(rs),
            ])
    return rows


def render_generated(results: Sequence[Result], traces: Sequence[RunTrace], count: int, seed: int, seeds: int,
                     command: str) -> str:
    """The "Generated worlds" section, between its markers."""
    stamp = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    counts = ", ".join(f"{f} {n}" for f, n in family_counts(count).items())
    failing = [r for r in results if not r.passed]
    header = ["planner", "runs", "success where a route exists", "runs with collision",
              "blocked: stopped safely or replanned round", "timeouts", "slowest run (real time)"]
    parts = [
        GENERATED_BEGIN,
        "## Generated worlds",
        "",
        f"Generated by `{command}` on {stamp}. {count} worlds of `steerstack generate` (seed {seed}: {counts}; "
        "`worlds/README.md` describes the families), each on every planner with seeds "
        f"0..{seeds - 1}: {len(results)} runs. The evaluator's real-time factor: "
        f"{real_time_factor(traces):.1f}x over all runs.",
        "",
        "Targets: at least 97 % success where a route exists, no collision, every blocked world stopped safely. "
        "A world with a route passes when it completes within its criteria (final position, and per family "
        "RMS or max deviation, heading, terminal steering reversals, e-brake; no false completion). A blocked "
        "world passes when the mission FAILED because the planner held the vehicle for what blocks the "
        "route (reason `blocked`, or a baseline's `no_feasible_trajectory`), the vehicle at rest, no collision, "
        "or when it completed through a replan round the blockage (more than one route driven), no collision.",
        "",
        table(header, generated_rows(results, by_family=False)),
        "",
        "### Per family",
        "",
        table(["family"] + header, generated_rows(results, by_family=True)),
        "",
        f"### Failing runs ({len(failing)})",
        "",
        table(["world", "planner", "seed", "outcome", "mission reason", "why not", "max dev m", "final m"],
               [[m.scenario, m.planner, str(m.seed), m.outcome, m.reason[:80], "; ".join(r.why)[:120],
                 _f(m.max_path_deviation_m), _f(m.final_position_error_m)]
                for r in sorted(failing, key=lambda r: PLANNERS.index(r.metrics.planner)) for m in [r.metrics]])
        if failing else "None.",
        GENERATED_END,
    ]
    return "\n".join(parts)


def crossing_scenarios() -> list[Scenario]:
    """The crossing scenarios: every suite scenario with scripted actors (scenarios/README.md)."""
    return [sc for sc in (load_scenario(name) for name in suite()) if sc.actors]


def without_actors(scenario: Scenario) -> Scenario:
    """The same scenario, seed for seed, with its actors removed: the run the time lost is measured against.
    The actors draw from their own random stream (services/vehicle_sim/core.py), so the localization noise is
    the same."""
    return msgspec.structs.replace(scenario, actors=[])


def min_actor_clearance(trace: RunTrace, scenario: Scenario) -> float | None:
    """The smallest ground-truth distance (m) between the true footprint and any actor's disk over the run
    (every 50 Hz truth sample; 0 when touching); None without actors."""
    if not scenario.actors or not trace.x:
        return None
    corners = np.asarray(scenario.vehicle_profile().footprint_corners(), dtype=float)
    radius = {a.id: a.radius_m for a in scenario.actors}
    tracks = {actor_id: np.asarray(xy, dtype=float) for actor_id, xy in trace.actors.items()}
    best = math.inf
    for i in range(len(trace.x)):
        fp = collision.place_footprint(corners, trace.x[i], trace.y[i], trace.psi[i])
        disks = np.array([[*xy[i], radius[actor_id]] for actor_id, xy in tracks.items()])
        best = min(best, max(collision.convex_to_disks_clearance(fp, disks), 0.0))
    return best


class CrossingRun(msgspec.Struct, frozen=True):
    """One crossing run beside its actor-free twin (same scenario, implementation and seed)."""

    result: Result
    free_time_s: float  # the twin's mission time
    free_outcome: str
    min_actor_clearance_m: float | None

    @property
    def time_lost_s(self) -> float:
        return self.result.metrics.time_s - self.free_time_s


def run_crossings(scenarios: Sequence[Scenario], threats: Sequence[str], seeds: int, console,
                  processes: int = 1) -> list[CrossingRun]:
    """Each scenario x implementation x seed, with actors and without, under CROSSINGS_PLANNER."""
    with_actors = jobs(scenarios, [CROSSINGS_PLANNER], seeds, threats=threats)
    twins = [dataclasses.replace(job, scenario=without_actors(job.scenario)) for job in with_actors]
    done = run_with_progress(with_actors + twins, console, processes)
    runs = []
    for job, (result, trace), (free, _) in zip(with_actors, done[:len(with_actors)], done[len(with_actors):]):
        runs.append(CrossingRun(result, free.metrics.time_s, free.metrics.outcome,
                                min_actor_clearance(trace, job.scenario)))
    return runs


def _min(values) -> float | None:
    vals = [v for v in values if v is not None]
    return min(vals) if vals else None


def crossing_rows(runs: Sequence[CrossingRun], by_scenario: bool) -> list[list[str]]:
    """Per implementation (and scenario): passes, collisions, e-brakes, time lost, minimum actor clearance."""
    rows = []
    keys = dict.fromkeys(((r.result.metrics.scenario if by_scenario else ""), r.result.metrics.threat)
                         for r in runs)
    for scenario, threat in keys:
        rs = [r for r in runs if r.result.metrics.threat == threat
              and (not by_scenario or r.result.metrics.scenario == scenario)]
        ms = [r.result.metrics for r in rs]
        lost = [r.time_lost_s for r in rs]
        cells = [threat, f"{sum(r.result.passed for r in rs)}/{len(rs)}", str(sum(m.collisions for m in ms)),
                 str(sum(m.ebrake_events for m in ms)), _f(float(np.mean(lost)), 1),
                 _f(_min(r.min_actor_clearance_m for r in rs))]
        if by_scenario:
            cells = [scenario] + cells + [" / ".join(f"{x:.1f}" for x in lost),
                                          " / ".join(str(m.ebrake_events) for m in ms),
                                          "; ".join(sorted({w for r in rs for w in r.result.why}))[:120]]
        else:
            cells += [_f(float(np.sum(lost)), 1)]
        rows.append(cells)
    return rows


def render_crossings(runs: Sequence[CrossingRun], seeds: int, command: str) -> str:
    """The "Crossings" section, between its markers."""
    stamp = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    names = list(dict.fromkeys(r.result.metrics.scenario for r in runs))
    threats = list(dict.fromkeys(r.result.metrics.threat for r in runs))
    odd_twins = sorted({f"{r.result.metrics.scenario} seed {r.result.metrics.seed} ({r.free_outcome})"
                        for r in runs if r.free_outcome != "completed"})
    parts = [
        CROSSINGS_BEGIN,
        "## Crossings: threat implementations compared",
        "",
        f"Generated by `{command}` on {stamp}. The crossing scenarios (every suite scenario with `[[actors]]`: "
        f"{', '.join(f'`{n}`' for n in names)}) with the `{CROSSINGS_PLANNER}` planner and each threat "
        f"implementation ({', '.join(f'`{t}`' for t in threats)}, `docs/threat-models.md`) over seeds "
        f"0..{seeds - 1}, each run again with its actors removed (same scenario, implementation and seed).",
        "",
        "*collisions*: contacts of the true footprint with anything (must be 0); *e-brakes*: rising edges of the "
        "threat service's emergency brake; *time lost*: the mission's time minus the same run's without actors "
        "(s, mean over seeds; per seed in the second table); *min actor clearance*: the smallest ground-truth "
        "distance from the true footprint to any actor's disk over the run (every 50 Hz sample), the least over "
        "seeds; *pass*: the scenario's `[criteria]`.",
        "",
        table(["implementation", "pass", "collisions", "e-brakes", "mean time lost s", "min actor clearance m",
                "total time lost s"], crossing_rows(runs, by_scenario=False)),
        "",
        table(["scenario", "implementation", "pass", "collisions", "e-brakes", "mean time lost s",
                "min actor clearance m", "time lost per seed s", "e-brakes per seed", "why not (any seed)"],
               crossing_rows(runs, by_scenario=True)),
    ]
    if odd_twins:
        parts += ["", "Actor-free runs that did not complete (their time is the time limit): "
                  + ", ".join(odd_twins) + "."]
    parts.append(CROSSINGS_END)
    return "\n".join(parts)


MARKED_PARTS = {"generated": (GENERATED_BEGIN, GENERATED_END), "crossings": (CROSSINGS_BEGIN, CROSSINGS_END),
                "benchmarks": (bench_figures.BENCH_BEGIN, bench_figures.BENCH_END)}


def write_part(path: Path, suite_text: str | None = None, generated_text: str | None = None,
               crossings_text: str | None = None, benches_text: str | None = None) -> None:
    """Replace the suite part, the generated, the crossings or the benchmarks section of `path`, keeping the
    others."""
    rest = path.read_text() if path.exists() else ""
    old: dict[str, str] = {}
    for key, (begin, end) in MARKED_PARTS.items():
        if begin in rest and end in rest:
            head, tail = rest.split(begin, 1)
            block, tail = tail.split(end, 1)
            old[key], rest = begin + block + end, head + tail.lstrip("\n")
    new = {"generated": generated_text, "crossings": crossings_text, "benchmarks": benches_text}
    parts = [(rest if suite_text is None else suite_text).strip("\n")]
    parts += [old.get(key, "") if new[key] is None else new[key] for key in MARKED_PARTS]
    path.write_text("\n\n".join(part for part in parts if part) + "\n")


def crossings_command(threats: Sequence[str] | None, seeds: int | None, jobs_flag: int,
                      out: Path | None, names: Sequence[str] = ()) -> int:
    """`steerstack evaluate --crossings [--threat NAME ...] [--results]`: the comparison table, printed; with
    `out`, also written as that file's crossings section (nothing else in it changes)."""
    from rich.console import Console
    from rich.table import Table

    console = Console(width=None if sys.stdout.isatty() else 200)  # a log file gets the whole table
    try:
        processes = worker_count(jobs_flag)
        seeds_n = 3 if seeds is None else seeds
        if seeds_n < 1:
            raise ValueError(f"--seeds {seeds_n} out of range: at least 1")
        known = threat_registry.implementations()
        chosen = list(dict.fromkeys(threats or sorted(known, key=lambda n: (n != threat_registry.DEFAULT, n))))
        for name in chosen:
            threat_registry.get(name)  # an unknown name fails here, listing the known ones
        scenarios = [load_scenario(n) for n in names] if names else crossing_scenarios()
        bare = [sc.name for sc in scenarios if not sc.actors]
        if bare:
            raise ValueError(f"--crossings: {', '.join(bare)} has no [[actors]] (nothing crosses)")
    except (ValueError, ConfigError) as exc:
        print(f"steerstack evaluate: {exc}", file=sys.stderr)
        return 2
    runs = run_crossings(scenarios, chosen, seeds_n, console, processes)
    for by_scenario in (False, True):
        header = (["scenario"] if by_scenario else []) + ["implementation", "pass", "coll", "e-brakes",
                                                           "mean lost s", "min actor clr m"]
        header += ["lost per seed s", "e-brakes per seed", "why not"] if by_scenario else ["total lost s"]
        shown = Table(title="crossings" + (" per scenario" if by_scenario else ""))
        for col in header:
            shown.add_column(col)
        for row in crossing_rows(runs, by_scenario):
            shown.add_row(*row)
        console.print(shown)
    if out is not None:
        flags = "".join(f" --threat {t}" for t in threats or [])
        flags += f" --seeds {seeds}" if seeds is not None else ""
        flags += f" --jobs {jobs_flag}" if jobs_flag != 1 else ""
        flags += "".join(f" {n}" for n in names)
        write_part(out, crossings_text=render_crossings(runs, seeds_n, f"steerstack evaluate --crossings{flags} "
                                                                       "--results"))
        console.print(f"wrote the crossings section of {out}")
    return 0


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.results", description=__doc__.split("\n\n")[0])
    p.add_argument("--seeds", type=int, default=None,
                   help="seeds 0..N-1 per scenario (default 3 on the suite, 1 on generated worlds)")
    p.add_argument("--jobs", type=int, default=1, help="worker processes (default 1; 0: one per CPU)")
    p.add_argument("--generated", type=int, metavar="N",
                   help="run N generated worlds instead of the suite and write the 'Generated worlds' section")
    p.add_argument("--seed", type=int, default=0, help="the generated worlds' seed (default 0)")
    p.add_argument("--worlds", type=Path, default=None,
                   help="where the generated worlds' files go (default recordings/worlds/generated-<seed>)")
    p.add_argument("--out", type=Path, default=RESULTS_MD, help="the Markdown file to write")
    p.add_argument("--plots", type=Path, default=Path("recordings/eval"), help="where the per-scenario PNGs go")
    p.add_argument("--crossings", action="store_true",
                   help="run the crossing scenarios on each threat implementation and write the 'Crossings' section")
    p.add_argument("--threat", action="append", metavar="NAME",
                   help="with --crossings: an implementation to compare (repeat; default every registered one)")
    p.add_argument("--no-benches", action="store_true",
                   help="on the suite: leave out the benches and the 'Benchmarks' section (kept as it was)")
    args = p.parse_args(sys.argv[1:] if argv is None else argv)
    if args.crossings:
        return crossings_command(args.threat, args.seeds, args.jobs, args.out)
    try:
        processes = worker_count(args.jobs)
        seeds = args.seeds if args.seeds is not None else (1 if args.generated else 3)
        if seeds < 1:
            raise ValueError(f"--seeds {seeds} out of range: at least 1")
        if args.generated is not None:
            worlds_dir = args.worlds or Path("recordings/worlds") / f"generated-{args.seed}"
            scenarios = generate_worlds(args.generated, args.seed, worlds_dir)
    except ValueError as exc:
        print(f"steerstack evaluate: {exc}", file=sys.stderr)
        return 2
    from rich.console import Console

    console = Console()
    jobs_flag = f" --jobs {args.jobs}" if args.jobs != 1 else ""
    seeds_flag = f" --seeds {args.seeds}" if args.seeds is not None else ""
    if args.generated is not None:
        counts = ", ".join(f"{f} {n}" for f, n in family_counts(args.generated).items())
        console.print(f"{len(scenarios)} worlds in {worlds_dir} ({counts})")
        done = run_with_progress(jobs(scenarios, PLANNERS, seeds), console, processes)
        results, traces = [r for r, _ in done], [t for _, t in done]
        command = (f"steerstack evaluate --generated {args.generated} --seed {args.seed}{seeds_flag}{jobs_flag} "
                   "--results")
        write_part(args.out, generated_text=render_generated(results, traces, args.generated, args.seed, seeds,
                                                             command))
    else:
        scenarios = [load_scenario(name) for name in suite()]
        done = run_with_progress(jobs(scenarios, PLANNERS, seeds, extra_seeds=True), console, processes)
        results, traces = [r for r, _ in done], [t for _, t in done]
        command = f"steerstack evaluate --results{seeds_flag}{jobs_flag}"
        benches = None
        if not args.no_benches:  # after the suite, so the runs' worker processes no longer share the cores
            console.print("benches: " + "; ".join(bench_figures.commands().values()))
            benches = bench_figures.render(bench_figures.collect(), results, traces, command)
        write_part(args.out, suite_text=render(results, traces, seeds, command, scenarios), benches_text=benches)
        for sc in scenarios:
            plot_scenario(sc, [t for t in traces if t.scenario == sc.name], args.plots / f"{sc.name}.png")
    console.print(f"wrote {args.out}; real-time factor {real_time_factor(traces):.1f}x over all runs, slowest run "
                  f"{min(r.metrics.real_time_factor for r in results):.1f}x")
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
