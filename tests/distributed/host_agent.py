"""One host of a site, run inside its network namespace and driven by a test over stdin/stdout.

`ip netns exec NS python -m tests.distributed.host_agent DESCRIPTOR --host vehicle:amr1 --recordings DIR`
starts that host's Deployment (deploy/launcher.py) and answers one JSON line per command line:

  {"op": "start"}                   -> the router endpoint, once every process is up
  {"op": "mission"}                 -> starts the scenario's mission (edge host: its mission manager)
  {"op": "poll"}                    -> the newest vehicle state, mission state and planner status seen
                                       here (their fields, and how many of each), the liveliness tokens
                                       up, and the processes that crashed
  {"op": "kill", "name": N}         -> SIGKILLs a process (a fault, not a crash)
  {"op": "restart", "name": N}      -> starts it again; the seconds until it was up
  {"op": "stop"}                    -> stops everything; exit codes, crashed, the recordings

The test process lives in the machine's own namespace and cannot join a Zenoh session inside one;
this agent's session (the launcher's) is its eyes there. Logs go to stderr, never stdout.
"""

from __future__ import annotations

import argparse
import json
import sys
import threading
from pathlib import Path

import msgspec

from common import keys, logs
from common.schemas import MissionReply, MissionState, PlannerStatus, VehicleState
from deploy.descriptor import load_descriptor
from deploy.launcher import Deployment
from services.mission_manager.node import scenario_mission

WATCHED = {"state": (keys.STATE, VehicleState), "mission": (keys.MISSION_STATE, MissionState),
           "status": (keys.PLANNER_STATUS, PlannerStatus)}
STATUS_FIELDS = ("active", "reason", "source")  # the planner status is large: only what the tests read


class Agent:
    def __init__(self, dep: Deployment, vehicle: str) -> None:
        self.dep = dep
        self.vehicle = vehicle
        self.lock = threading.Lock()
        self.latest: dict[str, dict] = {}
        self.counts: dict[str, int] = {name: 0 for name in WATCHED}

    def _seen(self, name: str, msg) -> None:
        fields = msgspec.to_builtins(msg)
        if name == "status":
            fields = {k: fields[k] for k in STATUS_FIELDS}
        with self.lock:
            self.latest[name] = fields
            self.counts[name] += 1

    def handle(self, cmd: dict) -> dict:
        op = cmd.get("op")
        if op == "start":
            self.dep.start()
            for name, (topic, type_) in WATCHED.items():
                self.dep.bus.subscribe(topic.for_vehicle(self.vehicle), type_,
                                       lambda m, n=name: self._seen(n, m))
            return {"router": self.dep.router_endpoint}
        if op == "mission":
            reply = self.dep.bus.request(keys.MISSION_COMMAND.for_vehicle(self.vehicle),
                                         scenario_mission(self.dep.scenario, self.dep.run), MissionReply,
                                         timeout_s=10.0)
            return {"accepted": reply.ok, "reason": reply.reason}
        if op == "poll":
            with self.lock:
                return {"latest": dict(self.latest), "counts": dict(self.counts),
                        "tokens": sorted(self.dep.alive_tokens()), "crashed": self.dep.crashed()}
        if op == "kill":
            self.dep.kill(cmd["name"])
            return {}
        if op == "restart":
            return {"up_after_s": self.dep.restart(cmd["name"])}
        if op == "stop":
            codes = self.dep.stop()
            return {"codes": codes, "crashed": self.dep.crashed(), "failures": self.dep.failure_report(),
                    "recordings": {k: str(v) for k, v in self.dep.recordings.items()}}
        raise ValueError(f"unknown op {op!r}")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m tests.distributed.host_agent")
    p.add_argument("descriptor")
    p.add_argument("--host", required=True)
    p.add_argument("--recordings", type=Path, required=True)
    p.add_argument("--run", required=True, help="the run name (both hosts use one)")
    args = p.parse_args(argv)
    logs.configure("warning")
    out = sys.stdout
    sys.stdout = sys.stderr  # nothing but replies on the reply channel
    desc = load_descriptor(args.descriptor)
    dep = Deployment(desc, host=args.host, recordings_dir=args.recordings, run=args.run)
    agent = Agent(dep, desc.vehicles[0])
    try:
        for line in sys.stdin:
            cmd = json.loads(line)
            try:
                reply = {"ok": True, **agent.handle(cmd)}
            except Exception as exc:  # the test reads the error; the agent keeps serving
                reply = {"ok": False, "error": f"{type(exc).__name__}: {exc}"}
            out.write(json.dumps(reply) + "\n")
            out.flush()
            if cmd.get("op") == "stop":
                return 0
    finally:
        dep.stop()
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
