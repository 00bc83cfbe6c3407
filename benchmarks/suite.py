"""The closed-loop evaluation suite: what to run, how each run is judged, and running it.

Each (scenario, planner, seed) is one lockstep run of the service nodes
(`benchmarks.closed_loop`), measured by `benchmarks.metrics` and judged by
its scenario's `[criteria]` table (`common.scenario.Criteria`; a scenario
without one must complete without collision or false completion). The suite
is every scenario file with such a table (`common.scenario.suite`); the
generated worlds (`generate_worlds`) are `steerstack generate`'s families,
each file with its criteria. Runs may be spread over worker processes
(`evaluate(..., processes=N)`) with the same records as one process.
"""

from __future__ import annotations

import gc
import math
import multiprocessing
import os
from concurrent.futures import ProcessPoolExecutor, as_completed
from contextlib import contextmanager
from dataclasses import dataclass
from pathlib import Path
from typing import Callable, Iterator, Sequence

import msgspec
import numba

from benchmarks.closed_loop import AT_REST_MPS, ClosedLoop, RunTrace
from benchmarks.metrics import RunMetrics, measure
from benchmarks.planners import PLANNERS as PLANNER_REGISTRY
from common.scenario import Criteria, Scenario, load_scenario
from services.mission_manager.core.fsm import RECOVERABLE
from worlds.families import FAMILIES
from worlds.generate import MAX_SEED, generate_world, world_name

PLANNERS = tuple(PLANNER_REGISTRY)


def criteria_of(scenario: Scenario) -> Criteria:
    return scenario.criteria if scenario.criteria is not None else Criteria()


def failures(m: RunMetrics, c: Criteria) -> list[str]:
    """Why a run misses its criterion ([] when it passes)."""
    out = []
    # A blocked world ends in a safe stop before the blockage, or in completion through a replan round it
    # (the replan's obstacle-aware search found a way): both are what the mission manager should do.
    replanned_round = c.outcome == "failed" and m.outcome == "completed" and m.routes > 1
    if m.outcome != c.outcome and not replanned_round:
        out.append(f"outcome {m.outcome}")
    if m.collisions:
        out.append(f"{m.collisions} collision(s)")
    if m.false_completion:
        out.append("false completion")
    if c.expect_ebrake and m.ebrake_events == 0:
        out.append("no e-brake")
    if c.outcome == "failed" and m.outcome == "failed":
        # An expected failure is a safe stop before what blocks the route: the mission failed because the
        # planner held the vehicle for an obstacle ('blocked', or a baseline's 'no_feasible_trajectory'),
        # and the vehicle is at rest.
        if not m.reason.startswith(RECOVERABLE):
            out.append(f"failed for another reason: {m.reason}")
        if m.final_speed_mps >= AT_REST_MPS:
            out.append(f"not at rest ({m.final_speed_mps:.2f} m/s)")
    limits = [
        ("final position error", m.final_position_error_m, c.max_final_position_error_m),
        ("final estimate error", m.final_estimate_error_m, c.max_estimate_position_error_m),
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
    expected_outcome: str = "completed"  # the criteria's outcome ("failed": a blocked world)


@dataclass(frozen=True)
class Job:
    scenario: Scenario
    planner: str
    seed: int
    threat: str = "baseline"


def jobs(scenarios: Sequence[Scenario], planners: Sequence[str], seeds: int, extra_seeds: bool = False,
         threats: Sequence[str] = ("baseline",)) -> list[Job]:
    """Every (scenario, planner, threat, seed); with `extra_seeds`, a scenario's criteria may ask for more seeds."""
    return [Job(sc, p, seed, threat) for sc in scenarios for p in planners for threat in threats
            for seed in range(seeds + (criteria_of(sc).extra_seeds if extra_seeds else 0))]


@contextmanager
def frozen_heap() -> Iterator[None]:
    """What exists now (the imports, the warmed kernels, the run's set-up) frozen out of the garbage collector's
    scans while the block runs, as a service's build is (docs/design.md): a full collection inside a timed
    cycle then scans only the run's own garbage. Unfrozen after, so one run's set-up is freed for the next."""
    gc.collect()
    gc.freeze()
    try:
        yield
    finally:
        gc.unfreeze()


def run_job(job: Job) -> tuple[Result, RunTrace]:
    """One run, measured and judged (what a worker process does with a job)."""
    loop = ClosedLoop(job.scenario, job.planner, job.seed, threat=job.threat)
    with frozen_heap():
        trace = loop.run()
    m = measure(trace, job.scenario)
    criteria = criteria_of(job.scenario)
    why = failures(m, criteria)
    return Result(m, not why, why, criteria.outcome), trace


MAX_JOBS = 256


def worker_count(requested: int) -> int:
    """`--jobs N`: N processes; 0 means one per CPU. Anything else is refused, naming the flag and the range."""
    if not 0 <= requested <= MAX_JOBS:
        raise ValueError(f"--jobs {requested} out of range: 0..{MAX_JOBS} (0: one per CPU, {os.cpu_count()} here)")
    return requested or os.cpu_count() or 1


def _single_threaded_worker() -> None:
    # The planner's kernels spread candidates over the cores (prange). A lockstep run is one core's work: with a
    # process per core more threads only oversubscribe them, and even alone they made the evaluator slower and
    # its timings noisier on a shared machine (eval_golf_course: planner 0.5 s on one thread, 0.9-2.3 s on two).
    # Each candidate writes only its own rows, so the thread count changes no result.
    numba.set_num_threads(1)


@contextmanager
def one_numba_thread() -> Iterator[None]:
    before = numba.get_num_threads()
    _single_threaded_worker()
    try:
        yield
    finally:
        numba.set_num_threads(before)


def evaluate(work: Sequence[Job], on_done: Callable[[Job, Result, RunTrace], None] | None = None,
             processes: int = 1) -> list[tuple[Result, RunTrace]]:
    """Every job's (result, trace), in the order of `work`, whichever process ran it.

    A run depends only on its job (the seed is its only randomness), so spreading runs over `processes`
    worker processes (spawned afresh, not forked: a fork would copy numba's threading state; the compiled
    kernels come from numba's disk cache) gives the same records as one process, wall-clock timings aside.
    Either way the compiled kernels run on one thread per run. `on_done` sees the runs as they finish.
    """
    work = list(work)
    if processes <= 1 or len(work) <= 1:
        out = []
        with one_numba_thread():
            for job in work:
                result, trace = run_job(job)
                out.append((result, trace))
                if on_done is not None:
                    on_done(job, result, trace)
        return out
    done: list[tuple[Result, RunTrace] | None] = [None] * len(work)
    context = multiprocessing.get_context("spawn")
    with ProcessPoolExecutor(max_workers=min(processes, len(work)), mp_context=context,
                             initializer=_single_threaded_worker) as pool:
        futures = {pool.submit(run_job, job): i for i, job in enumerate(work)}
        for future in as_completed(futures):
            i = futures[future]
            done[i] = future.result()
            if on_done is not None:
                on_done(work[i], *done[i])
    return done  # type: ignore[return-value]


def real_time_factor(traces: Sequence[RunTrace]) -> float:
    wall = sum(t.wall_s for t in traces)
    return sum(t.sim_s for t in traces) / wall if wall > 0 else math.inf


def run_with_progress(work: Sequence[Job], console, processes: int = 1) -> list[tuple[Result, RunTrace]]:
    from rich.progress import BarColumn, MofNCompleteColumn, Progress, TextColumn, TimeElapsedColumn

    with Progress(TextColumn("{task.description}"), BarColumn(), MofNCompleteColumn(), TimeElapsedColumn(),
                  console=console, transient=False) as progress:
        task = progress.add_task("runs", total=len(work))

        def done(job: Job, result: Result, trace: RunTrace) -> None:
            progress.update(task, advance=1, description=f"{job.scenario.name} / {job.planner} / seed {job.seed}: "
                                                         f"{result.metrics.outcome}")

        return evaluate(work, on_done=done, processes=processes)


def family_counts(count: int) -> dict[str, int]:
    """`count` generated worlds split over the families in their order (the first ones take the remainder)."""
    if count < 1:
        raise ValueError(f"--generated {count} out of range: at least 1 world")
    n, extra = divmod(count, len(FAMILIES))
    return {family: n + (i < extra) for i, family in enumerate(FAMILIES) if n + (i < extra)}


def generate_worlds(count: int, seed: int, out_dir: Path) -> list[Scenario]:
    """Write `count` worlds of `steerstack generate` (`family_counts`, seed `seed`) to out_dir and load them.

    World i of a family is the same file `steerstack generate --family F --count n --seed S` writes."""
    if not 0 <= seed <= MAX_SEED:
        raise ValueError(f"--seed {seed} out of range: 0..{MAX_SEED}")
    counts = family_counts(count)
    out = Path(out_dir)
    out.mkdir(parents=True, exist_ok=True)
    scenarios = []
    for family, n in counts.items():
        for index in range(n):
            text, _draft = generate_world(family, seed, index)
            path = out / f"{world_name(family, seed, index)}.toml"
            path.write_text(text)
            scenarios.append(load_scenario(path))
    return scenarios


def family_of(scenario_name: str) -> str:
    """The family of a generated world's name (`gen_<family>_<seed>_<index>`), '' for any other scenario."""
    for family in FAMILIES:
        if scenario_name.startswith(f"gen_{family}_"):
            return family
    return ""
