"""The crossing scenarios and their comparison (benchmarks/results.py, `steerstack evaluate --crossings`): a
new crossing driven closed-loop with the baseline threat service, the actor clearance and the time lost the
comparison reports, and its RESULTS.md section kept apart from the others."""

import math

import numpy as np
import pytest

from benchmarks import results
from benchmarks.closed_loop import ClosedLoop, RunTrace
from common.scenario import load_scenario

NEW_CROSSINGS = {"crossing_occluded_van", "crossing_two_pedestrians", "crossing_along_then_across",
                 "crossing_vehicle_45deg", "crossing_kerb_stop"}


def test_the_crossing_scenarios_are_the_suite_scenarios_with_actors():
    names = {sc.name for sc in results.crossing_scenarios()}
    assert names == NEW_CROSSINGS | {"construction_pedestrian", "eval_vehicle_crossing"}


def test_the_occluded_pedestrian_is_perceived_late_and_the_baseline_stops_for_it():
    sc = load_scenario("crossing_occluded_van")
    loop = ClosedLoop(sc, "steerstack", 0, threat="baseline")
    first_seen: list[tuple[float, float]] = []  # (the pedestrian's y, the truck's front x) when first perceived
    on_obstacles = loop.threat.on_obstacles

    def spy(msg, state, age):
        if msg.obstacles and not first_seen:
            truth = loop.vehicle.sim.ground_truth()
            first_seen.append((loop.vehicle.sim.actor_poses()["ped1"][1], truth.x + 3.7))
        return on_obstacles(msg, state, age)

    loop.threat.on_obstacles = spy
    trace = loop.run()
    assert trace.collisions == 0 and trace.mission_state == "COMPLETED"
    (ped_y, front_x), = first_seen
    assert ped_y > -3.1 + 0.05  # hidden by the van while it waited at (23.6, -3.1): seen only once it walked
    assert 23.6 - front_x < 9.0  # ... with the truck already close
    clearance = results.min_actor_clearance(trace, sc)
    assert 0.5 < clearance < 5.0  # it stopped for the pedestrian, who crossed in front of it
    free = ClosedLoop(results.without_actors(sc), "steerstack", 0, threat="baseline").run()
    assert free.mission_state == "COMPLETED" and free.end_s < trace.end_s  # the crossing cost time


def test_min_actor_clearance_is_the_footprint_to_disk_distance_over_the_trace():
    sc = load_scenario("crossing_kerb_stop")  # utility truck: rear axle 0.9 m from the back, 4.8 x 1.9 m
    trace = RunTrace(scenario=sc.name, planner="steerstack", seed=0, x=[0.0, 10.0], y=[0.0, 0.0], psi=[0.0, 0.0])
    trace.actors = {"ped1": [(20.0, -5.0), (14.9, 0.0)]}  # radius 0.3; the front bumper at x + 3.9
    assert results.min_actor_clearance(trace, sc) == pytest.approx(14.9 - 0.3 - 13.9)
    trace.actors = {"ped1": [(20.0, -5.0), (13.0, 0.0)]}  # inside the footprint: touching counts 0
    assert results.min_actor_clearance(trace, sc) == 0.0
    assert results.min_actor_clearance(trace, results.without_actors(sc)) is None


def test_the_comparison_writes_only_its_own_section(tmp_path):
    md = tmp_path / "RESULTS.md"
    results.write_part(md, suite_text="# Closed-loop results\n\nsuite\n")
    generated = f"{results.GENERATED_BEGIN}\nworlds\n{results.GENERATED_END}"
    results.write_part(md, generated_text=generated)
    code = results.crossings_command(["baseline"], 1, 1, md, ["construction_pedestrian"])
    assert code == 0
    text = md.read_text()
    assert text.startswith("# Closed-loop results\n\nsuite\n\n" + generated + "\n\n" + results.CROSSINGS_BEGIN)
    section = text.split(results.CROSSINGS_BEGIN, 1)[1]
    row = next(line for line in section.splitlines() if line.startswith("| construction_pedestrian | baseline |"))
    cells = [c.strip() for c in row.strip("|").split("|")]
    assert cells[2:5] == ["1/1", "0", "1"]  # passes, no collision, the e-brake the scenario expects
    assert float(cells[5]) > 0.0 and float(cells[6]) > 0.0  # time lost to the pedestrian; clearance kept
    results.write_part(md, suite_text="# Closed-loop results\n\nsuite two\n")
    assert md.read_text().count(results.CROSSINGS_BEGIN) == 1 and "suite two" in md.read_text()
    assert results.crossings_command(["baseline"], 1, 1, md, ["eval_u_turn"]) == 2  # no actors: refused
