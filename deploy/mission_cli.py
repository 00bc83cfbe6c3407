"""`steerstack mission`: the operator's terminal client of the mission manager.

    steerstack mission load FILE        send a mission (a scenario's or a mission file's [mission] table)
    steerstack mission start [FILE]     start FILE's mission, or the loaded one
    steerstack mission pause | resume | abort
    steerstack mission status           state, mission, progress and the last transition's cause
    steerstack mission watch            follow the state live (Ctrl-C stops)

Every command takes `--vehicle V` (default: the one vehicle whose mission manager is alive) and
`--connect ENDPOINT` (default: $STEERSTACK_CONNECT, else tcp/127.0.0.1:7447; `steerstack launch` prints
its router's endpoint); `--zenoh-config FILE.json5` connects with the operator's TLS identity
(docs/security.md). Commands are `fleet/{v}/mission_manager/command` queries (`MissionRequest` -> `MissionReply`); status and watch also read `fleet/{v}/mission_manager/state`. A refused command prints
the mission manager's reason and exits 1; no mission manager, or no answer, exits 2.
"""

from __future__ import annotations

import argparse
import os
import sys
import threading
import time
from pathlib import Path

import msgspec

from common import keys, logs
from common.bus import Bus, BusConfig, RequestError
from common.config import ConfigError, load_toml
from common.scenario import Mission
from services.mission_manager.node import mission_request
from common.schemas import MissionReply, MissionRequest, MissionState

DEFAULT_ENDPOINT = "tcp/127.0.0.1:7447"
ACTIONS = ("load", "start", "pause", "resume", "abort", "status", "watch")
STATE_WAIT_S = 1.5  # the state is published on change and at 2 Hz


class MissionFile(msgspec.Struct, frozen=True):
    """What `load`/`start` read from FILE: its [mission] table (a scenario has one; other tables ignored)."""

    mission: Mission
    name: str = ""


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="steerstack mission", description="command a vehicle's mission manager")
    p.add_argument("action", choices=ACTIONS)
    p.add_argument("file", nargs="?", type=Path, help="mission or scenario TOML (load, start)")
    p.add_argument("--vehicle", help="vehicle id (default: the one whose mission manager is alive)")
    p.add_argument("--connect", help=f"the router's endpoint (default: --zenoh-config's, else $STEERSTACK_CONNECT, "
                                     f"else {DEFAULT_ENDPOINT})")
    p.add_argument("--zenoh-config", type=Path,
                   help="a whole Zenoh config (JSON5: the operator's TLS identity); --connect given overrides its endpoint")
    p.add_argument("--mission-id", default="", help="id of a loaded or started mission (default: FILE's name)")
    p.add_argument("--timeout", type=float, default=5.0, help="seconds to wait for an answer")
    p.add_argument("--count", type=int, default=0, help="watch: stop after this many state changes (0: never)")
    return p


def request_from_file(action: str, path: Path, mission_id: str) -> MissionRequest:
    """The load/start request for FILE's [mission] table; ConfigError names the file and the field."""
    spec = load_toml(path, MissionFile)
    return mission_request(spec.mission, mission_id or spec.name or path.stem, action)


def pick_vehicle(bus: Bus, wanted: str | None, timeout_s: float) -> str:
    """`wanted`, or the only vehicle with a mission manager alive; ValueError says what was found."""
    if wanted:
        return keys.check_id(wanted)
    found = sorted({k.split("/")[1] for k in bus.alive_now(f"{keys.ROOT}/*/alive/mission_manager", timeout_s)})
    if len(found) == 1:
        return found[0]
    if not found:
        raise ValueError("no mission manager is alive on this bus")
    raise ValueError(f"several vehicles have a mission manager ({', '.join(found)}): name one with --vehicle")


def latest_state(bus: Bus, vehicle: str, wait_s: float = STATE_WAIT_S) -> MissionState | None:
    got: list[MissionState] = []
    seen = threading.Event()

    def on_state(msg: MissionState) -> None:
        got.append(msg)
        seen.set()

    sub = bus.subscribe(keys.MISSION_STATE.for_vehicle(vehicle), MissionState, on_state)
    seen.wait(wait_s)
    sub.undeclare()
    return got[-1] if got else None


def describe(state: MissionState) -> str:
    where = f"{state.state}/{state.substate}" if state.substate else state.state
    mission = state.mission_id or "-"
    task = f"  task {state.task_index + 1}/{state.task_count} {state.task_kind}" if state.task_index >= 0 else ""
    last = f"{state.transition}: {state.reason}" if state.transition and state.reason else state.reason or "-"
    return f"{where}  mission {mission}{task}  progress {100.0 * state.progress:.0f}%  last: {last}"


def watch(bus: Bus, vehicle: str, count: int, out) -> int:
    """Print the state on every change of (state, substate, reason, mission), until `count` changes or Ctrl-C."""
    changes: list[MissionState] = []
    changed = threading.Condition()
    last: list[tuple] = []

    def on_state(msg: MissionState) -> None:
        ident = (msg.state, msg.substate, msg.reason, msg.mission_id)
        with changed:
            if last and last[-1] == ident:
                return
            last.append(ident)
            changes.append(msg)
            changed.notify_all()

    bus.subscribe(keys.MISSION_STATE.for_vehicle(vehicle), MissionState, on_state)
    printed = 0
    try:
        while count == 0 or printed < count:
            with changed:
                changed.wait_for(lambda: len(changes) > printed, timeout=0.5)
                pending = changes[printed:]
            for msg in pending:
                print(f"{time.strftime('%H:%M:%S')}  {vehicle}  {describe(msg)}", file=out, flush=True)
            printed += len(pending)
    except KeyboardInterrupt:
        pass
    return 0


def main(argv: list[str] | None = None, out=None) -> int:
    out = out or sys.stdout
    args = parser().parse_args(argv)
    if args.file is not None and args.action not in ("load", "start"):
        print(f"mission {args.action}: takes no FILE", file=sys.stderr)
        return 2
    if args.action == "load" and args.file is None:
        print("mission load: needs FILE (a mission or scenario TOML)", file=sys.stderr)
        return 2
    try:
        body = (request_from_file(args.action, args.file, args.mission_id) if args.file is not None
                else MissionRequest(action="status" if args.action == "watch" else args.action,
                                    mission_id=args.mission_id))
        if args.zenoh_config is not None:
            cfg = BusConfig.from_flags(config_file=args.zenoh_config, mode="client",
                                       connect=[args.connect] if args.connect else None)
        else:
            args.connect = args.connect or os.environ.get("STEERSTACK_CONNECT", DEFAULT_ENDPOINT)
            cfg = BusConfig(mode="client", connect=[args.connect], listen=[])
    except (ConfigError, ValueError) as exc:
        print(f"mission {args.action}: {exc}", file=sys.stderr)
        return 2
    logs.configure("warning")
    where = args.connect or f"the endpoints of {args.zenoh_config}"
    try:
        bus = Bus(cfg, logs.get("mission_cli"))
    except Exception as exc:  # zenoh's own error type: nothing listens there, or the config is refused
        print(f"mission {args.action}: cannot connect to {where}: {exc}", file=sys.stderr)
        return 2
    try:
        try:
            vehicle = pick_vehicle(bus, args.vehicle, min(args.timeout, 2.0))
        except ValueError as exc:
            print(f"mission {args.action}: {exc} (connected to {where})", file=sys.stderr)
            return 2
        if args.action == "watch":
            return watch(bus, vehicle, args.count, out)
        try:
            reply = bus.request(keys.MISSION_COMMAND.for_vehicle(vehicle), body, MissionReply, args.timeout)
        except RequestError as exc:
            print(f"mission {args.action}: {exc}", file=sys.stderr)
            return 2
        if args.action == "status":
            state = latest_state(bus, vehicle)
            print(f"{vehicle}  {describe(state) if state else reply.state + '  (no state message yet)'}", file=out)
            return 0
        print(f"{vehicle}  {'ok' if reply.ok else 'refused'}: {reply.reason}  (now {reply.state})", file=out)
        return 0 if reply.ok else 1
    finally:
        bus.close()


if __name__ == "__main__":
    raise SystemExit(main())
