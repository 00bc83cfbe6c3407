"""RESULTS.md's two writers (the suite, the generated worlds) each replace only their own part; the judge of
an expected failure; the generated worlds' split over the families."""

from benchmarks.metrics import RunMetrics
from benchmarks.results import GENERATED_BEGIN, GENERATED_END, write_part
from benchmarks.suite import failures, family_counts, family_of
from common.scenario import Criteria


def metrics_with(**fields) -> RunMetrics:
    base = dict(scenario="s", planner="steerstack", seed=0, outcome="completed", time_s=10.0, collisions=0,
                min_clearance_m=0.5, rms_path_deviation_m=0.01, max_path_deviation_m=0.02,
                final_position_error_m=0.1, final_heading_error_rad=0.01, final_estimate_error_m=0.1,
                localization_error_m=0.0, completion_estimate_error_m=None, false_completion=False, ebrake_events=0,
                planner_cycle_p99_ms=1.0, planner_cycle_p50_ms=0.5, overshoot_m=None, terminal_steer_reversals=0,
                distance_m=5.0, final_speed_mps=0.0, reason="", sim_time_s=10.0, wall_time_s=0.5,
                real_time_factor=20.0)
    return RunMetrics(**{**base, **fields})


def generated(text: str) -> str:
    return f"{GENERATED_BEGIN}\n## Generated worlds\n\n{text}\n{GENERATED_END}"


def test_the_suite_and_the_generated_section_keep_each_other(tmp_path):
    md = tmp_path / "RESULTS.md"
    write_part(md, suite_text="# Closed-loop results\n\nsuite one\n")
    write_part(md, generated_text=generated("worlds one"))
    write_part(md, suite_text="# Closed-loop results\n\nsuite two\n")
    assert md.read_text() == "# Closed-loop results\n\nsuite two\n\n" + generated("worlds one") + "\n"
    write_part(md, generated_text=generated("worlds two"))
    text = md.read_text()
    assert "suite two" in text and "worlds two" in text and "worlds one" not in text
    assert text.count(GENERATED_BEGIN) == 1


def test_a_generated_section_alone_makes_a_file(tmp_path):
    md = tmp_path / "RESULTS.md"
    write_part(md, generated_text=generated("worlds"))
    assert md.read_text() == generated("worlds") + "\n"


def test_an_expected_failure_passes_only_as_a_safe_stop_for_an_obstacle():
    blocked = Criteria("t", outcome="failed")
    safe = dict(outcome="failed", final_speed_mps=0.0)
    assert failures(metrics_with(**safe, reason="blocked: 3 replans"), blocked) == []
    assert failures(metrics_with(**safe, reason="no_feasible_trajectory for > 10 s after 3 replans"), blocked) == []
    assert failures(metrics_with(**safe, reason="plan r1 unanswered for > 5 s"), blocked) == [
        "failed for another reason: plan r1 unanswered for > 5 s"]
    assert failures(metrics_with(outcome="failed", final_speed_mps=0.3, reason="blocked"), blocked) == [
        "not at rest (0.30 m/s)"]
    assert failures(metrics_with(outcome="collision", collisions=1, final_speed_mps=0.0, reason="blocked"),
                    blocked) == ["outcome collision", "1 collision(s)"]


def test_generated_worlds_split_evenly_over_the_families_in_order():
    counts = family_counts(200)
    assert sum(counts.values()) == 200 and set(counts.values()) == {28, 29}
    assert list(counts)[:4] == ["posts", "pallets", "pedestrians", "doorways"] and counts["posts"] == 29
    assert family_counts(21) == dict.fromkeys(counts, 3)
    assert family_of("gen_curved_goals_0_12") == "curved_goals" and family_of("warehouse_aisle") == ""


def test_the_generated_section_counts_per_family_what_the_targets_ask():
    from benchmarks.closed_loop import RunTrace
    from benchmarks.results import render_generated
    from benchmarks.suite import Result

    runs = [
        Result(metrics_with(scenario="gen_posts_0_0"), True, []),
        Result(metrics_with(scenario="gen_posts_0_1", outcome="timeout", real_time_factor=4.0), False,
               ["outcome timeout"]),
        Result(metrics_with(scenario="gen_blocked_0_0", outcome="failed", reason="blocked: no way round"), True, [],
               "failed"),
        Result(metrics_with(scenario="gen_blocked_0_0", planner="dwa", outcome="collision", collisions=1), False,
               ["outcome collision", "1 collision(s)"], "failed"),
    ]
    traces = [RunTrace(r.metrics.scenario, r.metrics.planner, 0, sim_s=10.0, wall_s=0.5) for r in runs]
    text = render_generated(runs, traces, 2, 0, 1, "steerstack evaluate --generated 2 --seed 0 --results")
    assert text.startswith(GENERATED_BEGIN) and text.endswith(GENERATED_END)
    assert "`steerstack evaluate --generated 2 --seed 0 --results`" in text
    assert "| steerstack | 3 | 1/2 (50.0%) | 0 | 1/1 (100.0%) | 1 | 4.0x (gen_posts_0_1 seed 0) |" in text
    assert "| dwa | 1 | - | 1 | 0/1 (0.0%) | 0 |" in text
    assert "| posts | steerstack | 2 | 1/2 (50.0%) | 0 | - | 1 |" in text
    assert "| blocked | steerstack | 1 | - | 0 | 1/1 (100.0%) | 0 |" in text
    assert "### Failing runs (2)" in text and "| gen_blocked_0_0 | dwa | 0 | collision |" in text
