"""Mission manager core: the pure mission FSM (no Zenoh, no clock).

    from services.mission_manager.core import MissionFsm, MissionParams, Tick, step
    fsm, actions = step(MissionFsm(), MissionRequest(action="start", waypoints=[...]), now_s=0.0)
"""

from services.mission_manager.core.fsm import (
    COMPLETED,
    EMERGENCY_STOP,
    EXECUTING,
    FAILED,
    FOLLOWING,
    IDLE,
    PAUSED,
    PLANNING,
    RECOVERING,
    WAITING_CLEAR,
    Mission,
    MissionFsm,
    Route,
    planner_command,
    step,
)
from services.mission_manager.core.messages import (
    Action,
    CommandPlanner,
    Event,
    PeerChange,
    PlanResult,
    RequestPlan,
    StateChanged,
    Tick,
)
from services.mission_manager.core.params import CONTEXTS, PEERS, MissionParams

__all__ = [
    "COMPLETED",
    "CONTEXTS",
    "EMERGENCY_STOP",
    "EXECUTING",
    "FAILED",
    "FOLLOWING",
    "IDLE",
    "PAUSED",
    "PEERS",
    "PLANNING",
    "RECOVERING",
    "WAITING_CLEAR",
    "Action",
    "CommandPlanner",
    "Event",
    "Mission",
    "MissionFsm",
    "MissionParams",
    "PeerChange",
    "PlanResult",
    "RequestPlan",
    "Route",
    "StateChanged",
    "Tick",
    "planner_command",
    "step",
]
