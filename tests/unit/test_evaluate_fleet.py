"""`steerstack evaluate` given a fleet file ([[fleet]], no single mission) among single-vehicle scenarios: the
fleet runs in its lockstep loop and gives one JSON record per vehicle; every line on stdout parses."""

import json

from benchmarks.evaluate import main
from tests import factories as F

# Two AMRs on parallel lanes 3 m apart, 4 m each: their routes never meet, so right of way holds nobody.
FLEET = """
name = "two_lanes"
vehicle = "warehouse_amr"
time_limit_s = 30.0
sdf_resolution_m = 0.05
sdf_size_cells = 200
inflation_m = 0.3

[world]
bounds = [-1.0, -1.5, 7.0, 4.5]

[[fleet]]
id = "amr1"
start = { x = 0.0, y = 0.0, psi = 0.0 }
mission = { waypoints = [[0.0, 0.0], [4.0, 0.0, 0.0]], context = "precision_arrival" }

[[fleet]]
id = "amr2"
start = { x = 0.0, y = 3.0, psi = 0.0 }
mission = { waypoints = [[0.0, 3.0], [4.0, 3.0, 0.0]], context = "precision_arrival" }

[noise]
profile = "none"

[criteria]
what = "two short lanes side by side: both complete"
"""


def test_a_fleet_file_is_evaluated_in_the_fleet_loop_with_one_record_per_vehicle(tmp_path, capsys):
    fleet = tmp_path / "two_lanes.toml"
    fleet.write_text(FLEET)
    single = tmp_path / "lane.toml"
    single.write_text(F.amr_drive_toml("lane", length=4.0))
    assert main([str(single), str(fleet), "--seeds", "1", "--json", "--out", str(tmp_path / "plots")]) == 0
    out = capsys.readouterr()
    rows = [json.loads(line) for line in out.out.splitlines()]  # every stdout line is one JSON object
    singles = [r for r in rows if not r.get("fleet")]
    fleets = [r for r in rows if r.get("fleet")]
    assert [r["scenario"] for r in singles] == ["lane"] and singles[0]["outcome"] == "completed"
    assert [(r["scenario"], r["vehicle"], r["seed"]) for r in fleets] == [("two_lanes", "amr1", 0),
                                                                          ("two_lanes", "amr2", 0)]
    for r in fleets:
        assert r["outcome"] == "completed" and r["passed"] and r["why"] == []
        assert r["collisions"] == 0 and r["vehicle_contacts"] == 0 and r["fleet_vehicles"] == 2
        assert r["min_vehicle_clearance_m"] > 2.0  # the lanes 3 m apart, less the AMRs' half-widths
        assert r["real_time_factor"] > 0.0 and r["planner"] == "steerstack"
    assert "fleet: 1/1 runs passed" in out.err


def test_only_a_fleet_file_gives_only_its_records(tmp_path, capsys):
    fleet = tmp_path / "two_lanes.toml"
    fleet.write_text(FLEET)
    assert main([str(fleet), "--seeds", "1", "--json"]) == 0
    rows = [json.loads(line) for line in capsys.readouterr().out.splitlines()]
    assert [r["vehicle"] for r in rows] == ["amr1", "amr2"] and all(r["fleet"] for r in rows)
