"""Partitions and faults between a vehicle and an edge host (network namespaces, deploy/netns.py).

Each test starts the shipped site descriptor in its own namespaces (the `netns_site` fixture), with
the link proxy (deploy/link_proxy.py) between the vehicle router and the edge router, and breaks
something: the link, a process, the edge router. The assertions are behaviour; the times measured
are printed (pytest -s) and are figures for docs/deploy.md, never thresholds.
"""

from __future__ import annotations

import time

import pytest

from common import keys
from recording.readback import read_messages, summary
from services.local_planner.node import StalenessLimits
from tests.distributed.faults import (
    DRIVING_MPS,
    STOPS_VEHICLE,
    SERVICES,
    STOPPED_MPS,
    ensure_driving,
    kill_and_restart,
    table,
)
from tests.distributed.site import mission, speed, vehicle_tokens

pytestmark = [pytest.mark.distributed, pytest.mark.timeout(420)]

CUT_S = 10.0
# The local planner's command age limit: a cut longer than it stops the vehicle (stale_command).
COMMAND_TIMEOUT_S = StalenessLimits().command_timeout_s
LOOP = {"vehicle_sim", "threat", "local_planner"}
# What the vehicle's safety loop publishes: its recording must hold every one of them, cut or not.
LOOP_KEYS = [t.for_vehicle("amr1") for t in (keys.STATE, keys.SDF, keys.TRAJECTORY, keys.PLANNER_STATUS)]
STALE = {"stale_state", "stale_sdf", "no_sdf"}


def no_gap(mcap: str) -> dict[str, int]:
    """Messages missing (by the publishers' sequence numbers) per safety-loop key of a recording."""
    topics = {t.key: t for t in summary(mcap).topics}
    missing = {k: k not in topics for k in LOOP_KEYS}
    assert not any(missing.values()), f"keys never recorded: {[k for k, m in missing.items() if m]}"
    return {k: topics[k].dropped or 0 for k in LOOP_KEYS}


def status_reason(snap: dict) -> str:
    return snap["latest"].get("status", {}).get("reason", "")


def settled(site) -> dict:
    """After a fault: the edge's mission either drives on / completed, or failed by policy."""
    snap = site.wait_for(
        "edge", lambda s: mission(s).get("state") in ("COMPLETED", "FAILED")
        or (mission(s).get("state") == "ACTIVE" and str(mission(s).get("substate")).startswith("EXECUTING")), 60.0)
    assert snap is not None, "the mission neither went on nor ended after the fault"
    return mission(snap)


def test_a_cut_link_leaves_the_vehicle_on_its_route_and_the_edge_sees_it_go(netns_site):
    site = netns_site
    assert site.call("edge", "mission")["accepted"]
    assert ensure_driving(site), "the vehicle never started driving"
    before = site.poll("vehicle")["counts"]["status"]
    site.proxy.send("cut")
    t_cut = time.monotonic()
    edge_lost_vehicle_after = None
    vehicle_loop_up, drove_past_the_lease, stale_command_stop = True, False, None
    while time.monotonic() - t_cut < CUT_S:
        edge, veh = site.poll("edge"), site.poll("vehicle")
        t = time.monotonic() - t_cut
        if edge_lost_vehicle_after is None and not vehicle_tokens(edge):
            edge_lost_vehicle_after = t
        vehicle_loop_up &= vehicle_tokens(veh) == LOOP
        # Past the edge's 1 s lease, before the mission's commands are older than the planner's limit: still
        # driving the route it had, on its own safety loop.
        if 1.5 < t < COMMAND_TIMEOUT_S - 0.5 and speed(veh) > DRIVING_MPS:
            drove_past_the_lease = True
        # Then the commands are stale: the planner stops the vehicle, keeping its route.
        if stale_command_stop is None and status_reason(veh) == "stale_command":
            stale_command_stop = t
        time.sleep(0.2)
    during = site.poll("vehicle")["counts"]["status"] - before
    site.proxy.send("heal")
    t_heal = time.monotonic()
    relinked = site.wait_for("edge", lambda s: vehicle_tokens(s) == LOOP, 30.0)
    relinked_after = time.monotonic() - t_heal

    assert edge_lost_vehicle_after is not None, "the edge never saw the vehicle's liveliness drop"
    assert vehicle_loop_up, "a safety-loop service dropped off the vehicle's own router during the cut"
    assert during > 0, "the local planner stopped cycling during the cut"
    assert drove_past_the_lease, "the vehicle did not keep driving its route once the edge was gone"
    assert stale_command_stop is not None, "the vehicle did not stop once the mission's commands went stale"
    assert site.wait_for("vehicle", lambda s: status_reason(s) != "stale_command" and speed(s) > DRIVING_MPS
                         or mission(s).get("state") in ("COMPLETED", "FAILED"), 60.0), \
        "the vehicle did not drive on (or end by policy) once fresh commands came after the heal"
    assert relinked is not None, "the edge did not see the vehicle again after the heal"
    verdict = settled(site)
    if verdict["state"] == "FAILED":  # failed by policy: the vehicle hears it and stops
        assert site.wait_for("vehicle", lambda s: mission(s).get("state") == "FAILED"
                             and speed(s) < STOPPED_MPS, 30.0), "the vehicle did not stop on the failed mission"
    print(f"\ncut {CUT_S:g} s: edge lost the vehicle after {edge_lost_vehicle_after:.2f} s, the vehicle stopped "
          f"on stale commands after {stale_command_stop:.2f} s, re-linked "
          f"{relinked_after:.2f} s after the heal; mission after: {verdict['state']} {verdict.get('reason', '')}")
    recorded = site.stop("vehicle")["recordings"]["vehicle_recorder"]
    assert no_gap(recorded) == {k: 0 for k in LOOP_KEYS}


def test_edge_router_restart_leaves_the_vehicle_driving_and_the_edge_relinks(netns_site):
    site = netns_site
    assert site.call("edge", "mission")["accepted"]
    assert ensure_driving(site)
    site.call("edge", "kill", name="router")
    t_kill = time.monotonic()
    drove, loop_up = False, True
    while time.monotonic() - t_kill < 3.0:
        veh = site.poll("vehicle")
        drove |= time.monotonic() - t_kill > 1.5 and speed(veh) > DRIVING_MPS
        loop_up &= vehicle_tokens(veh) == LOOP
        time.sleep(0.2)
    up_after = site.call("edge", "restart", name="router")["up_after_s"]
    t_up = time.monotonic()
    edge_services = {"global_planner", "mission_manager", "recorder"}

    def whole(s: dict) -> bool:
        prefix = "fleet/amr1/alive/"
        up = {t[len(prefix):] for t in s["tokens"] if t.startswith(prefix)}
        return vehicle_tokens(s) == LOOP and edge_services <= up

    relinked = site.wait_for("edge", whole, 60.0)
    assert drove and loop_up, "the vehicle's safety loop did not run on without the edge router"
    assert relinked is not None, "the edge's services and the vehicle did not come back on the restarted router"
    verdict = settled(site)
    print(f"\nedge router restart: up {up_after:.2f} s after the restart, the edge whole again "
          f"{time.monotonic() - t_up:.2f} s later; mission after: {verdict['state']} {verdict.get('reason', '')}")
    assert site.poll("vehicle")["crashed"] == [] and site.poll("edge")["crashed"] == []


def test_each_service_killed_and_restarted_stops_the_vehicle_or_not_and_the_mission_drives_again(netns_site):
    site = netns_site
    assert site.call("edge", "mission")["accepted"]
    rows = [kill_and_restart(site, host, name) for host, name in SERVICES]
    print("\n" + table(rows))
    for r in rows:
        if r.name in STOPS_VEHICLE:
            assert r.stopped_after_s is not None, f"the vehicle did not stop without {r.name}"
        assert r.driving_after_s is not None, f"the vehicle did not drive its mission again after {r.name} returned"
    assert site.poll("vehicle")["crashed"] == [] and site.poll("edge")["crashed"] == []


def test_a_degraded_link_still_completes_the_mission_and_the_safety_loop_never_waits_on_it(netns_site):
    site = netns_site
    site.proxy.send("set", delay_ms=200, loss=0.05)
    assert site.call("edge", "mission")["accepted"]
    snap = site.wait_for("edge", lambda s: mission(s).get("state") in ("COMPLETED", "FAILED"), 150.0, poll_s=0.5)
    assert snap is not None, "the mission did not end over the degraded link"
    stats = site.proxy.send("stats")
    assert mission(snap)["state"] == "COMPLETED", mission(snap)
    recorded = site.stop("vehicle")["recordings"]["vehicle_recorder"]
    status = [m.message for m in read_messages(recorded, [keys.PLANNER_STATUS.for_vehicle("amr1")])]
    truth = [m.message for m in read_messages(recorded, [keys.GROUND_TRUTH.for_vehicle("amr1")])]
    assert status and truth
    assert not {s.reason for s in status} & STALE, "a safety input went stale on the vehicle"
    assert not any(t.collision for t in truth)
    assert stats["up"]["stalls"] > 0 and stats["down"]["stalls"] > 0  # the loss was applied both ways
    print(f"\ndegraded link (200 ms, 5 % loss as stalls): up {stats['up']['bytes']} B in {stats['up']['chunks']} "
          f"chunks ({stats['up']['stalls']} stalls), down {stats['down']['bytes']} B ({stats['down']['stalls']} stalls)")
