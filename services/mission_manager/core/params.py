"""Mission policy parameters: one frozen Struct, validated on load (STYLE habit 5)."""

from __future__ import annotations

from typing import Annotated

import msgspec
from msgspec import Meta

PEERS = ("local_planner", "vehicle_sim", "threat", "global_planner")
CONTEXTS = ("open_area_following", "precision_arrival", "reverse_docking")


class MissionParams(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    """How the mission FSM reacts to trouble. Times are seconds of the `now_s` passed to `step`."""

    # no_feasible_trajectory must persist this long before a replan (RECOVERING).
    wait_before_replan_s: Annotated[float, Meta(ge=0.0, le=600.0)] = 3.0
    # Replans allowed per mission; one more blocked wait fails the mission.
    max_replans: Annotated[int, Meta(ge=0, le=100)] = 2
    # EMERGENCY_STOP lasting longer than this fails the mission.
    emergency_timeout_s: Annotated[float, Meta(gt=0.0, le=3600.0)] = 60.0
    # A needed peer lost for longer than this fails the mission (0: at once).
    peer_timeout_s: Annotated[float, Meta(ge=0.0, le=600.0)] = 2.0
    # The planner holding the vehicle for a reason other than no_feasible_trajectory
    # (stale_state, no_sdf, stale_sdf, no_path, emergency_brake) longer than this fails the mission.
    stall_timeout_s: Annotated[float, Meta(gt=0.0, le=3600.0)] = 10.0
    # A plan request (first plan or replan) unanswered for longer than this fails the mission.
    plan_timeout_s: Annotated[float, Meta(gt=0.0, le=600.0)] = 5.0
    # Peers whose loss matters while the vehicle executes (EXECUTING, EMERGENCY_STOP).
    execution_peers: tuple[str, ...] = ("local_planner", "vehicle_sim", "threat")
    # The global planner strategy a replan asks for ("": the mission's own). `auto` gets the obstacle-aware
    # search (hybrid_astar) wherever the global planner has a world, so a replan can route round a blockage.
    replan_strategy: str = "auto"
    # Mission contexts the local planner knows; a start with another name is rejected.
    contexts: tuple[str, ...] = CONTEXTS

    def __post_init__(self) -> None:
        unknown = sorted(set(self.execution_peers) - set(PEERS))
        if unknown:
            raise ValueError(f"execution_peers {unknown} not in {list(PEERS)}")
        if not self.contexts:
            raise ValueError("contexts must name at least one mission context")
