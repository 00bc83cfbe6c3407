"""Fault steps on a running NetnsSite, and the figures they measure.

`kill_and_restart` kills one process of a host, watches the vehicle, restarts the process and waits
until the vehicle drives its mission again; it returns what happened and how long each step took.
The tests assert the behaviour; the times are figures, printed by the tests and by

    sudo .venv/bin/python -m tests.distributed.faults     # one site, every service and router killed in turn

Mission policy decides what a lost peer does to the mission (services/mission_manager README): the
mission either goes on when the peer returns, or fails, and then the operator starts it again (as
these steps do); both are reported.
"""

from __future__ import annotations

import tempfile
import time
from dataclasses import dataclass
from pathlib import Path

from tests.distributed.site import NetnsSite, mission, speed

DRIVING_MPS = 0.3  # above this the vehicle is driving its route
STOPPED_MPS = 0.05
TERMINAL = ("COMPLETED", "FAILED", "IDLE")
# Each service of a host, in the order killed: the edge's first (the vehicle drives on), then the
# safety loop's (the vehicle stops); the simulator last, as it comes back at the scenario's start.
SERVICES = (("edge", "global_planner"), ("edge", "mission_manager"), ("vehicle", "threat"),
            ("vehicle", "local_planner"), ("vehicle", "vehicle_sim"))
# The routers too, in the script only (the router tests are in test_partitions.py): with the vehicle's
# router gone the watcher behind it sees nothing, so no stop time is shown for it.
ROUTERS = (("vehicle", "router"), ("edge", "router"))
# Without these the vehicle must stop (the planner publishes a stop, the simulator's watchdog brakes);
# without the simulator there is no vehicle to watch, it comes back at the start.
STOPS_VEHICLE = ("threat", "local_planner")


@dataclass
class Recovery:
    host: str
    name: str
    stopped_after_s: float | None  # from the kill to the vehicle at rest (None: it did not stop)
    up_after_s: float  # from the restart to the process up again
    driving_after_s: float | None  # from the restart to the vehicle driving its mission again
    mission_after: str  # what the mission did: "went on", or "failed: <reason> (restarted)"


def ensure_driving(site: NetnsSite, timeout_s: float = 60.0) -> bool:
    """Until the vehicle drives a mission: starts one when none is active (new, failed or completed)."""
    deadline = time.monotonic() + timeout_s
    while time.monotonic() < deadline:
        edge, veh = site.poll("edge"), site.poll("vehicle")
        if speed(veh) > DRIVING_MPS and mission(edge).get("state") == "ACTIVE":
            return True
        if mission(edge).get("state") in TERMINAL or not mission(edge):
            site.call("edge", "mission")
            time.sleep(1.0)
        time.sleep(0.2)
    return False


def kill_and_restart(site: NetnsSite, host: str, name: str, gone_s: float = 2.0) -> Recovery:
    """Kill `name` on `host` while the vehicle drives, keep it down `gone_s`, restart it, wait for driving."""
    assert ensure_driving(site), f"the vehicle did not drive before killing {name}"
    site.call(host, "kill", name=name)
    t_kill = time.monotonic()
    stopped_after = None
    while time.monotonic() - t_kill < gone_s:
        if stopped_after is None and speed(site.poll("vehicle")) < STOPPED_MPS:
            stopped_after = time.monotonic() - t_kill
        time.sleep(0.05)
    verdict = mission(site.poll("edge"))
    t_restart = time.monotonic()
    up_after = site.call(host, "restart", name=name)["up_after_s"]
    failed = ""
    driving_after = None
    deadline = time.monotonic() + 45.0
    while time.monotonic() < deadline:
        edge, veh = site.poll("edge"), site.poll("vehicle")
        st = mission(edge)
        if st.get("state") in TERMINAL and st.get("state") != "COMPLETED" and not failed:
            failed = f"{st.get('state')}: {st.get('reason')}"
            site.call("edge", "mission")  # the operator starts it again
        if speed(veh) > DRIVING_MPS and st.get("state") == "ACTIVE":
            driving_after = time.monotonic() - t_restart
            break
        time.sleep(0.1)
    if not failed and verdict.get("state") == "FAILED":
        failed = f"FAILED: {verdict.get('reason')}"
    return Recovery(host, name, stopped_after, up_after, driving_after,
                    f"failed ({failed}), restarted by the operator" if failed else "went on")


def table(rows: list[Recovery]) -> str:
    def s(v: float | None) -> str:
        return "-" if v is None else f"{v:.2f}"

    lines = [f"{'host':8} {'process':16} {'stopped after s':>16} {'up after s':>11} {'driving after s':>16}  mission"]
    lines += [f"{r.host:8} {r.name:16} {s(r.stopped_after_s):>16} {s(r.up_after_s):>11} {s(r.driving_after_s):>16}"
              f"  {r.mission_after}" for r in rows]
    return "\n".join(lines)


def main() -> int:
    from deploy.netns import unavailable

    why = unavailable()
    if why:
        print(f"cannot run: {why}")
        return 2
    with tempfile.TemporaryDirectory() as tmp:
        site = NetnsSite(Path(tmp))
        try:
            site.start()
            rows = [kill_and_restart(site, host, name) for host, name in SERVICES + ROUTERS]
        finally:
            site.close()
    print(table(rows))
    return 0


if __name__ == "__main__":
    raise SystemExit(main())
