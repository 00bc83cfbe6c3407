"""Mission manager core: the pure mission FSM (no Zenoh, no clock).

    from services.mission_manager.core import MissionFsm, MissionParams, Tick, step
    fsm, actions = step(MissionFsm(), MissionRequest(action="start", waypoints=[...]), now_s=0.0)
"""

from services.mission_manager.core.fsm import (
    Mission,
    MissionFsm,
    Route,
    current_task,
    planner_command,
    state_path,
    step,
    substate,
)
from services.mission_manager.core.messages import (
    Action,
    CommandPlanner,
    Event,
    PeerChange,
    PlanResult,
    RequestPlan,
    Restored,
    RightOfWay,
    StateChanged,
    Tick,
)
from services.mission_manager.core.params import CONTEXTS, PEERS, MissionParams
from services.mission_manager.core.tasks import Task
from services.mission_manager.core.transitions import (
    ACTIVE,
    COMPLETED,
    EMERGENCY_STOP,
    EXECUTING,
    FAILED,
    FORWARD,
    IDLE,
    PAUSED,
    PLANNING,
    RECOVERING,
    REVERSING,
    STANDING,
    TABLE,
    YIELDING,
    Transition,
)

__all__ = [
    "ACTIVE",
    "COMPLETED",
    "CONTEXTS",
    "EMERGENCY_STOP",
    "EXECUTING",
    "FAILED",
    "FORWARD",
    "IDLE",
    "PAUSED",
    "PEERS",
    "PLANNING",
    "RECOVERING",
    "REVERSING",
    "STANDING",
    "TABLE",
    "Action",
    "CommandPlanner",
    "Event",
    "Mission",
    "MissionFsm",
    "MissionParams",
    "PeerChange",
    "PlanResult",
    "RequestPlan",
    "Restored",
    "RightOfWay",
    "Route",
    "StateChanged",
    "Task",
    "Tick",
    "Transition",
    "YIELDING",
    "current_task",
    "planner_command",
    "state_path",
    "step",
    "substate",
]
