"""`steerstack`: one entry point, one subcommand per tool.

Each subcommand imports its module only when used and hands it the rest of
the command line (`steerstack launch --help` is the launcher's own help). A
tool whose module is not installed yet gets a one-line error, not a traceback.
"""

from __future__ import annotations

import argparse
import importlib
import runpy
import sys
from typing import NamedTuple

from deploy.descriptor import module_exists


class Command(NamedTuple):
    module: str
    help: str


COMMANDS: dict[str, Command] = {
    "schemas": Command("deploy.schemas_export", "write the JSON Schema of every message and the key table"),
    "launch": Command("deploy.launcher", "start the processes of a deployment descriptor"),
    "demo": Command("deploy.demo", "run a scenario mission end to end and summarize it"),
    "soak": Command("deploy.soak", "run the demo N times in a row: outcomes and the worst figures"),
    "router": Command("deploy.router", "run the Zenoh router"),
    "certs": Command("deploy.certs", "development CA, identity certificates and their Zenoh TLS configs"),
    "mission": Command("deploy.mission_cli", "operator client: mission load | start | pause | resume | abort | status | watch"),
    "service": Command("services", "run one service in this process: steerstack service NAME ARGS"),
    "bench": Command("benchmarks.bench", "benchmarks: bench planner | bench threat | bench pipeline"),
    "plot": Command("deploy.plot", "draw a recording as a PNG"),
    "inspect": Command("recording.inspect", "list what a recording holds"),
    "replay": Command("replay.cli", "recompute a recording's trajectories and compare"),
    "view": Command("deploy.view", "show a live deployment or a recording in Foxglove (WebSocket)"),
    "evaluate": Command("benchmarks.evaluate", "closed-loop evaluation over scenarios and seeds"),
    "generate": Command("worlds.generate", "write seeded, checked scenario files of a world family"),
    "train": Command("services.threat.predictive.train", "train a learned model from recordings: train threat MCAP... --out NPZ"),
}


def parser() -> argparse.ArgumentParser:
    p = argparse.ArgumentParser(prog="steerstack", description="steerstack: a Zenoh-networked planning stack")
    sub = p.add_subparsers(dest="command", required=True, metavar="COMMAND")
    for name, cmd in COMMANDS.items():
        sub.add_parser(name, help=cmd.help, add_help=False)
    return p


def module_missing(command: str, module: str) -> bool:
    if module_exists(module):
        return False
    print(f"steerstack {command} is not available: module {module} missing", file=sys.stderr)
    return True


def run_service(argv: list[str]) -> int:
    """`steerstack service threat --vehicle amr1` runs `python -m services.threat --vehicle amr1` in-process."""
    if not argv or argv[0].startswith("-"):
        print("usage: steerstack service NAME [ARGS ...]   (NAME: a package under services/)", file=sys.stderr)
        return 2
    name, rest = argv[0], argv[1:]
    module = f"services.{name}"
    if module_missing(f"service {name}", f"{module}.__main__"):
        return 2
    sys.argv = [f"steerstack service {name}", *rest]
    try:
        runpy.run_module(module, run_name="__main__", alter_sys=True)
    except SystemExit as exc:
        if exc.code is None or isinstance(exc.code, int):
            return exc.code or 0
        print(exc.code, file=sys.stderr)  # SystemExit("message"), as the interpreter would
        return 1
    return 0


def main(argv: list[str] | None = None) -> int:
    argv = sys.argv[1:] if argv is None else list(argv)
    # Only the command word is parsed here (and -h); the rest belongs to the tool.
    command = parser().parse_args(argv[:1]).command
    rest = argv[1:]
    if command == "service":
        return run_service(rest)
    module = COMMANDS[command].module
    if module_missing(command, module):
        return 2
    return importlib.import_module(module).main(rest)


if __name__ == "__main__":
    raise SystemExit(main())
