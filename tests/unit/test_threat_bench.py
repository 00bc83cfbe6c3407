"""`steerstack bench threat` runs and reports what it timed (its figures are never asserted)."""

import json

from benchmarks import threat_bench


def test_bench_threat_reports_each_part_on_a_200_cell_tile_and_the_planner_ratio(capsys):
    assert threat_bench.main(["--cycles", "3", "--planner-cycles", "2", "--obstacles", "4", "--json"]) == 0
    r = json.loads(capsys.readouterr().out)
    assert r["tile_cells"] == [200, 200] and r["obstacles"] == 4 and r["moving"] == 2 and r["cycles"] == 3
    assert r["danger"] is True  # the obstacles on the centre line are in the corridor
    for part in ("tile", "assess", "cycle", "planner"):
        assert {"p50_ms", "p99_ms", "max_ms"} <= set(r[part])
    assert r["planner"]["cycles"] == 2
    assert 0 <= r["preempted_cycles"] <= 3
    assert r["cycle_unpreempted"] is None or set(r["cycle_unpreempted"]) == {"p50_ms", "p99_ms", "max_ms"}
    assert r["threat_p99_over_planner_p50"] == r["cycle"]["p99_ms"] / r["planner"]["p50_ms"]


def test_perceived_obstacles_follow_the_heading_and_stay_on_the_tile():
    east = threat_bench.perceived_obstacles(0.0, 0.0, 0.0, 1, 5.0)
    north = threat_bench.perceived_obstacles(0.0, 0.0, 1.5707963, 1, 5.0)
    assert (east[0].x, east[0].y) == (3.0, 0.0)
    assert abs(north[0].x) < 1e-6 and abs(north[0].y - 3.0) < 1e-6
    many = threat_bench.perceived_obstacles(0.0, 0.0, 0.0, 50, 5.0)
    assert all(1.5 <= ob.x <= 4.5 and abs(ob.y) <= 4.5 for ob in many)
    assert sum(ob.y == 0.0 for ob in many) == 17  # every third on the centre line
    assert sum(ob.vx != 0.0 or ob.vy != 0.0 for ob in many) == 25
    assert {ob.kind for ob in many} == {"pedestrian", "static"}


def test_bench_threat_refuses_out_of_range_arguments(capsys):
    for argv in (["--obstacles", "101"], ["--cycles", "0"], ["--planner-cycles", "0"]):
        try:
            threat_bench.main(argv)
        except SystemExit as exc:
            assert exc.code == 2
        else:
            raise AssertionError(f"{argv} accepted")
    assert "must be in" in capsys.readouterr().err
