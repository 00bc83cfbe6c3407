"""Global planner core (pure, no Zenoh): validate a PlanRequest, run its strategy, check its path.

`plan(request, vehicle, params, world)` returns a `PlanOutcome`: either a
DensePath (with warnings, which become PlanReply.reason) or the reason it
failed, with the plan's diagnostics (`stats`) either way. The strategy comes
from the registry (strategies/registry.py) by name, or `auto` picks one from
the task (`choose_strategy`). Every path is checked against the output
contract (validate.py): a world-aware strategy's path that breaks it is
refused, the `waypoints` strategy's footprint is not checked (it does not see
the world) and its curvature problems are warnings. `RouteRevisions` is the
explicit state of the shell: the revision counter per route id.
`to_global_path` wraps a DensePath into the wire message.
"""

from __future__ import annotations

import dataclasses
import math
from dataclasses import dataclass, field
from typing import Callable

import msgspec

from common.schemas import GlobalPath, Header, PlanRequest, Pose2D, Region
from common.vehicle import VehicleProfile
from services.global_planner.strategies import DensePath, PlanError, PlannerParams, StrategyInput, registry
from services.global_planner.validate import path_length, path_problems, validation_resolution
from services.global_planner.world_view import PlannerWorld

AUTO = "auto"
FALLBACK = "waypoints"  # what auto falls back to when the strategy it chose fails


@dataclass(frozen=True)
class PlanOutcome:
    ok: bool
    reason: str  # the failure, or the warnings of a successful plan ("" if none)
    path: DensePath | None = None
    strategy: str = ""  # the strategy that ran (what `auto` chose)
    stats: dict[str, float] = field(default_factory=dict)


def choose_strategy(req: PlanRequest, world: PlannerWorld | None) -> str:
    """What `auto` runs: coverage for a field (an implement width), else the route graph when the
    world has one, else hybrid_astar when there is a world to see (or regions to avoid), else waypoints."""
    if req.implement_width_m is not None:
        return "coverage"
    if world is not None and world.graph is not None:
        return "route_graph"
    if world is not None:
        return "hybrid_astar"
    return "waypoints"


def validate(req: PlanRequest, vehicle: VehicleProfile, params: PlannerParams) -> str:
    """The first problem with a request, or "" when it can be planned."""
    if req.strategy != AUTO:
        try:
            registry.get(req.strategy)
        except registry.UnknownStrategy as exc:
            return str(exc).replace("; known: ", f"; known: {AUTO}, ", 1)
    if not req.waypoints:
        return "waypoints: empty (need at least one)"
    problem = _pose_problem("start", req.start)
    for i, w in enumerate(req.waypoints):
        problem = problem or _pose_problem(f"waypoints[{i}]", w)
    if problem:
        return problem
    if req.directions:
        if len(req.directions) != len(req.waypoints):
            return f"directions: {len(req.directions)} entries for {len(req.waypoints)} waypoints"
        for i, d in enumerate(req.directions):
            if d not in (1, -1):
                return f"directions[{i}]={d} must be +1 or -1"
        if -1 in req.directions and vehicle.max_reverse_speed_mps <= 0.0:
            return f"vehicle {vehicle.name} cannot reverse (max_reverse_speed_mps = 0)"
    if req.v_max_mps is not None and not (math.isfinite(req.v_max_mps) and req.v_max_mps > 0.0):
        return f"v_max_mps={req.v_max_mps} must be a finite speed > 0"
    for i, r in enumerate(req.avoid):
        if not (math.isfinite(r.x) and math.isfinite(r.y) and math.isfinite(r.radius_m) and r.radius_m > 0.0):
            return f"avoid[{i}]: x, y must be finite and radius_m > 0, got ({r.x}, {r.y}, {r.radius_m})"
    for name in ("implement_width_m", "headland_m"):
        value = getattr(req, name)
        if value is not None and not (math.isfinite(value) and value >= (0.0 if name == "headland_m" else 0.05)):
            return f"{name}={value} must be a finite width ({'>= 0' if name == 'headland_m' else '>= 0.05'} m)"
    corners = [(req.start.x, req.start.y)] + [(w.x, w.y) for w in req.waypoints]
    total = sum(math.dist(a, b) for a, b in zip(corners, corners[1:]))
    if total > params.max_path_length_m:
        return f"route length {total:.0f} m exceeds max_path_length_m={params.max_path_length_m:.0f}"
    return ""


def _pose_problem(name: str, pose: Pose2D) -> str:
    for field in ("x", "y", "psi"):
        value = getattr(pose, field)
        if value is not None and not math.isfinite(value):
            return f"{name}.{field}={value} is not finite"
    return ""


def plan(req: PlanRequest, vehicle: VehicleProfile, params: PlannerParams = PlannerParams(),
         world: PlannerWorld | None = None, clock: Callable[[], float] | None = None) -> PlanOutcome:
    """`clock` (monotonic seconds, injected by the node) bounds a search by `time_budget_s` and times the
    plan (`stats.planning_time_ms`); without it only `max_expansions` bounds a search and the plan is a
    pure function of its inputs."""
    t0 = clock() if clock is not None else 0.0
    outcome = _plan(req, vehicle, params, world, clock)
    if not outcome.ok and req.strategy == AUTO and outcome.strategy not in ("", FALLBACK):
        # auto is the best available: a search that cannot start or end (a start squeezed between posts
        # closer than its margins allow) or finds nothing falls back to the plain line, which the avoided
        # regions still bound; a mission's replan then gets what it got before there was a search.
        fallback = _plan(msgspec.structs.replace(req, strategy=FALLBACK), vehicle, params, world, clock)
        why = f"auto: {outcome.reason}; {FALLBACK} instead"
        if fallback.ok:
            outcome = dataclasses.replace(fallback, reason="; ".join(r for r in (why, fallback.reason) if r))
        else:  # both reasons: the mission's failure names what stopped each
            outcome = dataclasses.replace(outcome, reason=f"{why}: {fallback.reason}")
    if clock is not None:
        outcome.stats["planning_time_ms"] = round((clock() - t0) * 1e3, 3)
    return outcome


def _plan(req: PlanRequest, vehicle: VehicleProfile, params: PlannerParams,
          world: PlannerWorld | None, clock: Callable[[], float] | None) -> PlanOutcome:
    problem = validate(req, vehicle, params)
    if problem:
        return PlanOutcome(ok=False, reason=problem)
    name = choose_strategy(req, world) if req.strategy == AUTO else req.strategy
    try:
        strategy = registry.get(name)
    except registry.UnknownStrategy as exc:
        return PlanOutcome(ok=False, reason=f"auto chose {name}: {exc}", strategy=name)
    sees_world = bool(getattr(strategy, "SEES_WORLD", False))
    if sees_world and world is None:
        return PlanOutcome(ok=False, strategy=name, reason=(
            f"{name}: this planner has no world (start it with --scenario or map = 'FILE.toml' in --params)"))
    cap = req.v_max_mps if req.v_max_mps is not None else math.inf
    stats: dict[str, float] = {}
    avoid = regions_clear_of_start(req.avoid, req.start.x, req.start.y)
    try:
        setup = getattr(strategy, "setup", None)
        context = world.context(name, setup, vehicle, params) if setup is not None and world is not None else None
        inp = StrategyInput(
            start=req.start,
            waypoints=list(req.waypoints),
            directions=list(req.directions) or [1] * len(req.waypoints),
            vehicle=vehicle,
            params=params,
            v_forward_mps=min(vehicle.max_speed_mps, cap),
            v_reverse_mps=min(vehicle.max_reverse_speed_mps, cap),
            world=world,
            avoid=avoid,
            context=context,
            implement_width_m=req.implement_width_m,
            headland_m=req.headland_m,
            deadline=(clock() if clock is not None else 0.0) + params.time_budget_s,  # counted after setup
            clock=clock,
        )
        path = strategy.plan(inp)
    except PlanError as exc:
        stats.update(getattr(exc, "stats", {}))
        return PlanOutcome(ok=False, reason=f"{name}: {exc}", strategy=name, stats=stats)
    stats.update(path.stats)
    crossed = avoided_region_crossed(path, avoid)
    if crossed:  # every strategy's output is checked: one that cannot route round a region must not pretend
        return PlanOutcome(ok=False, reason=f"{name}: {crossed}", strategy=name, stats=stats)
    static = world.raster(validation_resolution(vehicle)) if sees_world else None
    problems = path_problems(path, vehicle, params, static)
    if sees_world and problems:  # a bug in the strategy: never hand out a path that breaks the contract
        return PlanOutcome(ok=False, reason=f"{name}: its path breaks the output contract: {'; '.join(problems)}",
                           strategy=name, stats=stats)
    warnings = list(path.warnings)
    if not sees_world:
        warnings += [p for p in problems if p not in warnings and "kappa" not in p]  # curvature is warned already
    stats["path_length_m"] = round(path_length(path), 3)
    return PlanOutcome(ok=True, reason="; ".join(warnings), path=path, strategy=name, stats=stats)


def regions_clear_of_start(avoid: list[Region], x: float, y: float) -> list[Region]:
    """The regions to avoid, each one that holds the start shrunk to leave it just outside.

    A replan after a blockage starts where the vehicle stopped, the stop margin short of the blocked point,
    so inside the disk round it: refusing that start would refuse every replan. The vehicle may leave the
    disk; a path that turns back into it is still refused."""
    out = []
    for r in avoid:
        d = math.hypot(x - r.x, y - r.y)
        out.append(msgspec.structs.replace(r, radius_m=d * (1.0 - 1e-6)) if d < r.radius_m else r)
    return out


def avoided_region_crossed(path: DensePath, avoid: list[Region]) -> str:
    """Why the path may not be driven ("" when it keeps out of every region)."""
    for i, r in enumerate(avoid):
        d2 = min((x - r.x) ** 2 + (y - r.y) ** 2 for x, y in zip(path.x, path.y))
        if d2 < r.radius_m ** 2:
            return (f"the route passes through avoid[{i}] at ({r.x:.2f}, {r.y:.2f}), radius {r.radius_m:.2f} m, "
                    "where the route was blocked; this strategy cannot route round it")
    return ""


def to_global_path(path: DensePath, header: Header, route_id: str, revision: int, strategy: str) -> GlobalPath:
    return GlobalPath(
        header=header, route_id=route_id, revision=revision,
        x=path.x, y=path.y, psi=path.psi, v_max=path.v_max, kappa=path.kappa,
        direction=path.direction, segment_id=path.segment_id, strategy=strategy,
    )


class RouteRevisions:
    """Revision numbers per route id: 0 for a route's first plan, then +1 per re-plan."""

    def __init__(self) -> None:
        self._last: dict[str, int] = {}

    def next(self, route_id: str) -> int:
        rev = self._last.get(route_id, -1) + 1
        self._last[route_id] = rev
        return rev
