"""Global planner shell: the `plan` queryable per vehicle, and the path publisher.

A successful plan is published on global_planner/path at once (revision
counting per route id) and the latest path is re-published at
republish_hz for late joiners. The vehicle profile comes from
--vehicle-profile, else from the --scenario's vehicle. The static world is
loaded as the threat service loads it (world_view.planner_world): the params'
`map` file, else the scenario's world; without either only the strategies that
do not see the world can plan.
"""

from __future__ import annotations

import argparse
import threading

from common import keys, logs
from common.bus import Bus
from common.config import ConfigError
from common.periodic import PeriodicLoop
from common.scenario import load_scenario
from common.schemas import PlanReply, PlanRequest
from common.vehicle import VehicleProfile, load_vehicle
from services.global_planner.core import PlannerParams
from services.global_planner.node import GlobalPlannerNode
from services.global_planner.strategies import hybrid_astar
from services.global_planner.world_view import PlannerWorld, planner_world

NAME = "global_planner"


class VehiclePlanner:
    def __init__(self, bus: Bus, vehicle: str, profile: VehicleProfile, params: PlannerParams,
                 world: PlannerWorld | None = None) -> None:
        self.vehicle = vehicle
        self.node = GlobalPlannerNode(vehicle, profile, params, world=world)
        self.log = logs.get(NAME, vehicle)
        self.lock = threading.Lock()  # one publisher and one latest path between query and republish threads
        self.path_pub = bus.publisher(keys.PATH.for_vehicle(vehicle))

    def on_plan(self, req: PlanRequest) -> PlanReply:
        with self.lock:
            reply = self.node.answer(req)
            if reply.ok:
                self.path_pub.put(reply.path)
        if reply.ok:
            self.log.info("path_planned", route_id=req.route_id, revision=reply.path.revision,
                          strategy=reply.path.strategy, points=len(reply.path.x), warnings=reply.reason,
                          **reply.stats)
        else:
            self.log.warning("plan_refused", route_id=req.route_id, reason=reply.reason, **reply.stats)
        return reply

    def republish(self) -> None:
        with self.lock:
            path = self.node.republication()
            if path is not None:
                self.path_pub.put(path)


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


def build(bus: Bus, args: argparse.Namespace, params: PlannerParams) -> GlobalPlannerService:
    scenario = load_scenario(args.scenario) if args.scenario is not None else None
    if args.vehicle_profile:
        profiles = dict.fromkeys(args.vehicle, load_vehicle(args.vehicle_profile))
    elif scenario is not None:  # a fleet scenario: each vehicle's own profile
        profiles = {vid: scenario.for_vehicle(vid).vehicle_profile() for vid in args.vehicle}
    else:
        raise ConfigError("give --scenario or --vehicle-profile (the vehicle's minimum turning radius and speeds)")
    world = planner_world(scenario, params.map, params.graph)  # one world for the fleet: rasters built once
    hybrid_astar.warm_up()
    planners = {vid: VehiclePlanner(bus, vid, profiles[vid], params, world) for vid in args.vehicle}
    return GlobalPlannerService(bus, planners, params.republish_hz)


def add_args(parser: argparse.ArgumentParser) -> argparse.ArgumentParser:
    parser.add_argument("--vehicle-profile", help="vehicle profile name or TOML (overrides the scenario's)")
    return parser
