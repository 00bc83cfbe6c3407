"""TLS with mutual authentication and default-deny access control at a real router (docs/security.md).

Every test makes its own CA and identities in tmp_path and starts `python -m deploy.router
--zenoh-config` on a free 127.0.0.1 port. A denied put returns normally and is dropped at the
router, so every check is on the receiving side: after the forged messages, an allowed message
proves the path works, and the forged ones are not among what arrived.
"""

from __future__ import annotations

import io
import json
import time

import pytest
import zenoh

from common import schemas
from common.schemas import MissionReply
from deploy import certs, mission_cli
from deploy.launcher import free_port
from tests.security.secure_site import WAIT_S, Received, Site, subscribe, wait_subscribed

pytestmark = [pytest.mark.security, pytest.mark.timeout(60)]

EBRAKE = "fleet/amr1/threat/ebrake"
TRAJECTORY = "fleet/amr1/local_planner/trajectory"
COMMAND = "fleet/amr1/mission_manager/command"


@pytest.fixture
def site(tmp_path):
    s = Site(tmp_path)
    try:
        s.start_router()
        yield s
    finally:
        s.close()


def client_config(tmp_path, name: str, conf: dict) -> zenoh.Config:
    path = tmp_path / f"{name}.json5"
    path.write_text(json.dumps(conf))
    return zenoh.Config.from_file(str(path))


def test_a_client_without_a_certificate_cannot_connect(site, tmp_path):
    received = subscribe(site.session("edge1"), "fleet/**")
    plain = {"mode": "client", "connect": {"endpoints": [f"tcp/127.0.0.1:{site.port}"]}}
    with pytest.raises(zenoh.ZError):  # TCP to the TLS listener: no handshake
        zenoh.open(client_config(tmp_path, "plain", plain))
    tls = {"root_ca_certificate": str(site.dir / certs.CA_CERT), "enable_mtls": True}
    no_cert = {"mode": "client", "connect": {"endpoints": [site.endpoint]}, "transport": {"link": {"tls": tls}}}
    with pytest.raises(zenoh.ZError):  # the router asks for a client certificate
        zenoh.open(client_config(tmp_path, "no_cert", no_cert))
    assert received.items == []


def test_a_certificate_from_another_ca_is_refused(site, tmp_path):
    other = tmp_path / "other_ca"
    certs.init_ca(other)
    certs.issue(other, "amr1", "vehicle")  # the same name, a CA the router does not trust
    conf = certs.zenoh_config(other, "amr1", "vehicle", connect=[site.endpoint])
    with pytest.raises(zenoh.ZError):
        zenoh.open(client_config(tmp_path, "impostor", conf))


def test_amr1_cannot_publish_under_amr2(site):
    amr2_sub = site.session("amr2")
    own = subscribe(amr2_sub, "fleet/amr2/**")
    shared = subscribe(amr2_sub, "fleet/*/localization/state")  # what amr2 may read of the others
    amr1, amr2 = site.session("amr1"), site.session("amr2")
    amr2_ebrake = wait_subscribed(amr2, "fleet/amr2/threat/ebrake", own)
    amr1_state = wait_subscribed(amr1, "fleet/amr1/localization/state", shared)
    tokens = subscribe_alive(site.session("edge1"))
    forged_token = amr1.liveliness().declare_token("fleet/amr2/alive/threat")
    for key in ("fleet/amr2/threat/ebrake", "fleet/amr2/local_planner/trajectory", "fleet/amr2/localization/state"):
        amr1.put(key, b"forged by amr1")  # returns normally: the router drops it
    amr1_state.put(b"amr1 after the forgery")  # same link, after the forged puts
    amr2_ebrake.put(b"amr2's own")
    own_token = amr1.liveliness().declare_token("fleet/amr1/alive/threat")
    shared.wait_for(("fleet/amr1/localization/state", b"amr1 after the forgery"))
    own.wait_for(("fleet/amr2/threat/ebrake", b"amr2's own"))
    assert b"forged by amr1" not in own.payloads()
    tokens.wait_for(("fleet/amr1/alive/threat", b""))  # the edge sees amr1's own token ...
    assert alive(amr2_sub, "fleet/amr2/alive/*") == []  # ... and nobody a token in amr2's name
    assert "fleet/amr2/alive/threat" not in [k for k, _ in tokens.items]
    forged_token.undeclare()
    own_token.undeclare()


def subscribe_alive(session: zenoh.Session) -> Received:
    got = Received()
    session.liveliness().declare_subscriber("fleet/*/alive/*", got, history=True)
    return got


def alive(session: zenoh.Session, key_expr: str) -> list[str]:
    return [str(r.ok.key_expr) for r in session.liveliness().get(key_expr, timeout=1.0) if r.ok is not None]


def serve_command(site: Site) -> zenoh.LivelinessToken:
    """A stand-in mission manager with the edge's identity: alive, and answers every command.

    Keep the token returned: a token dropped is undeclared.
    """
    session = site.session("edge1")
    reply = schemas.encode(MissionReply(ok=True, state="IDLE", reason="fake mission manager"))
    session.declare_queryable(COMMAND, lambda q: q.reply(COMMAND, reply))
    token = session.liveliness().declare_token("fleet/amr1/alive/mission_manager")
    watcher = site.session("operator1")
    deadline = time.monotonic() + WAIT_S
    while alive(watcher, "fleet/amr1/alive/mission_manager") == []:  # the router has the token
        assert time.monotonic() < deadline, "the mission manager's token never reached the router"
    return token


def test_a_forged_ebrake_or_trajectory_never_reaches_amr1(site):
    amr1_sub = site.session("amr1")
    ebrake, trajectory = subscribe(amr1_sub, EBRAKE), subscribe(amr1_sub, TRAJECTORY)
    amr2_state = subscribe(amr1_sub, "fleet/amr2/localization/state")
    command = subscribe(amr1_sub, "fleet/amr1/mission_manager/planner_command")
    amr1, amr2, edge, operator = (site.session(n) for n in ("amr1", "amr2", "edge1", "operator1"))
    mission_manager = serve_command(site)
    own_ebrake = wait_subscribed(amr1, EBRAKE, ebrake)
    own_trajectory = wait_subscribed(amr1, TRAJECTORY, trajectory)
    amr2_state_pub = wait_subscribed(amr2, "fleet/amr2/localization/state", amr2_state)
    command_pub = wait_subscribed(edge, "fleet/amr1/mission_manager/planner_command", command)
    for name, forger in (("amr2", amr2), ("edge1", edge), ("operator1", operator)):
        forger.put(EBRAKE, f"e-brake forged by {name}".encode())
        forger.put(TRAJECTORY, f"trajectory forged by {name}".encode())
    # Each forger's next message on the same link, which is allowed, arrives: the forged ones were dropped.
    amr2_state_pub.put(b"amr2 after")
    command_pub.put(b"edge after")
    assert [r.ok is not None for r in operator.get(COMMAND, timeout=5.0)] == [True]
    own_ebrake.put(b"amr1's own e-brake")
    own_trajectory.put(b"amr1's own trajectory")
    amr2_state.wait_for(("fleet/amr2/localization/state", b"amr2 after"))
    command.wait_for(("fleet/amr1/mission_manager/planner_command", b"edge after"))
    ebrake.wait_for((EBRAKE, b"amr1's own e-brake"))
    trajectory.wait_for((TRAJECTORY, b"amr1's own trajectory"))
    assert set(ebrake.payloads()) == {b"probe", b"amr1's own e-brake"}
    assert set(trajectory.payloads()) == {b"probe", b"amr1's own trajectory"}
    mission_manager.undeclare()


def test_vehicles_never_publish_paths_or_planner_commands(site):
    amr1_sub = site.session("amr1")
    path = subscribe(amr1_sub, "fleet/amr1/global_planner/path")
    command = subscribe(amr1_sub, "fleet/amr1/mission_manager/planner_command")
    status = subscribe(amr1_sub, "fleet/amr1/local_planner/status")
    amr1, edge = site.session("amr1"), site.session("edge1")
    edge_path = wait_subscribed(edge, "fleet/amr1/global_planner/path", path)
    own_status = wait_subscribed(amr1, "fleet/amr1/local_planner/status", status)
    amr1.put("fleet/amr1/global_planner/path", b"path from the vehicle")  # under its own id, but the edge's key
    amr1.put("fleet/amr1/mission_manager/planner_command", b"command from the vehicle")
    own_status.put(b"amr1 after")  # same link, after the denied puts
    edge_path.put(b"path from the edge")
    status.wait_for(("fleet/amr1/local_planner/status", b"amr1 after"))
    path.wait_for(("fleet/amr1/global_planner/path", b"path from the edge"))
    assert b"path from the vehicle" not in path.payloads()
    assert command.items == []


def mission_status(site, identity: str) -> tuple[int, str]:
    out = io.StringIO()
    # No --vehicle: the CLI finds amr1 by its mission manager's liveliness token.
    code = mission_cli.main(["status", "--zenoh-config", str(site.configs[identity]), "--timeout", "3"], out=out)
    return code, out.getvalue()


def test_the_operator_cli_works_only_with_the_operator_certificate(site, capsys):
    mission_manager = serve_command(site)
    code, text = mission_status(site, "operator1")
    assert code == 0 and text.startswith("amr1  IDLE"), (text, capsys.readouterr().err)
    for identity in ("amr1", "amr2", "edge1"):
        code, text = mission_status(site, identity)
        assert code == 2 and text == "", identity
        assert "no reply" in capsys.readouterr().err
    mission_manager.undeclare()


def test_the_routers_listen_flag_overrides_its_config(tmp_path):
    s = Site(tmp_path)
    written = s.endpoint  # the config file's listener
    s.port = free_port("127.0.0.1")
    s.endpoint = f"tls/127.0.0.1:{s.port}"
    try:
        s.start_router("--listen", s.endpoint)
        conf = certs.zenoh_config(s.dir, "edge1", "edge", connect=[s.endpoint])
        zenoh.open(client_config(tmp_path, "moved", conf)).close()
        stale = certs.zenoh_config(s.dir, "edge1", "edge", connect=[written])
        with pytest.raises(zenoh.ZError):
            zenoh.open(client_config(tmp_path, "stale", stale))
    finally:
        s.close()


def test_the_router_needs_a_listener_or_a_config(capsys):
    from deploy import router

    assert router.main([]) == 2
    assert "give --listen ENDPOINT or --zenoh-config FILE" in capsys.readouterr().err


def test_an_identity_issued_after_the_routers_config_can_do_nothing(site):
    edge_sub = site.session("edge1")
    received = subscribe(edge_sub, "fleet/**")
    certs.issue(site.dir, "amr9", "vehicle")  # the right CA, a name the router's policy does not list
    conf = certs.zenoh_config(site.dir, "amr9", "vehicle", connect=[site.endpoint])
    site.configs["amr9"] = certs.write_zenoh_config(site.dir / "amr9.json5", conf, "security test")
    stranger = site.session("amr9")  # the session opens: the access control filters messages
    stranger_sees = subscribe(site.session("amr9"), "fleet/amr1/**")  # another session: no local delivery
    amr1 = wait_subscribed(site.session("amr1"), "fleet/amr1/localization/state", received)
    stranger.put("fleet/amr9/localization/state", b"from amr9")
    stranger.put("fleet/amr1/threat/ebrake", b"from amr9")
    stranger.put("fleet/amr9/alive/ping", b"from amr9")
    amr1.put(b"amr1 state")
    received.wait_for(("fleet/amr1/localization/state", b"amr1 state"))
    assert b"from amr9" not in received.payloads()
    assert stranger_sees.items == []  # its subscription was refused too
