"""The fleet's right of way, fed from its mission FSMs: one `RightOfWay` event per vehicle per tick.

Pure (no Zenoh, no clock): the mission manager shell (service.py) and the
lockstep fleet evaluator (benchmarks/fleet_closed_loop.py) both call it. It
keeps each route's dense path from the plan results it is shown, tells the
reservation table (core/reservations.py) which route each vehicle drives (a
route is driven from its plan until the mission leaves it) and where each
vehicle stands, and turns the table's decisions into events, in id order.
"""

from __future__ import annotations

from common.schemas import GlobalPath, VehicleState
from services.mission_manager.core import ACTIVE, EMERGENCY_STOP, PAUSED, PLANNING, MissionFsm, PlanResult, RightOfWay
from services.mission_manager.core.reservations import Footprint, ReservationParams, ReservationTable


class FleetRightOfWay:
    def __init__(self, footprints: dict[str, Footprint], params: ReservationParams = ReservationParams()) -> None:
        self.table = ReservationTable(footprints, params)
        self._paths: dict[str, dict[str, GlobalPath]] = {v: {} for v in footprints}

    def on_plan(self, vehicle: str, result: PlanResult) -> None:
        """A plan result as the vehicle's FSM gets it: keep its path (the FSM keeps only the route's id)."""
        if result.ok and result.path is not None:
            self._paths[vehicle] = {result.route_id: result.path}  # one route at a time: the newest

    def tick(self, fsms: dict[str, MissionFsm], states: dict[str, VehicleState | None]) -> dict[str, RightOfWay]:
        """Every vehicle's right of way now (`fsms` and `states` keyed by vehicle id, one entry each)."""
        planning = []
        for v in sorted(fsms):
            fsm, state = fsms[v], states.get(v)
            route = self._driven(v, fsm)
            if route is None:
                if self.table.route_id(v):
                    self.table.clear_route(v)
            elif route.route_id != self.table.route_id(v):
                self.table.set_route(v, route.route_id, route.x, route.y, route.psi)
            if fsm.pending is not None and fsm.state == ACTIVE:
                planning.append(v)
            if state is not None:
                self.table.update(v, state.x, state.y, state.psi, state.v)
        return {d.vehicle: RightOfWay(granted=d.granted, reason=d.reason) for d in self.table.decide(planning)
                if d.vehicle in fsms}

    def _driven(self, vehicle: str, fsm: MissionFsm) -> GlobalPath | None:
        """The path of the route the vehicle drives or stands on (None while it has none or its mission ended)."""
        if fsm.route is None or fsm.state not in (ACTIVE, EMERGENCY_STOP, PAUSED) or fsm.phase == PLANNING:
            return None
        return self._paths[vehicle].get(fsm.route.route_id)
