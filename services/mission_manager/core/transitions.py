"""The mission FSM's declared transition table: every state change `step` makes is one of these rows.

States are paths: the top level (IDLE, ACTIVE, PAUSED, EMERGENCY_STOP,
COMPLETED, FAILED), inside ACTIVE the task's phase (PLANNING, EXECUTING,
RECOVERING) and inside EXECUTING the direction (FORWARD, REVERSING,
STANDING for a wait task, or YIELDING: the planner told to hold while the
fleet's reservation table gives another vehicle the way). A row's source matches a state and every state
below it (`ACTIVE` matches `ACTIVE/EXECUTING/FORWARD`). A target that stops
at EXECUTING takes its direction from the route (the path's first point, then
the planner's status) or STANDING for a wait task.

fsm.py moves only through `TABLE` (a transition not in it raises), and
`python -m services.mission_manager.transitions --write` renders `ROWS`
into the service's README (a test fails when they drift).
"""

from __future__ import annotations

import msgspec

IDLE = "IDLE"
ACTIVE = "ACTIVE"
PAUSED = "PAUSED"
EMERGENCY_STOP = "EMERGENCY_STOP"
COMPLETED = "COMPLETED"
FAILED = "FAILED"
TOP_STATES = (IDLE, ACTIVE, PAUSED, EMERGENCY_STOP, COMPLETED, FAILED)
PLANNING = "PLANNING"
EXECUTING = "EXECUTING"
RECOVERING = "RECOVERING"
PHASES = (PLANNING, EXECUTING, RECOVERING)
FORWARD = "FORWARD"
REVERSING = "REVERSING"
STANDING = "STANDING"
YIELDING = "YIELDING"
DIRECTIONS = (FORWARD, REVERSING, STANDING, YIELDING)

_RUNNING = ("ACTIVE/EXECUTING", "ACTIVE/RECOVERING")  # the planner drives (or holds) the vehicle on a route
_ENDED = (IDLE, COMPLETED, FAILED)


class Transition(msgspec.Struct, frozen=True):
    name: str
    sources: tuple[str, ...]
    event: str
    target: str
    when: str = ""

    def applies(self, state_path: str) -> bool:
        return any(state_path == s or state_path.startswith(s + "/") for s in self.sources)


ROWS = (
    Transition("start", _ENDED, "MissionRequest start", "ACTIVE/PLANNING",
               "a valid mission (or the loaded one) whose first task drives; asks for its route"),
    Transition("start_waiting", _ENDED, "MissionRequest start", "ACTIVE/EXECUTING/STANDING",
               "a valid mission whose first task is a wait"),
    Transition("planned", ("ACTIVE/PLANNING",), "PlanResult ok", "ACTIVE/EXECUTING",
               "the planner gets the route"),
    Transition("planned_in_emergency", ("ACTIVE/PLANNING",), "PlanResult ok", EMERGENCY_STOP,
               "the brake stands or an execution peer is lost"),
    Transition("plan_failed", ("ACTIVE/PLANNING",), "PlanResult refused", FAILED,
               "the global planner's reason (or why no answer came)"),
    Transition("plan_timeout", ("ACTIVE/PLANNING", "ACTIVE/RECOVERING"), "Tick", FAILED,
               "a plan request unanswered > plan_timeout_s"),
    Transition("reversing", ("ACTIVE/EXECUTING/FORWARD",), "PlannerStatus", "ACTIVE/EXECUTING/REVERSING",
               "the planner switched to a reverse segment (after its stop at the cusp)"),
    Transition("forward", ("ACTIVE/EXECUTING/REVERSING",), "PlannerStatus", "ACTIVE/EXECUTING/FORWARD",
               "the planner switched to a forward segment"),
    Transition("yield", ("ACTIVE/EXECUTING/FORWARD", "ACTIVE/EXECUTING/REVERSING"), "RightOfWay refused",
               "ACTIVE/EXECUTING/YIELDING",
               "another vehicle holds the way ahead (or is still planning): the planner is told to hold"),
    Transition("proceed", ("ACTIVE/EXECUTING/YIELDING",), "RightOfWay granted", "ACTIVE/EXECUTING",
               "the way ahead is reserved for this vehicle: the planner drives on"),
    Transition("yield_timeout", ("ACTIVE/EXECUTING/YIELDING",), "Tick", FAILED, "YIELDING > yield_timeout_s"),
    Transition("task_done", ("ACTIVE/EXECUTING",), "PlannerStatus completed / Tick", "ACTIVE/PLANNING",
               "the task is done (route completed, or the wait is over) and the next task drives"),
    Transition("task_done_waiting", ("ACTIVE/EXECUTING",), "PlannerStatus completed / Tick",
               "ACTIVE/EXECUTING/STANDING", "the task is done and the next task is a wait"),
    Transition("mission_done", ("ACTIVE/EXECUTING",), "PlannerStatus completed / Tick", COMPLETED,
               "the last task is done"),
    Transition("replan", ("ACTIVE/EXECUTING/FORWARD", "ACTIVE/EXECUTING/REVERSING"), "Tick", "ACTIVE/RECOVERING",
               "no_feasible_trajectory, blocked or off_route held > wait_before_replan_s, replans < max_replans: "
               "a route from the current pose to the waypoints left, avoiding every blockage seen"),
    Transition("replanned", ("ACTIVE/RECOVERING",), "PlanResult ok", "ACTIVE/EXECUTING",
               "the planner gets the new route"),
    Transition("replan_failed", ("ACTIVE/RECOVERING",), "PlanResult refused", FAILED,
               "the hold, then the global planner's reason"),
    Transition("replans_exhausted", ("ACTIVE/EXECUTING/FORWARD", "ACTIVE/EXECUTING/REVERSING"), "Tick", FAILED,
               "a recoverable hold > wait_before_replan_s after max_replans replans of the task"),
    Transition("stalled", ("ACTIVE/EXECUTING/FORWARD", "ACTIVE/EXECUTING/REVERSING"), "Tick", FAILED,
               "another hold (stale_state, no_sdf, stale_sdf, no_path, ...) > stall_timeout_s"),
    Transition("emergency", _RUNNING, "EmergencyBrake raised", EMERGENCY_STOP,
               "the planner's own e-brake subscriber has stopped the vehicle; a replan in flight is abandoned"),
    Transition("peer_lost", _RUNNING, "PeerChange lost", EMERGENCY_STOP,
               "an execution peer seen alive is gone; a replan in flight is abandoned"),
    Transition("released", (EMERGENCY_STOP,), "EmergencyBrake released / PeerChange back", "ACTIVE/EXECUTING",
               "the brake is down and every execution peer is back (peer_return = resume)"),
    Transition("peer_back_fail", (EMERGENCY_STOP,), "PeerChange back", FAILED,
               "a lost peer came back and peer_return = fail"),
    Transition("peer_timeout", (EMERGENCY_STOP,), "Tick", FAILED, "an execution peer gone > peer_timeout_s"),
    Transition("emergency_timeout", (EMERGENCY_STOP,), "Tick", FAILED, "EMERGENCY_STOP > emergency_timeout_s"),
    Transition("pause", (*_RUNNING, EMERGENCY_STOP), "MissionRequest pause", PAUSED,
               "the planner is told inactive (it stops the vehicle); a replan in flight is abandoned"),
    Transition("resume", (PAUSED,), "MissionRequest resume", "ACTIVE/EXECUTING", "nothing holds the vehicle"),
    Transition("resume_in_emergency", (PAUSED,), "MissionRequest resume", EMERGENCY_STOP,
               "the brake stands or an execution peer is lost"),
    Transition("abort", (ACTIVE, PAUSED, EMERGENCY_STOP, COMPLETED, FAILED), "MissionRequest abort", IDLE,
               "the mission is dropped"),
    Transition("restored", (IDLE,), "Restored", "ACTIVE/PLANNING",
               "a restarted mission manager's saved mission was ACTIVE or EMERGENCY_STOP: its task is planned "
               "again from where the vehicle stands (the brake and the peers are heard anew)"),
    Transition("restored_waiting", (IDLE,), "Restored", "ACTIVE/EXECUTING/STANDING",
               "the saved mission was standing out a wait task: it stands out what was left"),
    Transition("restored_paused", (IDLE,), "Restored", PAUSED, "the saved mission was PAUSED: it stays paused"),
)

TABLE: dict[str, Transition] = {t.name: t for t in ROWS}
assert len(TABLE) == len(ROWS), "transition names are unique"


def split(state_path: str) -> tuple[str, str, str]:
    """(top, phase, direction) of a state path; missing parts are ""."""
    parts = state_path.split("/")
    return parts[0], parts[1] if len(parts) > 1 else "", parts[2] if len(parts) > 2 else ""
