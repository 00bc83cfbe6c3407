"""The local planners the evaluator can run, by name: steerstack's own node and the baselines."""

from __future__ import annotations

import functools
from typing import Callable

from benchmarks.baselines.dwa import DwaPlanner
from benchmarks.baselines.pure_pursuit import PurePursuitPlanner
from benchmarks.interfaces import CycleInputs, LocalPlanner
from common.scenario import Scenario
from common.schemas import EmergencyBrake, PlannerStatus, Trajectory, VehicleState
from common.vehicle import VehicleProfile
from services.local_planner.core import Planner, load_params
from services.local_planner.node import PlannerNode, Planners


@functools.lru_cache(maxsize=None)
def _planner(profile: VehicleProfile, context: str, member: str) -> Planner:
    # Planner objects hold only deterministic caches (footprints, the prepared path), so runs one after another
    # may share them; a fleet's vehicles get one each (`member`), as each vehicle's service has its own: sharing
    # one, they swapped its one prepared path every cycle and each cycle prepared its path again.
    return Planner(load_params(profile, context))


class SteerstackPlanner:
    """The local planner node (services/local_planner/node.py), the code the Zenoh shell runs."""

    name = "steerstack"

    def __init__(self, vehicle: str, profile: VehicleProfile, default_context: str,
                 clock: Callable[[], int], member: str = "") -> None:
        def shared(profile: VehicleProfile, context: str, overrides: dict) -> Planner:
            assert not overrides, "the evaluator runs the tuned planner"
            return _planner(profile, context, member)

        self.node = PlannerNode(vehicle, Planners(profile, default_context, {}, make=shared), clock=clock)

    def cycle(self, inp: CycleInputs) -> tuple[Trajectory, PlannerStatus]:
        out = self.node.cycle(inp.snapshot, inp.cycle_ns)
        return out.trajectory, out.status

    def on_ebrake(self, msg: EmergencyBrake, state: VehicleState, now_ns: int) -> Trajectory | None:
        return self.node.on_ebrake(msg, state, now_ns)


PLANNERS: dict[str, Callable[..., LocalPlanner]] = {
    "steerstack": lambda sc, vehicle, clock, member: SteerstackPlanner(vehicle, sc.vehicle_profile(),
                                                                       sc.mission.context, clock, member),
    "dwa": lambda sc, vehicle, clock, member: DwaPlanner(sc.vehicle_profile(), sc.mission.context, sc.inflation_m),
    "pure_pursuit": lambda sc, vehicle, clock, member: PurePursuitPlanner(sc.vehicle_profile(), sc.mission.context,
                                                                          sc.inflation_m),
}


def make_planner(kind: str, scenario: Scenario, vehicle: str, clock: Callable[[], int],
                 member: str = "") -> LocalPlanner:
    """`member`: the fleet vehicle the planner drives ("" in a single-vehicle run)."""
    try:
        factory = PLANNERS[kind]
    except KeyError:
        raise ValueError(f"unknown planner {kind!r}; known: {', '.join(PLANNERS)}") from None
    return factory(scenario, vehicle, clock, member)
