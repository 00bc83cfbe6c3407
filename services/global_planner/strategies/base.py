"""The contract every global-planner strategy implements.

A strategy is a function `plan(StrategyInput) -> DensePath`; it raises
`PlanError` (with a reason a person can act on) when it cannot plan. The
request has already been validated (finite numbers, directions +1/-1, at
least one waypoint) by the core before a strategy sees it.
"""

from __future__ import annotations

from dataclasses import dataclass, field
from typing import Annotated, Callable

import msgspec
from msgspec import Meta

from common.schemas import Pose2D
from common.vehicle import VehicleProfile


class PlannerParams(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    # Fillet radius = vehicle minimum turning radius x this.
    turn_radius_margin: Annotated[float, Meta(ge=1.0, le=10.0)] = 1.2
    # Largest distance between consecutive path points (GlobalPath contract: <= 0.25 m).
    max_spacing_m: Annotated[float, Meta(gt=0.0, le=0.25)] = 0.25
    # Requests longer than this are refused (bounds the message size).
    max_path_length_m: Annotated[float, Meta(gt=0.0, le=100_000.0)] = 20_000.0
    # Shell: the latest path is re-published at this rate for late joiners.
    republish_hz: Annotated[float, Meta(gt=0.0, le=10.0)] = 1.0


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


Strategy = Callable[[StrategyInput], DensePath]
