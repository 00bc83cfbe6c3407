"""The "Benchmarks" section of RESULTS.md: the bench figures beside the suite's, in one run, against the targets.

`steerstack evaluate --results` runs, after the suite, the planner bench on its three cases with the compiled
reference (`steerstack bench planner --case all --reference`), the paper case at 1000 candidates
(`--candidates 1000 --reference --cycles 300`) and the threat bench with 20 obstacles (`steerstack bench threat
--obstacles 20`), through their Python entry points (benchmarks/planner_bench.py, benchmarks/threat_bench.py),
and writes each figure with its command and the ratio the target reads (benchmarks/README.md):

- paper cycle p50 <= 0.25 x and p99 <= 0.5 x the reference p50; 1000 candidates p99 <= 10 x the reference p50;
- parking p99 <= 4 x the paper p50; threat (tile + assessment) p99 <= 0.5 x the planner's paper p50;
- on every suite scenario steerstack's planner cycle p99 <= 4 x the bench's paper p50, and every steerstack run
  at least 30 x real time (its simulated over its own wall time).

The figures are the machine's and the moment's (a shared machine's p99 is the scheduler's as much as the
code's); the tests assert none of them.
"""

from __future__ import annotations

import datetime
from typing import Sequence

import numpy as np

from benchmarks.markdown import table

BENCH_BEGIN = "<!-- benchmarks: begin (steerstack evaluate --results) -->"
BENCH_END = "<!-- benchmarks: end -->"

PAPER_P50_PER_REF = 0.25
PAPER_P99_PER_REF = 0.5
MANY_P99_PER_REF = 10.0
PARKING_P99_PER_PAPER_P50 = 4.0
THREAT_P99_PER_PLANNER_P50 = 0.5
SUITE_P99_PER_PAPER_P50 = 4.0
MIN_REAL_TIME = 30.0

PLANNER_CYCLES = 2000
MANY_CANDIDATES, MANY_CYCLES = 1000, 300
THREAT_OBSTACLES, THREAT_CYCLES, THREAT_PLANNER_CYCLES = 20, 2000, 500
SUITE_PLANNER = "steerstack"


def commands(cycles: int = PLANNER_CYCLES, many_cycles: int = MANY_CYCLES, threat_cycles: int = THREAT_CYCLES,
             threat_planner_cycles: int = THREAT_PLANNER_CYCLES) -> dict[str, str]:
    """The command line of each bench as `collect` runs it."""
    def flag(name: str, value: int, default: int) -> str:
        return f" --{name} {value}" if value != default else ""

    return {
        "planner": f"steerstack bench planner --case all --reference{flag('cycles', cycles, 2000)} --json",
        "many": f"steerstack bench planner --candidates {MANY_CANDIDATES} --reference --cycles {many_cycles} --json",
        "threat": f"steerstack bench threat --obstacles {THREAT_OBSTACLES}{flag('cycles', threat_cycles, 2000)}"
                  f"{flag('planner-cycles', threat_planner_cycles, 500)} --json",
    }


def collect(cycles: int = PLANNER_CYCLES, many_cycles: int = MANY_CYCLES, threat_cycles: int = THREAT_CYCLES,
            threat_planner_cycles: int = THREAT_PLANNER_CYCLES) -> dict:
    """Run the benches as their commands do (`commands`); their JSON objects by name."""
    from benchmarks import planner_bench, threat_bench

    reference = planner_bench.Reference()
    cases = [planner_bench.run(planner_bench.BUILDERS[name](25, True), cycles, reference)
             for name in planner_bench.CASES]
    many = planner_bench.run(planner_bench.BUILDERS["paper"](MANY_CANDIDATES, True), many_cycles,
                             planner_bench.Reference())
    threat = threat_bench.run("warehouse_aisle", THREAT_OBSTACLES, threat_cycles, threat_planner_cycles)
    return {"planner": cases, "many": many, "threat": threat,
            "commands": commands(cycles, many_cycles, threat_cycles, threat_planner_cycles)}


def _f(value: float | None, digits: int = 3) -> str:
    return "-" if value is None else f"{value:.{digits}f}"


def _against(value: float, limit: float, at_most: bool = True) -> str:
    met = value <= limit if at_most else value >= limit
    return f"{value:.2f} ({'<=' if at_most else '>='} {limit:g}: {'met' if met else 'NOT met'})"


def suite_rows(results: Sequence, traces: Sequence, paper_p50_ms: float | None) -> list[list[str]]:
    """Per suite scenario, steerstack's runs: planner cycle p50/p99 over every seed's active cycles, p99 over
    the bench's paper p50, and the real-time factor of each run (the slowest against the target)."""
    rows = []
    for name in dict.fromkeys(r.metrics.scenario for r in results):
        runs = [(r, t) for r, t in zip(results, traces)
                if r.metrics.scenario == name and r.metrics.planner == SUITE_PLANNER]
        if not runs:
            continue
        cycles = np.concatenate([np.asarray(t.planner_cycle_ns, float) for _, t in runs]) / 1e6
        p50 = float(np.percentile(cycles, 50)) if cycles.size else None
        p99 = float(np.percentile(cycles, 99)) if cycles.size else None
        rtf = [r.metrics.real_time_factor for r, _ in runs]
        rows.append([
            name, str(len(runs)), _f(p50), _f(p99),
            _against(p99 / paper_p50_ms, SUITE_P99_PER_PAPER_P50) if p99 is not None and paper_p50_ms else "-",
            " / ".join(f"{x:.1f}" for x in rtf), _against(min(rtf), MIN_REAL_TIME, at_most=False),
        ])
    return rows


def evaluator_line(results: Sequence, traces: Sequence) -> str:
    """The evaluator's speed over the suite's steerstack runs: simulated over summed run wall time, the slowest."""
    runs = [(r, t) for r, t in zip(results, traces) if r.metrics.planner == SUITE_PLANNER]
    if not runs:
        return "No suite runs."
    sim, wall = sum(t.sim_s for _, t in runs), sum(t.wall_s for _, t in runs)
    slow = min(runs, key=lambda rt: rt[0].metrics.real_time_factor)[0].metrics
    below = sum(r.metrics.real_time_factor < MIN_REAL_TIME for r, _ in runs)
    return (f"Evaluator: {len(runs)} {SUITE_PLANNER} runs, {sim:.0f} s simulated in {wall:.1f} s of run wall time "
            f"({sim / wall if wall > 0 else float('inf'):.1f}x); slowest run {slow.real_time_factor:.1f}x "
            f"({slow.scenario} seed {slow.seed}); {below} below {MIN_REAL_TIME:g}x.")


def render(bench: dict, results: Sequence, traces: Sequence, suite_command: str) -> str:
    """The section, between its markers: `bench` is `collect`'s, the results and traces the suite's runs."""
    stamp = datetime.datetime.now(datetime.timezone.utc).strftime("%Y-%m-%d %H:%M UTC")
    cmd = bench["commands"]
    by_case = {r["case"]: r for r in bench["planner"]}
    paper = by_case.get("paper")
    paper_p50 = paper["p50_ms"] if paper is not None else None
    planner_rows = []
    for r in bench["planner"] + [bench["many"]]:
        ref = r["reference"]["p50_ms"]
        many = r is bench["many"]
        unpre = r["cycle_unpreempted"]
        if many:
            p50_cell, p99_cell = _f(r["p50_ms"] / ref, 2), _against(r["p99_ms"] / ref, MANY_P99_PER_REF)
        elif r["case"] == "paper":
            p50_cell = _against(r["p50_ms"] / ref, PAPER_P50_PER_REF)
            p99_cell = _against(r["p99_ms"] / ref, PAPER_P99_PER_REF)
        else:
            p50_cell, p99_cell = _f(r["p50_ms"] / ref, 2), _f(r["p99_ms"] / ref, 2)
        if r["case"] == "parking" and paper_p50:
            vs_paper = _against(r["p99_ms"] / paper_p50, PARKING_P99_PER_PAPER_P50)
        elif paper_p50 and not many:
            vs_paper = _f(r["p99_ms"] / paper_p50, 2)
        else:
            vs_paper = "-"
        ratios = r.get("ratios", {})
        cpu = (f"{ratios['cpu_p50_per_reference_cpu_p50']:.2f} / {ratios['cpu_p99_per_reference_cpu_p50']:.2f}"
               if "cpu_p50_per_reference_cpu_p50" in ratios else "-")
        planner_rows.append([
            f"{r['case']}, {r['candidates']}", str(r["steps"]), _f(r["p50_ms"]), _f(r["p99_ms"]), _f(r["max_ms"]),
            _f(unpre["p99_ms"]) if unpre is not None else "-", f"{r['preempted_cycles']}/{r['cycles']}", _f(ref),
            p50_cell, p99_cell, cpu, vs_paper, f"`{cmd['many' if many else 'planner']}`",
        ])
    t = bench["threat"]
    threat_rows = [[
        f"{t['obstacles']} ({t['moving']} moving)", _f(t["tile"]["p50_ms"]), _f(t["assess"]["p50_ms"]),
        _f(t["cycle"]["p50_ms"]), _f(t["cycle"]["p99_ms"]), _f(t["planner"]["p50_ms"]),
        _against(t["threat_p99_over_planner_p50"], THREAT_P99_PER_PLANNER_P50),
        _f(t["cycle"]["p99_ms"] / paper_p50, 2) if paper_p50 else "-", f"`{cmd['threat']}`",
    ]]
    parts = [
        BENCH_BEGIN,
        "## Benchmarks",
        "",
        f"Generated by `{suite_command}` on {stamp}: after the suite's runs, in the same process, each bench "
        "through its Python entry point as its command runs it (`benchmarks/bench_figures.py`); the suite's "
        "figures are its steerstack runs above. Ratios are read against the targets in `benchmarks/README.md`; "
        "a shared machine's p99 is the scheduler's as much as the code's, so the unpreempted p99 (the cycles the "
        "thread was not preempted in) is beside it, and the ratios on this thread's CPU time (what the code cost, "
        "whatever else ran on the core).",
        "",
        "### Planner cycle (`steerstack bench planner`), ms",
        "",
        table(["case, candidates", "steps", "cycle p50", "p99", "max", "unpreempted p99", "preempted",
                "reference p50", "p50 / ref", "p99 / ref", "CPU p50 / p99 over ref CPU p50", "p99 / paper p50",
                "command"], planner_rows),
        "",
        "### Threat core (`steerstack bench threat`), ms",
        "",
        table(["obstacles", "tile p50", "assessment p50", "tile + assessment p50", "p99",
                "planner paper p50 (same run)", "p99 / planner p50", "p99 / planner bench paper p50",
                "command"], threat_rows),
        "",
        f"### Closed loop per suite scenario ({SUITE_PLANNER}; `{suite_command}`)",
        "",
        "Planner cycle over every seed's active cycles, ms; p99 over the planner bench's paper p50 "
        f"({_f(paper_p50)} ms) above; each run's real-time factor (simulated over its own wall time). "
        + evaluator_line(results, traces),
        "",
        table(["scenario", "runs", "cycle p50", "cycle p99", "p99 / paper p50", "real time x per seed",
                "slowest run"], suite_rows(results, traces, paper_p50)),
        BENCH_END,
    ]
    return "\n".join(parts)
