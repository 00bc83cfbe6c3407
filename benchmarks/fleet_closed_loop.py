"""The lockstep fleet closed loop: N vehicles of a fleet scenario on one simulated clock.

`python -m benchmarks.fleet_closed_loop [SCENARIO ...] [--seeds 3] [--planner steerstack] [--json]`

Each vehicle runs the single-vehicle closed loop's nodes (benchmarks/closed_loop.py: its simulator, threat,
local planner, mission and global planner nodes, in the same order) on its own view of the scenario
(`Scenario.for_vehicle`). What the fleet adds, in the order the services would:

- 50 Hz: every plant advances, then each simulator sees the others' true footprints
  (services/vehicle_sim/fleet.py: in its truth, so contact is a collision for both, and in its perception);
- 10 Hz: the mission manager's right of way (services/mission_manager/right_of_way.py: one reservation table
  for the fleet, the vehicles in id order), then each vehicle's cycle and Tick, as in the single loop.

Vehicle i runs with seed + i. A run passes when every mission reaches the criteria's outcome with no
collision and no contact between vehicles. Inputs are never stale and no wall clock enters the loop.
"""

from __future__ import annotations

import argparse
import json
import math
import sys
import time
from dataclasses import asdict, dataclass, field

from benchmarks.closed_loop import CYCLE_EVERY, SETTLE_S, SIM_DT_S, AT_REST_MPS, ClosedLoop
from common.scenario import Criteria, Scenario, fleet_suite, load_scenario
from services.mission_manager.core import COMPLETED, FAILED, YIELDING, PlanResult, Tick
from services.mission_manager.core.reservations import Footprint
from services.mission_manager.node import scenario_mission
from services.mission_manager.right_of_way import FleetRightOfWay
from services.threat import registry as threats
from services.vehicle_sim.node import step_nodes

ENDED = (COMPLETED, FAILED)


@dataclass
class VehicleResult:
    vehicle: str
    outcome: str  # the mission's end state (COMPLETED, FAILED) or "timeout"
    reason: str
    end_s: float
    collisions: int  # rising edges of any contact (the static world, actors, another vehicle)
    vehicle_contacts: int  # rising edges of contact with another vehicle
    min_vehicle_clearance_m: float  # to the nearest other vehicle, over the run
    yield_s: float  # time spent YIELDING (told to hold for the right of way)
    ebrakes: int


@dataclass
class FleetResult:
    scenario: str
    seed: int
    planner: str
    vehicles: list[VehicleResult] = field(default_factory=list)
    sim_s: float = 0.0
    wall_s: float = 0.0

    @property
    def min_vehicle_clearance_m(self) -> float:
        return min((v.min_vehicle_clearance_m for v in self.vehicles), default=math.inf)

    @property
    def vehicle_contacts(self) -> int:
        return sum(v.vehicle_contacts for v in self.vehicles)

    def passed(self, criteria: Criteria) -> bool:
        want = {"completed": COMPLETED, "failed": FAILED, "timeout": "timeout"}[criteria.outcome]
        return all(v.outcome == want and v.collisions == 0 and v.vehicle_contacts == 0 for v in self.vehicles)


class _Member(ClosedLoop):
    """One vehicle's closed loop whose plan results the fleet's right of way also sees."""

    def __init__(self, vehicle: str, right_of_way: FleetRightOfWay, *args, **kwargs) -> None:
        self.fleet_id, self.right_of_way = vehicle, right_of_way
        super().__init__(*args, **kwargs)

    def handle(self, event) -> None:
        if isinstance(event, PlanResult):
            self.right_of_way.on_plan(self.fleet_id, event)
        super().handle(event)


class FleetClosedLoop:
    def __init__(self, scenario: Scenario, planner: str = "steerstack", seed: int = 0,
                 threat: str = threats.DEFAULT, time_limit_s: float | None = None) -> None:
        if not scenario.fleet:
            raise ValueError(f"scenario {scenario.name!r} has no [[fleet]]: use benchmarks/closed_loop.py")
        self.scenario = scenario
        ids = sorted(scenario.vehicle_ids())
        views = {v: scenario.for_vehicle(v) for v in ids}
        self.right_of_way = FleetRightOfWay({v: Footprint.of(views[v].vehicle_profile()) for v in ids})
        order = scenario.vehicle_ids()  # seeds in file order
        self.members = {v: _Member(v, self.right_of_way, views[v], planner, seed + order.index(v),
                                   time_limit_s=time_limit_s, threat=threat, member=v) for v in ids}
        self.limit_s = scenario.time_limit_s if time_limit_s is None else time_limit_s
        self.result = FleetResult(scenario=scenario.name, seed=seed, planner=planner)
        self._contact = dict.fromkeys(ids, False)
        self._stats = {v: dict(contacts=0, min_gap=math.inf, yield_s=0.0, end_s=None) for v in ids}

    def _set_time(self, k: int) -> None:
        now_s = k * SIM_DT_S
        for m in self.members.values():
            m.now_s, m.now_ns = now_s, round(now_s * 1e9)

    def run(self) -> FleetResult:
        wall0 = time.perf_counter()
        for v, m in self.members.items():
            m.handle(scenario_mission(m.scenario, f"{self.scenario.name}-{v}"))
        members = list(self.members.values())
        settle_until: float | None = None
        k = 0
        while True:
            k += 1
            self._set_time(k)
            now_s = k * SIM_DT_S
            steps = step_nodes([m.vehicle for m in members], k, SIM_DT_S, ids=list(self.members))
            for m, step in zip(members, steps):
                m.state_msg = step.state
                if step.obstacles is not None:
                    m.threat.on_obstacles(step.obstacles, m.state_msg, 0.0)
                self._watch(m, step.true)
            if k % CYCLE_EVERY == 0:
                events = self.right_of_way.tick({v: m.mission.fsm for v, m in self.members.items()},
                                                {v: m.state_msg for v, m in self.members.items()})
                for v, m in self.members.items():
                    m.handle(events[v])
                    m._cycle()
                    m.handle(Tick())
                    st = self._stats[v]
                    fsm = m.mission.fsm
                    if fsm.direction == YIELDING and fsm.state not in ENDED and fsm.phase == "EXECUTING":
                        st["yield_s"] += CYCLE_EVERY * SIM_DT_S
                    if st["end_s"] is None and fsm.state in ENDED:
                        st["end_s"] = now_s
                if settle_until is None and all(st["end_s"] is not None for st in self._stats.values()):
                    settle_until = now_s + SETTLE_S
            for m in members:
                m._record()
            if settle_until is not None:
                if all(abs(m.trace.v[-1]) < AT_REST_MPS for m in members) or now_s >= settle_until:
                    break
            elif now_s >= self.limit_s:
                break
        res = self.result
        res.sim_s, res.wall_s = k * SIM_DT_S, time.perf_counter() - wall0
        for v, m in self.members.items():
            fsm, st, truth = m.mission.fsm, self._stats[v], m.vehicle.sim.ground_truth()
            outcome = fsm.state if fsm.state in ENDED else "timeout"
            res.vehicles.append(VehicleResult(
                vehicle=v, outcome=outcome, reason=fsm.reason, end_s=st["end_s"] if st["end_s"] is not None
                else res.sim_s, collisions=truth.collision_count, vehicle_contacts=st["contacts"],
                min_vehicle_clearance_m=st["min_gap"], yield_s=round(st["yield_s"], 2),
                ebrakes=m.trace.ebrake_events,
            ))
        return res

    def _watch(self, m: _Member, truth) -> None:
        st = self._stats[m.fleet_id]
        gap = truth.vehicle_clearance_m
        st["min_gap"] = min(st["min_gap"], gap)
        touching = gap <= 0.0
        if touching and not self._contact[m.fleet_id]:
            st["contacts"] += 1
        self._contact[m.fleet_id] = touching


def vehicle_records(r: FleetResult, criteria: Criteria, threat: str = threats.DEFAULT) -> list[dict]:
    """One record per vehicle of a fleet run, for `steerstack evaluate --json`: the keys a single run's record
    has where they mean the same (scenario, planner, threat, seed, outcome in lower case, collisions,
    ebrake_events, time_s, real_time_factor, passed, why), then the fleet's own. `passed` and `why` judge the
    whole fleet run (every vehicle at the criteria's outcome, no collision, no contact between vehicles);
    `real_time_factor` is the fleet run's: all its vehicles on one clock."""
    why = []
    for v in r.vehicles:
        if v.outcome.lower() != criteria.outcome:
            why.append(f"{v.vehicle}: outcome {v.outcome.lower()} ({v.reason})")
        if v.collisions:
            why.append(f"{v.vehicle}: {v.collisions} collision(s)")
        if v.vehicle_contacts:
            why.append(f"{v.vehicle}: {v.vehicle_contacts} contact(s) with another vehicle")
    passed = r.passed(criteria)
    rtf = r.sim_s / r.wall_s if r.wall_s > 0 else math.inf
    return [{
        "scenario": r.scenario, "planner": r.planner, "threat": threat, "seed": r.seed, "fleet": True,
        "vehicle": v.vehicle, "fleet_vehicles": len(r.vehicles), "outcome": v.outcome.lower(), "reason": v.reason,
        "time_s": round(v.end_s, 2), "collisions": v.collisions, "vehicle_contacts": v.vehicle_contacts,
        "min_vehicle_clearance_m": v.min_vehicle_clearance_m, "yield_s": v.yield_s, "ebrake_events": v.ebrakes,
        "sim_s": round(r.sim_s, 2), "wall_s": r.wall_s, "real_time_factor": rtf, "passed": passed, "why": why,
    } for v in r.vehicles]


def run(scenario: Scenario | str, planner: str = "steerstack", seed: int = 0, **kwargs) -> FleetResult:
    sc = load_scenario(scenario) if isinstance(scenario, str) else scenario
    return FleetClosedLoop(sc, planner, seed, **kwargs).run()


def _row(r: FleetResult, criteria: Criteria) -> str:
    outcomes = " ".join(f"{v.vehicle}:{v.outcome.lower()}@{v.end_s:.1f}s" for v in r.vehicles)
    yields = sum(v.yield_s for v in r.vehicles)
    collisions = sum(v.collisions for v in r.vehicles)
    return (f"| {r.scenario} | {r.seed} | {'pass' if r.passed(criteria) else 'FAIL'} | {outcomes} | {collisions} "
            f"| {r.vehicle_contacts} | {r.min_vehicle_clearance_m:.2f} | {yields:.1f} "
            f"| {max(v.end_s for v in r.vehicles):.1f} | {r.wall_s:.0f} |")


def main(argv: list[str] | None = None) -> int:
    p = argparse.ArgumentParser(prog="python -m benchmarks.fleet_closed_loop",
                                description="lockstep closed loop of the fleet scenarios (all vehicles, one clock)")
    p.add_argument("scenarios", nargs="*", help="fleet scenario names or paths (default: every fleet scenario "
                                                "with criteria)")
    p.add_argument("--seeds", type=int, default=3, help="seeds 0..N-1 (vehicle i runs seed + i)")
    p.add_argument("--planner", default="steerstack")
    p.add_argument("--threat", default=threats.DEFAULT)
    p.add_argument("--json", action="store_true", help="one JSON object per run instead of the table")
    args = p.parse_args(argv)
    names = args.scenarios or fleet_suite()
    failed = 0
    if not args.json:
        print("| scenario | seed | result | outcomes (end time) | collisions | vehicle contacts "
              "| min vehicle clearance m | yielding s | time s | wall s |")
        print("|---|---|---|---|---|---|---|---|---|---|")
    for name in names:
        sc = load_scenario(name)
        criteria = sc.criteria or Criteria()
        for seed in range(args.seeds):
            r = run(sc, args.planner, seed, threat=args.threat)
            failed += not r.passed(criteria)
            if args.json:
                print(json.dumps({**asdict(r), "passed": r.passed(criteria)}))
            else:
                print(_row(r, criteria), flush=True)
    return 1 if failed else 0


if __name__ == "__main__":
    sys.exit(main())
