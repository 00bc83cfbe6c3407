"""What crosses the vehicle-edge link: the shipped site descriptor, both hosts on loopback.

The vehicle router links to the edge router through the link proxy (deploy/link_proxy.py), which
counts the bytes each way. The edge side hears what crossed (the launcher's own session is on the
edge router and subscribes to everything, as the edge recorder does): none of the vehicle-local keys
(deploy/descriptor.py VEHICLE_LOCAL_KEYS), only the pose and the planner's status the mission
manager reads, and liveliness. The vehicle's own recording holds every key. No namespaces needed.
"""

from __future__ import annotations

import threading
import time

import pytest

from common import keys
from common.schemas import MissionReply, MissionState
from deploy.descriptor import DESCRIPTOR_DIR, load_descriptor
from deploy.launcher import Deployment, free_port
from deploy.link_proxy import LinkProxy
from recording.readback import summary
from services.mission_manager.node import scenario_mission

pytestmark = [pytest.mark.distributed, pytest.mark.timeout(300)]

V = "amr1"
LOCAL = {t.for_vehicle(V) for t in (keys.SDF, keys.THREAT, keys.TRAJECTORY, keys.OBSTACLES, keys.GROUND_TRUTH,
                                    keys.PLANNER_CONFIG)}
# Published on the vehicle and read on the edge by the mission manager: these cross, and only these.
CROSSES_UP = {keys.STATE.for_vehicle(V), keys.PLANNER_STATUS.for_vehicle(V), keys.EBRAKE.for_vehicle(V)}
VEHICLE_PUBLISHED = LOCAL | CROSSES_UP
EDGE_PUBLISHED = {t.for_vehicle(V) for t in (keys.PATH, keys.PLANNER_COMMAND, keys.MISSION_STATE)}


def site_via_proxy(tmp_path, edge_port: int, proxy_port: int, keep_local: list[str] | None = None):
    """site.toml with free loopback ports, the vehicle reaching the edge through the proxy."""
    text = (DESCRIPTOR_DIR / "site.toml").read_text()
    if keep_local is not None:
        text = text.replace('links = ["edge"]', f'links = ["edge"]\nkeep_local = {keep_local!r}')
    text = text.replace('router = "tcp/127.0.0.1:7447"',
                        f'router = "tcp/127.0.0.1:{edge_port}"\naddress = "tcp/127.0.0.1:{proxy_port}"')
    text = text.replace('router = "tcp/127.0.0.1:7448"', 'router = "tcp/127.0.0.1:0"')
    path = tmp_path / "site.toml"
    path.write_text(text)
    return load_descriptor(path)


def test_vehicle_local_keys_stay_on_the_vehicle_and_the_edge_hears_only_what_it_reads(tmp_path):
    edge_port = free_port("127.0.0.1")
    proxy = LinkProxy(("127.0.0.1", 0), ("127.0.0.1", edge_port)).start()
    heard: set[str] = set()
    lock = threading.Lock()

    def on_edge(sample) -> None:
        with lock:
            heard.add(str(sample.key_expr))

    desc = site_via_proxy(tmp_path, edge_port, proxy.address[1])
    try:
        with Deployment(desc, recordings_dir=tmp_path / "rec") as dep:
            dep.start()
            dep.bus.subscribe_raw(keys.ALL, on_edge)
            reply = dep.bus.request(keys.MISSION_COMMAND.for_vehicle(V), scenario_mission(dep.scenario, dep.run),
                                    MissionReply, timeout_s=10.0)
            assert reply.ok, reply.reason
            states: list[MissionState] = []
            dep.bus.subscribe(keys.MISSION_STATE.for_vehicle(V), MissionState, states.append)
            assert dep.wait(lambda: any(s.substate.startswith("EXECUTING") for s in states), timeout_s=60) == "condition"
            t0, before = time.monotonic(), proxy.stats()
            assert dep.wait(timeout_s=6.0) == "timeout"  # six seconds of driving
            after, span = proxy.stats(), time.monotonic() - t0
            dep.stop()
            assert dep.crashed() == []
            recordings = dict(dep.recordings)
    finally:
        proxy.close()

    with lock:
        seen_on_edge = {k for k in heard if k.startswith(f"fleet/{V}/")}
    assert not seen_on_edge & LOCAL, f"vehicle-local keys crossed the link: {sorted(seen_on_edge & LOCAL)}"
    assert seen_on_edge & VEHICLE_PUBLISHED <= CROSSES_UP
    assert {keys.STATE.for_vehicle(V), keys.PLANNER_STATUS.for_vehicle(V)} <= seen_on_edge
    edge_recorded = {t.key for t in summary(recordings["recorder"]).topics}
    vehicle_recorded = {t.key for t in summary(recordings["vehicle_recorder"]).topics}
    assert not edge_recorded & LOCAL
    assert LOCAL <= vehicle_recorded
    assert EDGE_PUBLISHED <= vehicle_recorded  # what the edge sends down is on the vehicle's record
    up = (after["up"]["bytes"] - before["up"]["bytes"]) / span
    down = (after["down"]["bytes"] - before["down"]["bytes"]) / span
    print(f"\nlink while driving: up {up / 1000:.1f} kB/s, down {down / 1000:.1f} kB/s; "
          f"vehicle keys heard on the edge: {sorted(k.split('/', 2)[2] for k in seen_on_edge & VEHICLE_PUBLISHED)}")


def test_without_the_uplink_filter_the_edge_recorder_pulls_every_vehicle_key_across(tmp_path):
    """Why the filter: a router forwards a put to another router for any subscriber behind it, and the
    edge recorder subscribes to `fleet/**`."""
    edge_port = free_port("127.0.0.1")
    proxy = LinkProxy(("127.0.0.1", 0), ("127.0.0.1", edge_port)).start()
    heard: set[str] = set()
    desc = site_via_proxy(tmp_path, edge_port, proxy.address[1], keep_local=[])
    try:
        with Deployment(desc, recordings_dir=tmp_path / "rec") as dep:
            dep.start()
            dep.bus.subscribe_raw(keys.ALL, lambda s: heard.add(str(s.key_expr)))
            assert dep.wait(lambda: keys.SDF.for_vehicle(V) in heard, timeout_s=20) == "condition"
    finally:
        proxy.close()
