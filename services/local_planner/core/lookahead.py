"""Stage 2: speed-adaptive lookahead distance and the lookahead goal node (paper II-B, II-C).

The walk starts at the nearest-point pointer and accumulates arc length
along the active direction segment. Only waypoints within +-half_angle of the
direction of travel (body heading, reversed on reverse segments: XII-D) are
eligible; if the point at exactly L is not eligible, the walk goes on to the
first eligible waypoint. If the segment ends first, its last waypoint is the
goal. The target speed is the minimum speed limit met during the walk.
"""

from __future__ import annotations

import math

import msgspec
import numpy as np

from services.local_planner.core.path import PreparedPath


def lookahead_distance(v: float, t_predict_s: float, factor: float, l_min: float, l_max: float) -> float:
    """L = clamp(|v| * T_predict * factor, L_min, L_max) [m]."""
    return min(max(abs(v) * t_predict_s * factor, l_min), l_max)


class LookaheadGoal(msgspec.Struct, frozen=True):
    x: float
    y: float
    psi: float  # body heading of the underlying waypoint [rad]
    v_max: float  # speed limit of the underlying waypoint [m/s]
    kappa: float
    index: int  # the waypoint the goal lies on or just before
    v_target: float  # min speed limit over the walk [m/s]


def _eligible(gx: float, gy: float, x: float, y: float, travel_heading: float, half_angle: float) -> bool:
    dx, dy = gx - x, gy - y
    if dx == 0.0 and dy == 0.0:
        return True
    rel = math.atan2(dy, dx) - travel_heading
    rel = math.atan2(math.sin(rel), math.cos(rel))
    return abs(rel) <= half_angle


def lookahead_goal(
    pp: PreparedPath,
    speed_limits: np.ndarray,
    pointer: int,
    x: float,
    y: float,
    travel_heading: float,
    lookahead_m: float,
    half_angle: float,
) -> LookaheadGoal:
    p = pp.path
    end = int(pp.seg_end[pointer])
    s0 = pp.s[pointer]
    # First waypoint at or beyond L along the segment (arc from the pointer).
    j = int(np.searchsorted(pp.s[pointer : end + 1], s0 + lookahead_m, side="left")) + pointer
    if j <= end and j > pointer:
        seg = pp.s[j] - pp.s[j - 1]
        frac = (s0 + lookahead_m - pp.s[j - 1]) / seg if seg > 0.0 else 1.0
        gx = p.x[j - 1] + frac * (p.x[j] - p.x[j - 1])
        gy = p.y[j - 1] + frac * (p.y[j] - p.y[j - 1])
        if _eligible(gx, gy, x, y, travel_heading, half_angle):
            i = j - 1
            v_target = float(np.min(speed_limits[pointer : j + 1]))
            return LookaheadGoal(gx, gy, float(p.psi[i]), float(speed_limits[i]), float(p.kappa[i]), i, v_target)
        k = j
    else:
        k = min(max(j, pointer), end)
    # The point at L is behind the vehicle (or the segment is shorter than L):
    # the first eligible waypoint from there on, else the segment end.
    while k < end and not _eligible(p.x[k], p.y[k], x, y, travel_heading, half_angle):
        k += 1
    v_target = float(np.min(speed_limits[pointer : k + 1]))
    return LookaheadGoal(
        float(p.x[k]), float(p.y[k]), float(p.psi[k]), float(speed_limits[k]), float(p.kappa[k]), k, v_target
    )
