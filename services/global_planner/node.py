"""The global planner node: a PlanRequest in, the PlanReply and the path to publish out, written once.

The Zenoh shell (service.py) serves it on the `plan` queryable and re-publishes
its latest path at 1 Hz; the closed-loop evaluator asks it in lockstep
(docs/design.md, "One node per service"). Revisions count per route id, so a
replan of the same route is a new revision of it.
"""

from __future__ import annotations

import time
from typing import Callable

import msgspec

from common.clock import Stamper, now_ns
from common.schemas import GlobalPath, PlanReply, PlanRequest
from common.vehicle import VehicleProfile
from services.global_planner.core import PlannerParams, RouteRevisions, plan, to_global_path
from services.global_planner.strategies import hybrid_astar, registry
from services.global_planner.world_view import PlannerWorld


class GlobalPlannerNode:
    """One vehicle's route planning and its latest path."""

    def __init__(self, vehicle: str, profile: VehicleProfile, params: PlannerParams = PlannerParams(),
                 clock: Callable[[], int] = now_ns, world: PlannerWorld | None = None,
                 monotonic: Callable[[], float] = time.monotonic) -> None:
        self.vehicle = vehicle
        self.profile = profile
        self.params = params
        self.world = world  # the static world the world-aware strategies plan in (None: waypoints only)
        self.monotonic = monotonic  # bounds each plan by the params' time budget, and times it
        self.revisions = RouteRevisions()
        self.stamper = Stamper(vehicle, clock)
        self.latest: GlobalPath | None = None
        registry.strategies()  # discovered (entry points, imports) at start, not in the first plan
        if world is not None:  # the search's kernels compiled (or loaded from numba's disk cache) now, not in a plan
            hybrid_astar.warm_up()

    def answer(self, req: PlanRequest) -> PlanReply:
        """Plan the request; a successful plan becomes `latest` (publish it at once)."""
        if req.vehicle != self.vehicle:
            return PlanReply(ok=False, reason=f"request for vehicle {req.vehicle!r} on {self.vehicle!r}'s planner")
        outcome = plan(req, self.profile, self.params, self.world, self.monotonic)
        if not outcome.ok:
            return PlanReply(ok=False, reason=outcome.reason, stats=outcome.stats)
        self.latest = to_global_path(outcome.path, self.stamper.header(), req.route_id,
                                     self.revisions.next(req.route_id), outcome.strategy)
        return PlanReply(ok=True, reason=outcome.reason, path=self.latest, stats=outcome.stats)

    def republication(self) -> GlobalPath | None:
        """The latest path again with a fresh header (seq, stamp): same route, same revision."""
        if self.latest is not None:
            self.latest = msgspec.structs.replace(self.latest, header=self.stamper.header())
        return self.latest
