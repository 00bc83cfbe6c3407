"""The threat core: static world prepared once, then one pure step per cycle.

`ThreatCore` holds only what never changes (static raster, its cost field,
vehicle, parameters); building one compiles the kernels (kernels.py), so no
cycle compiles. The per-vehicle evolving state is `ThreatState`, passed in
and returned, so a replay with the same inputs and times gives the same
outputs.
"""

from __future__ import annotations

import msgspec
import numpy as np

from common.scenario import Scenario, World
from common.schemas import Obstacle, PerceivedObstacles, VehicleState
from common.vehicle import VehicleProfile
from common.world import StaticMap, rasterize, rasterize_scenario
from services.threat.core.assessment import (
    Assessment,
    EmergencyLatch,
    dynamic_findings,
    evaluate,
    static_finding,
)
from services.threat.core import kernels
from services.threat.core.corridor import Corridor
from services.threat.core.params import ThreatParams, TileSpec
from services.threat.core.tile import build_tile, static_cost_field


class ThreatState(msgspec.Struct, frozen=True):
    latch: EmergencyLatch = EmergencyLatch()
    direction: int = 1  # last travel direction seen while moving


class ThreatCore:
    """The `baseline` threat implementation (core/model.py's contract): perceived obstacles stamped where
    they are, the corridor tested along their constant velocity."""

    name = "baseline"
    version = "1"
    model_params: dict = {}
    model_sha256 = ""
    frames = 1
    frame_step_s = 0.0

    def __init__(self, static: StaticMap, vehicle: VehicleProfile, spec: TileSpec,
                 params: ThreatParams = ThreatParams()) -> None:
        """`static`: the world rasterized at spec.resolution_m (fleet mode shares one between cores)."""
        self.vehicle = vehicle
        self.spec = spec
        self.params = params
        self.static = static
        self.static_cost = static_cost_field(static, spec.inflation_m)
        kernels.warm_up()  # no compilation ever happens inside a cycle

    @classmethod
    def from_world(cls, world: World, vehicle: VehicleProfile, spec: TileSpec,
                   params: ThreatParams = ThreatParams(), grid_occupied: np.ndarray | None = None) -> "ThreatCore":
        return cls(rasterize(world, spec.resolution_m, grid_occupied), vehicle, spec, params)

    @classmethod
    def from_scenario(cls, scenario: Scenario, params: ThreatParams = ThreatParams(),
                      vehicle: VehicleProfile | None = None, static: StaticMap | None = None) -> "ThreatCore":
        spec = params.tile or TileSpec.from_scenario(scenario)
        static = static if static is not None else rasterize_scenario(scenario, spec.resolution_m)
        return cls(static, vehicle or scenario.vehicle_profile(), spec, params)

    def tile(self, state: VehicleState, obstacles: list[Obstacle]) -> np.ndarray:
        """The float32 (rows, cols) SDF tile centred on the state's (x, y)."""
        return build_tile(self.static, self.static_cost, self.spec, state.x, state.y, obstacles)

    def corridor(self, state: VehicleState, direction: int) -> Corridor:
        p = self.params
        return Corridor.ahead(state.x, state.y, state.psi, state.delta, direction, self.vehicle,
                              p.corridor_margin_m, p.corridor_range_m)

    def assess(self, tstate: ThreatState, state: VehicleState, obstacles: list[Obstacle],
               now_ns: int) -> tuple[Assessment, ThreatState]:
        """Severity, danger and the latched emergency flag at time `now_ns`."""
        direction = tstate.direction
        if abs(state.v) >= self.params.stationary_speed_mps:
            direction = 1 if state.v > 0 else -1
        corridor = self.corridor(state, direction)
        findings = dynamic_findings(corridor, state.v, obstacles, self.params)
        if self.params.static_threats:
            wall = static_finding(corridor, state.v, self.static)
            if wall is not None:
                findings.append(wall)
        result, latch = evaluate(findings, state.v, self.vehicle, self.params, tstate.latch, now_ns)
        return msgspec.structs.replace(result, direction=direction), ThreatState(latch=latch, direction=direction)

    # -- the rest of the ThreatModel contract ------------------------------------------
    def initial_state(self) -> ThreatState:
        return ThreatState()

    def observe(self, mstate: ThreatState, msg: PerceivedObstacles) -> ThreatState:
        return mstate  # no tracking: each message is taken as it is

    def resume(self, mstate: ThreatState, direction: int) -> ThreatState:
        return msgspec.structs.replace(mstate, direction=direction)

    def sdf(self, mstate: ThreatState, state: VehicleState, obstacles: list[Obstacle], now_ns: int) -> np.ndarray:
        return self.tile(state, obstacles)[np.newaxis]
