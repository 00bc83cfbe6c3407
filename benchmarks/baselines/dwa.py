"""Classical Dynamic Window Approach (Fox, Burgard and Thrun), as the paper describes it (I.2, Table II).

Each 10 Hz cycle:

1. the dynamic window: (v, omega) reachable within one cycle from the current
   (v, omega = v tan(delta) / L) at the acceleration limits, cut to the
   velocity limits (`dynamic_window`);
2. a grid of n_v x n_omega samples in it, each rolled out as a unicycle with
   constant (v, omega) over a fixed time horizon (steps 2-4 are one compiled
   pass, `benchmarks/baselines/dwa_kernel.py`);
3. point-based obstacle evaluation: the vehicle's centre point on the SDF
   tile along each rollout; a rollout whose centre comes within the
   footprint's circumscribed radius of an obstacle (as far as the tile's
   inflation ramp can tell) has a collision distance, and (v, omega) is admissible only
   if v can stop before it, v <= sqrt(2 dist a_brake) (Fox's admissible set);
4. the cost: endpoint distance to the local goal point (normalised by the
   lookahead) + endpoint heading error to the goal's path heading + the
   peak centre-point tile cost along the rollout + a velocity term
   (Fox's "prefer fast"); the cheapest admissible sample wins;
5. (v*, omega*) is converted to a steering angle for the Ackermann plant,
   delta = atan(L omega / v), clamped to the steering limit;
6. completion: a hard distance threshold to the path's last point.

Tuning (benchmarks/README.md): the local goal and its speed limit come from
the same lookahead walk steerstack uses (context lookahead, curvature speed
limits), the speed cap brakes to reach the completion radius at creep speed,
omega and its acceleration limit are the vehicle's yaw-rate limits at top
speed, the horizon covers the vehicle's stopping distance.
"""

from __future__ import annotations

import math
from typing import Annotated

import msgspec
import numpy as np
from msgspec import Meta

from benchmarks.baselines import REASON_BLOCKED, Approach, BaselinePlanner, Command, hit_cost
from benchmarks.baselines.dwa_kernel import score_samples
from benchmarks.interfaces import CycleInputs
from common.schemas import PlannerStatus
from common.vehicle import VehicleProfile


class DwaParams(msgspec.Struct, frozen=True, forbid_unknown_fields=True):
    window_s: Annotated[float, Meta(gt=0.0, le=2.0)] = 0.1  # the window: what one cycle can reach
    horizon_s: Annotated[float, Meta(gt=0.0, le=20.0)] = 2.5  # fixed time horizon of the rollouts
    rollout_dt_s: Annotated[float, Meta(gt=0.0, le=1.0)] = 0.1
    n_v: Annotated[int, Meta(ge=1, le=100)] = 7
    n_omega: Annotated[int, Meta(ge=1, le=200)] = 21
    w_goal: Annotated[float, Meta(ge=0.0)] = 1.0
    w_heading: Annotated[float, Meta(ge=0.0)] = 0.5
    w_clearance: Annotated[float, Meta(ge=0.0)] = 1.0
    w_velocity: Annotated[float, Meta(ge=0.0)] = 0.3
    command_points: Annotated[int, Meta(ge=1, le=100)] = 10  # length of the (v*, delta*) command
    min_speed_for_steer_mps: Annotated[float, Meta(gt=0.0)] = 1e-3  # below: keep the steering angle


def dynamic_window(v: float, omega: float, v_max: float, omega_max: float, accel_mps2: float, decel_mps2: float,
                   yaw_accel_radps2: float, window_s: float) -> tuple[float, float, float, float]:
    """(v_lo, v_hi, omega_lo, omega_hi): reachable within window_s, inside [0, v_max] x [-omega_max, omega_max]."""
    v_lo = min(max(v - decel_mps2 * window_s, 0.0), v_max)
    v_hi = max(min(v + accel_mps2 * window_s, v_max), v_lo)
    w_lo = min(max(omega - yaw_accel_radps2 * window_s, -omega_max), omega_max)
    w_hi = max(min(omega + yaw_accel_radps2 * window_s, omega_max), w_lo)
    return v_lo, v_hi, w_lo, w_hi


def steering_from_omega(v: float, omega: float, wheelbase_m: float, max_steer_rad: float) -> float:
    """The Ackermann angle that turns at omega at speed v: atan(L omega / v), clamped."""
    return min(max(math.atan(wheelbase_m * omega / v), -max_steer_rad), max_steer_rad)


class DwaPlanner(BaselinePlanner):
    name = "dwa"

    def __init__(self, profile: VehicleProfile, context: str, inflation_m: float,
                 params: DwaParams = DwaParams()) -> None:
        """`inflation_m`: the threat tile's inflation width (which tile cost means 'within half a width')."""
        super().__init__(profile, context, params.rollout_dt_s, params.command_points)
        self.params = params
        self.context = context
        veh = profile
        # Yaw-rate limits of the plant at top speed (a unicycle planner has no other notion of them).
        self.omega_max = veh.max_speed_mps * math.tan(veh.max_steer_rad) / veh.wheelbase_m
        self.yaw_accel = veh.max_speed_mps * veh.max_steer_rate_radps / veh.wheelbase_m
        self.centre_offset_m = veh.length_m / 2.0 - veh.rear_overhang_m  # rear axle to the footprint centre
        # Classical DWA treats the robot as a circle: grow obstacles by the circumscribed radius of the footprint.
        self.radius_m = math.hypot(veh.length_m / 2.0, veh.width_m / 2.0)
        self.hit = hit_cost(self.radius_m, inflation_m)

    def cycle(self, inp: CycleInputs) -> tuple[Command, PlannerStatus]:
        heading = self.approach(inp)
        if not isinstance(heading, Approach):
            return heading
        s, p, veh = inp.state, self.params, self.profile
        goal, L, v_cap = heading.goal, heading.lookahead_m, heading.v_cap

        omega_now = s.v * math.tan(s.delta) / veh.wheelbase_m
        v_lo, v_hi, w_lo, w_hi = dynamic_window(max(s.v, 0.0), omega_now, v_cap, self.omega_max,
                                                veh.max_accel_mps2, veh.hard_decel_mps2, self.yaw_accel, p.window_s)
        vs = np.linspace(v_lo, v_hi, p.n_v) if v_hi > v_lo else np.array([v_lo])
        ws = np.linspace(w_lo, w_hi, p.n_omega) if w_hi > w_lo else np.array([w_lo])
        vv, ww = (a.ravel() for a in np.meshgrid(vs, ws, indexing="ij"))
        n_steps = max(1, round(p.horizon_s / p.rollout_dt_s))
        tile = inp.tile
        total = np.empty(vv.shape[0])
        moving = score_samples(s.x, s.y, s.psi, vv, ww, p.rollout_dt_s, n_steps, self.centre_offset_m,
                               np.ascontiguousarray(tile.data), tile.center_x, tile.center_y, tile.resolution_m,
                               self.hit, veh.hard_decel_mps2, goal.x, goal.y, goal.psi, L, veh.max_speed_mps,
                               p.w_goal, p.w_heading, p.w_clearance, p.w_velocity, total)
        if not moving:
            return self.stop(inp, REASON_BLOCKED)
        best = int(np.argmin(total))
        v_star, w_star = float(vv[best]), float(ww[best])
        delta = (steering_from_omega(v_star, w_star, veh.wheelbase_m, veh.max_steer_rad)
                 if v_star >= p.min_speed_for_steer_mps else s.delta)
        return self.drive(inp, v_star, delta)
