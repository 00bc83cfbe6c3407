"""Events into and actions out of the mission FSM that are not wire messages.

The FSM also takes three wire messages as events, unchanged:
`MissionRequest` (operator), `PlannerStatus` (local planner) and
`EmergencyBrake` (threat). It answers a `MissionRequest` with a
`MissionReply` action.
"""

from __future__ import annotations

from typing import Any

import msgspec

from common.schemas import EmergencyBrake, GlobalPath, MissionReply, MissionRequest, PlannerStatus, Pose2D, Region

# --- events -----------------------------------------------------------------


class PlanResult(msgspec.Struct, frozen=True):
    """The global planner's answer to a `RequestPlan` (or the shell's failure to get one)."""

    route_id: str
    ok: bool
    reason: str = ""
    path: GlobalPath | None = None


class PeerChange(msgspec.Struct, frozen=True):
    """A liveliness token `fleet/{vehicle}/alive/{peer}` appeared (alive) or vanished."""

    peer: str
    alive: bool


class RightOfWay(msgspec.Struct, frozen=True):
    """The fleet's reservation table (core/reservations.py) on this vehicle's way ahead, every tick."""

    granted: bool
    reason: str = ""  # why not: who holds the way, or whose route is not known yet


class Tick(msgspec.Struct, frozen=True):
    """Time passes: timeouts are evaluated on ticks only."""


class Restored(msgspec.Struct, frozen=True):
    """A restarted mission manager found the state it had saved (`snapshot`, as of `saved_at_s` on its clock
    then): an in-progress mission resumes (fsm.py, "Restored")."""

    snapshot: Any  # MissionFsm (typed Any: fsm.py imports this module)
    saved_at_s: float


Event = MissionRequest | PlanResult | PlannerStatus | EmergencyBrake | PeerChange | RightOfWay | Tick | Restored

# --- actions ----------------------------------------------------------------


class RequestPlan(msgspec.Struct, frozen=True):
    """Ask the global planner for a route from the vehicle's current pose (the shell fills the start)."""

    route_id: str
    mission_id: str
    waypoints: tuple[Pose2D, ...]
    directions: tuple[int, ...]
    strategy: str
    avoid: tuple[Region, ...] = ()  # where the route was found blocked (a replan keeps out of them)
    implement_width_m: float | None = None  # a cover task's swath
    headland_m: float | None = None  # a cover task's turning strip


class CommandPlanner(msgspec.Struct, frozen=True):
    """The planner command changed: publish it (the shell repeats the latest as a heartbeat)."""

    active: bool
    context: str
    route_id: str
    mission_id: str


class StateChanged(msgspec.Struct, frozen=True):
    """The mission state, its cause or the task changed: log it and publish MissionState.

    States are paths (`ACTIVE/EXECUTING/FORWARD`); `transition` names the row of the
    table taken ("" when only the cause changed, e.g. the planner's hold).
    """

    from_state: str
    to_state: str
    reason: str
    mission_id: str
    transition: str = ""
    task_index: int = -1


Action = RequestPlan | CommandPlanner | StateChanged | MissionReply
