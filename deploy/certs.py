"""`steerstack certs`: a development CA, identities, and the Zenoh config of each identity.

    steerstack certs init DIR                       DIR/ca.key + DIR/ca.pem (self-signed)
    steerstack certs issue DIR NAME --role ROLE     DIR/NAME.key + DIR/NAME.pem, signed by DIR's CA
    steerstack certs zenoh-config DIR NAME --role ROLE [--listen EP] [--connect EP] [--out FILE]

An identity's certificate has CN = NAME (a vehicle's is its id), its role in the OU, and
subjectAltNames for localhost and 127.0.0.1 (and any `--host`), so a client verifying the
router's name works on loopback. Keys are P-256, PKCS#8 PEM, written 0600.

`zenoh-config` writes the JSON5 Zenoh config of one identity: TLS with mutual
authentication against DIR's CA, and, for a router, the access-control block built
from every identity issued in DIR (default deny; the table is docs/security.md).
Issue every identity before writing the router's config, and write it again after
issuing a new one: a name the router does not know is denied everything.
"""

from __future__ import annotations

import argparse
import datetime as dt
import ipaddress
import json
import os
import re
import sys
from pathlib import Path
from typing import NamedTuple

from cryptography import x509
from cryptography.hazmat.primitives import hashes, serialization
from cryptography.hazmat.primitives.asymmetric import ec
from cryptography.x509.oid import ExtendedKeyUsageOID, NameOID

from common import keys

ROLES = ("vehicle", "edge", "operator", "router")
CA_KEY, CA_CERT = "ca.key", "ca.pem"
CA_DAYS, CERT_DAYS = 3650, 365
LOOPBACK_NAMES = ("localhost", "127.0.0.1")
DEFAULT_LISTEN = "tls/127.0.0.1:7447"
_TLS_ENDPOINT = re.compile(r"^tls/(\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9_.\-]+):[0-9]{1,5}$")


class CertError(ValueError):
    """A certs command cannot do what was asked; the message says what is wrong."""


class Identity(NamedTuple):
    name: str
    role: str
    key: Path
    cert: Path


# -- files ----------------------------------------------------------------------


def _write_private(path: Path, data: bytes) -> None:
    """Write a key readable by its owner only (also when it replaces an older file)."""
    fd = os.open(path, os.O_WRONLY | os.O_CREAT | os.O_TRUNC, 0o600)
    try:
        os.fchmod(fd, 0o600)
        os.write(fd, data)
    finally:
        os.close(fd)


def _key_pem(key: ec.EllipticCurvePrivateKey) -> bytes:
    return key.private_bytes(serialization.Encoding.PEM, serialization.PrivateFormat.PKCS8,
                             serialization.NoEncryption())


def _check_name(name: str) -> str:
    try:
        keys.check_id(name, "identity name")
    except ValueError as exc:
        raise CertError(str(exc)) from None
    if name == "ca":
        raise CertError("identity name 'ca' is the CA's own file name; pick another")
    return name


def _check_role(role: str) -> str:
    if role not in ROLES:
        raise CertError(f"role {role!r} must be one of {', '.join(ROLES)}")
    return role


def _check_days(days: int) -> int:
    if not 1 <= days <= 36500:
        raise CertError(f"--days {days} must be in [1, 36500]")
    return days


def _load_ca(directory: Path) -> tuple[ec.EllipticCurvePrivateKey, x509.Certificate]:
    key_path, cert_path = directory / CA_KEY, directory / CA_CERT
    if not key_path.is_file() or not cert_path.is_file():
        raise CertError(f"{directory}: no CA here (want {CA_KEY} and {CA_CERT}); run `steerstack certs init {directory}`")
    key = serialization.load_pem_private_key(key_path.read_bytes(), password=None)
    return key, x509.load_pem_x509_certificate(cert_path.read_bytes())


def _now() -> dt.datetime:
    return dt.datetime.now(dt.timezone.utc)


# -- init / issue ---------------------------------------------------------------------


def init_ca(directory: Path, *, force: bool = False, days: int = CA_DAYS) -> Path:
    """Make DIR's development CA; returns the CA certificate's path."""
    directory = Path(directory)
    _check_days(days)
    if (directory / CA_CERT).exists() and not force:
        raise CertError(f"{directory / CA_CERT} exists; --force replaces the CA (every issued certificate then fails)")
    directory.mkdir(parents=True, exist_ok=True)
    key = ec.generate_private_key(ec.SECP256R1())
    name = x509.Name([x509.NameAttribute(NameOID.ORGANIZATION_NAME, "steerstack"),
                      x509.NameAttribute(NameOID.COMMON_NAME, "steerstack development CA")])
    now = _now()
    cert = (
        x509.CertificateBuilder()
        .subject_name(name)
        .issuer_name(name)
        .public_key(key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(now - dt.timedelta(minutes=5))
        .not_valid_after(now + dt.timedelta(days=days))
        .add_extension(x509.BasicConstraints(ca=True, path_length=0), critical=True)
        .add_extension(x509.KeyUsage(digital_signature=True, key_cert_sign=True, crl_sign=True,
                                     content_commitment=False, key_encipherment=False, data_encipherment=False,
                                     key_agreement=False, encipher_only=False, decipher_only=False), critical=True)
        .add_extension(x509.SubjectKeyIdentifier.from_public_key(key.public_key()), critical=False)
        .sign(key, hashes.SHA256())
    )
    _write_private(directory / CA_KEY, _key_pem(key))
    (directory / CA_CERT).write_bytes(cert.public_bytes(serialization.Encoding.PEM))
    return directory / CA_CERT


def _san(hosts: list[str]) -> x509.SubjectAlternativeName:
    names: list[x509.GeneralName] = []
    for h in dict.fromkeys([*LOOPBACK_NAMES, *hosts]):
        try:
            names.append(x509.IPAddress(ipaddress.ip_address(h)))
        except ValueError:
            if not re.fullmatch(r"[A-Za-z0-9.\-]+", h):
                raise CertError(f"host {h!r} is neither an IP address nor a DNS name") from None
            names.append(x509.DNSName(h))
    return x509.SubjectAlternativeName(names)


def issue(directory: Path, name: str, role: str, *, hosts: list[str] | None = None, force: bool = False,
          days: int = CERT_DAYS) -> Identity:
    """A key and a certificate for NAME (CN) in ROLE (OU), signed by DIR's CA."""
    directory = Path(directory)
    _check_name(name)
    _check_role(role)
    _check_days(days)
    ca_key, ca_cert = _load_ca(directory)
    ident = Identity(name, role, directory / f"{name}.key", directory / f"{name}.pem")
    if ident.cert.exists() and not force:
        raise CertError(f"{ident.cert} exists; --force replaces it")
    key = ec.generate_private_key(ec.SECP256R1())
    now = _now()
    cert = (
        x509.CertificateBuilder()
        .subject_name(x509.Name([x509.NameAttribute(NameOID.ORGANIZATION_NAME, "steerstack"),
                                 x509.NameAttribute(NameOID.ORGANIZATIONAL_UNIT_NAME, role),
                                 x509.NameAttribute(NameOID.COMMON_NAME, name)]))
        .issuer_name(ca_cert.subject)
        .public_key(key.public_key())
        .serial_number(x509.random_serial_number())
        .not_valid_before(now - dt.timedelta(minutes=5))
        .not_valid_after(now + dt.timedelta(days=days))
        .add_extension(x509.BasicConstraints(ca=False, path_length=None), critical=True)
        .add_extension(x509.KeyUsage(digital_signature=True, key_cert_sign=False, crl_sign=False,
                                     content_commitment=False, key_encipherment=False, data_encipherment=False,
                                     key_agreement=False, encipher_only=False, decipher_only=False), critical=True)
        # Every identity both accepts (a router listens) and opens TLS links.
        .add_extension(x509.ExtendedKeyUsage([ExtendedKeyUsageOID.SERVER_AUTH, ExtendedKeyUsageOID.CLIENT_AUTH]),
                       critical=False)
        .add_extension(_san(list(hosts or [])), critical=False)
        .add_extension(x509.SubjectKeyIdentifier.from_public_key(key.public_key()), critical=False)
        .add_extension(x509.AuthorityKeyIdentifier.from_issuer_public_key(ca_key.public_key()), critical=False)
        .sign(ca_key, hashes.SHA256())
    )
    _write_private(ident.key, _key_pem(key))
    ident.cert.write_bytes(cert.public_bytes(serialization.Encoding.PEM))
    return ident


def read_identity(cert_path: Path) -> Identity:
    cert = x509.load_pem_x509_certificate(Path(cert_path).read_bytes())
    cn = cert.subject.get_attributes_for_oid(NameOID.COMMON_NAME)
    ou = cert.subject.get_attributes_for_oid(NameOID.ORGANIZATIONAL_UNIT_NAME)
    if not cn or not ou or ou[0].value not in ROLES:
        raise CertError(f"{cert_path}: not a steerstack identity (needs CN and OU = one of {', '.join(ROLES)})")
    path = Path(cert_path)
    return Identity(str(cn[0].value), str(ou[0].value), path.with_suffix(".key"), path)


def identities(directory: Path) -> list[Identity]:
    """Every identity issued in DIR (each NAME.pem beside the CA), by name."""
    _load_ca(Path(directory))
    return sorted((read_identity(p) for p in Path(directory).glob("*.pem") if p.name != CA_CERT),
                  key=lambda i: i.name)


# -- Zenoh config -------------------------------------------------------------------------


ALIVE_ANY = f"{keys.ROOT}/*/alive/**"
# Paths and planner commands: the edge's (global planner, mission manager), for every vehicle.
EDGE_SERVICES = ("global_planner", "mission_manager", "recorder")
EDGE_OWNED = [f"{keys.ROOT}/*/global_planner/**", f"{keys.ROOT}/*/mission_manager/**"]
EDGE_ALIVE = [f"{keys.ROOT}/*/alive/{s}" for s in EDGE_SERVICES]


def _any_vehicle(topic: keys.Topic) -> str:
    return f"{keys.ROOT}/*/{topic.service}/{topic.topic}"


PLAN_ANY = _any_vehicle(keys.PLAN)
COMMAND_ANY = _any_vehicle(keys.MISSION_COMMAND)
MISSION_STATE_ANY = _any_vehicle(keys.MISSION_STATE)
SHARED_STATE_ANY = _any_vehicle(keys.STATE)  # every vehicle sees the others' localization (fleets)
PUBLISH = ["put", "delete"]
WATCH_ALIVE = ["declare_liveliness_subscriber", "liveliness_query"]
ALL_MESSAGES = ["put", "delete", "query", "reply", "declare_subscriber", "declare_queryable",
                "liveliness_token", "declare_liveliness_subscriber", "liveliness_query"]


def _rule(rule_id: str, flow: str, messages: list[str], key_exprs: list[str], permission: str = "allow") -> dict:
    return {"id": rule_id, "permission": permission, "flows": [flow], "messages": messages, "key_exprs": key_exprs}


def _vehicle_rules(v: str) -> list[dict]:
    own = f"{keys.ROOT}/{v}/**"
    return [
        _rule(f"vehicle-{v}-publishes-its-own", "ingress", PUBLISH, [own]),
        _rule(f"vehicle-{v}-alive", "ingress", ["liveliness_token"], [f"{keys.ROOT}/{v}/alive/*"]),
        _rule(f"vehicle-{v}-subscribes", "ingress", ["declare_subscriber"], [own, SHARED_STATE_ANY]),
        _rule(f"vehicle-{v}-receives", "egress", PUBLISH, [own, SHARED_STATE_ANY]),
    ]


def LEARN_SUBSCRIBERS(who: str) -> dict:  # noqa: N802 (reads as the rule it makes)
    """A declared publisher sends only once the router has told it of a matching subscriber.

    The rule must include the subscriber's key expression, and the recorder's is `fleet/**`,
    so publishers learn of every subscription under `fleet/` (which keys are read, not the data).
    """
    return _rule(f"{who}-learn-subscribers", "egress", ["declare_subscriber"], [keys.ALL])


# Rules shared by every identity of a role (ingress: what it may send; egress: what the router hands it).
ROLE_RULES: dict[str, list[dict]] = {
    "vehicle": [
        # Explicit deny wins over the vehicle's own-subtree allow: paths and planner commands are the edge's.
        _rule("vehicles-never-publish-edge-keys", "ingress", PUBLISH, EDGE_OWNED, "deny"),
        _rule("vehicles-never-claim-edge-services", "ingress", ["liveliness_token"], EDGE_ALIVE, "deny"),
        LEARN_SUBSCRIBERS("vehicles"),
    ],
    "edge": [
        _rule("edge-publishes-paths-and-commands", "ingress", PUBLISH, EDGE_OWNED),
        _rule("edge-alive", "ingress", ["liveliness_token"], EDGE_ALIVE),
        _rule("edge-subscribes-to-all", "ingress", ["declare_subscriber"], [keys.ALL]),
        _rule("edge-serves", "ingress", ["declare_queryable", "reply"], [PLAN_ANY, COMMAND_ANY]),
        _rule("edge-asks-plans", "ingress", ["query"], [PLAN_ANY]),
        _rule("edge-receives-all", "egress", PUBLISH, [keys.ALL]),
        _rule("edge-is-asked", "egress", ["query"], [PLAN_ANY, COMMAND_ANY]),
        _rule("edge-gets-plans", "egress", ["reply"], [PLAN_ANY]),
        LEARN_SUBSCRIBERS("edge"),
    ],
    "operator": [
        _rule("operator-commands", "ingress", ["query"], [COMMAND_ANY]),
        _rule("operator-watches-missions", "ingress", ["declare_subscriber"], [MISSION_STATE_ANY]),
        _rule("operator-gets-answers", "egress", ["reply"], [COMMAND_ANY]),
        _rule("operator-receives-mission-state", "egress", PUBLISH, [MISSION_STATE_ANY]),
    ],
    # A router linked to this one enforces its own clients; between routers everything passes.
    "router": [
        _rule("routers-relay-in", "ingress", ALL_MESSAGES, ["**"]),
        _rule("routers-relay-out", "egress", ALL_MESSAGES, ["**"]),
    ],
}
# Everyone may see who is alive (the launcher and the mission manager wait on the tokens).
COMMON_RULES = [
    _rule("all-watch-alive", "ingress", WATCH_ALIVE, [ALIVE_ANY]),
    _rule("all-see-alive", "egress", ["liveliness_token"], [ALIVE_ANY]),
]


def access_control(idents: list[Identity]) -> dict:
    """The router's `access_control` block: default deny, one subject per vehicle and per role.

    A role with no identity gets no subject at all: Zenoh reads a subject without
    cert_common_names as "any certificate".
    """
    rules: list[dict] = [*COMMON_RULES]
    subjects: list[dict] = []
    policies: list[dict] = []
    by_role: dict[str, list[str]] = {r: [] for r in ROLES}
    for ident in idents:
        by_role[ident.role].append(ident.name)
    for role in ROLES:
        names = by_role[role]
        if not names:
            continue
        role_rules = ROLE_RULES[role]
        rules += role_rules
        subjects.append({"id": f"role-{role}", "cert_common_names": names})
        policies.append({"id": f"{role}-policy", "subjects": [f"role-{role}"],
                         "rules": [r["id"] for r in role_rules] + [r["id"] for r in COMMON_RULES]})
    for v in by_role["vehicle"]:
        own = _vehicle_rules(v)
        rules += own
        subjects.append({"id": f"vehicle-{v}", "cert_common_names": [v]})
        policies.append({"id": f"vehicle-{v}-policy", "subjects": [f"vehicle-{v}"], "rules": [r["id"] for r in own]})
    return {"enabled": True, "default_permission": "deny", "rules": rules, "subjects": subjects, "policies": policies}


def _check_endpoint(ep: str) -> str:
    if not _TLS_ENDPOINT.match(ep):
        raise CertError(f"endpoint {ep!r} must look like tls/HOST:PORT (the links are TLS)")
    return ep


def zenoh_config(directory: Path, name: str, role: str, *, listen: list[str] | None = None,
                 connect: list[str] | None = None) -> dict:
    """NAME's Zenoh config: mTLS with DIR's CA; a router listens and carries the access control."""
    directory = Path(directory)
    _check_role(role)
    ident = next((i for i in identities(directory) if i.name == _check_name(name)), None)
    if ident is None:
        raise CertError(f"{directory}: no certificate for {name!r}; run `steerstack certs issue {directory} {name} "
                        f"--role {role}`")
    if ident.role != role:
        raise CertError(f"{ident.cert}: {name!r} was issued as {ident.role}, not {role}")
    listen = [_check_endpoint(e) for e in listen or []]
    connect = [_check_endpoint(e) for e in connect or []]
    if role != "router" and not connect:
        raise CertError(f"a {role} connects to its router: give --connect tls/HOST:PORT")
    if role != "router" and listen:
        raise CertError(f"a {role} is a client and listens on nothing; --listen is for the router")
    ca, key, cert = (str(p.resolve()) for p in (directory / CA_CERT, ident.key, ident.cert))
    conf: dict = {
        "mode": "router" if role == "router" else "client",
        "connect": {"endpoints": connect},
        "scouting": {"multicast": {"enabled": False}, "gossip": {"enabled": False}},
        "transport": {"link": {
            "protocols": ["tls"],  # no plain TCP link at all
            "tls": {
                "root_ca_certificate": ca,
                "enable_mtls": True,  # both sides show a certificate; the router names the client by its CN
                "verify_name_on_connect": True,
                "listen_private_key": key, "listen_certificate": cert,
                "connect_private_key": key, "connect_certificate": cert,
            },
        }},
    }
    if role == "router":
        conf["listen"] = {"endpoints": listen or [DEFAULT_LISTEN]}
        conf["access_control"] = access_control(identities(directory))
    return conf


def write_zenoh_config(path: Path, conf: dict, how: str) -> Path:
    path = Path(path)
    path.parent.mkdir(parents=True, exist_ok=True)
    path.write_text(f"// {how}\n// Zenoh's JSON5 config format; the access policy is docs/security.md.\n"
                    + json.dumps(conf, indent=2) + "\n")
    return path


# -- steerstack certs ---------------------------------------------------------------------


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="steerstack certs", description="development CA, identities, Zenoh TLS configs")
    sub = p.add_subparsers(dest="action", required=True)
    init = sub.add_parser("init", help="make DIR's development CA (ca.key, ca.pem)")
    init.add_argument("dir", type=Path)
    init.add_argument("--days", type=int, default=CA_DAYS, help="validity (default %(default)s)")
    init.add_argument("--force", action="store_true", help="replace an existing CA")
    iss = sub.add_parser("issue", help="a key and a certificate for NAME, signed by DIR's CA")
    iss.add_argument("dir", type=Path)
    iss.add_argument("name", help="CN; a vehicle's is its vehicle id")
    iss.add_argument("--role", required=True, choices=ROLES)
    iss.add_argument("--host", action="append", default=[],
                     help="another DNS name or IP the certificate is valid for (a router's address); repeatable")
    iss.add_argument("--days", type=int, default=CERT_DAYS, help="validity (default %(default)s)")
    iss.add_argument("--force", action="store_true", help="replace an existing certificate")
    zc = sub.add_parser("zenoh-config", help="write NAME's JSON5 Zenoh config (mTLS; a router's access control)")
    zc.add_argument("dir", type=Path)
    zc.add_argument("name")
    zc.add_argument("--role", required=True, choices=ROLES)
    zc.add_argument("--listen", action="append", default=[], help=f"router: listen endpoint (default {DEFAULT_LISTEN})")
    zc.add_argument("--connect", action="append", default=[], help="the router's endpoint, tls/HOST:PORT")
    zc.add_argument("--out", type=Path, help="where to write it (default DIR/NAME.json5)")
    return p


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    try:
        if args.action == "init":
            print(f"CA: {init_ca(args.dir, force=args.force, days=args.days)}")
        elif args.action == "issue":
            ident = issue(args.dir, args.name, args.role, hosts=args.host, force=args.force, days=args.days)
            print(f"{ident.name} ({ident.role}): {ident.cert}, key {ident.key}")
        else:
            conf = zenoh_config(args.dir, args.name, args.role, listen=args.listen, connect=args.connect)
            out = write_zenoh_config(args.out or args.dir / f"{args.name}.json5", conf,
                                     f"steerstack certs zenoh-config {args.dir} {args.name} --role {args.role}")
            print(f"{args.name} ({args.role}): {out}")
    except CertError as exc:
        print(f"certs {args.action}: {exc}", file=sys.stderr)
        return 2
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
