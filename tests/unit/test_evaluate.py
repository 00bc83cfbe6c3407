"""The evaluator on scenarios whose answers are known by construction (short runs, a few s of sim time)."""

import json

import pytest

from benchmarks.closed_loop import run
from benchmarks.evaluate import main
from benchmarks.suite import failures
from common.scenario import Criteria
from benchmarks.metrics import measure
from common.scenario import load_scenario
from tests import factories as F

WALL = """
[[world.polygons]]
points = [[4.0, -1.5], [4.3, -1.5], [4.3, 1.5], [4.0, 1.5]]
"""


def scenario(tmp_path, name, length=4.0, limit=30.0, extra=""):
    p = tmp_path / f"{name}.toml"
    p.write_text(F.amr_drive_toml(name, length=length, limit_s=limit, extra=extra))
    return load_scenario(p)


@pytest.fixture(scope="module")
def corridor_run(tmp_path_factory):
    sc = scenario(tmp_path_factory.mktemp("corridor"), "corridor")
    return sc, run(sc, "steerstack", seed=0)


def test_straight_empty_corridor_without_noise_has_zero_deviation_and_completes(corridor_run):
    sc, trace = corridor_run
    m = measure(trace, sc)
    assert m.outcome == "completed" and not m.false_completion
    assert m.collisions == 0 and m.ebrake_events == 0
    assert m.rms_path_deviation_m < 0.01 and m.max_path_deviation_m < 0.01
    assert m.final_heading_error_rad < 0.01
    assert m.min_clearance_m > 0.8  # the west bound 0.85 m behind the rear bumper at the start
    assert m.planner_cycle_p99_ms > 0.0 and m.real_time_factor > 0.0  # measured; their size is a bench's business
    assert m.time_s < 30.0 and trace.completion_s == m.time_s


def test_the_run_is_reproducible_for_a_seed(corridor_run):
    sc, first = corridor_run
    again = run(sc, "steerstack", seed=0)
    assert again.x == first.x and again.y == first.y and again.end_s == first.end_s


@pytest.mark.parametrize("planner", ["steerstack", "pure_pursuit"])
def test_wall_across_the_path_blocks_without_collision(tmp_path, planner):
    sc = scenario(tmp_path, "wall", length=8.0, limit=25.0, extra=WALL)
    m = measure(run(sc, planner, seed=0), sc)
    assert m.collisions == 0 and m.min_clearance_m > 0.0
    assert m.outcome in ("failed", "timeout")
    assert not m.false_completion
    assert m.final_position_error_m > 3.0  # still in front of the wall, 4 m from the goal


def test_criterion_names_what_a_run_missed(corridor_run):
    sc, trace = corridor_run
    m = measure(trace, sc)
    assert failures(m, Criteria("t", max_final_position_error_m=5.0)) == []
    why = failures(m, Criteria("t", outcome="failed", max_final_position_error_m=0.0, expect_ebrake=True))
    assert why[0] == "outcome completed" and "no e-brake" in why and why[-1].startswith("final position error")


def test_cli_json_prints_one_object_per_run(tmp_path, capsys):
    sc = scenario(tmp_path, "short", length=2.0, limit=20.0)
    assert main([sc.source, "--planner", "dwa", "--seeds", "2", "--json", "--out", str(tmp_path)]) == 0
    rows = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert [r["seed"] for r in rows] == [0, 1]
    required = {"scenario", "planner", "seed", "outcome", "time_s", "collisions", "min_clearance_m",
                "rms_path_deviation_m", "max_path_deviation_m", "final_position_error_m", "final_heading_error_rad",
                "false_completion", "ebrake_events", "planner_cycle_p99_ms"}
    assert required <= rows[0].keys()
    assert rows[0]["planner"] == "dwa" and rows[0]["outcome"] == "completed"
    assert (tmp_path / "short.png").stat().st_size > 0
