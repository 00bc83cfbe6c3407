"""RESULTS.md's "Benchmarks" section (benchmarks/bench_figures.py): each figure with its command and its
ratio against the target, the suite's per-scenario figures beside them; the benches it runs give what it reads."""

from benchmarks import bench_figures as bf
from benchmarks.closed_loop import RunTrace
from benchmarks.metrics import RunMetrics
from benchmarks.results import write_part
from benchmarks.suite import Result


def metrics(scenario: str, seed: int, real_time_factor: float, planner: str = "steerstack") -> RunMetrics:
    return RunMetrics(scenario=scenario, planner=planner, seed=seed, outcome="completed", time_s=10.0,
                      collisions=0, min_clearance_m=0.5, rms_path_deviation_m=0.01, max_path_deviation_m=0.02,
                      final_position_error_m=0.1, final_heading_error_rad=0.01, final_estimate_error_m=0.1,
                      localization_error_m=0.0, completion_estimate_error_m=None, false_completion=False,
                      ebrake_events=0, planner_cycle_p99_ms=1.0, planner_cycle_p50_ms=1.0, overshoot_m=None,
                      terminal_steer_reversals=0, distance_m=5.0, final_speed_mps=0.0, reason="", sim_time_s=10.0,
                      wall_time_s=10.0 / real_time_factor, real_time_factor=real_time_factor)


def case(name: str, p50: float, p99: float, candidates: int = 25, ref: float = 1.0) -> dict:
    return {"case": name, "candidates": candidates, "steps": 100, "p50_ms": p50, "p99_ms": p99, "max_ms": 2.0,
            "cycle_unpreempted": {"p50_ms": p50, "p99_ms": p99 * 0.5, "max_ms": p99}, "preempted_cycles": 3,
            "cycles": 100, "reference": {"p50_ms": ref, "p99_ms": ref, "max_ms": ref},
            "ratios": {"cpu_p50_per_reference_cpu_p50": p50 * 1.25 / ref,
                       "cpu_p99_per_reference_cpu_p50": p99 * 1.25 / ref}}


BENCH = {
    "planner": [case("paper", 0.2, 0.4), case("parking", 0.3, 1.0), case("dense", 0.1, 0.5)],
    "many": case("paper", 5.0, 12.0, candidates=1000),
    "threat": {"obstacles": 20, "moving": 10, "tile": {"p50_ms": 0.02}, "assess": {"p50_ms": 0.03},
               "cycle": {"p50_ms": 0.05, "p99_ms": 0.1}, "planner": {"p50_ms": 0.25},
               "threat_p99_over_planner_p50": 0.4},
    "commands": bf.commands(),
}


def test_the_section_reads_each_figure_against_its_target_with_its_command():
    results = [Result(metrics("hall", 0, 40.0), True, []), Result(metrics("hall", 1, 25.0), True, []),
               Result(metrics("hall", 0, 5.0, planner="dwa"), True, [])]
    traces = [RunTrace("hall", "steerstack", 0, planner_cycle_ns=[1_000_000] * 50, sim_s=10.0, wall_s=0.25),
              RunTrace("hall", "steerstack", 1, planner_cycle_ns=[1_000_000] * 50, sim_s=10.0, wall_s=0.4),
              RunTrace("hall", "dwa", 0, planner_cycle_ns=[9_000_000] * 50, sim_s=10.0, wall_s=2.0)]
    text = bf.render(BENCH, results, traces, "steerstack evaluate --results")
    assert text.startswith(bf.BENCH_BEGIN) and text.endswith(bf.BENCH_END)
    for command in BENCH["commands"].values():
        assert f"`{command}`" in text
    # paper: 0.2 / 1.0 and 0.4 / 1.0; parking p99 1.0 over the paper's p50 0.2; 1000 candidates 12 / 1.0
    assert "| paper, 25 | 100 | 0.200 | 0.400 | 2.000 | 0.200 | 3/100 | 1.000 | 0.20 (<= 0.25: met) | " \
           "0.40 (<= 0.5: met) | 0.25 / 0.50 | 2.00 |" in text
    assert "| parking, 25 | 100 | 0.300 | 1.000 |" in text and "5.00 (<= 4: NOT met)" in text
    assert "| paper, 1000 |" in text and "12.00 (<= 10: NOT met)" in text
    # threat: 0.1 / 0.25 in its own run; 0.1 / the planner bench's paper 0.2
    assert "| 20 (10 moving) | 0.020 | 0.030 | 0.050 | 0.100 | 0.250 | 0.40 (<= 0.5: met) | 0.50 |" in text
    # the suite, steerstack's runs only: 1 ms cycles over the paper's 0.2 ms, the slower of 40x and 25x
    assert "| hall | 2 | 1.000 | 1.000 | 5.00 (<= 4: NOT met) | 40.0 / 25.0 | 25.00 (>= 30: NOT met) |" in text
    # 2 x 10 s simulated in 10/40 + 10/25 s
    assert "Evaluator: 2 steerstack runs, 20 s simulated in 0.7 s of run wall time (30.8x); slowest run 25.0x " \
           "(hall seed 1); 1 below 30x." in text


def test_rewriting_the_suite_keeps_the_benchmarks_section(tmp_path):
    md = tmp_path / "RESULTS.md"
    section = f"{bf.BENCH_BEGIN}\n## Benchmarks\n\nfigures\n{bf.BENCH_END}"
    write_part(md, suite_text="# Closed-loop results\n\nsuite one\n", benches_text=section)
    write_part(md, suite_text="# Closed-loop results\n\nsuite two\n")
    text = md.read_text()
    assert "suite two" in text and "suite one" not in text and text.count(bf.BENCH_BEGIN) == 1
    assert "figures" in text


def test_the_benches_give_what_the_section_reads():
    bench = bf.collect(cycles=3, many_cycles=2, threat_cycles=3, threat_planner_cycles=3)
    assert [r["case"] for r in bench["planner"]] == ["paper", "parking", "dense"]
    assert bench["many"]["candidates"] == 1000 and bench["threat"]["obstacles"] == 20
    assert bench["commands"]["planner"] == "steerstack bench planner --case all --reference --cycles 3 --json"
    text = bf.render(bench, [], [], "steerstack evaluate --results")
    assert "### Planner cycle" in text and "### Threat core" in text


def test_results_on_the_suite_writes_the_benchmarks_section_beside_it(tmp_path, monkeypatch):
    import functools

    from benchmarks import results
    from tests import factories as F

    lane = tmp_path / "lane.toml"
    lane.write_text(F.amr_drive_toml("lane", length=3.0, criteria="a short lane"))
    monkeypatch.setattr(results, "suite", lambda: [str(lane)])
    monkeypatch.setattr(bf, "collect", functools.partial(bf.collect, cycles=3, many_cycles=2, threat_cycles=3,
                                                         threat_planner_cycles=3))
    md = tmp_path / "RESULTS.md"
    assert results.main(["--seeds", "1", "--out", str(md), "--plots", str(tmp_path / "plots")]) == 0
    text = md.read_text()
    assert text.startswith("# Closed-loop results") and text.count(bf.BENCH_BEGIN) == 1
    section = text.split(bf.BENCH_BEGIN, 1)[1]
    assert "Generated by `steerstack evaluate --results --seeds 1`" in section
    assert "| lane | 1 |" in section  # steerstack's one run of the suite's one scenario
