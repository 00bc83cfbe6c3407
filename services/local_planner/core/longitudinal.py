"""Stage 3: longitudinal profile (paper V).

Curvature speed limits, effective remaining distance d_eff, the three-zone
braking controller and severity modulation, then the speed profile v_k that
stage 4 and stage 5 share (speed is planned independently of steering, so
every candidate has the same v_k and the same number of steps).

Speeds here are magnitudes along the active direction; the planner applies
the direction's sign.
"""

from __future__ import annotations

import math

import msgspec
import numpy as np

from services.local_planner.core import route_kernels

ZONE_EMERGENCY = "emergency"
ZONE_PROPORTIONAL = "proportional"
ZONE_ACCELERATE = "accelerate"


def curvature_speed_limits(
    v_max_path: np.ndarray, kappa: np.ndarray, direction: np.ndarray, v_cap_forward: float, v_cap_reverse: float,
    v_min: float, alpha: float,
) -> np.ndarray:
    """V-A: v_i = max(v_min, v_cap / (1 + alpha |kappa_i|)), never above the path's own limit.

    v_cap is the effective forward or reverse cap, so recomputing every
    cycle does not compound (the paper updates the path "in place").
    """
    cap = np.where(direction < 0, v_cap_reverse, v_cap_forward)
    v_curv = np.maximum(v_min, cap / (1.0 + alpha * np.abs(kappa)))
    return np.minimum(v_max_path, np.minimum(v_curv, cap))


def pursuit_curvature(x: float, y: float, travel_heading: float, gx: float, gy: float) -> float:
    """The curvature of the arc from (x, y), tangent to the direction of travel, through the goal (gx, gy):
    2 sin(alpha) / d, alpha the goal's bearing off the direction of travel, d its distance [1/m]; what the
    vehicle has to steer to reach the lookahead goal (the regulated pure pursuit's measure)."""
    dx, dy = gx - x, gy - y
    d = math.hypot(dx, dy)
    if d == 0.0:
        return 0.0
    alpha = math.atan2(dy, dx) - travel_heading
    return 2.0 * math.sin(alpha) / d


def steering_settle_limit(delta_now: float, kappa_goal: float, wheelbase_m: float, delta_max: float,
                          u_return: float, u_rest: float, v_top: float, lag_s: float,
                          heading_tolerance_rad: float) -> float:
    """The highest speed at which bringing the steering from `delta_now` to the goal's curvature turns the
    vehicle at most `heading_tolerance_rad` more (or less) than the goal's curvature would [m/s]; inf when no
    change is due (docs/paper-readings.md, Stage 3: the steering-settle limit).

    The change takes T(v) = lag + a / u_return + b / (u_rest (1 - v / v_top)): `a` of it back toward straight
    at the fan's return-side rate, `b` away from straight at the speed-tapered rate of IV-B. The curvature
    moves roughly linearly meanwhile, so the heading error it leaves is v T(v) |kappa_now - kappa_goal| / 2.
    Solving v T(v) dk = 2 tol for v (T grows with v) gives the root below. A truck at full lock that
    accelerates out of a corner overshoots its route's heading by that error; V-A's law looks only at the
    path's curvature, never at the vehicle's. The planner takes the goal's curvature as `pursuit_curvature`
    to the lookahead goal: the curvature the vehicle must steer to get back to its route.
    """
    delta_goal = min(max(math.atan(wheelbase_m * kappa_goal), -delta_max), delta_max)
    d_kappa = abs(math.tan(delta_now) - math.tan(delta_goal)) / wheelbase_m
    if delta_now * delta_goal < 0.0:  # through straight: all of |delta_now| back, all of |delta_goal| away
        back, away = abs(delta_now), abs(delta_goal)
    elif abs(delta_goal) < abs(delta_now):
        back, away = abs(delta_now) - abs(delta_goal), 0.0
    else:
        back, away = 0.0, abs(delta_goal) - abs(delta_now)
    e = 2.0 * heading_tolerance_rad
    a = (lag_s + (back / u_return if back > 0.0 else 0.0)) * d_kappa  # the speed-independent part of T dk
    if u_rest <= 0.0 or v_top <= 0.0:
        return math.inf if a <= 0.0 else e / a
    b = away / u_rest * d_kappa
    if a <= 0.0 and b <= 0.0:
        return math.inf
    # v a + v b / (1 - v / v_top) = e  <=>  (a / v_top) v^2 - (a + b + e / v_top) v + e = 0, smaller root,
    # in the form without cancellation: (q - sqrt(.)) / (2 a / v_top) lost every digit for a change of
    # 1e-17 rad (a ~ 0) and returned about 0, so a vehicle with no change due crawled at v_min.
    q = a + b + e / v_top
    return 2.0 * e / (q + math.sqrt(max(q * q - 4.0 * a * e / v_top, 0.0)))


def effective_distance(
    d_arc: float, margin_m: float, t_react_s: float, speed: float,
    danger: bool = False, forward_distance_m: float | None = None, clearance_m: float = 0.0,
    blocked_m: float | None = None, blocked_margin_m: float = 0.0,
) -> float:
    """V-B: d_eff = d_arc - d_margin - T_react |v|, capped by a danger obstacle's distance, and by a blockage
    of the route ahead like a path end: blocked_m - its margin - T_react |v| (the route cannot be driven past it)."""
    d_eff = d_arc - margin_m - t_react_s * abs(speed)
    if danger and forward_distance_m is not None:
        d_eff = min(d_eff, forward_distance_m - clearance_m)
    if blocked_m is not None:
        d_eff = min(d_eff, blocked_m - blocked_margin_m - t_react_s * abs(speed))
    return d_eff


class BrakingDecision(msgspec.Struct, frozen=True):
    zone: str
    accel_mps2: float  # signed acceleration along the direction of travel
    v_goal: float  # speed the profile moves toward [m/s]


def braking_zone(d_eff: float, speed: float, a_hard: float, a_smooth: float, a_accel: float, v_path: float,
                 dt_s: float = 0.0) -> BrakingDecision:
    """V-C three zones from d_hard = v^2/(2|a_hard|) and d_smooth = v^2/(2|a_smooth|).

    Accelerate: toward the path speed at a_accel (or down to it at a_smooth
    when above it: the paper's clamp would otherwise drop the speed in one step),
    but never above sqrt(2 |a_smooth| (d_eff - |v| dt)), the speed from which a
    comfortable stop is still possible after one more step of dt: without that
    cap the speed climbs until d_smooth is crossed, then brakes harder than
    a_smooth, and toggles between the two zones all the way to a stop
    (docs/paper-readings.md, Stage 3).
    """
    v = abs(speed)
    d_hard = v * v / (2.0 * a_hard)
    d_smooth = v * v / (2.0 * a_smooth)
    if d_eff <= d_hard:
        return BrakingDecision(ZONE_EMERGENCY, -a_hard, 0.0)
    if d_eff <= d_smooth:
        return BrakingDecision(ZONE_PROPORTIONAL, -v * v / (2.0 * d_eff), 0.0)
    v_goal = min(v_path, math.sqrt(2.0 * a_smooth * max(d_eff - v * dt_s, 0.0)))
    if speed > v_goal:
        return BrakingDecision(ZONE_ACCELERATE, -a_smooth, v_goal)
    return BrakingDecision(ZONE_ACCELERATE, a_accel, v_goal)


def severity_modulation(v_target: float, severity: float, v_min: float, gain: float = 0.5) -> float:
    """V-D: v_target <- max(v_min, v_target (1 - 0.5 s)); a zero target (stop) stays zero."""
    if v_target <= 0.0:
        return v_target
    return max(v_min, v_target * (1.0 - gain * severity))


def speed_profile(speed0: float, decision: BrakingDecision, dt: float, lookahead_m: float, max_steps: int) -> np.ndarray:
    """v_k, k = 0..N: v_{k+1} moves from v_k toward v_goal by |a| dt (IV-D's clamp), and
    N is the first step count whose arc sum_k |v_k| dt reaches L, at most max_steps (compiled:
    `route_kernels.speed_profile`)."""
    v = np.empty(max_steps + 1)
    n = route_kernels.speed_profile(float(speed0), float(decision.accel_mps2), float(decision.v_goal), float(dt),
                                    float(lookahead_m), int(max_steps), v)
    return v[: n + 1]
