"""The contract every global-planner strategy implements.

A strategy is a module (or any object) registered under the entry-point group
`steerstack.strategies` (see registry.py) with:

- `NAME`: the name a PlanRequest gives in `strategy`;
- `plan(StrategyInput) -> DensePath`: raises `PlanError` (a reason a person can act on) when it cannot plan;
- optionally `SEES_WORLD = True`: it routes round the static world, so its output must pass the
  footprint check (validate.py) or the plan is refused; without it a footprint problem is a warning;
- optionally `setup(world, vehicle, params) -> context`: precomputation once per world (an inflated
  distance map, a graph index), cached on the `PlannerWorld` and handed back as `StrategyInput.context`.

The request has already been validated (finite numbers, directions +1/-1, at least one waypoint)
by the core before a strategy sees it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Annotated, Any, Callable

import msgspec
from msgspec import Meta

from common.schemas import Pose2D, Region
from common.vehicle import VehicleProfile


class PlannerParams(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    # Fillet radius = vehicle minimum turning radius x this.
    turn_radius_margin: Annotated[float, Meta(ge=1.0, le=10.0)] = 1.2
    # waypoints: a leading waypoint (not the last) within this of the start, or passed by it along the
    # next leg within this of that leg, is already reached and dropped.
    waypoint_reached_m: Annotated[float, Meta(ge=0.0, le=100.0)] = 1.0
    # Largest distance between consecutive path points (GlobalPath contract: <= 0.25 m).
    max_spacing_m: Annotated[float, Meta(gt=0.0, le=0.25)] = 0.25
    # Requests longer than this are refused (bounds the message size).
    max_path_length_m: Annotated[float, Meta(gt=0.0, le=100_000.0)] = 20_000.0
    # Shell: the latest path is re-published at this rate for late joiners.
    republish_hz: Annotated[float, Meta(gt=0.0, le=10.0)] = 1.0
    # The static map: a TOML file with a [world] table (scenarios/README.md); "" = the scenario's world.
    map: str = ""
    # A route graph for `route_graph`: a TOML file with [[graph.nodes]] and [[graph.edges]] tables.
    graph: str = ""
    # The footprint keeps at least this far from the static world (validate.py's clearance).
    clearance_margin_m: Annotated[float, Meta(ge=0.0, le=2.0)] = 0.1
    # A search that has not found a path by then is refused (never a hang).
    time_budget_s: Annotated[float, Meta(gt=0.0, le=60.0)] = 3.0
    # hybrid_astar: expansions before it gives up (bounds memory as the time budget bounds time).
    max_expansions: Annotated[int, Meta(ge=100, le=5_000_000)] = 20_000
    # hybrid_astar/coverage: turning radius of the motion primitives = min turning radius x this, so the local
    # planner keeps steering headroom on the tightest arc (at 1.05 the parking robot needed 0.58 of its 0.6 rad
    # lock and could not correct); only when no path exists at it, the search retries at
    # min turning radius x `search_turn_radius_fallback_margin` (equal: no retry).
    search_turn_radius_margin: Annotated[float, Meta(ge=1.0, le=3.0)] = 1.25
    search_turn_radius_fallback_margin: Annotated[float, Meta(ge=1.0, le=3.0)] = 1.05
    # hybrid_astar: cost factor of reversing, and the cost (m) of each change of direction.
    reverse_penalty: Annotated[float, Meta(ge=1.0, le=10.0)] = 1.5
    direction_change_penalty_m: Annotated[float, Meta(ge=0.0, le=100.0)] = 3.0
    # hybrid_astar: a footprint nearer the world than this costs extra per metre, rising linearly to
    # `clearance_cost` at the nearest the search may go, so a route keeps a margin the local planner can
    # track where there is room (bounded: a tight bay still costs at most 1 + clearance_cost per metre).
    preferred_clearance_m: Annotated[float, Meta(ge=0.0, le=5.0)] = 0.5
    clearance_cost: Annotated[float, Meta(ge=0.0, le=10.0)] = 1.0
    # hybrid_astar: the last waypoint is approached along a straight this long (forward, else in reverse)
    # when it is clear and the leg is longer than twice it, so the vehicle arrives settled on its heading.
    final_straight_m: Annotated[float, Meta(ge=0.0, le=20.0)] = 1.0
    # coverage: each row is entered along up to this much straight in the headland (the turn ends that far
    # before the row; halved, then none, when it does not fit), and the last row runs out as far, so the
    # tracker has settled off a turn where the implement starts and comes to rest beyond the last row.
    row_run_in_m: Annotated[float, Meta(ge=0.0, le=20.0)] = 2.0

    def __post_init__(self) -> None:
        if self.search_turn_radius_fallback_margin > self.search_turn_radius_margin:
            raise ValueError(f"search_turn_radius_fallback_margin={self.search_turn_radius_fallback_margin} must be "
                             f"<= search_turn_radius_margin={self.search_turn_radius_margin} (1.0 .. it): the "
                             "fallback is the tighter radius")

    def search_turn_radius_margins(self) -> tuple[float, ...]:
        """The margins a search tries in order: the comfortable one, then (if tighter) the fallback."""
        a, b = self.search_turn_radius_margin, self.search_turn_radius_fallback_margin
        return (a,) if b >= a else (a, b)


class PlanError(ValueError):
    """The strategy cannot produce a path; the message is PlanReply.reason."""


@dataclass(frozen=True)
class StrategyInput:
    start: Pose2D
    waypoints: list[Pose2D]
    directions: list[int]  # one per waypoint (+1/-1): the leg that ends there
    vehicle: VehicleProfile
    params: PlannerParams
    v_forward_mps: float  # speed limit on forward legs
    v_reverse_mps: float  # speed limit on reverse legs
    world: Any = None  # the static world (world_view.PlannerWorld), None when the planner has none
    avoid: list[Region] = field(default_factory=list)  # disks the rear axle keeps out of (a replan)
    context: Any = None  # what the strategy's setup() returned for this world and vehicle
    implement_width_m: float | None = None  # coverage: swath width
    headland_m: float | None = None  # coverage: turning strip width
    deadline: float = float("inf")  # clock() reading after which a search gives up
    clock: Callable[[], float] | None = None  # seconds, monotonic; None: no time budget (deterministic)

    def out_of_time(self) -> bool:
        return self.clock is not None and self.clock() > self.deadline


@dataclass
class DensePath:
    """Per-point arrays of the dense path (GlobalPath without header and route)."""

    x: list[float] = field(default_factory=list)
    y: list[float] = field(default_factory=list)
    psi: list[float] = field(default_factory=list)  # body heading (reverse: against travel)
    kappa: list[float] = field(default_factory=list)  # 1/m, dpsi/ds along travel, left positive
    v_max: list[float] = field(default_factory=list)
    direction: list[int] = field(default_factory=list)
    segment_id: list[int] = field(default_factory=list)
    warnings: list[str] = field(default_factory=list)
    stats: dict[str, float] = field(default_factory=dict)  # diagnostics: expanded_nodes, path_length_m, ...


Strategy = Callable[[StrategyInput], DensePath]
