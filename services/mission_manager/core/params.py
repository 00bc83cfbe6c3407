"""Mission policy parameters: one frozen Struct, validated on load (docs/style.md, habit 5)."""

from __future__ import annotations

from typing import Annotated, Literal

import msgspec
from msgspec import Meta

PEERS = ("local_planner", "vehicle_sim", "threat", "global_planner")
CONTEXTS = ("open_area_following", "precision_arrival", "reverse_docking")


class MissionParams(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """How the mission FSM reacts to trouble. Times are seconds of the `now_s` passed to `step`."""

    # no_feasible_trajectory, blocked or off_route must persist this long before a replan (RECOVERING).
    wait_before_replan_s: Annotated[float, Meta(ge=0.0, le=600.0)] = 3.0
    # Replans allowed per task; one more recoverable wait fails the mission.
    max_replans: Annotated[int, Meta(ge=0, le=100)] = 2
    # EMERGENCY_STOP lasting longer than this fails the mission.
    emergency_timeout_s: Annotated[float, Meta(gt=0.0, le=3600.0)] = 60.0
    # An execution peer lost for longer than this (in EMERGENCY_STOP) fails the mission. Long enough for a
    # supervisor to restart a service (a local planner loads its compiled kernels in a few seconds).
    peer_timeout_s: Annotated[float, Meta(ge=0.0, le=600.0)] = 30.0
    # What a lost execution peer's return does: resume the task, or fail the mission.
    peer_return: Literal["resume", "fail"] = "resume"
    # The planner holding the vehicle for a reason other than no_feasible_trajectory, blocked or off_route
    # (stale_state, no_sdf, stale_sdf, no_path, emergency_brake) longer than this fails the mission.
    stall_timeout_s: Annotated[float, Meta(gt=0.0, le=3600.0)] = 10.0
    # A plan request (first plan or replan) unanswered for longer than this fails the mission.
    plan_timeout_s: Annotated[float, Meta(gt=0.0, le=600.0)] = 5.0
    # Peers whose loss stops the vehicle (EMERGENCY_STOP) while it runs a route.
    execution_peers: tuple[str, ...] = ("local_planner", "vehicle_sim", "threat")
    # The global planner strategy a replan asks for ("": the task's own). `auto` gets the obstacle-aware
    # search (hybrid_astar) wherever the global planner has a world, so a replan can route round a blockage.
    # A cover task always replans with its own strategy (coverage).
    replan_strategy: str = "auto"
    # Waiting for the right of way (YIELDING) longer than this fails the mission (core/reservations.py, limits).
    yield_timeout_s: Annotated[float, Meta(gt=0.0, le=3600.0)] = 120.0
    # Mission contexts the local planner knows; a task with another name is rejected.
    contexts: tuple[str, ...] = CONTEXTS

    def __post_init__(self) -> None:
        unknown = sorted(set(self.execution_peers) - set(PEERS))
        if unknown:
            raise ValueError(f"execution_peers {unknown} not in {list(PEERS)}")
        if not self.contexts:
            raise ValueError("contexts must name at least one mission context")
