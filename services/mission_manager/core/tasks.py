"""Mission tasks: a request's tasks checked and resolved (kind defaults applied), in mission order.

A task is what one route is planned for (goto, route, cover, park) or a timed
stand (wait). The kinds' default strategy and context are the wire's
(`common.schemas.TASK_DEFAULTS`); a request that names no tasks but gives
waypoints is one `route` task, as before tasks existed.
"""

from __future__ import annotations

import math

import msgspec

from common.schemas import TASK_DEFAULTS, MissionRequest, MissionTask, Pose2D

MAX_TASKS = 200
MAX_WAIT_S = 3600.0


class Task(msgspec.Struct, frozen=True):
    """One resolved task: every default applied, so the FSM never looks one up."""

    kind: str
    name: str
    context: str
    strategy: str  # "" for wait
    waypoints: tuple[Pose2D, ...] = ()
    directions: tuple[int, ...] = ()
    implement_width_m: float | None = None
    headland_m: float | None = None
    duration_s: float = 0.0

    @property
    def drives(self) -> bool:
        """The task plans and drives a route (every kind but wait)."""
        return self.kind != "wait"


def request_tasks(req: MissionRequest) -> list[MissionTask]:
    """The request's tasks as sent: `tasks`, or its waypoints as one `route` task."""
    if req.tasks:
        return list(req.tasks)
    if not req.waypoints:
        return []
    return [MissionTask(kind="route", waypoints=req.waypoints, directions=req.directions, strategy=req.strategy)]


def check(req: MissionRequest, contexts: tuple[str, ...]) -> str:
    """What is wrong with the request's mission ("" if nothing), naming the task and the field."""
    if req.tasks and req.waypoints:
        return "give waypoints (one route) or tasks, not both"
    tasks = request_tasks(req)
    if not tasks:
        return "start needs at least one waypoint or task (or a mission loaded first)"
    if len(tasks) > MAX_TASKS:
        return f"{len(tasks)} tasks; at most {MAX_TASKS}"
    if req.context not in contexts:
        return f"unknown context {req.context!r}; known: {', '.join(contexts)}"
    for i, t in enumerate(tasks):
        problem = _check_task(t, contexts)
        if problem:
            where = f"tasks[{i}] ({t.kind})" if req.tasks else "route"
            return f"{where}: {problem}"
    return ""


def _check_task(t: MissionTask, contexts: tuple[str, ...]) -> str:
    if t.context and t.context not in contexts:
        return f"unknown context {t.context!r}; known: {', '.join(contexts)}"
    if t.kind == "wait":
        if t.waypoints:
            return "a wait task has no waypoints"
        if not (math.isfinite(t.duration_s) and 0.0 <= t.duration_s <= MAX_WAIT_S):
            return f"duration_s {t.duration_s} must be in [0, {MAX_WAIT_S:g}] s"
        return ""
    if not t.waypoints:
        return "needs at least one waypoint"
    if any(not (math.isfinite(w.x) and math.isfinite(w.y)) or (w.psi is not None and not math.isfinite(w.psi))
           for w in t.waypoints):
        return "waypoints must be finite"
    if t.kind in ("goto", "park") and len(t.waypoints) != 1:
        return f"one goal pose, got {len(t.waypoints)} waypoints"
    if t.kind == "park" and t.waypoints[0].psi is None:
        return "the goal needs a heading (psi)"
    if t.kind == "cover":
        if t.implement_width_m is None or not (t.implement_width_m > 0.0 and math.isfinite(t.implement_width_m)):
            return f"implement_width_m must be > 0, got {t.implement_width_m}"
        if t.headland_m is not None and not (t.headland_m >= 0.0 and math.isfinite(t.headland_m)):
            return f"headland_m must be >= 0, got {t.headland_m}"
        if len(t.waypoints) < 3:
            return f"the field boundary needs >= 3 points, got {len(t.waypoints)}"
    if t.directions and len(t.directions) != len(t.waypoints):
        return f"directions has {len(t.directions)} entries, waypoints {len(t.waypoints)}"
    if any(d not in (1, -1) for d in t.directions):
        return f"directions must be +1 or -1, got {list(t.directions)}"
    return ""


def resolve(req: MissionRequest) -> tuple[Task, ...]:
    """The checked request's tasks with the kinds' defaults applied (call `check` first)."""
    out = []
    for i, t in enumerate(request_tasks(req)):
        strategy, context = TASK_DEFAULTS[t.kind]
        out.append(Task(
            kind=t.kind,
            name=t.name or f"{t.kind}-{i + 1}",
            context=t.context or context or req.context,
            strategy=t.strategy or strategy,
            waypoints=tuple(t.waypoints),
            directions=tuple(t.directions),
            implement_width_m=t.implement_width_m,
            headland_m=t.headland_m,
            duration_s=t.duration_s,
        ))
    return tuple(out)
