"""`steerstack evaluate --jobs N`: the runs spread over worker processes give the records one process gives."""

import dataclasses

import msgspec
import pytest

from benchmarks.evaluate import main
from benchmarks.suite import evaluate, jobs, worker_count
from common.scenario import load_scenario
from tests import factories as F

POST = """
[[world.circles]]
x = 1.8
y = 0.9
radius_m = 0.1
"""

# Wall-clock readings: the only fields that may differ between two executions of the same run.
TIMING_METRICS = ("wall_time_s", "real_time_factor", "planner_cycle_p99_ms", "planner_cycle_p50_ms")
TIMING_TRACE = ("wall_s", "planner_cycle_ns")


def short_scenarios(tmp_path):
    out = []
    for name, length, end_y, extra in (("short_straight", 2.5, 0.0, ""), ("short_jog", 3.0, 0.5, POST)):
        p = tmp_path / f"{name}.toml"
        p.write_text(F.amr_drive_toml(name, length=length, end_y=end_y, limit_s=15.0, bounds=(-1.0, -2.0, 8.0, 2.0),
                                      extra=extra, noise="indoor", criteria="a short drive"))
        out.append(load_scenario(p))
    return out


def without_timings(result, trace):
    metrics = msgspec.structs.replace(result.metrics, **{f: 0.0 for f in TIMING_METRICS})
    return msgspec.structs.replace(result, metrics=metrics), dataclasses.replace(
        trace, **{f: type(getattr(trace, f))() for f in TIMING_TRACE})


def test_two_processes_give_the_records_of_one_in_the_same_order(tmp_path):
    work = jobs(short_scenarios(tmp_path), ["steerstack"], seeds=2)
    one = evaluate(work, processes=1)
    two = evaluate(work, processes=2)
    assert [(r.metrics.scenario, r.metrics.seed) for r, _ in two] == [
        ("short_straight", 0), ("short_straight", 1), ("short_jog", 0), ("short_jog", 1)]
    assert [without_timings(*run) for run in two] == [without_timings(*run) for run in one]
    assert all(r.metrics.outcome == "completed" for r, _ in one)  # the runs did something worth comparing
    assert len({r.metrics.final_position_error_m for r, _ in one}) == 4  # and the seeds differ


def test_jobs_zero_is_one_per_cpu_and_out_of_range_is_refused(capsys, monkeypatch):
    monkeypatch.setattr("os.cpu_count", lambda: 6)
    assert worker_count(0) == 6 and worker_count(3) == 3
    with pytest.raises(ValueError, match=r"--jobs -1 out of range: 0\.\.256"):
        worker_count(-1)
    assert main(["--jobs", "-2"]) == 2
    assert "--jobs -2 out of range" in capsys.readouterr().err
