"""The stack's Zenoh router: `steerstack router --listen tcp/127.0.0.1:7447`.

There is no zenohd on PyPI; a Python session in router mode routes peer and
client traffic. Multicast scouting is off, so only processes that name this
endpoint find it. `--zenoh-config FILE.json5` takes a whole Zenoh config (TLS,
access control: `steerstack certs zenoh-config`, docs/security.md); the mode is
always router, and `--listen` / `--connect` / `--lease-ms` given as flags override the
file's. `--connect` links this router to another (a vehicle's router to the edge's: docs/deploy.md);
`host_router_config` writes the config a host's router runs with: its fixed id and the uplink
filter that keeps vehicle-local keys on the vehicle. Runs until SIGINT or SIGTERM and closes its session (a session never closed
keeps the process alive). Started by the launcher, it dies with it
(common/lifeline.py).
"""

from __future__ import annotations

import argparse
import json
import signal
import sys
import threading
from pathlib import Path

import zenoh

from common import lifeline, logs
from common.bus import Bus, BusConfig
from deploy.descriptor import split_endpoint


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="steerstack router", description="run the steerstack Zenoh router")
    p.add_argument("--listen", action="append", default=[],
                   help="endpoint to listen on, e.g. tcp/127.0.0.1:7447; repeatable (required without --zenoh-config)")
    p.add_argument("--connect", action="append", default=[],
                   help="a router to link to, e.g. the edge router tcp/10.0.0.5:7447; repeatable")
    p.add_argument("--zenoh-config", type=Path, help="a whole Zenoh config (JSON5: TLS, access control, ...)")
    p.add_argument("--lease-ms", type=int, default=None,
                   help="link lease; a silent link is dropped after it (default: the config file's, else 1000 ms)")
    p.add_argument("--log-level", default="info", choices=["debug", "info", "warning", "error"])
    return p


def uplink_filter(keep_local: list[str], uplink_zids: list[str]) -> tuple[dict, dict, dict]:
    """(rule, subject, policy) of an access control that drops puts on `keep_local` toward the routers
    `uplink_zids`, and nothing else. A router forwards a put to another router only for a subscriber behind
    it; the edge recorder subscribes to everything, so without this every vehicle key would cross."""
    rule = {"id": "keep-local", "permission": "deny", "flows": ["egress"], "messages": ["put", "delete"],
            "key_exprs": list(keep_local)}
    subject = {"id": "uplink", "zids": list(uplink_zids)}
    policy = {"id": "keep-local-on-uplink", "rules": ["keep-local"], "subjects": ["uplink"]}
    return rule, subject, policy


def host_router_config(base: str | Path | None, zid: str, keep_local: list[str] = (),
                       uplink_zids: list[str] = ()) -> str:
    """The JSON config of a host's router: `base` (a Zenoh config file, or none) with the id fixed and,
    when it links to other routers, the uplink filter added to its access control (kept as it is
    otherwise: default deny stays deny)."""
    conf = zenoh.Config.from_file(str(base)) if base else zenoh.Config()
    conf.insert_json5("id", json.dumps(zid))
    conf.insert_json5("scouting/multicast/enabled", "false")  # only the named endpoints link
    if keep_local and uplink_zids:
        acl = json.loads(conf.get_json("access_control"))
        if not acl.get("enabled"):
            acl = {"enabled": True, "default_permission": "allow", "rules": [], "subjects": [], "policies": []}
        rule, subject, policy = uplink_filter(list(keep_local), list(uplink_zids))
        for field, item in (("rules", rule), ("subjects", subject), ("policies", policy)):
            acl[field] = [*(acl.get(field) or []), item]
        conf.insert_json5("access_control", json.dumps(acl))
    return str(conf)


def main(argv: list[str] | None = None) -> int:
    args = parser().parse_args(argv)
    logs.configure(args.log_level)
    log = logs.get("router")
    lifeline.tie_to_launcher(log)
    try:
        if not args.listen and args.zenoh_config is None:
            raise ValueError("give --listen ENDPOINT or --zenoh-config FILE")
        for ep in args.listen + args.connect:
            split_endpoint(ep)
        cfg = BusConfig.from_flags(config_file=args.zenoh_config, mode="router", listen=args.listen,
                                   connect=args.connect, lease_ms=args.lease_ms)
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
        log.info("started", listen=args.listen, connect=args.connect, zenoh_config=str(args.zenoh_config or ""),
                 zid=str(bus.session.zid()))
        while not stop.wait(0.2):
            pass
        log.info("stopping")
        return 0
    finally:
        bus.close()


if __name__ == "__main__":
    raise SystemExit(main())
