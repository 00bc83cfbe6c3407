"""Deployment descriptors: which processes make up a running steerstack.

A descriptor is a TOML file (format in `deploy/README.md`) decoded into the
frozen Structs below; a bad value fails at load with the field path and the
allowed range (common.config.ConfigError). The launcher (`deploy/launcher.py`)
turns a descriptor into processes. Without `[[host]]` tables one router (`[bus]`)
carries everything; with them every host runs its own router, the vehicle
routers link to the edge routers, and `launch --host vehicle:amr1` starts one
host (docs/deploy.md).
"""

from __future__ import annotations

import hashlib
import importlib.util
import re
from pathlib import Path
from typing import Annotated

import msgspec
from msgspec import Meta

from common import keys
from common.config import ConfigError, load_toml, resolve_named
from deploy.scheduling import POLICIES

DESCRIPTOR_DIR = Path(__file__).resolve().parent / "descriptors"

# tcp/HOST:PORT (or tls/, with a Zenoh TLS config) with HOST a name, an IPv4 address or a bracketed IPv6 address.
_ENDPOINT = re.compile(r"^(?P<proto>tcp|tls)/(?P<host>\[[0-9A-Fa-f:.]+\]|[A-Za-z0-9_.\-]+):(?P<port>[0-9]{1,5})$")
_MODULE = re.compile(r"^[A-Za-z_][A-Za-z0-9_]*(\.[A-Za-z_][A-Za-z0-9_]*)*$")

HOSTS = ("vehicle", "edge")  # host labels: on the vehicle's computer, or on the edge server
MODES = ("peer", "client")  # how services join the router (common.runner --mode)
Id = Annotated[str, Meta(pattern=r"^[A-Za-z0-9_\-]+$")]
# Services that only listen (publish nothing): one may run on each host for the same vehicle.
LISTENERS = ("recorder",)
# What a vehicle's router keeps on the vehicle by default: the safety loop's high-rate keys, read by
# nothing on the edge. What does cross, and why, is in docs/deploy.md ("What crosses the link").
VEHICLE_LOCAL_KEYS = tuple(
    f"{keys.ROOT}/*/{t.service}/{t.topic}"
    for t in (keys.SDF, keys.THREAT, keys.TRAJECTORY, keys.OBSTACLES, keys.GROUND_TRUTH, keys.PLANNER_CONFIG)
)


def split_endpoint(endpoint: str) -> tuple[str, int]:
    """`tcp/127.0.0.1:7447` -> ("127.0.0.1", 7447); `tcp/[::1]:7447` -> ("::1", 7447)."""
    m = _ENDPOINT.match(endpoint)
    if m is None:
        raise ValueError(f"endpoint {endpoint!r} must look like tcp/HOST:PORT (or tls/HOST:PORT)")
    port = int(m["port"])
    if port > 65535:
        raise ValueError(f"endpoint {endpoint!r}: port {port} must be in [0, 65535]")
    return m["host"].strip("[]"), port


def module_exists(module: str) -> bool:
    """Whether `module` can be imported here, without importing it."""
    try:
        return importlib.util.find_spec(module) is not None
    except ModuleNotFoundError:  # a parent package is missing
        return False


def join_endpoint(host: str, port: int, proto: str = "tcp") -> str:
    return f"{proto}/[{host}]:{port}" if ":" in host else f"{proto}/{host}:{port}"


def router_zid(host: str) -> str:
    """A host router's Zenoh id, fixed by its name: a vehicle router names the edge routers by it in its
    uplink filter, on every machine that reads the same descriptor. Hex, no leading zero (Zenoh's rule)."""
    digest = hashlib.sha256(f"steerstack-router/{host}".encode()).hexdigest()[:16]
    return "1" + digest[1:] if digest[0] == "0" else digest


def local_endpoint(endpoint: str) -> str:
    """The endpoint a process on the same host connects to: a wildcard listener is reached on loopback."""
    host, port = split_endpoint(endpoint)
    proto = endpoint.split("/", 1)[0]
    return join_endpoint({"0.0.0.0": "127.0.0.1", "::": "::1"}.get(host, host), port, proto)


def _check_zenoh_config(field: str, path: str) -> None:
    if path and not Path(path).is_file():
        raise ValueError(f"{field}: zenoh config {path!r} is not a file")


class BusSection(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """[bus]: the router every process connects to."""

    # The router's listen endpoint, which every process connects to. Port 0:
    # the launcher picks a free port (only with start_router).
    router: str = "tcp/127.0.0.1:0"
    # False: a router already runs at `router` (distributed: on the edge host).
    start_router: bool = True
    # How the services join: peers (direct links where possible) or clients (all via the router).
    mode: str = "peer"
    lease_ms: Annotated[int, Meta(ge=100, le=60_000)] = 1000
    # The router carries the e-brake between the threat service and the planner: realtime by default.
    router_scheduling: str = "high"
    # Zenoh configs (JSON5; TLS and access control: docs/security.md). "": the flags alone.
    router_zenoh_config: str = ""  # the router's (`steerstack router --zenoh-config`)
    zenoh_config: str = ""  # the launcher's own session's, and every process's without its own

    def __post_init__(self) -> None:
        try:
            _, port = split_endpoint(self.router)
        except ValueError as exc:
            raise ValueError(f"bus.router: {exc}") from None
        if self.router_scheduling not in POLICIES:
            raise ValueError(f"bus.router_scheduling {self.router_scheduling!r} must be one of {POLICIES}")
        if self.mode not in MODES:
            raise ValueError(f"bus.mode {self.mode!r} must be one of {MODES}")
        if port == 0 and not self.start_router:
            raise ValueError("bus.router: port 0 (pick a free port) needs bus.start_router = true")
        _check_zenoh_config("bus.router_zenoh_config", self.router_zenoh_config)
        _check_zenoh_config("bus.zenoh_config", self.zenoh_config)
        if self.router.startswith("tls/") and not self.zenoh_config:
            raise ValueError("bus.router: a tls/ router needs bus.zenoh_config (the certificates to connect with)")
        if self.router.startswith("tls/") and self.start_router and not self.router_zenoh_config:
            raise ValueError("bus.router: starting a tls/ router needs bus.router_zenoh_config (its certificate)")


class HostSpec(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """One [[host]]: a computer with its own router. A vehicle host is named by its vehicle id."""

    name: Id  # the edge's name, or the vehicle id of a vehicle host; `launch --host ROLE:NAME`
    role: str  # one of HOSTS; the processes of that `host` label run here
    # The router's listen endpoint; this host's processes connect to it (a 0.0.0.0 listener on loopback).
    router: str
    # How the other hosts reach this router ("": `router`); e.g. the edge's address on the site network.
    address: str = ""
    # Vehicle hosts: the hosts whose routers this router links to (connects to). []: every edge host.
    links: list[Id] = []
    # Vehicle hosts: key expressions its router never sends to the routers it links to (docs/deploy.md).
    keep_local: list[str] = msgspec.field(default_factory=lambda: list(VEHICLE_LOCAL_KEYS))
    zenoh_config: str = ""  # the router's Zenoh config (TLS, access control); "": the flags alone
    scheduling: str = "high"  # the router's scheduling (deploy/scheduling.py)

    def __post_init__(self) -> None:
        where = f"host {self.name!r}"
        if self.role not in HOSTS:
            raise ValueError(f"{where}: role {self.role!r} must be one of {HOSTS}")
        for field, ep in (("router", self.router), ("address", self.address)):
            if ep:
                try:
                    split_endpoint(ep)
                except ValueError as exc:
                    raise ValueError(f"{where}: {field}: {exc}") from None
        if self.role == "edge" and self.links:
            raise ValueError(f"{where}: links: an edge router is linked to by the vehicles, it links to none")
        if self.scheduling not in POLICIES:
            raise ValueError(f"{where}: scheduling {self.scheduling!r} must be one of {POLICIES}")
        _check_zenoh_config(f"{where}: zenoh_config", self.zenoh_config)

    @property
    def spec(self) -> str:
        """`vehicle:amr1`, `edge:edge`: what `launch --host` names."""
        return f"{self.role}:{self.name}"

    @property
    def reach(self) -> str:
        """The endpoint the other hosts connect to."""
        return self.address or self.router


class ProcessSpec(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """One [[process]]: a service process serving one or more vehicles."""

    name: Id  # unique within the descriptor; names the log file
    # The service whose liveliness token fleet/{vehicle}/alive/{service} marks it started.
    service: Annotated[str, Meta(pattern=r"^[A-Za-z0-9_\-]*$")] = ""  # "": same as name
    module: str = ""  # "": services.{service}; any module with the same keys and schemas fits
    # Instead of a Python module: an executable and its first arguments, any language (a relative path is
    # from the descriptor's directory). It gets the flags a service gets (--vehicle, --connect, --mode,
    # --lease-ms, --scenario, then `args`) and must keep the service's wire contract (docs/threat-models.md).
    command: list[str] = []
    args: list[str] = []
    vehicles: list[Id] = []  # []: every vehicle of the descriptor
    host: str = "edge"  # where it runs in a distributed deployment: one of HOSTS
    start_timeout_s: Annotated[float, Meta(gt=0.0, le=600.0)] = 30.0
    scheduling: str = "normal"  # one of scheduling.POLICIES (deploy/scheduling.py)
    zenoh_config: str = ""  # its Zenoh config (its TLS identity); "": bus.zenoh_config

    def __post_init__(self) -> None:
        _check_zenoh_config(f"process {self.name!r}: zenoh_config", self.zenoh_config)
        if self.host not in HOSTS:
            raise ValueError(f"process {self.name!r}: host {self.host!r} must be one of {HOSTS}")
        if self.scheduling not in POLICIES:
            raise ValueError(f"process {self.name!r}: scheduling {self.scheduling!r} must be one of {POLICIES}")
        if self.module and not _MODULE.match(self.module):
            raise ValueError(f"process {self.name!r}: module {self.module!r} is not a dotted module name")
        if self.module and self.command:
            raise ValueError(f"process {self.name!r}: give module or command, not both")
        if self.command and not self.command[0]:
            raise ValueError(f"process {self.name!r}: command[0] must name an executable")

    @property
    def service_name(self) -> str:
        return self.service or self.name

    @property
    def module_name(self) -> str:
        return self.module or f"services.{self.service_name}"


class Descriptor(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    vehicles: Annotated[list[Id], Meta(min_length=1)] = msgspec.field(default_factory=lambda: ["amr1"])
    scenario: str = ""  # scenario name or path; "": the services get no --scenario
    bus: BusSection = BusSection()
    process: list[ProcessSpec] = []
    host: list[HostSpec] = []  # []: one router ([bus]) for all; else a router per host
    name: str = ""  # names runs (recordings/<name or scenario>-<time>)
    source: str = ""  # the file it was loaded from (set by load_descriptor)

    def __post_init__(self) -> None:
        if len(set(self.vehicles)) != len(self.vehicles):
            raise ValueError(f"vehicles {self.vehicles} lists a vehicle twice")
        names = [p.name for p in self.process]
        for n in names:
            if n == "router" or names.count(n) > 1:
                raise ValueError(f"process name {n!r} must be unique and not 'router'")
        served: dict[tuple[str, str], str] = {}
        for p in self.process:
            for v in p.vehicles:
                if v not in self.vehicles:
                    raise ValueError(f"process {p.name!r}: vehicle {v!r} is not in vehicles {self.vehicles}")
            # Two processes publishing the same service's keys for one vehicle would fight; a listener
            # (the recorder) may run once per host label: one on the vehicle, one on the edge.
            for v in self.vehicles_of(p):
                slot = (p.service_name, v, p.host if p.service_name in LISTENERS else "")
                other = served.setdefault(slot, p.name)
                if other != p.name:
                    raise ValueError(
                        f"processes {other!r} and {p.name!r} both serve {p.service_name} for vehicle {v!r}"
                    )

        if self.host:
            self._check_hosts()

    def _check_hosts(self) -> None:
        if self.bus.router != BusSection().router or self.bus.router_zenoh_config or not self.bus.start_router:
            raise ValueError("bus.router, bus.router_zenoh_config and bus.start_router are for a descriptor "
                             "without [[host]]: with hosts, each [[host]] names its router")
        names = [h.name for h in self.host]
        if len(set(names)) != len(names):
            raise ValueError(f"host names {names} must be unique")
        edges = [h.name for h in self.host if h.role == "edge"]
        if len(edges) != 1:
            raise ValueError(f"[[host]]: exactly one edge host is needed, got {edges}")
        carried = [h.name for h in self.host if h.role == "vehicle"]
        if sorted(carried) != sorted(self.vehicles):
            raise ValueError(f"[[host]]: one vehicle host per vehicle, named by its id: vehicles {self.vehicles}, "
                             f"vehicle hosts {carried}")
        if self.bus.mode != "client":
            raise ValueError("bus.mode: with [[host]] the services join their host's router as clients "
                             "(mode = \"client\"), so nothing links past it")
        for h in self.host:
            for target in h.links:
                if target not in edges:
                    raise ValueError(f"host {h.name!r}: links: {target!r} is not an edge host ({edges})")
            if h.router.startswith("tls/") and not (h.zenoh_config and self.bus.zenoh_config):
                raise ValueError(f"host {h.name!r}: a tls/ router needs its zenoh_config and bus.zenoh_config")

    def vehicles_of(self, proc: ProcessSpec) -> list[str]:
        return list(proc.vehicles) or list(self.vehicles)

    def host_named(self, spec: str) -> HostSpec:
        """`vehicle:amr1`, `edge`, `vehicle` (when there is one vehicle host), `amr1`: one [[host]]."""
        role, _, name = spec.partition(":")
        if role not in HOSTS:  # a bare host name
            role, name = "", spec
        found = [h for h in self.host if (not role or h.role == role) and (not name or h.name == name)]
        if len(found) != 1:
            raise ValueError(f"--host {spec!r} must name one of {[h.spec for h in self.host]}")
        return found[0]

    def edge_host(self) -> HostSpec:
        return next(h for h in self.host if h.role == "edge")

    def links_of(self, host: HostSpec) -> list[HostSpec]:
        """The routers a host's router connects to: its `links`, by default every edge router."""
        if host.role == "edge":
            return []
        return [h for h in self.host if h.role == "edge" and (not host.links or h.name in host.links)]

    def processes_on(self, host: HostSpec) -> list[ProcessSpec]:
        """The processes of a host: its role's, and on a vehicle host only those serving its vehicle."""
        return [p for p in self.process if p.host == host.role
                and (host.role == "edge" or host.name in self.vehicles_of(p))]

    def vehicles_on(self, proc: ProcessSpec, host: HostSpec | None) -> list[str]:
        """The vehicles a process serves on a host: a vehicle host's process serves that vehicle only."""
        if host is None or host.role == "edge":
            return self.vehicles_of(proc)
        return [host.name]

    def alive_keys(self, proc: ProcessSpec, host: HostSpec | None = None) -> list[str]:
        return [keys.alive(v, proc.service_name) for v in self.vehicles_on(proc, host)]


def resolve(name_or_path: str | Path) -> Path:
    """`default` -> deploy/descriptors/default.toml; a path ending in .toml is taken as is."""
    return resolve_named(name_or_path, DESCRIPTOR_DIR, "descriptor")


def load_descriptor(name_or_path: str | Path) -> Descriptor:
    path = resolve(name_or_path)
    desc = load_toml(path, Descriptor)
    return msgspec.structs.replace(desc, name=desc.name or path.stem, source=str(path.resolve()))


def override(desc: Descriptor, *, scenario: str | None = None, vehicles: list[str] | None = None,
             threat: str | None = None) -> Descriptor:
    """The descriptor with command-line overrides, validated again (a process may name a dropped vehicle).

    `threat` swaps the threat implementation of every `threat` service process (`--threat NAME`,
    docs/threat-models.md); a descriptor without one is refused."""
    changes: dict = {}
    if scenario is not None:
        changes["scenario"] = scenario
    if vehicles:
        changes["vehicles"] = list(vehicles)
    if threat is not None:
        if not any(p.service_name == "threat" for p in desc.process):
            raise ConfigError(f"descriptor {desc.name!r} runs no threat service to give --threat {threat}")
        changes["process"] = [msgspec.structs.replace(p, args=[*_without_threat(p.args), "--threat", threat])
                              if p.service_name == "threat" else p for p in desc.process]
    if not changes:
        return desc
    try:
        return msgspec.convert(
            msgspec.to_builtins(msgspec.structs.replace(desc, **changes)), Descriptor, strict=True
        )
    except (msgspec.ValidationError, ValueError) as exc:
        raise ConfigError(f"descriptor {desc.name!r} with overrides {changes}: {exc}") from None


def _without_threat(args: list[str]) -> list[str]:
    """A process's args without a `--threat NAME` it already had (the override replaces it)."""
    out, skip = [], False
    for a in args:
        if skip:
            skip = False
        elif a == "--threat":
            skip = True
        elif not a.startswith("--threat="):
            out.append(a)
    return out
