"""`steerstack evaluate SCENARIO... [--planner P] [--seeds N] [--json] [--out DIR]`: closed-loop evaluation.

Each (scenario, planner, seed) is one lockstep run of the service cores
(`benchmarks.closed_loop`), measured by `benchmarks.metrics`. Shows a progress
bar over runs, then a table with each run's figures and whether it met its
scenario's pass criterion, and writes one PNG per scenario (the driven paths
of every seed and planner over the world). `--json` prints one JSON object per
run on stdout instead of the table. `--results` runs the whole suite on all
three planners and writes benchmarks/RESULTS.md (`benchmarks.results`).

Pass criteria are kept here, keyed by scenario name (`CRITERIA`); a scenario
without an entry must complete without collision or false completion.
"""

from __future__ import annotations

import argparse
import math
import sys
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterable, Sequence

import msgspec

from benchmarks.closed_loop import ClosedLoop, RunTrace
from benchmarks.metrics import RunMetrics, measure
from common.config import ConfigError
from common.scenario import Scenario, load_scenario

PLANNERS = ("steerstack", "dwa", "pure_pursuit")


@dataclass(frozen=True)
class Criterion:
    """What a run must achieve. Always: the expected outcome, no collision, no false completion."""

    what: str  # one line: what the scenario tests
    outcome: str = "completed"
    max_final_position_error_m: float | None = None
    max_final_heading_error_rad: float | None = None
    max_rms_deviation_m: float | None = None
    max_path_deviation_m: float | None = None
    max_overshoot_m: float | None = None
    max_terminal_steer_reversals: int | None = None
    expect_ebrake: bool = False


# The suite (paper domains; scenarios/README.md and the eval_*.toml files describe each world).
CRITERIA: dict[str, Criterion] = {
    "warehouse_aisle": Criterion("2.0 m aisle with the 0.8 x 0.6 m AMR, corner, precise stop",
                                 max_rms_deviation_m=0.15, max_final_position_error_m=0.8),
    "eval_narrow_doorway": Criterion("S-bend onto a 1.3 m doorway (0.35 m each side), precise stop",
                                     max_path_deviation_m=0.3, max_final_position_error_m=0.8),
    "eval_shelving_slalom": Criterion("slalom through 1.7 m passages between shelf ends",
                                      max_rms_deviation_m=0.2, max_final_position_error_m=0.8),
    "eval_u_turn": Criterion("golf-cart hairpin round a hedge end (1.2x minimum radius)",
                             max_rms_deviation_m=0.5, max_final_position_error_m=3.0),
    "field_headland": Criterion("6.5 m tractor, headland U-turn, GNSS bias",
                                max_rms_deviation_m=2.5, max_final_position_error_m=3.5),
    "eval_golf_course": Criterion("cart path between trees, GNSS 1-3 m class",
                                  max_rms_deviation_m=2.5, max_final_position_error_m=3.5),
    "construction_pedestrian": Criterion("pedestrian steps out: emergency brake, then complete",
                                         max_final_position_error_m=3.0, expect_ebrake=True),
    "eval_parking_bay": Criterion("forward into a 3.8 m bay between parked cars",
                                  max_final_position_error_m=0.75, max_final_heading_error_rad=0.15),
    "eval_vehicle_crossing": Criterion("a vehicle crosses ahead at 3 m/s: yield, then complete",
                                       max_final_position_error_m=3.0),
    "eval_curve_at_angle": Criterion("goal at the end of a curve met at 46 deg (terminal oscillation)",
                                     max_final_position_error_m=1.0, max_final_heading_error_rad=0.2,
                                     max_terminal_steer_reversals=2),
    "eval_goal_at_speed": Criterion("arrive from 2.5 m/s (overshoot)", max_overshoot_m=0.5,
                                    max_final_position_error_m=2.0),
    "eval_cluttered_field": Criterion("random clutter 1.6-6 m off the route (several seeds)",
                                      max_final_position_error_m=3.0),
}
SUITE = tuple(CRITERIA)
EXTRA_SEEDS = {"eval_cluttered_field": 2}  # the random field gets more seeds than the rest
DEFAULT = Criterion("complete without collision or false completion")


def criterion_for(name: str) -> Criterion:
    return CRITERIA.get(name, DEFAULT)


def failures(m: RunMetrics, c: Criterion) -> list[str]:
    """Why a run misses its criterion ([] when it passes)."""
    out = []
    if m.outcome != c.outcome:
        out.append(f"outcome {m.outcome}")
    if m.collisions:
        out.append(f"{m.collisions} collision(s)")
    if m.false_completion:
        out.append("false completion")
    if c.expect_ebrake and m.ebrake_events == 0:
        out.append("no e-brake")
    limits = [
        ("final position error", m.final_position_error_m, c.max_final_position_error_m),
        ("final heading error", m.final_heading_error_rad, c.max_final_heading_error_rad),
        ("RMS deviation", m.rms_path_deviation_m, c.max_rms_deviation_m),
        ("max deviation", m.max_path_deviation_m, c.max_path_deviation_m),
        ("overshoot", m.overshoot_m, c.max_overshoot_m),
        ("terminal steer reversals", m.terminal_steer_reversals, c.max_terminal_steer_reversals),
    ]
    for label, value, limit in limits:
        if limit is not None and (value is None or value > limit):
            out.append(f"{label} {'n/a' if value is None else f'{value:.2f}'} > {limit:g}")
    return out


class Result(msgspec.Struct, frozen=True):
    """One run: its metrics and its verdict."""

    metrics: RunMetrics
    passed: bool
    why: list[str]


@dataclass(frozen=True)
class Job:
    scenario: Scenario
    planner: str
    seed: int


def jobs(scenarios: Sequence[Scenario], planners: Sequence[str], seeds: int, extra: dict[str, int] | None = None
         ) -> list[Job]:
    extra = extra or {}
    return [Job(sc, p, seed) for sc in scenarios for p in planners for seed in range(seeds + extra.get(sc.name, 0))]


def evaluate(work: Iterable[Job], on_done: Callable[[Job, Result, RunTrace], None] | None = None,
             on_cycle: Callable[[float], None] | None = None) -> list[tuple[Result, RunTrace]]:
    out = []
    for job in work:
        trace = ClosedLoop(job.scenario, job.planner, job.seed).run(on_cycle)
        m = measure(trace, job.scenario)
        why = failures(m, criterion_for(job.scenario.name))
        result = Result(m, not why, why)
        out.append((result, trace))
        if on_done is not None:
            on_done(job, result, trace)
    return out


def real_time_factor(traces: Sequence[RunTrace]) -> float:
    wall = sum(t.wall_s for t in traces)
    return sum(t.sim_s for t in traces) / wall if wall > 0 else math.inf


# --- presentation ----------------------------------------------------------------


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
    for col in ("scenario", "planner", "seed", "outcome", "pass", "time s", "coll", "min clr m", "rms dev m",
                "max dev m", "final m", "final rad", "false compl", "ebrake", "p99 ms", "why not"):
        table.add_column(col, justify="left" if col in ("scenario", "planner", "outcome", "why not") else "right")
    for r in results:
        m = r.metrics
        table.add_row(m.scenario, m.planner, str(m.seed), m.outcome, "[green]pass" if r.passed else "[red]FAIL",
                      _fmt(m.time_s, 1), str(m.collisions), _fmt(m.min_clearance_m), _fmt(m.rms_path_deviation_m),
                      _fmt(m.max_path_deviation_m), _fmt(m.final_position_error_m), _fmt(m.final_heading_error_rad),
                      _fmt(m.false_completion), str(m.ebrake_events), _fmt(m.planner_cycle_p99_ms),
                      "; ".join(r.why))
    return table


PLANNER_COLOURS = {"steerstack": "tab:blue", "dwa": "tab:orange", "pure_pursuit": "tab:green"}


def plot_scenario(scenario: Scenario, traces: Sequence[RunTrace], png: Path) -> Path:
    """World, global path, and the driven path of every run (colour per planner, one line per seed)."""
    import matplotlib

    matplotlib.use("Agg")
    import matplotlib.pyplot as plt

    from deploy.plot import _draw_world  # the recording plot's world drawing, shared

    fig, ax = plt.subplots(figsize=(9, 7))
    notes: list[str] = []
    _draw_world(ax, scenario, notes)
    drawn_path = False
    for tr in traces:
        path = tr.paths.get(tr.final_route_id) or next(iter(tr.paths.values()), None)
        if path is not None and not drawn_path:
            ax.plot(path.x, path.y, "k--", lw=0.8, label="global path")
            drawn_path = True
        for track in tr.actors.values():
            ax.plot([p[0] for p in track], [p[1] for p in track], color="tab:red", lw=0.6, alpha=0.4)
    seen: set[str] = set()
    for tr in traces:
        colour = PLANNER_COLOURS.get(tr.planner, "tab:purple")
        label = tr.planner if tr.planner not in seen else None
        seen.add(tr.planner)
        ax.plot(tr.x, tr.y, color=colour, lw=1.0, alpha=0.8, label=label)
        ax.plot(tr.x[-1:], tr.y[-1:], "o", color=colour, ms=3)
    ax.set_aspect("equal")
    ax.set_xlabel("x [m]")
    ax.set_ylabel("y [m]")
    seeds = sorted({t.seed for t in traces})
    ax.set_title(f"{scenario.name}: seeds {seeds[0]}..{seeds[-1]}" + (f" ({'; '.join(notes)})" if notes else ""))
    ax.legend(loc="best", fontsize=8)
    png.parent.mkdir(parents=True, exist_ok=True)
    fig.savefig(png, dpi=110, bbox_inches="tight")
    plt.close(fig)
    return png


def run_with_progress(work: Sequence[Job], console) -> list[tuple[Result, RunTrace]]:
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    with Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                  console=console, transient=False) as progress:
        task = progress.add_task("runs", total=len(work))

        def done(job: Job, result: Result, trace: RunTrace) -> None:
            progress.update(task, advance=1, description=f"{job.scenario.name} / {job.planner} / seed {job.seed}: "
                                                         f"{result.metrics.outcome}")

        return evaluate(work, on_done=done)


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="steerstack evaluate", description=__doc__.split("\n\n")[0])
    p.add_argument("scenarios", nargs="*", metavar="SCENARIO",
                   help=f"scenario names or .toml paths (default: the suite: {', '.join(SUITE)})")
    p.add_argument("--planner", action="append", choices=PLANNERS,
                   help="local planner (repeat to compare; default steerstack)")
    p.add_argument("--seeds", type=int, default=3, help="seeds 0..N-1 per scenario (default 3)")
    p.add_argument("--json", action="store_true", help="one JSON object per run on stdout, no table")
    p.add_argument("--out", type=Path, default=Path("recordings/eval"), help="where the PNGs go")
    p.add_argument("--results", action="store_true",
                   help="run the suite on all planners and write benchmarks/RESULTS.md")
    return p


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(sys.argv[1:] if argv is None else argv)
    if args.results:
        from benchmarks import results

        return results.main(["--seeds", str(args.seeds)] if args.seeds != 3 else [])
    if args.seeds < 1:
        print("--seeds must be >= 1", file=sys.stderr)
        return 2
    from rich.console import Console

    stream = sys.stderr if args.json else sys.stdout
    console = Console(stderr=args.json, width=None if stream.isatty() else 220)  # a log file gets the whole table
    try:
        scenarios = [load_scenario(s) for s in (args.scenarios or SUITE)]
    except ConfigError as exc:
        print(f"steerstack evaluate: {exc}", file=sys.stderr)
        return 2
    planners = args.planner or ["steerstack"]
    done = run_with_progress(jobs(scenarios, planners, args.seeds), console)
    results = [r for r, _ in done]
    traces = [t for _, t in done]
    if args.json:
        for r in results:
            row = msgspec.to_builtins(r.metrics)
            row.update(passed=r.passed, why=r.why)
            print(msgspec.json.encode(row).decode(), flush=True)
    else:
        console.print(results_table(results))
    for sc in scenarios:
        png = plot_scenario(sc, [t for t in traces if t.scenario == sc.name], args.out / f"{sc.name}.png")
        console.print(f"plot: {png}")
    passed = sum(r.passed for r in results)
    console.print(f"{passed}/{len(results)} runs passed; real-time factor {real_time_factor(traces):.1f}x "
                  f"({sum(t.sim_s for t in traces):.0f} s simulated in {sum(t.wall_s for t in traces):.1f} s)")
    return 0
