"""Global planner shell: the `plan` queryable per vehicle, and the path publisher.

A successful plan is published on global_planner/path at once (revision
counting per route id) and the latest path is re-published at
republish_hz for late joiners. The vehicle profile comes from
--vehicle-profile, else from the --scenario's vehicle.
"""

from __future__ import annotations

import argparse
import threading
from pathlib import Path

import msgspec

from common import keys, logs
from common.bus import Bus
from common.clock import Stamper
from common.config import ConfigError, load_toml
from common.periodic import PeriodicLoop
from common.scenario import load_scenario
from common.schemas import GlobalPath, PlanReply, PlanRequest
from common.vehicle import VehicleProfile, load_vehicle
from services.global_planner.core import PlannerParams, RouteRevisions, plan, to_global_path

NAME = "global_planner"


class VehiclePlanner:
    def __init__(self, bus: Bus, vehicle: str, profile: VehicleProfile, params: PlannerParams) -> None:
        self.vehicle = vehicle
        self.profile = profile
        self.params = params
        self.log = logs.get(NAME, vehicle)
        self.revisions = RouteRevisions()
        self.lock = threading.Lock()  # guards `latest` and the publisher between query and republish threads
        self.latest: GlobalPath | None = None
        self.path_pub = bus.publisher(keys.PATH.for_vehicle(vehicle))
        self.stamper = Stamper(vehicle)

    def on_plan(self, req: PlanRequest) -> PlanReply:
        if req.vehicle != self.vehicle:
            return PlanReply(ok=False, reason=f"request for vehicle {req.vehicle!r} on {self.vehicle!r}'s planner")
        outcome = plan(req, self.profile, self.params)
        if not outcome.ok:
            self.log.warning("plan_refused", route_id=req.route_id, reason=outcome.reason)
            return PlanReply(ok=False, reason=outcome.reason)
        with self.lock:
            path = to_global_path(outcome.path, self.stamper.header(), req.route_id,
                                  self.revisions.next(req.route_id), req.strategy)
            self.latest = path
            self.path_pub.put(path)
        self.log.info("path_planned", route_id=req.route_id, revision=path.revision, points=len(path.x),
                      warnings=outcome.reason)
        return PlanReply(ok=True, reason=outcome.reason, path=path)

    def republish(self) -> None:
        with self.lock:
            if self.latest is not None:
                # Fresh header (seq, stamp), same route and revision.
                self.latest = msgspec.structs.replace(self.latest, header=self.stamper.header())
                self.path_pub.put(self.latest)


class GlobalPlannerService:
    def __init__(self, bus: Bus, planners: dict[str, VehiclePlanner], republish_hz: float) -> None:
        self.bus = bus
        self.planners = planners
        period_s = 1.0 / republish_hz
        self._loop = PeriodicLoop("global-planner-republish", period_s, self._tick, logs.get(NAME),
                                  first_delay_s=period_s)

    def start(self) -> None:
        for vid, vp in self.planners.items():
            self.bus.queryable(keys.PLAN.for_vehicle(vid), PlanRequest, vp.on_plan)
        self._loop.start()

    def stop(self) -> None:
        self._loop.stop()

    def _tick(self, _i: int) -> None:
        for vp in self.planners.values():
            try:
                vp.republish()
            except Exception:
                vp.log.exception("republish_failed")


def build(bus: Bus, args: argparse.Namespace) -> GlobalPlannerService:
    if args.vehicle_profile:
        profile = load_vehicle(args.vehicle_profile)
    elif args.scenario is not None:
        profile = load_scenario(args.scenario).vehicle_profile()
    else:
        raise ConfigError("give --scenario or --vehicle-profile (the vehicle's minimum turning radius and speeds)")
    params = load_toml(args.params, PlannerParams) if args.params else PlannerParams()
    planners = {vid: VehiclePlanner(bus, vid, profile, params) for vid in args.vehicle}
    return GlobalPlannerService(bus, planners, params.republish_hz)


def add_args(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    parser.add_argument("--vehicle-profile", help="vehicle profile name or TOML (overrides the scenario's)")
    parser.add_argument("--params", type=Path, help="PlannerParams TOML (default: built-in defaults)")
    return parser
