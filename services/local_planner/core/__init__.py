"""The local planner core: the paper's seven stages as a pure, compiled library.

No Zenoh here. `Planner(params).step(state, inputs, cycle_time_ns)` is the
whole cycle; `emergency_trajectory` is the e-brake bypass.
"""

from services.local_planner.core.inputs import (
    PathIn,
    PlannerInputs,
    ThreatIn,
    TileIn,
    VehicleStateIn,
    path_from_lists,
)
from services.local_planner.core.params import PlannerParams, load_params
from services.local_planner.core.planner import (
    Diagnostics,
    PlanOutput,
    Planner,
    PlannerState,
    TrajectoryOut,
    emergency_trajectory,
    hold_trajectory,
)

__all__ = [
    "Diagnostics",
    "PathIn",
    "PlanOutput",
    "Planner",
    "PlannerInputs",
    "PlannerParams",
    "PlannerState",
    "ThreatIn",
    "TileIn",
    "TrajectoryOut",
    "VehicleStateIn",
    "emergency_trajectory",
    "hold_trajectory",
    "load_params",
    "path_from_lists",
]
