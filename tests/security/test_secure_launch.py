"""A secure descriptor: the launcher starts a TLS router with the access control and each process with its identity."""

from __future__ import annotations

import re

import pytest

from common.config import ConfigError, decode_mapping
from deploy.descriptor import Descriptor
from deploy.launcher import Deployment, LaunchError
from tests.security.secure_site import Site

pytestmark = [pytest.mark.security, pytest.mark.timeout(60)]

DUMMY = "tests.integration.dummy_service"  # joins the bus and declares fleet/{v}/alive/{name}


def secure_descriptor(site: Site, *processes: dict) -> Descriptor:
    procs = [{"module": DUMMY, **p, "args": ["--service-name", p["name"]]} for p in processes]
    bus = {"router": "tls/127.0.0.1:0", "router_zenoh_config": str(site.configs["router"]),
           "zenoh_config": str(site.configs["edge1"])}
    return decode_mapping({"vehicles": ["amr1", "amr2"], "bus": bus, "process": procs, "name": "secure"}, Descriptor)


def test_each_process_joins_the_tls_router_with_its_own_identity(tmp_path):
    site = Site(tmp_path)
    desc = secure_descriptor(
        site,
        {"name": "threat", "vehicles": ["amr1"], "host": "vehicle", "zenoh_config": str(site.configs["amr1"])},
        {"name": "mission_manager"},  # the edge's identity, from [bus]
    )
    with Deployment(desc, recordings_dir=tmp_path / "runs") as dep:
        dep.start()
        assert dep.router_endpoint.startswith("tls/127.0.0.1:")
        assert dep.bus.alive_now("fleet/*/alive/*") == [
            "fleet/amr1/alive/mission_manager", "fleet/amr1/alive/threat", "fleet/amr2/alive/mission_manager"]
    assert dep.crashed() == []


def test_a_process_with_another_vehicles_identity_never_comes_up(tmp_path):
    site = Site(tmp_path)
    desc = secure_descriptor(
        site, {"name": "threat", "vehicles": ["amr2"], "host": "vehicle", "zenoh_config": str(site.configs["amr1"]),
               "start_timeout_s": 5.0})  # it never comes up, however long: the wait need not be long
    with Deployment(desc, recordings_dir=tmp_path / "runs") as dep:
        with pytest.raises(LaunchError, match="threat did not come up"):
            dep.start()  # amr1's certificate may not declare fleet/amr2/alive/threat


@pytest.mark.parametrize("bus, process, message", [
    ({"zenoh_config": "missing.json5"}, {}, "bus.zenoh_config: zenoh config 'missing.json5' is not a file"),
    ({}, {"zenoh_config": "missing.json5"}, "process 'p': zenoh_config: zenoh config 'missing.json5' is not a file"),
    ({"router": "tls/127.0.0.1:0"}, {}, "a tls/ router needs bus.zenoh_config"),
    ({"router": "tls/127.0.0.1:0", "zenoh_config": "{edge}"}, {}, "needs bus.router_zenoh_config"),
])
def test_a_bad_secure_descriptor_fails_at_load_naming_the_field(tmp_path, bus, process, message):
    site = Site(tmp_path)
    bus = {k: v.format(edge=site.configs["edge1"]) for k, v in bus.items()}
    with pytest.raises(ConfigError, match=re.escape(message)):
        decode_mapping({"bus": bus, "process": [{"name": "p", **process}]}, Descriptor)
