"""Stage 2: speed-adaptive lookahead distance and the lookahead goal node (paper II-B, II-C).

The walk starts at the nearest-point pointer and accumulates arc length
along the active direction segment. Only waypoints within +-half_angle of the
direction of travel (body heading, reversed on reverse segments: XII-D) are
eligible; if the point at exactly L is not eligible, the walk goes on to the
first eligible waypoint. If the segment ends first, its last waypoint is the
goal. The target speed is the minimum speed limit met during the walk.
"""

from __future__ import annotations

import msgspec
import numpy as np

from services.local_planner.core import route_kernels
from services.local_planner.core.path import PreparedPath

_eligible = route_kernels.eligible  # a waypoint within +-half_angle of the direction of travel (or at the vehicle)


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
    """The goal node: the module docstring's walk, compiled (`route_kernels.lookahead_walk`)."""
    p = pp.path
    gx, gy, i, v_target = route_kernels.lookahead_walk(pp.s, p.x, p.y, speed_limits, int(pointer),
                                                       int(pp.seg_end[pointer]), float(x), float(y),
                                                       float(travel_heading), float(lookahead_m), float(half_angle))
    return LookaheadGoal(gx, gy, float(p.psi[i]), float(speed_limits[i]), float(p.kappa[i]), i, v_target)
