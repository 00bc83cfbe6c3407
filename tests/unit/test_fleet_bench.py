"""`steerstack bench fleet`'s own arithmetic, on hand-computed values (benchmarks/README.md defines a
missed cycle); the world and descriptor it generates load. No timing is asserted."""

from __future__ import annotations

import os
from pathlib import Path

import pytest

from benchmarks.fleet_bench import (
    FLEET_VIZ_HZ,
    cpu_share,
    fleet_descriptor,
    fleet_scenario,
    lane_length_m,
    loop_stats_in,
    max_gap_ns,
    missed_cycles,
    proc_cpu_ticks,
    schedstat_ns,
    summarize_loops,
    wait_share,
    within_tick_steps,
)
from common.periodic import advance
from common.scenario import load_scenario
from deploy.descriptor import load_descriptor

MS = 1_000_000
PERIOD = 100 * MS


def test_a_periodic_stream_misses_nothing_whatever_its_phase_and_jitter():
    assert missed_cycles([10 * MS + k * PERIOD for k in range(10)], PERIOD, 0, 1000 * MS) == 0
    assert missed_cycles([95 * MS + k * PERIOD for k in range(10)], PERIOD, 0, 1000 * MS) == 0
    # 40 ms late once (under half a period): its slot [60, 160) ms still holds it
    assert missed_cycles([10 * MS, 150 * MS, 210 * MS, 310 * MS], PERIOD, 0, 400 * MS) == 0


def test_missing_cycles_are_the_empty_slots():
    # slots laid from 10 ms: [-40, 60), [60, 160), ...; the cycles due at 310 and 410 ms never came
    stamps = [10, 110, 210, 520, 610, 710, 810, 910]
    assert missed_cycles([s * MS for s in stamps], PERIOD, 0, 1000 * MS) == 2
    assert max_gap_ns([s * MS for s in stamps], 0, 1000 * MS) == 310 * MS
    # a loop that needs 140 ms a cycle: 7 outputs in 10 periods
    assert missed_cycles([k * 140 * MS for k in range(7)], PERIOD, 0, 1000 * MS) == 3
    # a stream that stops after three cycles misses the other seven; one that never came misses all ten
    assert missed_cycles([10 * MS, 110 * MS, 210 * MS], PERIOD, 0, 1000 * MS) == 7
    assert missed_cycles([], PERIOD, 0, 1000 * MS) == 10
    # stamps outside the window do not count
    assert missed_cycles([-50 * MS, 1200 * MS], PERIOD, 0, 1000 * MS) == 10


def test_missed_cycles_refuses_a_bad_period_or_window():
    with pytest.raises(ValueError, match="period_ns"):
        missed_cycles([1], 0, 0, 10)
    with pytest.raises(ValueError, match="window"):
        missed_cycles([1], PERIOD, 10, 10)


def test_cpu_ticks_from_a_proc_stat_line_with_a_difficult_command_name():
    # fields 14 and 15 (utime 250, stime 75) counted after the last ')', the name holding spaces and ')'
    line = "1234 (my (weird) proc) S 1 1234 1234 0 -1 4194560 100 0 0 0 250 75 0 0 20 0 3 0 5000 1000 200\n"
    assert proc_cpu_ticks(line) == 325
    with open(f"/proc/{os.getpid()}/stat") as f:
        assert proc_cpu_ticks(f.read()) >= 0


def test_cpu_share_is_cpu_seconds_over_wall_seconds():
    assert cpu_share(1000, 1600, 10.0, 100) == pytest.approx(0.6)  # 6 s of CPU in 10 s
    assert cpu_share(0, 2000, 10.0, 100) == pytest.approx(2.0)  # two cores busy
    with pytest.raises(ValueError, match="wall_s"):
        cpu_share(0, 1, 0.0, 100)


def test_run_and_runqueue_wait_from_a_thread_schedstat():
    assert schedstat_ns("65952579 40935240 52\n") == (65952579, 40935240)
    with open(f"/proc/thread-self/schedstat") as f:
        run, wait = schedstat_ns(f.read())
    assert run > 0 and wait >= 0


def test_runqueue_wait_share_sums_the_threads_alive_at_both_ends():
    start = {1: 0, 2: 1_000_000_000, 3: 5}  # thread 3 ended inside the window
    end = {1: 500_000_000, 2: 2_500_000_000, 4: 9_000_000_000}  # thread 4 started inside it
    # threads 1 and 2 waited 0.5 s + 1.5 s in 10 s: 0.2 of a core
    assert wait_share(start, end, 10.0) == pytest.approx(0.2)
    assert wait_share({}, {}, 1.0) == 0.0
    with pytest.raises(ValueError, match="wall_s"):
        wait_share(start, end, 0.0)


def test_one_vehicles_share_of_a_tick_is_the_stamp_step_to_the_next_vehicle():
    stamps = {"a": [0, 100 * MS], "b": [300_000, 100 * MS + 500_000], "c": [80 * MS]}
    # a -> b: 0.3 ms and 0.5 ms; b -> c: 79.7 ms is more than half a period: not the same tick
    assert within_tick_steps(stamps, ["a", "b", "c"], PERIOD) == [300_000, 500_000]


def _stats_line(t_s: int, missed: int, p99: float) -> str:
    return ('{"service": "threat", "loop": "threat-loop", "ticks": 100, "missed": %d, "tick_p50_ms": 5.0, '
            '"tick_p99_ms": %s, "tick_max_ms": %s, "event": "loop_stats", "timestamp": "2026-01-01T00:00:%02d.000000Z"}'
            % (missed, p99, p99, t_s))


def test_loop_stats_count_only_intervals_inside_the_window():
    log = "\n".join(["not json", _stats_line(10, 5, 90.0), _stats_line(20, 1, 30.0), _stats_line(30, 2, 40.0),
                     _stats_line(40, 7, 99.0)])
    t0 = 1767225600 * 10**9  # 2026-01-01T00:00:00Z
    inside = loop_stats_in(log, t0 + 15 * 10**9, t0 + 35 * 10**9)
    # the 20 s line began at 10 s (before the window), the 40 s one ends after it: only the 30 s one
    assert [r["missed"] for r in inside] == [2]
    both = loop_stats_in(log, t0 + 10 * 10**9, t0 + 30 * 10**9)
    assert summarize_loops(both) == {"threat-loop": {"span_s": 20.0, "ticks": 200, "missed": 3, "tick_p50_ms": 5.0,
                                                     "tick_p99_ms": 40.0, "tick_max_ms": 40.0}}


def test_the_generated_world_and_descriptor_load(tmp_path):
    path = tmp_path / "fleet_bench.toml"
    vehicles = [f"v{i:02d}" for i in range(1, 21)]
    path.write_text(fleet_scenario(vehicles, 60.0, obstacles=20))
    sc = load_scenario(path)
    assert sc.vehicle_ids() == vehicles
    length = lane_length_m(60.0)
    assert length >= 1.2 * (60.0 + 60.0)  # outlasts the start and the window at the AMR's top speed
    for k, v in enumerate(vehicles):  # each its own lane, 3 m apart, and its own pedestrians beside it
        view = sc.for_vehicle(v)
        assert (view.start.x, view.start.y) == (0.0, 3.0 * k)
        assert [list(w) for w in view.mission.waypoints] == [[0.0, 3.0 * k], [length, 3.0 * k]]
        assert len(view.actors) == 20 and {a.path[0][1] for a in view.actors} == {3.0 * k - 1.5, 3.0 * k + 1.5}
        assert min(a.path[0][0] for a in view.actors) == 5.0 and max(a.path[0][0] for a in view.actors) == 9.0
    desc_path = tmp_path / "fleet.toml"
    desc_path.write_text(fleet_descriptor(vehicles, path))
    desc = load_descriptor(desc_path)
    assert desc.vehicles == vehicles and len(desc.process) == 6
    assert all(desc.vehicles_of(p) == vehicles for p in desc.process)
    (mm,) = [p for p in desc.process if p.name == "mission_manager"]
    assert mm.args == ["--autostart"]
    assert [p.args for p in desc.process if p.name == "recorder"] == [["--viz-hz", "0"]]  # as fleet.toml
    desc_path.write_text(fleet_descriptor(vehicles, path, ("recorder", "threat"), viz_hz=2.5))
    assert [(p.name, p.args, p.scheduling) for p in load_descriptor(desc_path).process] == [
        ("recorder", ["--viz-hz", "2.5"], "background"), ("threat", [], "realtime")]


def test_the_bench_records_as_the_shipped_fleet_descriptor_does():
    shipped = load_descriptor(Path(__file__).resolve().parents[2] / "deploy" / "descriptors" / "fleet.toml")
    (recorder,) = [p for p in shipped.process if p.name == "recorder"]
    assert recorder.args == ["--viz-hz", f"{FLEET_VIZ_HZ:g}"]


def test_the_loops_own_count_of_missed_slots():
    # on time: the next slot follows, nothing missed
    assert advance(1.0, 1.001, 1.01, 0.1) == (pytest.approx(1.1), 0)
    # started 0.15 s after its slot (more than a period): this tick is missed
    assert advance(1.0, 1.15, 1.16, 0.1) == (pytest.approx(1.1), 1)
    # a 0.35 s tick from its slot at 0.3: slots 0.4 and 0.5 are more than a period late at 0.65, skipped;
    # the schedule restarts at 0.65 (the next tick stands in for the slot at 0.6)
    assert advance(0.3, 0.3, 0.65, 0.1) == (pytest.approx(0.65), 2)
    # a tick that overran by less than a period: the next one runs at once to catch up, nothing missed
    assert advance(0.3, 0.3, 0.48, 0.1) == (pytest.approx(0.4), 0)
