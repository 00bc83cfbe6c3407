"""What a local planner in the closed-loop evaluator is: the seam steerstack's node and the baselines share.

`benchmarks.closed_loop` builds one `CycleInputs` per 10 Hz cycle and calls
`LocalPlanner.cycle`; on every e-brake message it calls `on_ebrake` first.
The registry of planners by name is `benchmarks.planners`.
"""

from __future__ import annotations

from dataclasses import dataclass
from functools import cached_property
from typing import Protocol

from common.schemas import EmergencyBrake, PlannerStatus, VehicleState
from services.local_planner.core import PathIn, ThreatIn, TileIn, VehicleStateIn
from services.local_planner.node import Snapshot
from services.local_planner.wire import state_in, threat_in, tile_in
from services.vehicle_sim.core import TrajectoryLike


@dataclass(frozen=True)
class CycleInputs:
    """One cycle's inputs: the wire messages, and the same messages in the planner core's form."""

    snapshot: Snapshot  # what the local planner shell would hand its node (ages 0: lockstep is never stale)
    cycle_ns: int
    path: PathIn | None  # the core form of snapshot.path (converted once per plan, not per cycle)
    route_id: str
    emergency: bool  # the e-brake flag (threat service)
    active: bool  # the mission manager's planner command
    context: str

    # Core forms (services/local_planner/wire.py) for planners that are not steerstack's node, converted only
    # when one asks (steerstack's node converts the snapshot itself).
    @cached_property
    def state(self) -> VehicleStateIn:
        return state_in(self.snapshot.state)

    @cached_property
    def tile(self) -> TileIn:
        return tile_in(self.snapshot.sdf)

    @cached_property
    def threat(self) -> ThreatIn:
        assessment = self.snapshot.threat
        return threat_in(assessment) if assessment is not None else ThreatIn()


class LocalPlanner(Protocol):
    """One cycle, plus the reaction to an e-brake message (the local planner's own subscriber)."""

    name: str

    def cycle(self, inp: CycleInputs) -> tuple[TrajectoryLike, PlannerStatus]: ...

    def on_ebrake(self, msg: EmergencyBrake, state: VehicleState, now_ns: int) -> TrajectoryLike | None:
        """The trajectory sent at once on an e-brake message, or None (no bypass, or not a rising edge)."""
