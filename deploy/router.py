"""The stack's Zenoh router: `steerstack router --listen tcp/127.0.0.1:7447`.

There is no zenohd on PyPI; a Python session in router mode routes peer and
client traffic. Multicast scouting is off, so only processes that name this
endpoint find it. `--zenoh-config FILE.json5` takes a whole Zenoh config (TLS,
access control: `steerstack certs zenoh-config`, docs/security.md); the mode is
always router, and `--listen` / `--lease-ms` given as flags override the file's.
Runs until SIGINT or SIGTERM and closes its session (a session never closed
keeps the process alive). Started by the launcher, it dies with it
(common/lifeline.py).
"""

from __future__ import annotations

import argparse
import signal
import sys
import threading
from pathlib import Path

from common import lifeline, logs
from common.bus import Bus, BusConfig
from deploy.descriptor import split_endpoint


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="steerstack router", description="run the steerstack Zenoh router")
    p.add_argument("--listen", action="append", default=[],
                   help="endpoint to listen on, e.g. tcp/127.0.0.1:7447; repeatable (required without --zenoh-config)")
    p.add_argument("--zenoh-config", type=Path, help="a whole Zenoh config (JSON5: TLS, access control, ...)")
    p.add_argument("--lease-ms", type=int, default=None,
                   help="link lease; a silent link is dropped after it (default: the config file's, else 1000 ms)")
    p.add_argument("--log-level", default="info", choices=["debug", "info", "warning", "error"])
    return p


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    logs.configure(args.log_level)
    log = logs.get("router")
    lifeline.tie_to_launcher(log)
    try:
        if not args.listen and args.zenoh_config is None:
            raise ValueError("give --listen ENDPOINT or --zenoh-config FILE")
        for ep in args.listen:
            split_endpoint(ep)
        cfg = BusConfig.from_flags(config_file=args.zenoh_config, mode="router", listen=args.listen,
                                   lease_ms=args.lease_ms)
    except ValueError as exc:
        print(f"router: bad configuration: {exc}", file=sys.stderr)
        return 2
    stop = threading.Event()
    signal.signal(signal.SIGINT, lambda *_: stop.set())
    signal.signal(signal.SIGTERM, lambda *_: stop.set())
    try:
        bus = Bus(cfg, log)
    except Exception as exc:  # zenoh.ZError, e.g. the port is taken
        where = ", ".join(args.listen) or f"the endpoints of {args.zenoh_config}"
        print(f"router: cannot listen on {where}: {exc}", file=sys.stderr)
        return 1
    try:
        log.info("started", listen=args.listen, zenoh_config=str(args.zenoh_config or ""), zid=str(bus.session.zid()))
        while not stop.wait(0.2):
            pass
        log.info("stopping")
        return 0
    finally:
        bus.close()


if __name__ == "__main__":
    raise SystemExit(main())
