"""Deployment descriptors: the shipped files load; a bad value names its field and range."""

from __future__ import annotations

import pytest

from common.config import ConfigError
from deploy.descriptor import (
    BusSection,
    join_endpoint,
    load_descriptor,
    local_endpoint,
    override,
    router_zid,
    split_endpoint,
)

SERVICES = ["recorder", "vehicle_sim", "threat", "global_planner", "local_planner", "mission_manager"]


def write(tmp_path, text: str):
    path = tmp_path / "d.toml"
    path.write_text(text)
    return path


def test_default_descriptor_is_the_whole_stack_for_one_vehicle():
    d = load_descriptor("default")
    assert d.name == "default"
    assert d.vehicles == ["amr1"]
    assert d.scenario == "warehouse_aisle"
    assert d.bus == BusSection()  # loopback, free port, launcher starts the router
    assert [p.name for p in d.process] == SERVICES
    assert {p.name: p.host for p in d.process}["local_planner"] == "vehicle"
    assert d.alive_keys(d.process[0]) == ["fleet/amr1/alive/recorder"]


def test_fleet_descriptor_serves_both_vehicles_from_one_process_per_service():
    d = load_descriptor("fleet")
    assert d.vehicles == ["amr1", "amr2"]
    assert [p.name for p in d.process] == SERVICES
    threat = next(p for p in d.process if p.name == "threat")
    assert d.alive_keys(threat) == ["fleet/amr1/alive/threat", "fleet/amr2/alive/threat"]


def test_defaults_fill_module_service_and_vehicles(tmp_path):
    d = load_descriptor(write(tmp_path, 'vehicles = ["a", "b"]\n[[process]]\nname = "threat"\n'))
    p = d.process[0]
    assert (p.service_name, p.module_name, d.vehicles_of(p)) == ("threat", "services.threat", ["a", "b"])
    assert p.args == [] and p.host == "edge" and p.start_timeout_s == 30.0
    assert d.name == "d" and d.source.endswith("d.toml")


def test_swapped_module_keeps_the_service_name(tmp_path):
    d = load_descriptor(write(tmp_path, '[[process]]\nname = "threat"\nmodule = "ai_threat.service"\n'))
    assert d.alive_keys(d.process[0]) == ["fleet/amr1/alive/threat"]
    assert d.process[0].module_name == "ai_threat.service"


@pytest.mark.parametrize(
    "text, words",
    [
        ('[[process]]\nname = "x"\nstart_timeout_s = 0\n', ["$.process[0].start_timeout_s", "> 0.0"]),
        ('[[process]]\nname = "x"\nstart_timeout_s = 601\n', ["$.process[0].start_timeout_s", "<= 600.0"]),
        ("[bus]\nlease_ms = 50\n", ["$.bus.lease_ms", ">= 100"]),
        ('[[process]]\nname = "x"\nhost = "cloud"\n', ["$.process[0]", "host 'cloud'", "('vehicle', 'edge')"]),
        ('[bus]\nmode = "router"\n', ["$.bus", "bus.mode 'router'", "('peer', 'client')"]),
        ('[[process]]\nname = "x/y"\n', ["$.process[0].name"]),
        ("vehicles = []\n", ["$.vehicles", "length >= 1"]),
        ('[[process]]\nname = "x"\ncolour = "red"\n', ["colour", "$.process[0]"]),
        ('[bus]\nrouter = "udp/127.0.0.1:7447"\n', ["bus.router", "tcp/HOST:PORT"]),
        ('[bus]\nrouter = "tcp/127.0.0.1:70000"\n', ["bus.router", "[0, 65535]"]),
        ('[bus]\nrouter = "tcp/127.0.0.1:0"\nstart_router = false\n', ["bus.router", "start_router"]),
        ('[[process]]\nname = "x"\nvehicles = ["amr9"]\n', ["'amr9'", "vehicles"]),
        ('[[process]]\nname = "x"\n[[process]]\nname = "x"\n', ["'x'", "unique"]),
        ('[[process]]\nname = "router"\n', ["'router'"]),
        ('[[process]]\nname = "x"\nmodule = "not a module"\n', ["module", "dotted"]),
        (
            '[[process]]\nname = "t1"\nservice = "threat"\n[[process]]\nname = "t2"\nservice = "threat"\n',
            ["'t1'", "'t2'", "threat", "'amr1'"],
        ),
    ],
)
def test_bad_descriptor_names_the_field(tmp_path, text, words):
    with pytest.raises(ConfigError) as err:
        load_descriptor(write(tmp_path, text))
    message = str(err.value)
    assert "d.toml" in message
    for w in words:
        assert w in message


def test_one_service_may_be_split_over_processes_by_vehicle(tmp_path):
    text = (
        'vehicles = ["a", "b"]\n'
        '[[process]]\nname = "sim_a"\nservice = "vehicle_sim"\nvehicles = ["a"]\nhost = "vehicle"\n'
        '[[process]]\nname = "sim_b"\nservice = "vehicle_sim"\nvehicles = ["b"]\nhost = "vehicle"\n'
    )
    d = load_descriptor(write(tmp_path, text))
    assert [d.alive_keys(p) for p in d.process] == [["fleet/a/alive/vehicle_sim"], ["fleet/b/alive/vehicle_sim"]]
    assert d.process[0].module_name == "services.vehicle_sim"


def test_unknown_descriptor_name_lists_the_known_ones():
    with pytest.raises(ConfigError, match="default, fleet"):
        load_descriptor("nope")


def test_overrides_are_validated_again(tmp_path):
    d = load_descriptor(write(tmp_path, 'vehicles = ["a", "b"]\n[[process]]\nname = "x"\nvehicles = ["b"]\n'))
    assert override(d, scenario="field_headland").scenario == "field_headland"
    assert override(d, vehicles=["b", "c"]).vehicles == ["b", "c"]
    assert override(d) is d
    with pytest.raises(ConfigError, match="'b'"):
        override(d, vehicles=["a"])


@pytest.mark.parametrize(
    "endpoint, host, port",
    [("tcp/127.0.0.1:7447", "127.0.0.1", 7447), ("tcp/[::1]:0", "::1", 0), ("tcp/edge-host:7447", "edge-host", 7447)],
)
def test_endpoints_split_and_join(endpoint, host, port):
    assert split_endpoint(endpoint) == (host, port)
    assert join_endpoint(host, port) == endpoint


def test_site_descriptor_puts_the_safety_loop_on_the_vehicle_with_its_own_router():
    d = load_descriptor("site")
    assert [h.spec for h in d.host] == ["edge:edge", "vehicle:amr1"]
    vehicle = d.host_named("vehicle:amr1")
    assert d.links_of(vehicle) == [d.host_named("edge")]
    on_vehicle = [p.name for p in d.processes_on(vehicle)]
    assert on_vehicle == ["vehicle_recorder", "vehicle_sim", "threat", "local_planner"]
    assert [p.name for p in d.processes_on(d.host_named("edge"))] == ["recorder", "global_planner", "mission_manager"]
    assert "fleet/*/threat/sdf" in vehicle.keep_local and d.bus.mode == "client"
    assert d.host_named("vehicle") == vehicle  # the only vehicle host


HOSTS = '''vehicles = ["a"]
[bus]
mode = "client"
[[host]]
name = "edge"
role = "edge"
router = "tcp/0.0.0.0:7447"
address = "tcp/10.0.0.5:7447"
[[host]]
name = "a"
role = "vehicle"
router = "tcp/127.0.0.1:7448"
'''


@pytest.mark.parametrize(
    "extra, words",
    [
        ('[[host]]\nname = "e2"\nrole = "edge"\nrouter = "tcp/127.0.0.1:1"\n', ["exactly one edge host"]),
        ('[[host]]\nname = "b"\nrole = "vehicle"\nrouter = "tcp/127.0.0.1:1"\n', ["one vehicle host per vehicle"]),
        ('[[host]]\nname = "x"\nrole = "cloud"\nrouter = "tcp/127.0.0.1:1"\n', ["role", "cloud"]),
    ],
)
def test_bad_hosts_are_named(tmp_path, extra, words):
    with pytest.raises(ConfigError) as err:
        load_descriptor(write(tmp_path, HOSTS + extra))
    assert all(w in str(err.value) for w in words), str(err.value)


def test_hosts_need_client_mode_and_their_own_routers(tmp_path):
    with pytest.raises(ConfigError, match="mode"):
        load_descriptor(write(tmp_path, HOSTS.replace('mode = "client"', 'mode = "peer"')))
    with pytest.raises(ConfigError, match="bus.router"):
        load_descriptor(write(tmp_path, HOSTS.replace('mode = "client"', 'mode = "client"\nrouter = "tcp/1.2.3.4:1"')))


def test_a_host_is_named_by_role_and_name_and_a_wildcard_listener_is_reached_on_loopback(tmp_path):
    d = load_descriptor(write(tmp_path, HOSTS))
    assert d.host_named("vehicle:a").name == "a" and d.host_named("edge").reach == "tcp/10.0.0.5:7447"
    with pytest.raises(ValueError, match="vehicle:b"):
        d.host_named("vehicle:b")
    assert local_endpoint("tcp/0.0.0.0:7447") == "tcp/127.0.0.1:7447"
    assert router_zid("edge") == router_zid("edge") != router_zid("amr1")


def test_a_recorder_may_run_on_each_side_but_no_other_service_twice(tmp_path):
    two = '[[process]]\nname = "r1"\nservice = "{s}"\nhost = "edge"\n[[process]]\nname = "r2"\nservice = "{s}"\nhost = "vehicle"\n'
    load_descriptor(write(tmp_path, two.format(s="recorder")))
    with pytest.raises(ConfigError, match="both serve threat"):
        load_descriptor(write(tmp_path, two.format(s="threat")))


def test_a_process_may_be_any_executable_instead_of_a_python_module(tmp_path):
    """A third party in another language: `command` instead of `module`, resolved from the descriptor's
    directory, given the flags every service gets; a missing one is named before anything starts."""
    import stat
    import sys

    from deploy.descriptor import load_descriptor
    from deploy.launcher import Deployment, LaunchError

    script = tmp_path / "bin" / "their_threat"
    script.parent.mkdir()
    script.write_text(f"#!/bin/sh\nexec {sys.executable} -m tests.integration.dummy_service --service-name threat \"$@\"\n")
    script.chmod(script.stat().st_mode | stat.S_IXUSR)
    (tmp_path / "d.toml").write_text('vehicles = ["a"]\n[[process]]\nname = "threat"\ncommand = ["bin/their_threat"]\n'
                                     'args = ["--stop-delay-s", "0"]\n')
    desc = load_descriptor(tmp_path / "d.toml")
    dep = Deployment(desc, recordings_dir=tmp_path / "rec")
    (proc,) = desc.process
    argv = dep._process_args(proc)
    assert argv[0] == str(script) and argv[1:3] == ["--vehicle", "a"] and argv[-2:] == ["--stop-delay-s", "0"]
    (tmp_path / "e.toml").write_text('vehicles = ["a"]\n[[process]]\nname = "threat"\ncommand = ["bin/nothing"]\n')
    with pytest.raises(LaunchError, match="command 'bin/nothing' is not an executable file"):
        Deployment(load_descriptor(tmp_path / "e.toml"), recordings_dir=tmp_path / "rec").start()
    with pytest.raises(ConfigError, match="give module or command, not both"):
        (tmp_path / "f.toml").write_text('[[process]]\nname = "x"\nmodule = "a.b"\ncommand = ["x"]\n')
        load_descriptor(tmp_path / "f.toml")
