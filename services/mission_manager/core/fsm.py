"""The hierarchical mission FSM: an explicit state and one pure `step`.

A mission is a sequence of tasks (core/tasks.py). The top level is IDLE,
ACTIVE, PAUSED, EMERGENCY_STOP, COMPLETED or FAILED; inside ACTIVE the task in
progress is PLANNING its route, EXECUTING it (FORWARD, REVERSING, or STANDING
for a wait task) or RECOVERING (replanning round what holds it). Every state
change is a row of the declared table (core/transitions.py), named in the
`StateChanged` action with its cause; the table is rendered into the
service's README.

`step(fsm, event, now_s, params) -> (fsm', actions)` is deterministic: no
clock, no randomness, no dict or set order; time comes in as `now_s` and
timeouts are evaluated on `Tick` events only. The planner command is derived
from the state (never set on the side), so the same events at the same times
give the same states and actions.

In a fleet, a `RightOfWay` event each tick (core/reservations.py) moves a
route being driven into EXECUTING/YIELDING (the planner told to hold) and back.

Choices the brief left open (services/mission_manager/README.md, "Decisions"):
- A peer counts as lost only after it was seen alive (a deployment without,
  say, a threat process still runs). A lost execution peer while the vehicle
  runs a route is an EMERGENCY_STOP; when it is back the mission resumes
  (`peer_return = "resume"`) or fails (`"fail"`); gone > `peer_timeout_s`
  fails it. Lost while PLANNING or PAUSED, it is remembered: the route, or the
  resume, enters EMERGENCY_STOP.
- Planner statuses with `active=False` are ignored (the planner has not yet
  adopted our command), and so are statuses of another route than ours (a
  finished task's completion still in flight must not complete the next).
- Completion counts only in EXECUTING: never during EMERGENCY_STOP, and not
  in RECOVERING (the old route's end is not the task's).
- The emergency brake, a lost peer and a pause abandon a replan in flight;
  if the planner still holds the vehicle afterwards, a new wait starts.
- `no_feasible_trajectory`, `blocked` and `off_route` are waited out, then
  replanned from the current pose to the task's waypoints not yet passed,
  keeping out of every blocked region seen this mission, with
  `replan_strategy`; after `max_replans` replans of the task it fails.
- Another planner hold lasting longer than `stall_timeout_s` fails the
  mission. A failed task fails the mission: tasks build on each other.
- Progress gives each task an equal share; a route's progress continues
  across its replans; a wait counts its elapsed time.
- `load` keeps a mission (checked like a start) in any state; a start without
  waypoints or tasks starts it.
"""

from __future__ import annotations

import msgspec

from common.schemas import EmergencyBrake, MissionReply, MissionRequest, PlannerStatus, Pose2D, Region
from services.mission_manager.core import route as route_geometry
from services.mission_manager.core import tasks as task_rules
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
from services.mission_manager.core.params import MissionParams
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
    split,
)

NO_FEASIBLE = "no_feasible_trajectory"
BLOCKED = "blocked"
OFF_ROUTE = "off_route"  # at rest where its route ends, out of reach of the end point
RECOVERABLE = (NO_FEASIBLE, BLOCKED, OFF_ROUTE)  # holds the mission waits out, then replans
DEFAULT_CONTEXT = "open_area_following"
_IN_PROGRESS = (ACTIVE, PAUSED, EMERGENCY_STOP)


class Mission(msgspec.Struct, frozen=True):
    mission_id: str
    tasks: tuple[Task, ...]


class Route(msgspec.Struct, frozen=True):
    """The route being driven: the waypoints it was planned to and where they lie on its path."""

    route_id: str
    waypoints: tuple[Pose2D, ...]
    directions: tuple[int, ...]
    indices: tuple[int, ...]  # dense path index of each waypoint
    progress_base: float  # the task's progress when this route began


class MissionFsm(msgspec.Struct, frozen=True):
    state: str = IDLE  # top level
    phase: str = ""  # ACTIVE only: PLANNING, EXECUTING, RECOVERING
    direction: str = FORWARD  # EXECUTING's: FORWARD / REVERSING / STANDING (kept through a stop, for the return)
    reason: str = ""
    transition: str = ""  # the last transition's name
    transitions_taken: int = 0  # counts them, so a repeat of the same row is still a new one
    entered_s: float = 0.0  # when (state, phase) began
    mission: Mission | None = None
    task_index: int = -1
    route: Route | None = None
    pending: RequestPlan | None = None  # the plan request awaiting its PlanResult
    plans_requested: int = 0  # makes route ids unique
    missions_started: int = 0  # names missions started without an id
    replans: int = 0  # of the task in progress
    hold: str = ""  # the planner's reason for holding the vehicle; "" while optimizing
    hold_since_s: float = 0.0
    ebrake: bool = False
    ebrake_reason: str = ""
    peers_alive: tuple[str, ...] = ()  # sorted
    peers_lost: tuple[tuple[str, float], ...] = ()  # (peer, lost at s), sorted; seen alive, then gone
    pointer: int = 0  # the planner's path pointer on the current route
    task_progress: float = 0.0  # of the task in progress, [0, 1]
    progress: float = 0.0  # of the mission, [0, 1]
    blockage: Region | None = None  # where the planner last reported the route blocked
    avoid: tuple[Region, ...] = ()  # blocked regions of this mission, for its replans
    recovering_from: str = ""  # the hold the pending replan answers ("" for a task's first plan)
    wait_left_s: float = 0.0  # a wait task: the time still to stand
    wait_until_s: float = 0.0  # a wait task while STANDING: when it is over
    loaded: Mission | None = None  # the operator's loaded mission, started by a start without waypoints


def state_path(fsm: MissionFsm) -> str:
    """`ACTIVE/EXECUTING/FORWARD`, `ACTIVE/PLANNING`, `PAUSED`, ..."""
    if fsm.state != ACTIVE:
        return fsm.state
    return f"{ACTIVE}/{fsm.phase}/{fsm.direction}" if fsm.phase == EXECUTING else f"{ACTIVE}/{fsm.phase}"


def substate(fsm: MissionFsm) -> str:
    """The state path below the top level (MissionState.substate)."""
    return state_path(fsm).partition("/")[2]


def current_task(fsm: MissionFsm) -> Task | None:
    if fsm.mission is None or not 0 <= fsm.task_index < len(fsm.mission.tasks):
        return None
    return fsm.mission.tasks[fsm.task_index]


def planner_command(fsm: MissionFsm) -> CommandPlanner:
    """The command the local planner should hold now: active while a route is run (or e-stopped on)."""
    task = current_task(fsm)
    running = (fsm.state == ACTIVE and fsm.phase in (EXECUTING, RECOVERING)) or fsm.state == EMERGENCY_STOP
    yielding = fsm.state == ACTIVE and fsm.phase == EXECUTING and fsm.direction == YIELDING
    return CommandPlanner(
        active=running and not yielding and fsm.route is not None and task is not None and task.drives,
        context=task.context if task else DEFAULT_CONTEXT,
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
            new = _on_plan(fsm, event, now_s, params)
        case PlannerStatus():
            new = _on_status(fsm, event, now_s, params)
        case EmergencyBrake():
            new = _on_ebrake(fsm, event, now_s, params)
        case PeerChange():
            new = _on_peer(fsm, event, now_s, params)
        case RightOfWay():
            new = _on_right_of_way(fsm, event, now_s)
        case Tick():
            new = _on_tick(fsm, now_s, params)
        case Restored():
            new = _on_restored(fsm, event, now_s)
        case _:
            raise TypeError(f"not a mission event: {type(event).__name__}")
    new = _progress(new, now_s)

    actions: list[Action] = []
    before, after = state_path(fsm), state_path(new)
    if (after, new.reason, new.task_index) != (before, fsm.reason, fsm.task_index):
        mission = new.mission or fsm.mission
        actions.append(StateChanged(
            from_state=before, to_state=after, reason=new.reason, mission_id=mission.mission_id if mission else "",
            transition=new.transition if new.transitions_taken != fsm.transitions_taken else "",
            task_index=new.task_index,
        ))
    command = planner_command(new)
    if command != planner_command(fsm):
        actions.append(command)
    if new.pending is not None and (fsm.pending is None or new.pending.route_id != fsm.pending.route_id):
        actions.append(new.pending)  # route ids never repeat, so a new id is a new request
    if reply is not None:
        actions.append(MissionReply(ok=reply[0], state=new.state, reason=reply[1]))
    return new, actions


# --- moving through the table -----------------------------------------------


def _go(fsm: MissionFsm, name: str, now_s: float, reason: str, **changes) -> MissionFsm:
    """Take transition `name` (it must apply to the current state) with its cause and field changes."""
    row = TABLE[name]
    here = state_path(fsm)
    if not row.applies(here):
        raise AssertionError(f"transition {name!r} does not leave {here}")
    top, phase, direction = split(row.target)
    new = msgspec.structs.replace(fsm, state=top, phase=phase, reason=reason, transition=name,
                                  transitions_taken=fsm.transitions_taken + 1, **changes)
    if phase == EXECUTING:
        task = current_task(new)
        new = msgspec.structs.replace(new, direction=direction or (STANDING if task and not task.drives
                                                                   else _route_direction(new)))
    if top != ACTIVE or phase != EXECUTING:
        new = msgspec.structs.replace(new, hold="")  # a hold matters only while the planner executes
    if (top, phase) != (fsm.state, fsm.phase):
        new = msgspec.structs.replace(new, entered_s=now_s)
    if new.state == ACTIVE and new.phase == EXECUTING:
        new = msgspec.structs.replace(new, hold_since_s=now_s) if not new.hold else new
    return _standing_clock(fsm, new, now_s)


def _standing_clock(old: MissionFsm, new: MissionFsm, now_s: float) -> MissionFsm:
    """A wait task's time runs only while STANDING: it stops at a pause or an emergency stop."""
    was = state_path(old).endswith(STANDING) and old.task_index == new.task_index
    now = state_path(new).endswith(STANDING)
    if was and not now:
        return msgspec.structs.replace(new, wait_left_s=max(0.0, old.wait_until_s - now_s))
    if now and not was:
        return msgspec.structs.replace(new, wait_until_s=now_s + new.wait_left_s)
    return new


def _route_direction(fsm: MissionFsm) -> str:
    return REVERSING if fsm.direction == REVERSING and fsm.route is not None else FORWARD


def _blocked_by(fsm: MissionFsm, params: MissionParams) -> str:
    """Why the vehicle may not run now ("" if nothing): the brake, or a lost execution peer."""
    if fsm.ebrake:
        return f"emergency brake: {fsm.ebrake_reason}" if fsm.ebrake_reason else "emergency brake"
    peer = _lost_execution_peer(fsm, params)
    return f"peer_lost: {peer}" if peer else ""


def _lost_execution_peer(fsm: MissionFsm, params: MissionParams) -> str:
    return next((peer for peer, _ in fsm.peers_lost if peer in params.execution_peers), "")


# --- event handlers ---------------------------------------------------------


def _on_request(
    fsm: MissionFsm, req: MissionRequest, now_s: float, params: MissionParams
) -> tuple[MissionFsm, tuple[bool, str]]:
    mission_id = fsm.mission.mission_id if fsm.mission else ""
    match req.action:
        case "status":
            return fsm, (True, fsm.reason)
        case "load":
            problem = task_rules.check(req, params.contexts)
            if problem:
                return fsm, (False, problem.replace("start needs", "load needs"))
            mission = _mission(req, req.mission_id or f"mission-{fsm.missions_started + 1}")
            kinds = ", ".join(t.kind for t in mission.tasks)
            return msgspec.structs.replace(fsm, loaded=mission), (
                True, f"loaded mission {mission.mission_id}: {len(mission.tasks)} tasks ({kinds})")
        case "start":
            if fsm.state in _IN_PROGRESS:
                return fsm, (False, f"mission {mission_id} is {fsm.state}; abort it first")
            if not req.waypoints and not req.tasks and fsm.loaded is not None:  # start the loaded mission
                mission = fsm.loaded
            else:
                problem = task_rules.check(req, params.contexts)
                if problem:
                    return fsm, (False, problem)
                mission = _mission(req, req.mission_id or f"mission-{fsm.missions_started + 1}")
            new = msgspec.structs.replace(
                fsm, mission=mission, missions_started=fsm.missions_started + 1, progress=0.0, avoid=(),
            )
            new = _begin_task(new, 0, now_s, f"mission {mission.mission_id} started", first=True)
            return new, (True, "planning" if new.phase == PLANNING else "started")
        case "pause":
            if state_path(fsm) == f"{ACTIVE}/{PLANNING}":
                return fsm, (False, "cannot pause while planning; abort, or pause once the route is planned")
            if not TABLE["pause"].applies(state_path(fsm)):
                return fsm, (False, f"cannot pause in {fsm.state}")
            return _go(fsm, "pause", now_s, "paused by operator", pending=None, recovering_from=""), (True, "paused")
        case "resume":
            if fsm.state != PAUSED:
                return fsm, (False, f"cannot resume in {fsm.state}")
            why = _blocked_by(fsm, params)
            if why:
                return _go(fsm, "resume_in_emergency", now_s, why), (True, f"resumed into {EMERGENCY_STOP}: {why}")
            return _go(fsm, "resume", now_s, "resumed by operator"), (True, "resumed")
        case "abort":
            if fsm.state == IDLE:
                return fsm, (True, "nothing to abort")
            new = _go(fsm, "abort", now_s, "aborted by operator", mission=None, route=None, pending=None,
                      task_index=-1)
            return new, (True, f"mission {mission_id} aborted")
    raise AssertionError(req.action)  # MissionRequest.action is a Literal; msgspec rejects others


def _mission(req: MissionRequest, mission_id: str) -> Mission:
    return Mission(mission_id=mission_id, tasks=task_rules.resolve(req))


def _begin_task(fsm: MissionFsm, index: int, now_s: float, cause: str, first: bool = False) -> MissionFsm:
    """Enter task `index`: plan its route, or stand for a wait."""
    assert fsm.mission is not None
    task = fsm.mission.tasks[index]
    new = msgspec.structs.replace(
        fsm, task_index=index, route=None, pending=None, replans=0, pointer=0, task_progress=0.0,
        blockage=None, recovering_from="", direction=FORWARD, wait_left_s=task.duration_s,
    )
    label = f"task {index + 1}/{len(fsm.mission.tasks)} {task.name}"
    if not task.drives:
        name = "start_waiting" if first else "task_done_waiting"
        new = _go(new, name, now_s, f"{cause}: {label}: standing {task.duration_s:g} s")
        return msgspec.structs.replace(new, wait_until_s=now_s + task.duration_s)  # also after another wait
    new = _go(new, "start" if first else "task_done", now_s, f"{cause}: {label}: planning")
    return _request_plan(new, task.waypoints, task.directions, task.strategy)


def _task_done(fsm: MissionFsm, now_s: float, cause: str) -> MissionFsm:
    assert fsm.mission is not None
    nxt = fsm.task_index + 1
    if nxt < len(fsm.mission.tasks):
        return _begin_task(fsm, nxt, now_s, cause)
    return _go(fsm, "mission_done", now_s, cause, pending=None, task_progress=1.0, progress=1.0)


def _on_plan(fsm: MissionFsm, result: PlanResult, now_s: float, params: MissionParams) -> MissionFsm:
    pending = fsm.pending
    if pending is None or result.route_id != pending.route_id:
        return fsm  # an answer to a request we abandoned
    replanning = fsm.phase == RECOVERING
    if not result.ok or result.path is None:
        why = result.reason or ("no path in the reply" if result.ok else "no reason given")
        prefix = f"{fsm.recovering_from}: re" if fsm.recovering_from else ""
        return _go(fsm, "replan_failed" if replanning else "plan_failed", now_s,
                   f"{prefix}plan {result.route_id} failed: {why}", pending=None)
    route = Route(
        route_id=pending.route_id,
        waypoints=pending.waypoints,
        directions=pending.directions,
        indices=route_geometry.waypoint_indices(result.path.x, result.path.y, pending.waypoints),
        progress_base=fsm.task_progress,
    )
    first = result.path.direction[0] if result.path.direction else 1
    new = msgspec.structs.replace(fsm, route=route, pending=None, pointer=0, recovering_from="",
                                  direction=REVERSING if first < 0 else FORWARD)
    why = _blocked_by(new, params)
    if replanning:
        return _go(new, "replanned", now_s, f"route {route.route_id} planned")
    if why:
        return _go(new, "planned_in_emergency", now_s, f"route {route.route_id} planned; {why}")
    return _go(new, "planned", now_s, f"route {route.route_id} planned")


def _on_status(fsm: MissionFsm, status: PlannerStatus, now_s: float, params: MissionParams) -> MissionFsm:
    running = (fsm.state == ACTIVE and fsm.phase in (EXECUTING, RECOVERING)) or fsm.state == EMERGENCY_STOP
    if not running or not status.active or fsm.route is None:
        return fsm
    if status.route_id not in (fsm.route.route_id, ""):  # "": the planner has no path (its hold says so)
        return fsm
    base = fsm.route.progress_base
    route_progress = min(max(status.progress, 0.0), 1.0)  # MissionState.progress is bounded to [0, 1]
    new = msgspec.structs.replace(fsm, pointer=status.pointer, task_progress=base + (1.0 - base) * route_progress)
    if fsm.state != ACTIVE or fsm.phase != EXECUTING:
        return new  # stopped, or replanning: the old route's end and holds no longer matter
    ours = status.route_id == fsm.route.route_id
    if ours and ((status.completion is not None and status.completion.completed) or status.reason == "completed"):
        return _task_done(new, now_s, f"route {fsm.route.route_id} completed")
    if fsm.direction == YIELDING:
        return new  # told to hold: a status from before the yield says nothing of the way ahead
    if ours:
        want = REVERSING if status.direction < 0 else FORWARD
        if want != fsm.direction:
            new = _go(new, "reversing" if want == REVERSING else "forward", now_s,
                      f"{'reverse' if want == REVERSING else 'forward'} segment", hold=new.hold)
    if status.blockage is not None:
        b = status.blockage
        new = msgspec.structs.replace(new, blockage=Region(x=b.x, y=b.y, radius_m=b.radius_m))
    if status.reason != new.hold:
        if status.reason:
            return msgspec.structs.replace(new, hold=status.reason, hold_since_s=now_s, reason=status.reason)
        return msgspec.structs.replace(new, hold="", hold_since_s=now_s, reason=f"cleared: {new.hold}")
    return new


def _on_ebrake(fsm: MissionFsm, brake: EmergencyBrake, now_s: float, params: MissionParams) -> MissionFsm:
    if brake.active == fsm.ebrake:
        return fsm  # a heartbeat, not an edge
    new = msgspec.structs.replace(fsm, ebrake=brake.active, ebrake_reason=brake.reason if brake.active else "")
    if brake.active and TABLE["emergency"].applies(state_path(fsm)):
        # The planner stays active: its own e-brake subscriber stops the vehicle, and it resumes on release.
        return _go(new, "emergency", now_s, _blocked_by(new, params), pending=None, recovering_from="")
    if not brake.active and fsm.state == EMERGENCY_STOP:
        return _release(new, now_s, params, "emergency brake released")
    return new


def _release(fsm: MissionFsm, now_s: float, params: MissionParams, cause: str) -> MissionFsm:
    why = _blocked_by(fsm, params)
    if why:
        return msgspec.structs.replace(fsm, reason=why)  # still stopped, for the other cause
    return _go(fsm, "released", now_s, cause)


def _on_peer(fsm: MissionFsm, change: PeerChange, now_s: float, params: MissionParams) -> MissionFsm:
    alive = set(fsm.peers_alive)
    lost = dict(fsm.peers_lost)
    if change.alive:
        alive.add(change.peer)
        came_back = lost.pop(change.peer, None) is not None
    elif change.peer in alive:
        alive.discard(change.peer)
        lost[change.peer] = now_s
        came_back = False
    else:
        return fsm  # never seen alive: not a loss
    new = msgspec.structs.replace(fsm, peers_alive=tuple(sorted(alive)), peers_lost=tuple(sorted(lost.items())))
    if change.peer not in params.execution_peers:
        return new
    if not change.alive and TABLE["peer_lost"].applies(state_path(fsm)):
        return _go(new, "peer_lost", now_s, f"peer_lost: {change.peer}", pending=None, recovering_from="")
    if came_back and fsm.state == EMERGENCY_STOP:
        if params.peer_return == "fail":
            return _go(new, "peer_back_fail", now_s, f"peer {change.peer} back; peer_return = fail")
        return _release(new, now_s, params, f"peer {change.peer} back")
    return new


def _on_tick(fsm: MissionFsm, now_s: float, params: MissionParams) -> MissionFsm:
    if fsm.state == EMERGENCY_STOP:
        for peer, lost_at in fsm.peers_lost:
            if peer in params.execution_peers and now_s - lost_at > params.peer_timeout_s:
                return _go(fsm, "peer_timeout", now_s, f"peer_lost: {peer} gone for > {params.peer_timeout_s:g} s")
        if now_s - fsm.entered_s > params.emergency_timeout_s:
            return _go(fsm, "emergency_timeout", now_s, f"emergency stop lasted > {params.emergency_timeout_s:g} s")
        return fsm
    if fsm.state != ACTIVE:
        return fsm
    if fsm.pending is not None:
        if now_s - fsm.entered_s > params.plan_timeout_s:
            return _go(fsm, "plan_timeout", now_s,
                       f"plan {fsm.pending.route_id} unanswered for > {params.plan_timeout_s:g} s", pending=None)
        return fsm
    if fsm.direction == STANDING:
        if now_s >= fsm.wait_until_s:
            task = current_task(fsm)
            return _task_done(fsm, now_s, f"waited {task.duration_s:g} s" if task else "waited")
        return fsm
    if fsm.direction == YIELDING:
        if now_s - fsm.hold_since_s > params.yield_timeout_s:
            return _go(fsm, "yield_timeout", now_s, f"yielded for > {params.yield_timeout_s:g} s: {fsm.reason}")
        return fsm
    if fsm.phase != EXECUTING or not fsm.hold:
        return fsm
    held_s = now_s - fsm.hold_since_s
    if fsm.hold in RECOVERABLE:
        if held_s <= params.wait_before_replan_s:
            return fsm
        if fsm.replans >= params.max_replans:
            return _go(fsm, "replans_exhausted", now_s,
                       f"{fsm.hold} for > {params.wait_before_replan_s:g} s after {fsm.replans} replans")
        return _replan(fsm, now_s, params)
    if held_s > params.stall_timeout_s:
        return _go(fsm, "stalled", now_s, f"{fsm.hold} for > {params.stall_timeout_s:g} s")
    return fsm


def _on_right_of_way(fsm: MissionFsm, row: RightOfWay, now_s: float) -> MissionFsm:
    """Yield while another vehicle holds the way ahead; drive on once it is ours (only while a route is driven)."""
    here = state_path(fsm)
    if not row.granted and TABLE["yield"].applies(here):
        return _go(fsm, "yield", now_s, f"yielding: {row.reason}", hold="")
    if row.granted and TABLE["proceed"].applies(here):
        return _go(fsm, "proceed", now_s, "right of way granted")
    if not row.granted and here.endswith(YIELDING) and row.reason != fsm.reason.removeprefix("yielding: "):
        return msgspec.structs.replace(fsm, reason=f"yielding: {row.reason}")
    return fsm


def _on_restored(fsm: MissionFsm, restored: Restored, now_s: float) -> MissionFsm:
    """Resume a restarted mission manager's saved mission (only into a fresh FSM).

    The saved clock is not this one and the world moved on meanwhile: times are not carried over (a wait
    keeps what it had left), the brake and the peers are heard anew (the threat heartbeats a set brake at
    10 Hz; liveliness replays every token), and a running task is planned again from where the vehicle
    stands, to the waypoints it had not passed, without counting as a replan. An ended mission is not
    resumed; a loaded one is kept.
    """
    if fsm.state != IDLE or fsm.mission is not None:
        return fsm  # only a fresh FSM takes a snapshot
    saved: MissionFsm = restored.snapshot
    left = saved.wait_until_s - restored.saved_at_s if state_path(saved).endswith(STANDING) else saved.wait_left_s
    base = msgspec.structs.replace(
        MissionFsm(), loaded=saved.loaded, missions_started=saved.missions_started,
        plans_requested=saved.plans_requested, transitions_taken=saved.transitions_taken,
    )
    if saved.state not in _IN_PROGRESS or saved.mission is None or current_task(saved) is None:
        return base
    kept = msgspec.structs.replace(
        base, mission=saved.mission, task_index=saved.task_index, route=saved.route, pointer=saved.pointer,
        task_progress=saved.task_progress, progress=saved.progress, replans=saved.replans, avoid=saved.avoid,
        direction=saved.direction, wait_left_s=max(0.0, left),
    )
    cause = f"restored after a restart ({saved.state}{'/' + saved.phase if saved.phase else ''})"
    if saved.state == PAUSED:
        return _go(kept, "restored_paused", now_s, cause)
    task = current_task(kept)
    if not task.drives:
        new = _go(kept, "restored_waiting", now_s, f"{cause}: standing {kept.wait_left_s:g} s more")
        return msgspec.structs.replace(new, wait_until_s=now_s + kept.wait_left_s)
    new = _go(kept, "restored", now_s, f"{cause}: planning again from here")
    if kept.route is not None and task.kind != "cover":
        waypoints, directions = route_geometry.remaining(kept.route.waypoints, kept.route.directions,
                                                         kept.route.indices, kept.pointer)
    else:
        waypoints, directions = task.waypoints, task.directions
    return _request_plan(msgspec.structs.replace(new, route=None), waypoints, directions, task.strategy)


# --- plan requests ------------------------------------------------------------


def _request_plan(fsm: MissionFsm, waypoints: tuple[Pose2D, ...], directions: tuple[int, ...],
                  strategy: str) -> MissionFsm:
    task = current_task(fsm)
    assert fsm.mission is not None and task is not None
    n = fsm.plans_requested + 1
    pending = RequestPlan(
        route_id=f"{fsm.mission.mission_id}-r{n}",
        mission_id=fsm.mission.mission_id,
        waypoints=waypoints,
        directions=directions,
        strategy=strategy,
        avoid=fsm.avoid,
        implement_width_m=task.implement_width_m,
        headland_m=task.headland_m,
    )
    return msgspec.structs.replace(fsm, pending=pending, plans_requested=n)


def _replan(fsm: MissionFsm, now_s: float, params: MissionParams) -> MissionFsm:
    assert fsm.route is not None
    task = current_task(fsm)
    assert task is not None
    if task.kind == "cover":  # a coverage route is the field, not waypoints to reach: cover all of it again
        waypoints, directions = task.waypoints, task.directions
    else:
        waypoints, directions = route_geometry.remaining(
            fsm.route.waypoints, fsm.route.directions, fsm.route.indices, fsm.pointer
        )
    n = fsm.replans + 1
    avoid = fsm.avoid
    if fsm.hold == BLOCKED and fsm.blockage is not None and fsm.blockage not in avoid:
        avoid = (*avoid, fsm.blockage)
    strategy = task.strategy if task.kind == "cover" else (params.replan_strategy or task.strategy)
    new = _go(fsm, "replan", now_s, f"{fsm.hold} for > {params.wait_before_replan_s:g} s: "
              f"replan {n}/{params.max_replans}", replans=n, avoid=avoid, recovering_from=fsm.hold)
    return _request_plan(new, waypoints, directions, strategy)


def _progress(fsm: MissionFsm, now_s: float) -> MissionFsm:
    """Mission progress: each task an equal share (a wait counts its elapsed time)."""
    if fsm.mission is None or fsm.state in (IDLE, COMPLETED):
        return fsm
    task = current_task(fsm)
    frac = fsm.task_progress
    if task is not None and not task.drives:
        left = fsm.wait_until_s - now_s if state_path(fsm).endswith(STANDING) else fsm.wait_left_s
        frac = 1.0 - max(0.0, min(left, task.duration_s)) / task.duration_s if task.duration_s > 0 else 1.0
    n = len(fsm.mission.tasks)
    progress = min(1.0, max(0.0, (fsm.task_index + frac) / n))
    if progress == fsm.progress and frac == fsm.task_progress:
        return fsm
    return msgspec.structs.replace(fsm, progress=progress, task_progress=frac)
