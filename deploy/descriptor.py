"""Deployment descriptors: which processes make up a running steerstack.

A descriptor is a TOML file (format in `deploy/README.md`) decoded into the
frozen Structs below; a bad value fails at load with the field path and the
allowed range (common.config.ConfigError). The launcher (`deploy/launcher.py`)
turns a descriptor into processes.
"""

from __future__ import annotations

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


class ProcessSpec(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """One [[process]]: a service process serving one or more vehicles."""

    name: Id  # unique within the descriptor; names the log file
    # The service whose liveliness token fleet/{vehicle}/alive/{service} marks it started.
    service: Annotated[str, Meta(pattern=r"^[A-Za-z0-9_\-]*$")] = ""  # "": same as name
    module: str = ""  # "": services.{service}; any module with the same keys and schemas fits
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
            # Two processes publishing the same service's keys for one vehicle would fight.
            for v in self.vehicles_of(p):
                other = served.setdefault((p.service_name, v), p.name)
                if other != p.name:
                    raise ValueError(
                        f"processes {other!r} and {p.name!r} both serve {p.service_name} for vehicle {v!r}"
                    )

    def vehicles_of(self, proc: ProcessSpec) -> list[str]:
        return list(proc.vehicles) or list(self.vehicles)

    def alive_keys(self, proc: ProcessSpec) -> list[str]:
        return [keys.alive(v, proc.service_name) for v in self.vehicles_of(proc)]


def resolve(name_or_path: str | Path) -> Path:
    """`default` -> deploy/descriptors/default.toml; a path ending in .toml is taken as is."""
    return resolve_named(name_or_path, DESCRIPTOR_DIR, "descriptor")


def load_descriptor(name_or_path: str | Path) -> Descriptor:
    path = resolve(name_or_path)
    desc = load_toml(path, Descriptor)
    return msgspec.structs.replace(desc, name=desc.name or path.stem, source=str(path.resolve()))


def override(desc: Descriptor, *, scenario: str | None = None, vehicles: list[str] | None = None) -> Descriptor:
    """The descriptor with command-line overrides, validated again (a process may name a dropped vehicle)."""
    changes: dict = {}
    if scenario is not None:
        changes["scenario"] = scenario
    if vehicles:
        changes["vehicles"] = list(vehicles)
    if not changes:
        return desc
    try:
        return msgspec.convert(
            msgspec.to_builtins(msgspec.structs.replace(desc, **changes)), Descriptor, strict=True
        )
    except (msgspec.ValidationError, ValueError) as exc:
        raise ConfigError(f"descriptor {desc.name!r} with overrides {changes}: {exc}") from None
