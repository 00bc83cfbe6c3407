"""One lockstep fleet run (benchmarks/fleet_closed_loop.py): two AMRs meet head-on in one aisle."""

from benchmarks.fleet_closed_loop import FleetClosedLoop
from common.scenario import load_scenario
from services.mission_manager.core import COMPLETED


def test_a_head_on_meeting_completes_both_missions_with_one_waiting_and_no_contact():
    sc = load_scenario("fleet_aisle_headon")
    loop = FleetClosedLoop(sc, "steerstack", seed=0)
    result = loop.run()
    by_id = {v.vehicle: v for v in result.vehicles}
    assert [v.outcome for v in result.vehicles] == [COMPLETED, COMPLETED]
    assert result.vehicle_contacts == 0 and all(v.collisions == 0 for v in result.vehicles)
    assert result.min_vehicle_clearance_m > 0.5
    assert by_id["amr1"].yield_s == 0.0 and by_id["amr2"].yield_s > 0.0  # amr1 reserved the aisle first
    assert by_id["amr2"].end_s > by_id["amr1"].end_s
    assert result.passed(sc.criteria)
    # Each simulator saw the other vehicle: its disks reached the threat node's perception.
    assert loop.members["amr2"].vehicle.sim.others[0].id == "amr1"
