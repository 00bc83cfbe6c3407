"""The one way a service process starts, runs and stops.

`run(name, build, argv, params=ParamsType)` parses the common flags,
configures logging, ties the process to its launcher (common/lifeline.py),
loads the service's parameters (`--params FILE.toml`, validated: a bad file
fails here, before any network, naming the field and its range), opens the
bus (`--zenoh-config FILE.json5` and the endpoint flags, common/bus.py),
builds the service with its parameters (one node per vehicle in fleet mode), declares
`fleet/{vehicle}/alive/{name}` for every vehicle, and waits for SIGINT or
SIGTERM; then it stops the service and closes the session (a process that
never closes its session does not exit).
"""

from __future__ import annotations

import argparse
import gc
import signal
import sys
import threading
from pathlib import Path
from typing import Callable, Protocol, TypeVar

from common import keys, lifeline, logs
from common.bus import Bus, BusConfig
from common.config import ConfigError, load_toml

P = TypeVar("P")


class Service(Protocol):
    def start(self) -> None: ...
    def stop(self) -> None: ...


def common_args(name: str) -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog=f"python -m services.{name}", description=f"steerstack {name} service")
    p.add_argument("--vehicle", action="append", required=True, help="vehicle id; repeat for fleet mode")
    p.add_argument("--scenario", type=Path, help="scenario TOML (world, vehicle, mission)")
    p.add_argument("--params", type=Path, help="the service's parameters (TOML; default: built-in defaults)")
    p.add_argument("--zenoh-config", type=Path,
                   help="a whole Zenoh config (JSON5: TLS, access control, ...); the flags below override its keys")
    p.add_argument("--mode", choices=["peer", "client"], default=None, help="Zenoh mode (default peer)")
    p.add_argument("--connect", action="append", default=[], help="Zenoh endpoint, e.g. tcp/127.0.0.1:7447")
    p.add_argument("--listen", action="append", default=[], help="Zenoh listen endpoint (default tcp/127.0.0.1:0)")
    p.add_argument("--lease-ms", type=int, default=None, help="Zenoh link lease (default 1000 ms)")
    p.add_argument("--log-level", default="info", choices=["debug", "info", "warning", "error"])
    return p


def bus_config(args: argparse.Namespace) -> BusConfig:
    """The bus from the common flags; raises ConfigError on a bad combination or a bad config file."""
    try:
        return BusConfig.from_flags(config_file=args.zenoh_config, mode=args.mode, connect=args.connect,
                                    listen=args.listen, lease_ms=args.lease_ms)
    except ValueError as exc:
        raise ConfigError(str(exc)) from None


def load_service_params(args: argparse.Namespace, params_type: type[P]) -> P:
    return load_toml(args.params, params_type) if args.params is not None else params_type()


def run(
    name: str,
    build: Callable[[Bus, argparse.Namespace, P], Service],
    argv: list[str] | None = None,
    parser: argparse.ArgumentParser | None = None,
    *,
    params: type[P],
) -> int:
    args = (parser or common_args(name)).parse_args(argv)
    logs.configure(args.log_level)
    log = logs.get(name)
    lifeline.tie_to_launcher(log)  # as soon as it can log: a child whose launcher is gone starts nothing
    for v in args.vehicle:
        keys.check_id(v)
    try:
        cfg = bus_config(args)
        service_params = load_service_params(args, params)
    except ConfigError as exc:
        print(f"{name}: configuration error: {exc}", file=sys.stderr)
        log.error("config_error", error=str(exc))
        return 2
    stop = threading.Event()
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    bus = Bus(cfg, log)
    try:
        try:
            service = build(bus, args, service_params)
        except ConfigError as exc:
            print(f"{name}: configuration error: {exc}", file=sys.stderr)
            log.error("config_error", error=str(exc))
            return 2
        # Everything built so far (imported modules, compiled kernels, params) lives as long as the process:
        # frozen out of the collector's scans, a full collection inside a cycle costs only the cycle's own
        # garbage (unfrozen, one was ~37 ms inside a planner step).
        gc.freeze()
        service.start()
        for v in args.vehicle:
            bus.declare_alive(keys.alive(v, name))
        log.info("started", vehicles=args.vehicle)
        while not stop.wait(0.2):
            pass
        log.info("stopping")
        service.stop()
        return 0
    finally:
        bus.close()
