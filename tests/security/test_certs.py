"""`steerstack certs`: the CA, identities and the Zenoh configs they make (no network)."""

from __future__ import annotations

import ipaddress
import json
import stat

import pytest
import zenoh
from cryptography import x509
from cryptography.x509.oid import NameOID

from deploy import certs, cli

pytestmark = pytest.mark.security


def run(capsys, *argv: str) -> tuple[int, str]:
    code = cli.main(["certs", *map(str, argv)])
    captured = capsys.readouterr()
    return code, captured.out + captured.err


def test_issue_signs_a_certificate_naming_the_identity_and_its_role(tmp_path, capsys):
    assert run(capsys, "init", tmp_path)[0] == 0
    code, text = run(capsys, "issue", tmp_path, "amr1", "--role", "vehicle", "--host", "edge.example", "--host",
                     "10.0.0.5")
    assert code == 0 and "amr1 (vehicle)" in text
    cert = x509.load_pem_x509_certificate((tmp_path / "amr1.pem").read_bytes())
    ca = x509.load_pem_x509_certificate((tmp_path / "ca.pem").read_bytes())
    cert.verify_directly_issued_by(ca)
    assert cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)[0].value == "amr1"
    assert cert.subject.get_attributes_for_oid(NameOID.ORGANIZATIONAL_UNIT_NAME)[0].value == "vehicle"
    san = cert.extensions.get_extension_for_class(x509.SubjectAlternativeName).value
    assert san.get_values_for_type(x509.DNSName) == ["localhost", "edge.example"]
    assert san.get_values_for_type(x509.IPAddress) == [ipaddress.ip_address("127.0.0.1"),
                                                        ipaddress.ip_address("10.0.0.5")]
    for key in ("ca.key", "amr1.key"):
        assert stat.S_IMODE((tmp_path / key).stat().st_mode) == 0o600
    assert certs.identities(tmp_path) == [certs.Identity("amr1", "vehicle", tmp_path / "amr1.key",
                                                         tmp_path / "amr1.pem")]


@pytest.mark.parametrize("argv, message", [
    (["issue", "{d}/empty", "amr1", "--role", "vehicle"], "no CA here"),
    (["issue", "{d}", "amr/1", "--role", "vehicle"], "identity name 'amr/1' must match"),
    (["issue", "{d}", "ca", "--role", "edge"], "the CA's own file name"),
    (["issue", "{d}", "amr1", "--role", "vehicle"], "amr1.pem exists; --force replaces it"),
    (["init", "{d}"], "ca.pem exists; --force replaces the CA"),
    (["issue", "{d}", "amr2", "--role", "vehicle", "--host", "bad host"], "neither an IP address nor a DNS name"),
    (["issue", "{d}", "amr2", "--role", "vehicle", "--days", "0"], "--days 0 must be in [1, 36500]"),
    (["zenoh-config", "{d}", "amr2", "--role", "vehicle", "--connect", "tls/127.0.0.1:7447"],
     "no certificate for 'amr2'"),
    (["zenoh-config", "{d}", "amr1", "--role", "edge", "--connect", "tls/127.0.0.1:7447"],
     "'amr1' was issued as vehicle, not edge"),
    (["zenoh-config", "{d}", "amr1", "--role", "vehicle"], "give --connect tls/HOST:PORT"),
    (["zenoh-config", "{d}", "amr1", "--role", "vehicle", "--connect", "tcp/127.0.0.1:7447"],
     "must look like tls/HOST:PORT"),
])
def test_bad_requests_fail_with_a_message_naming_the_problem(tmp_path, capsys, argv, message):
    certs.init_ca(tmp_path)
    certs.issue(tmp_path, "amr1", "vehicle")
    before = (tmp_path / "amr1.pem").read_bytes()
    code, text = run(capsys, *(a.format(d=tmp_path) for a in argv))
    assert code == 2 and message in text, text
    assert (tmp_path / "amr1.pem").read_bytes() == before


def test_force_replaces_a_certificate(tmp_path):
    certs.init_ca(tmp_path)
    before = certs.issue(tmp_path, "edge1", "edge").cert.read_bytes()
    assert certs.issue(tmp_path, "edge1", "edge", force=True).cert.read_bytes() != before


def test_a_router_config_is_mtls_and_default_deny_for_every_issued_name(tmp_path, capsys):
    certs.init_ca(tmp_path)
    for name, role in (("amr1", "vehicle"), ("amr2", "vehicle"), ("edge1", "edge"), ("site-router", "router")):
        certs.issue(tmp_path, name, role)
    code, _ = run(capsys, "zenoh-config", tmp_path, "site-router", "--role", "router", "--listen",
                  "tls/127.0.0.1:7447")
    assert code == 0
    path = tmp_path / "site-router.json5"
    zenoh.Config.from_file(str(path))  # Zenoh itself reads it
    conf = json.loads("\n".join(line for line in path.read_text().splitlines() if not line.startswith("//")))
    assert conf["mode"] == "router" and conf["listen"]["endpoints"] == ["tls/127.0.0.1:7447"]
    assert conf["transport"]["link"]["protocols"] == ["tls"]
    assert conf["transport"]["link"]["tls"]["enable_mtls"] is True
    acl = conf["access_control"]
    assert acl["enabled"] is True and acl["default_permission"] == "deny"
    subjects = {s["id"]: s["cert_common_names"] for s in acl["subjects"]}
    # No operator issued: no operator subject (one without names would match any certificate).
    assert subjects == {"role-vehicle": ["amr1", "amr2"], "role-edge": ["edge1"], "role-router": ["site-router"],
                        "vehicle-amr1": ["amr1"], "vehicle-amr2": ["amr2"]}
    rules = {r["id"]: r for r in acl["rules"]}
    assert rules["vehicle-amr1-publishes-its-own"]["key_exprs"] == ["fleet/amr1/**"]
    for policy in acl["policies"]:
        assert all(r in rules for r in policy["rules"]) and all(s in subjects for s in policy["subjects"])


def test_a_client_config_connects_with_its_own_identity(tmp_path):
    certs.init_ca(tmp_path)
    certs.issue(tmp_path, "operator1", "operator")
    conf = certs.zenoh_config(tmp_path, "operator1", "operator", connect=["tls/127.0.0.1:7447"])
    tls = conf["transport"]["link"]["tls"]
    assert conf["mode"] == "client" and "access_control" not in conf and "listen" not in conf
    assert tls["connect_certificate"] == str((tmp_path / "operator1.pem").resolve())
    assert tls["connect_private_key"] == str((tmp_path / "operator1.key").resolve())
    assert tls["root_ca_certificate"] == str((tmp_path / "ca.pem").resolve())
