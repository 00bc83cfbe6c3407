"""The hierarchical mission FSM: an explicit state and one pure `step`.

    IDLE --start--> PLANNING --plan ok--> EXECUTING --completion--> COMPLETED
                       |                   |  FOLLOWING      (planner optimizing)
                       plan failed/        |  WAITING_CLEAR  (planner holds the vehicle, or a peer is lost)
                       timed out           |  RECOVERING     (replanning to the remaining waypoints)
                       v                   |
                     FAILED <--------------+-- replan limit, stall, peer timeout
    EXECUTING <--ebrake falls-- EMERGENCY_STOP <--ebrake rises-- EXECUTING  (timeout -> FAILED)
    EXECUTING / EMERGENCY_STOP --pause--> PAUSED --resume--> EXECUTING
    any --abort--> IDLE

`step(fsm, event, now_s, params) -> (fsm', actions)` is deterministic: no
clock, no randomness, no dict or set order; time comes in as `now_s` and
timeouts are evaluated on `Tick` events only. The planner command and the
EXECUTING substate are derived from the state (never set on the side), so the
same events at the same times give the same states and actions.

Choices the brief left open:
- A peer counts as lost only after it was seen alive (a deployment without,
  say, a threat process still runs). A lost execution peer turns EXECUTING
  into WAITING_CLEAR; if it does not come back within `peer_timeout_s`
  (0: at once) the mission FAILS naming the peer. The vehicle is safe
  meanwhile: its watchdog and the planner's input-age checks stop it.
- Planner statuses with `active=False` are ignored: the planner has not yet
  adopted our command (it says "inactive" until it does).
- `completion.completed` or `reason == "completed"` completes the mission,
  except in EMERGENCY_STOP (completion counts once the brake is released).
- The emergency brake abandons a replan in flight; if the planner is still
  blocked after the brake is released, a new wait (and replan) starts.
- `off_route` (at rest where its route ends, but out of reach of the end point:
  the vehicle swung wide and would wait there for good) is waited out and
  replanned from the current pose like `no_feasible_trajectory`.
- A planner hold other than `no_feasible_trajectory`, `blocked` or `off_route` (stale_state,
  no_sdf, stale_sdf, no_path, emergency_brake without our flag, unknown reasons)
  lasting longer than `stall_timeout_s` FAILS the mission.
- `blocked` (the route ahead is blocked within the corridor) is waited out
  like `no_feasible_trajectory`, then replanned from the current pose with the
  blocked region to avoid (every blockage seen this mission accumulates); after
  `max_replans`, or when the global planner cannot route round it, the mission
  FAILS with a reason starting "blocked". A replan asks for `replan_strategy`
  (`auto`: the global planner's obstacle-aware search where it has a world),
  not the mission's own strategy, which drew the line through the wall.
- The replan count is per mission.
- `load` keeps a mission (checked like a start) in any state; a start without
  waypoints starts it (the operator's `steerstack mission load FILE`, then `start`).
"""

from __future__ import annotations

import msgspec

from common.schemas import EmergencyBrake, MissionReply, MissionRequest, PlannerStatus, Pose2D, Region
from services.mission_manager.core import route as route_geometry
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
from services.mission_manager.core.params import MissionParams

IDLE = "IDLE"
PLANNING = "PLANNING"
EXECUTING = "EXECUTING"
PAUSED = "PAUSED"
EMERGENCY_STOP = "EMERGENCY_STOP"
COMPLETED = "COMPLETED"
FAILED = "FAILED"
FOLLOWING = "FOLLOWING"
WAITING_CLEAR = "WAITING_CLEAR"
RECOVERING = "RECOVERING"

NO_FEASIBLE = "no_feasible_trajectory"
BLOCKED = "blocked"
OFF_ROUTE = "off_route"  # at rest where its route ends, out of reach of the end point
RECOVERABLE = (NO_FEASIBLE, BLOCKED, OFF_ROUTE)  # holds the mission waits out, then replans
DEFAULT_CONTEXT = "open_area_following"
_IN_PROGRESS = (PLANNING, EXECUTING, PAUSED, EMERGENCY_STOP)
_PLANNER_ACTIVE = (EXECUTING, EMERGENCY_STOP)


class Mission(msgspec.Struct, frozen=True):
    mission_id: str
    context: str
    strategy: str
    waypoints: tuple[Pose2D, ...]
    directions: tuple[int, ...]


class Route(msgspec.Struct, frozen=True):
    """The route being driven: the waypoints it was planned to and where they lie on its path."""

    route_id: str
    waypoints: tuple[Pose2D, ...]
    directions: tuple[int, ...]
    indices: tuple[int, ...]  # dense path index of each waypoint
    progress_base: float  # mission progress when this route began


class MissionFsm(msgspec.Struct, frozen=True):
    state: str = IDLE
    substate: str = ""  # EXECUTING only
    reason: str = ""
    entered_s: float = 0.0  # when (state, substate) began
    mission: Mission | None = None
    route: Route | None = None
    pending: RequestPlan | None = None  # the plan request awaiting its PlanResult
    plans_requested: int = 0  # makes route ids unique
    missions_started: int = 0  # names missions started without an id
    replans: int = 0
    hold: str = ""  # the planner's reason for holding the vehicle; "" while optimizing
    hold_since_s: float = 0.0
    ebrake: bool = False
    ebrake_reason: str = ""
    peers_alive: tuple[str, ...] = ()  # sorted
    peers_lost: tuple[tuple[str, float], ...] = ()  # (peer, lost at s), sorted; seen alive, then gone
    pointer: int = 0  # the planner's path pointer on the current route
    progress: float = 0.0  # mission progress in [0, 1]
    blockage: Region | None = None  # where the planner last reported the route blocked
    avoid: tuple[Region, ...] = ()  # blocked regions of this mission, for its replans
    recovering_from: str = ""  # the hold the pending replan answers ("" for the first plan)
    loaded: Mission | None = None  # the operator's loaded mission, started by a start without waypoints


def planner_command(fsm: MissionFsm) -> CommandPlanner:
    """The command the local planner should hold now (active only while executing)."""
    return CommandPlanner(
        active=fsm.state in _PLANNER_ACTIVE and fsm.route is not None,
        context=fsm.mission.context if fsm.mission else DEFAULT_CONTEXT,
        route_id=fsm.route.route_id if fsm.route else "",
        mission_id=fsm.mission.mission_id if fsm.mission else "",
    )


def step(
    fsm: MissionFsm, event: Event, now_s: float, params: MissionParams = MissionParams()
) -> tuple[MissionFsm, list[Action]]:
    """Apply one event at time `now_s`; return the new state and the actions to carry out.

    Actions come in this order: StateChanged, CommandPlanner, RequestPlan, MissionReply.
    """
    reply: tuple[bool, str] | None = None
    match event:
        case MissionRequest():
            new, reply = _on_request(fsm, event, now_s, params)
        case PlanResult():
            new = _on_plan(fsm, event, now_s)
        case PlannerStatus():
            new = _on_status(fsm, event, now_s)
        case EmergencyBrake():
            new = _on_ebrake(fsm, event, now_s)
        case PeerChange():
            new = _on_peer(fsm, event, now_s, params)
        case Tick():
            new = _on_tick(fsm, now_s, params)
        case _:
            raise TypeError(f"not a mission event: {type(event).__name__}")
    new = _settle(fsm, new, now_s, params)

    actions: list[Action] = []
    if (new.state, new.substate, new.reason) != (fsm.state, fsm.substate, fsm.reason):
        mission = new.mission or fsm.mission
        actions.append(
            StateChanged(fsm.state, fsm.substate, new.state, new.substate, new.reason, mission.mission_id if mission else "")
        )
    command = planner_command(new)
    if command != planner_command(fsm):
        actions.append(command)
    if new.pending is not None and (fsm.pending is None or new.pending.route_id != fsm.pending.route_id):
        actions.append(new.pending)  # route ids never repeat, so a new id is a new request
    if reply is not None:
        actions.append(MissionReply(ok=reply[0], state=new.state, reason=reply[1]))
    return new, actions


# --- event handlers ---------------------------------------------------------


def _on_request(
    fsm: MissionFsm, req: MissionRequest, now_s: float, params: MissionParams
) -> tuple[MissionFsm, tuple[bool, str]]:
    mission_id = fsm.mission.mission_id if fsm.mission else ""
    match req.action:
        case "status":
            return fsm, (True, fsm.reason)
        case "load":
            problem = _check_start(req, params)
            if problem:
                return fsm, (False, problem.replace("start needs", "load needs"))
            mission = _mission(req, req.mission_id or f"mission-{fsm.missions_started + 1}")
            return msgspec.structs.replace(fsm, loaded=mission), (
                True, f"loaded mission {mission.mission_id}: {len(mission.waypoints)} waypoints, {mission.context}")
        case "start":
            if fsm.state in _IN_PROGRESS:
                return fsm, (False, f"mission {mission_id} is {fsm.state}; abort it first")
            if not req.waypoints and fsm.loaded is not None:  # start the loaded mission
                mission = fsm.loaded
            else:
                problem = _check_start(req, params)
                if problem:
                    return fsm, (False, problem)
                mission = _mission(req, req.mission_id or f"mission-{fsm.missions_started + 1}")
            new = msgspec.structs.replace(
                fsm,
                state=PLANNING,
                substate="",
                reason=f"planning mission {mission.mission_id}",
                mission=mission,
                route=None,
                missions_started=fsm.missions_started + 1,
                replans=0,
                hold="",
                pointer=0,
                progress=0.0,
                blockage=None,
                avoid=(),
                recovering_from="",
            )
            return _request_plan(new, mission.waypoints, mission.directions), (True, "planning")
        case "pause":
            if fsm.state not in _PLANNER_ACTIVE:
                return fsm, (False, f"cannot pause in {fsm.state}")
            return msgspec.structs.replace(fsm, state=PAUSED, reason="paused by operator", pending=None, hold=""), (
                True,
                "paused",
            )
        case "resume":
            if fsm.state != PAUSED:
                return fsm, (False, f"cannot resume in {fsm.state}")
            return _enter_executing(fsm, now_s, "resumed by operator"), (True, "resumed")
        case "abort":
            if fsm.state == IDLE:
                return fsm, (True, "nothing to abort")
            new = msgspec.structs.replace(
                fsm, state=IDLE, reason="aborted by operator", mission=None, route=None, pending=None, hold=""
            )
            return new, (True, f"mission {mission_id} aborted")
    raise AssertionError(req.action)  # MissionRequest.action is a Literal; msgspec rejects others


def _mission(req: MissionRequest, mission_id: str) -> Mission:
    return Mission(mission_id=mission_id, context=req.context, strategy=req.strategy,
                   waypoints=tuple(req.waypoints), directions=tuple(req.directions))


def _check_start(req: MissionRequest, params: MissionParams) -> str:
    if not req.waypoints:
        return "start needs at least one waypoint (or a mission loaded first)"
    if req.directions and len(req.directions) != len(req.waypoints):
        return f"directions has {len(req.directions)} entries, waypoints {len(req.waypoints)}"
    if any(d not in (1, -1) for d in req.directions):
        return f"directions must be +1 or -1, got {list(req.directions)}"
    if req.context not in params.contexts:
        return f"unknown context {req.context!r}; known: {', '.join(params.contexts)}"
    return ""


def _on_plan(fsm: MissionFsm, result: PlanResult, now_s: float) -> MissionFsm:
    pending = fsm.pending
    if pending is None or result.route_id != pending.route_id:
        return fsm  # an answer to a request we abandoned
    if not result.ok or result.path is None:
        why = result.reason or ("no path in the reply" if result.ok else "no reason given")
        prefix = f"{fsm.recovering_from}: re" if fsm.recovering_from else ""
        return _fail(fsm, f"{prefix}plan {result.route_id} failed: {why}")
    route = Route(
        route_id=pending.route_id,
        waypoints=pending.waypoints,
        directions=pending.directions,
        indices=route_geometry.waypoint_indices(result.path.x, result.path.y, pending.waypoints),
        progress_base=fsm.progress,
    )
    new = msgspec.structs.replace(fsm, route=route, pending=None, pointer=0, recovering_from="")
    return _enter_executing(new, now_s, f"route {route.route_id} planned")


def _on_status(fsm: MissionFsm, status: PlannerStatus, now_s: float) -> MissionFsm:
    if fsm.state not in _PLANNER_ACTIVE or not status.active or fsm.route is None:
        return fsm
    base = fsm.route.progress_base
    route_progress = min(max(status.progress, 0.0), 1.0)  # MissionState.progress is bounded to [0, 1]
    new = msgspec.structs.replace(fsm, pointer=status.pointer, progress=base + (1.0 - base) * route_progress)
    if fsm.state == EMERGENCY_STOP:
        return new
    if (status.completion is not None and status.completion.completed) or status.reason == "completed":
        return msgspec.structs.replace(
            new, state=COMPLETED, reason="planner declared completion", progress=1.0, pending=None, hold=""
        )
    if fsm.pending is not None:
        return new  # replanning: holds of the old route no longer matter
    if status.blockage is not None:
        b = status.blockage
        new = msgspec.structs.replace(new, blockage=Region(x=b.x, y=b.y, radius_m=b.radius_m))
    if status.reason != fsm.hold:
        return msgspec.structs.replace(new, hold=status.reason, hold_since_s=now_s)
    return new


def _on_ebrake(fsm: MissionFsm, brake: EmergencyBrake, now_s: float) -> MissionFsm:
    if brake.active == fsm.ebrake:
        return fsm  # a heartbeat, not an edge
    new = msgspec.structs.replace(fsm, ebrake=brake.active, ebrake_reason=brake.reason if brake.active else "")
    if brake.active and fsm.state == EXECUTING:
        # The planner stays active: its own e-brake subscriber stops the vehicle, and it resumes on release.
        return msgspec.structs.replace(
            new, state=EMERGENCY_STOP, reason=_ebrake_reason(new), pending=None, hold=""
        )
    if not brake.active and fsm.state == EMERGENCY_STOP:
        return _enter_executing(new, now_s, "emergency brake released")
    return new


def _on_peer(fsm: MissionFsm, change: PeerChange, now_s: float, params: MissionParams) -> MissionFsm:
    alive = set(fsm.peers_alive)
    lost = dict(fsm.peers_lost)
    if change.alive:
        alive.add(change.peer)
        lost.pop(change.peer, None)
    elif change.peer in alive:
        alive.discard(change.peer)
        lost[change.peer] = now_s
    else:
        return fsm  # never seen alive: not a loss
    new = msgspec.structs.replace(fsm, peers_alive=tuple(sorted(alive)), peers_lost=tuple(sorted(lost.items())))
    if params.peer_timeout_s == 0.0 and new.state in _PLANNER_ACTIVE:
        peer = _lost_execution_peer(new, params)
        if peer:
            return _fail(new, f"peer_lost: {peer}")
    return new


def _on_tick(fsm: MissionFsm, now_s: float, params: MissionParams) -> MissionFsm:
    if fsm.state in _PLANNER_ACTIVE:
        for peer, lost_at in fsm.peers_lost:
            if peer in params.execution_peers and now_s - lost_at > params.peer_timeout_s:
                return _fail(fsm, f"peer_lost: {peer} gone for > {params.peer_timeout_s:g} s")
    if fsm.state == EMERGENCY_STOP and now_s - fsm.entered_s > params.emergency_timeout_s:
        return _fail(fsm, f"emergency stop lasted > {params.emergency_timeout_s:g} s")
    if fsm.pending is not None:
        if now_s - fsm.entered_s > params.plan_timeout_s:
            return _fail(fsm, f"plan {fsm.pending.route_id} unanswered for > {params.plan_timeout_s:g} s")
        return fsm
    if fsm.state != EXECUTING or not fsm.hold or _lost_execution_peer(fsm, params):
        return fsm
    held_s = now_s - fsm.hold_since_s
    if fsm.hold in RECOVERABLE:
        if held_s <= params.wait_before_replan_s:
            return fsm
        if fsm.replans >= params.max_replans:
            return _fail(fsm, f"{fsm.hold} for > {params.wait_before_replan_s:g} s after {fsm.replans} replans")
        return _replan(fsm, params)
    if held_s > params.stall_timeout_s:
        return _fail(fsm, f"{fsm.hold} for > {params.stall_timeout_s:g} s")
    return fsm


# --- transitions ------------------------------------------------------------


def _request_plan(fsm: MissionFsm, waypoints: tuple[Pose2D, ...], directions: tuple[int, ...],
                  strategy: str = "") -> MissionFsm:
    assert fsm.mission is not None
    n = fsm.plans_requested + 1
    pending = RequestPlan(
        route_id=f"{fsm.mission.mission_id}-r{n}",
        mission_id=fsm.mission.mission_id,
        waypoints=waypoints,
        directions=directions,
        strategy=strategy or fsm.mission.strategy,
        avoid=fsm.avoid,
    )
    return msgspec.structs.replace(fsm, pending=pending, plans_requested=n)


def _replan(fsm: MissionFsm, params: MissionParams) -> MissionFsm:
    assert fsm.route is not None
    waypoints, directions = route_geometry.remaining(
        fsm.route.waypoints, fsm.route.directions, fsm.route.indices, fsm.pointer
    )
    n = fsm.replans + 1
    avoid = fsm.avoid
    if fsm.hold == BLOCKED and fsm.blockage is not None and fsm.blockage not in avoid:
        avoid = (*avoid, fsm.blockage)
    new = msgspec.structs.replace(
        fsm,
        replans=n,
        hold="",
        avoid=avoid,
        recovering_from=fsm.hold,
        reason=f"{fsm.hold} for > {params.wait_before_replan_s:g} s: replan {n}/{params.max_replans}",
    )
    return _request_plan(new, waypoints, directions, params.replan_strategy)


def _enter_executing(fsm: MissionFsm, now_s: float, reason: str) -> MissionFsm:
    if fsm.ebrake:
        return msgspec.structs.replace(fsm, state=EMERGENCY_STOP, reason=_ebrake_reason(fsm), hold="")
    return msgspec.structs.replace(fsm, state=EXECUTING, substate=FOLLOWING, reason=reason, hold="", hold_since_s=now_s)


def _fail(fsm: MissionFsm, reason: str) -> MissionFsm:
    return msgspec.structs.replace(fsm, state=FAILED, reason=reason, pending=None, hold="")


def _ebrake_reason(fsm: MissionFsm) -> str:
    return f"emergency brake: {fsm.ebrake_reason}" if fsm.ebrake_reason else "emergency brake"


def _lost_execution_peer(fsm: MissionFsm, params: MissionParams) -> str:
    return next((peer for peer, _ in fsm.peers_lost if peer in params.execution_peers), "")


def _settle(old: MissionFsm, new: MissionFsm, now_s: float, params: MissionParams) -> MissionFsm:
    """Derive the EXECUTING substate and its reason; stamp the entry time of a new (state, substate)."""
    if new.state == EXECUTING:
        lost = _lost_execution_peer(new, params)
        if new.pending is not None:
            substate, reason = RECOVERING, new.reason
        elif lost:
            substate, reason = WAITING_CLEAR, f"waiting for peer {lost}"
        elif new.hold:
            substate, reason = WAITING_CLEAR, new.hold
        elif old.state == EXECUTING and old.substate == WAITING_CLEAR:
            substate, reason = FOLLOWING, f"cleared: {old.reason}"
        else:
            substate, reason = FOLLOWING, new.reason
        new = msgspec.structs.replace(new, substate=substate, reason=reason)
    elif new.substate:
        new = msgspec.structs.replace(new, substate="")
    if (new.state, new.substate) != (old.state, old.substate):
        new = msgspec.structs.replace(new, entered_s=now_s)
    return new
