"""One wiring per service: the local planner node gives the same trajectories whoever schedules it.

The closed-loop evaluator drives a mission (with an e-brake) and records every input its local
planner node was given. The same inputs are then fed, in the same order, to the Zenoh shell's
`VehicleChannel` over a fake bus (its own receipt bookkeeping, staleness decision and path cache),
and the shell's published outputs become a recording that replay recomputes. All three must
agree bit for bit.
"""

from __future__ import annotations

import threading
import time
from dataclasses import dataclass

import pytest

from benchmarks.closed_loop import VEHICLE_ID, ClosedLoop
from benchmarks.planners import SteerstackPlanner
from common import keys, logs
from common.scenario import load_scenario
from common.schemas import EmergencyBrake, Header, Trajectory, VehicleState
from recording.readback import RecordedMessage
from replay.index import RecordingIndex
from replay.planner import PlannerReplay
from services.local_planner.node import PlannerNode, Planners
from services.local_planner.service import VehicleChannel

FIELDS = ("x", "y", "psi", "v", "delta", "t", "source", "reason", "origin")
CYCLE_S = 0.1


@dataclass
class Event:
    kind: str  # "cycle" | "ebrake"
    cycle_ns: int
    inputs: dict  # input name -> message
    trajectory: Trajectory | None


class RecordingPlanner(SteerstackPlanner):
    """The evaluator's steerstack planner, keeping what it was given and what it answered."""

    def __init__(self, *args) -> None:
        super().__init__(*args)
        self.events: list[Event] = []

    def cycle(self, inp):
        traj, status = super().cycle(inp)
        s = inp.snapshot
        self.events.append(Event("cycle", inp.cycle_ns, dict(state=s.state, path=s.path, sdf=s.sdf,
                                                             threat=s.threat, command=s.command), traj))
        return traj, status

    def on_ebrake(self, msg: EmergencyBrake, state: VehicleState, now_ns: int):
        traj = super().on_ebrake(msg, state, now_ns)
        self.events.append(Event("ebrake", now_ns, dict(state=state, ebrake=msg), traj))
        return traj


class FakeBus:
    def __init__(self) -> None:
        self.callbacks: dict[str, object] = {}
        self.sent: list[tuple[str, object]] = []

    def publisher(self, key: str, **_):
        bus = self

        class Pub:
            def put(self, msg) -> None:
                bus.sent.append((key, msg))

        return Pub()

    def subscribe(self, key: str, _type, callback) -> None:
        self.callbacks[key] = callback


TOPIC_OF = dict(state=keys.STATE, path=keys.PATH, sdf=keys.SDF, threat=keys.THREAT, command=keys.PLANNER_COMMAND,
                ebrake=keys.EBRAKE)


@pytest.fixture(scope="module")
def evaluated() -> list[Event]:
    scenario = load_scenario("construction_pedestrian")
    holder: dict = {}

    def make(sc, vehicle, clock):
        holder["p"] = RecordingPlanner(vehicle, sc.vehicle_profile(), sc.mission.context, clock)
        return holder["p"]

    loop = ClosedLoop(scenario, "steerstack", seed=0, time_limit_s=25.0)
    loop.local = make(scenario, VEHICLE_ID, lambda: loop.now_ns)
    trace = loop.run()
    assert trace.ebrake_events >= 1, "the run must exercise the e-brake bypass"
    return holder["p"].events


def shell_outputs(events: list[Event], scenario_name: str = "construction_pedestrian"):
    """Feed the evaluator's inputs to the shell in order; its published messages, with log times."""
    sc = load_scenario(scenario_name)
    bus, now = FakeBus(), {"s": 0.0, "ns": 0}
    node = PlannerNode(VEHICLE_ID, Planners(sc.vehicle_profile(), sc.mission.context, {}))
    channel = VehicleChannel(bus, node, logs.get("test"), clock=lambda: now["s"], wall_ns=lambda: now["ns"])
    channel.publish_config(10.0)
    recorded: list[RecordedMessage] = []
    log_ns = 0

    def record(key: str, msg) -> None:
        nonlocal log_ns
        log_ns += 1000
        recorded.append(RecordedMessage(key, type(msg).__name__, log_ns, log_ns, msg))

    delivered: dict[str, object] = {}
    sent = 0
    for ev in events:
        now["ns"], now["s"] = ev.cycle_ns, ev.cycle_ns * 1e-9
        for name, msg in ev.inputs.items():
            # The mission manager repeats its command at 2 Hz (a heartbeat the shell ages: stale_command);
            # the evaluator holds one object while the command stands, so the shell gets it every cycle.
            if msg is not None and (delivered.get(name) is not msg or name == "command"):
                key = TOPIC_OF[name].for_vehicle(VEHICLE_ID)
                delivered[name] = msg
                record(key, msg)
                bus.callbacks[key](msg)
        if ev.kind == "cycle":
            channel.cycle()
        for key, msg in bus.sent[sent:]:
            record(key, msg)
        sent = len(bus.sent)
    return [m for k, m in bus.sent if k.endswith("/trajectory")], recorded


def test_shell_replay_and_evaluator_give_identical_trajectories(evaluated):
    expected = [ev.trajectory for ev in evaluated if ev.trajectory is not None]
    assert any(t.origin == "ebrake" for t in expected)
    shell, recording = shell_outputs(evaluated)
    assert len(shell) == len(expected)
    for i, (a, b) in enumerate(zip(expected, shell)):
        for f in FIELDS:
            assert getattr(a, f) == getattr(b, f), f"trajectory {i} ({a.origin}): {f} differs, evaluator vs shell"
        assert a.inputs.unavailable == b.inputs.unavailable and a.inputs.emergency == b.inputs.emergency

    checks = list(PlannerReplay(RecordingIndex.build(recording), VEHICLE_ID).checks())
    trajectory_checks = [c for c in checks if c.kind == "trajectory"]
    assert len(trajectory_checks) == len(shell)
    assert [c for c in checks if c.difference is not None] == []
    assert sum(c.kind == "status" for c in checks) == sum(ev.kind == "cycle" for ev in evaluated)


def test_the_shell_decides_staleness_from_receipt_ages(evaluated):
    """The same inputs, with the state delivered long before the cycle: the shell's node stops."""
    sc = load_scenario("construction_pedestrian")
    bus, now = FakeBus(), {"s": 0.0}
    node = PlannerNode(VEHICLE_ID, Planners(sc.vehicle_profile(), sc.mission.context, {}))
    channel = VehicleChannel(bus, node, logs.get("test"), clock=lambda: now["s"], wall_ns=lambda: 1)
    ev = next(e for e in evaluated if e.kind == "cycle" and e.inputs["path"] is not None)
    for name, msg in ev.inputs.items():
        bus.callbacks[TOPIC_OF[name].for_vehicle(VEHICLE_ID)](msg)
    now["s"] = node.limits.state_max_age_s + 0.05
    channel.cycle()
    traj = [m for k, m in bus.sent if k.endswith("/trajectory")][-1]
    assert traj.reason == "stale_state" and traj.inputs.unavailable == "stale_state"
    assert max(abs(v) for v in traj.v) <= abs(ev.inputs["state"].v)


class SlowPlanner:
    """A Planner wrapper whose step takes `delay_s` (a slow cycle the e-brake lands in)."""

    def __init__(self, planner, delay_s: float) -> None:
        self.planner, self.delay_s = planner, delay_s
        self.params = planner.params

    def step(self, *args, **kwargs):
        time.sleep(self.delay_s)
        return self.planner.step(*args, **kwargs)


@pytest.mark.parametrize("offset_ms", [0, 5, 10, 20, 30, 40, 45, 50, 55, 60, 80])
def test_an_edge_anywhere_in_a_cycle_publishes_nothing_moving_after_it(evaluated, offset_ms):
    """A rising edge injected while a 50 ms cycle plans (or just before or after it): once the e-brake
    trajectory is out, nothing moving follows it, and a cycle that planned across the edge is superseded."""
    sc = load_scenario("construction_pedestrian")
    bus = FakeBus()
    node = PlannerNode(VEHICLE_ID, Planners(sc.vehicle_profile(), sc.mission.context, {}))
    slow = SlowPlanner(node.planners.get(sc.mission.context), 0.05)
    node.planners._by_context[sc.mission.context] = slow
    channel = VehicleChannel(bus, node, logs.get("test"))
    ev = next(e for e in evaluated if e.kind == "cycle" and e.trajectory.source == "optimizer" and e.trajectory.v[0] > 0.5)
    for name, msg in ev.inputs.items():
        bus.callbacks[TOPIC_OF[name].for_vehicle(VEHICLE_ID)](msg)
    edge = EmergencyBrake(header=Header(vehicle=VEHICLE_ID, seq=7, stamp_ns=1), active=True, reason="test")
    fire = threading.Timer(offset_ms / 1000.0, bus.callbacks[keys.EBRAKE.for_vehicle(VEHICLE_ID)], args=(edge,))
    fire.start()
    channel.cycle()
    fire.join()
    trajs = [m for k, m in bus.sent if k.endswith("/trajectory")]
    first_stop = next(i for i, t in enumerate(trajs) if t.origin in ("ebrake", "cycle_ebrake"))
    assert all(max(abs(v) for v in t.v) == 0.0 for t in trajs[first_stop:]), [t.origin for t in trajs]
    i, cycle_traj = next((i, t) for i, t in enumerate(trajs) if t.origin != "ebrake")
    if i < first_stop:  # published before the planner knew of the edge
        assert cycle_traj.origin == "cycle" and cycle_traj.inputs.ebrake_seq < 7
    elif cycle_traj.origin == "cycle":  # planned with the flag already up: its own stop
        assert cycle_traj.inputs.emergency and cycle_traj.inputs.ebrake_seq == 7
    else:  # planned across the edge: superseded, naming the edge
        assert cycle_traj.origin == "cycle_ebrake" and cycle_traj.inputs.ebrake_seq == 7
