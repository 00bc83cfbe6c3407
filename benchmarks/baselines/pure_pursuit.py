"""Pure pursuit (Coulter 1992) with a stop-on-obstacle rule: the paper's "pure waypoint tracking" (Table IV).

Each 10 Hz cycle:

1. the target point: the point of the global path one lookahead distance
   Ld = clamp(k_v |v|, Ld_min, Ld_max) ahead of the nearest point (the same
   lookahead walk steerstack uses, so the target is on the path, ahead);
2. the arc through it: alpha = bearing of the target in the vehicle frame
   (rear axle), curvature kappa = 2 sin(alpha) / Ld, steering delta =
   atan(L_wb kappa), clamped (`pursuit_curvature`, `pursuit_steering`);
3. speed: the path's curvature speed limits over the lookahead walk, capped
   so the vehicle reaches the completion radius at creep speed;
4. stop-on-obstacle: the path's centre line ahead of the nearest point, out
   to the front bumper plus the stopping distance and a margin, sampled on
   the SDF tile; a sample within half a vehicle width of an obstacle stops the
   vehicle (reason `no_feasible_trajectory`, so the mission manager waits and
   replans as it does for steerstack);
5. completion: a hard distance threshold to the path's last point.

Tuning (benchmarks/README.md): Ld from the mission context's lookahead range
(k_v = the context's T_predict x lookahead factor), curvature speed limits
from the context, stopping distance at comfort deceleration plus the
context's reaction time.
"""

from __future__ import annotations

import math
from typing import Annotated

import msgspec
import numpy as np
from msgspec import Meta

from benchmarks.baselines import (
    REASON_BLOCKED,
    REASON_COMPLETED,
    REASON_INACTIVE,
    REASON_NO_PATH,
    Command,
    RouteCursor,
    Stamps,
    approach_speed,
    baseline_status,
    constant_command,
    hit_cost,
    tile_values,
)
from benchmarks.closed_loop import CycleInputs
from common.schemas import PlannerStatus
from common.vehicle import VehicleProfile
from services.local_planner.core import VehicleStateIn, load_params
from services.local_planner.core.lookahead import lookahead_distance, lookahead_goal


class PurePursuitParams(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    stop_margin_m: Annotated[float, Meta(ge=0.0)] = 0.5  # beyond the stopping distance, from the bumper
    check_spacing_m: Annotated[float, Meta(gt=0.0)] = 0.1  # centre-line sample spacing (<= the tile cell)
    command_dt_s: Annotated[float, Meta(gt=0.0)] = 0.1
    command_points: Annotated[int, Meta(ge=1, le=100)] = 10


def pursuit_curvature(x: float, y: float, psi: float, tx: float, ty: float) -> tuple[float, float]:
    """(kappa, Ld): the arc from the rear axle at (x, y, psi) through the target, kappa = 2 sin(alpha) / Ld."""
    ld = math.hypot(tx - x, ty - y)
    if ld < 1e-9:
        return 0.0, 0.0
    alpha = math.atan2(ty - y, tx - x) - psi
    return 2.0 * math.sin(alpha) / ld, ld


def pursuit_steering(kappa: float, wheelbase_m: float, max_steer_rad: float) -> float:
    return min(max(math.atan(wheelbase_m * kappa), -max_steer_rad), max_steer_rad)


class PurePursuitPlanner:
    name = "pure_pursuit"

    def __init__(self, profile: VehicleProfile, context: str, inflation_m: float,
                 params: PurePursuitParams = PurePursuitParams()) -> None:
        """`inflation_m`: the threat tile's inflation width (which tile cost means 'within half a width')."""
        self.profile = profile
        self.params = params
        self.planner_params = load_params(profile, context)
        self.cursor = RouteCursor(self.planner_params)
        self.stamps = Stamps()
        self.hit = hit_cost(profile.width_m / 2.0, inflation_m)

    def ebrake(self, state: VehicleStateIn) -> None:
        return None  # the tracker's own stop rule is its only obstacle reaction

    def _stop(self, inp: CycleInputs, reason: str) -> tuple[Command, PlannerStatus]:
        cmd = constant_command(0.0, inp.state.delta, self.params.command_dt_s, self.params.command_points)
        return cmd, baseline_status(self.stamps, inp.cycle_ns, inp.active, reason, "stop", self.cursor, inp.route_id)

    def blocked(self, inp: CycleInputs, speed: float) -> bool:
        """Centre-line corridor check: the global path ahead, out to the stopping distance, on the tile."""
        veh, ctx, cur = self.profile, self.planner_params.context, self.cursor
        stopping = speed**2 / (2.0 * veh.comfort_decel_mps2) + speed * ctx.reaction_time_s
        reach = veh.front_m + stopping + self.params.stop_margin_m
        pp = cur.pp
        s0 = float(pp.s[cur.pointer])
        s = np.arange(s0, min(s0 + reach, pp.total_arc) + 1e-9, self.params.check_spacing_m)
        cx, cy = np.interp(s, pp.s, pp.path.x), np.interp(s, pp.s, pp.path.y)
        cost = tile_values(inp.tile, cx, cy)
        return bool(np.any((cost > self.hit) | (cost >= 1.0)))

    def cycle(self, inp: CycleInputs) -> tuple[Command, PlannerStatus]:
        if not inp.active:
            return self._stop(inp, REASON_INACTIVE)
        if inp.path is None:
            return self._stop(inp, REASON_NO_PATH)
        s, veh, p = inp.state, self.profile, self.params
        ctx = self.planner_params.context
        cur = self.cursor
        pp = cur.update(inp.path, s.x, s.y, s.psi)
        radius = ctx.near_goal_full_m
        if cur.completed or cur.goal_distance(s.x, s.y) <= radius:  # hard distance threshold
            cur.completed = True
            return self._stop(inp, REASON_COMPLETED)

        ld = lookahead_distance(s.v, ctx.t_predict_s, ctx.lookahead_factor, ctx.lookahead_min_m, ctx.lookahead_max_m)
        target = lookahead_goal(pp, cur.limits, cur.pointer, s.x, s.y, s.psi, ld, ctx.forward_half_angle_rad)
        kappa, _ = pursuit_curvature(s.x, s.y, s.psi, target.x, target.y)
        delta = pursuit_steering(kappa, veh.wheelbase_m, veh.max_steer_rad)
        to_goal = min(cur.remaining_m, cur.goal_distance(s.x, s.y))
        v = min(target.v_target, approach_speed(to_goal, radius, veh.comfort_decel_mps2, ctx.v_min_mps))
        if self.blocked(inp, max(s.v, v)):
            return self._stop(inp, REASON_BLOCKED)
        cmd = constant_command(v, delta, p.command_dt_s, p.command_points)
        return cmd, baseline_status(self.stamps, inp.cycle_ns, inp.active, "", "pure_pursuit", cur, inp.route_id)
