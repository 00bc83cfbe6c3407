"""Stage 4: time-indexed kinematic reference trajectory (paper III).

s(t_k) by trapezoidal integration of the shared speed profile, capped at the
lookahead distance L and at T_predict; each s(t_k) is located on the path by
segment walking (np.interp's arithmetic on cumulative arc) from the vehicle's
projection onto the path, with sub-segment interpolation of position, heading,
curvature and steering angle; compiled, `route_kernels.reference_points`.
The reference is {r_k} for k = 0..N_ref
(N_ref = min(T_predict / dt, the profile's steps)); the deviation sum of IV-E
runs over the same k, so candidate points past the horizon are not compared.
(Holding the last point for them, as first written, gave every candidate the
same metres of tail deviation: with L = v T_predict factor the rollout always
outlasts T_predict, and C_path saturated.) The arrays themselves hold the last
point past the horizon, for display.
"""

from __future__ import annotations

import math

import msgspec
import numpy as np

from services.local_planner.core import route_kernels
from services.local_planner.core.path import PreparedPath


class Reference(msgspec.Struct, frozen=True):
    x: np.ndarray  # (n_steps+1,)
    y: np.ndarray
    psi: np.ndarray
    kappa: np.ndarray
    delta: np.ndarray
    n_horizon: int  # N_ref: reference steps before it holds
    s: np.ndarray  # s_k: arc of r_k from the vehicle's projection, capped at L and held after N_ref [m]

    def compared(self) -> tuple[np.ndarray, np.ndarray]:
        """x, y with NaN past the horizon: the points the rollout kernel compares against."""
        x, y = self.x.copy(), self.y.copy()
        x[self.n_horizon + 1 :] = np.nan
        y[self.n_horizon + 1 :] = np.nan
        return x, y


def projected_arc(pp: PreparedPath, pointer: int, x: float, y: float) -> float:
    """Arc length of the vehicle's projection onto the segment leaving the pointer."""
    p = pp.path
    end = int(pp.seg_end[pointer])
    if pointer >= end:
        return float(pp.s[pointer])
    tx, ty = p.x[pointer + 1] - p.x[pointer], p.y[pointer + 1] - p.y[pointer]
    seg = math.hypot(tx, ty)
    if seg == 0.0:
        return float(pp.s[pointer])
    along = ((x - p.x[pointer]) * tx + (y - p.y[pointer]) * ty) / seg
    return float(pp.s[pointer] + min(max(along, 0.0), seg))


def arc_to_segment_end(pp: PreparedPath, pointer: int, x: float, y: float) -> float:
    """Arc length from the vehicle's projection to the end of the active segment [m]. The nearest waypoint (the
    pointer) may lie ahead of the vehicle, the segment's last one included: then the leg before it is the one
    projected onto (a vehicle short of the end is not at it)."""
    start, end = int(pp.seg_start[pointer]), int(pp.seg_end[pointer])
    i = min(pointer, end - 1)
    if i > start:
        p = pp.path
        behind = (x - p.x[i]) * (p.x[i + 1] - p.x[i]) + (y - p.y[i]) * (p.y[i + 1] - p.y[i]) < 0.0
        i -= int(behind)
    return float(pp.s[end]) - projected_arc(pp, max(i, start), x, y)


def reference_trajectory(
    pp: PreparedPath, pointer: int, x: float, y: float, v_abs: np.ndarray, dt: float,
    t_predict_s: float, lookahead_m: float, wheelbase_m: float,
) -> Reference:
    """s_k = s_{k-1} + (v_{k-1} + v_k) dt / 2 for k <= N_ref, capped at L, then held; r_k on the active segment
    at the projection's arc + s_k (held at the segment's end). `v_abs` is the speed magnitude profile."""
    n_horizon = max(1, int(round(t_predict_s / dt)))
    start = int(pp.seg_start[pointer])
    end = int(pp.seg_end[pointer])
    p = pp.path
    s, rx, ry, rpsi, rk, rdelta = np.empty((6, v_abs.shape[0]))  # fresh each cycle: the diagnostics keep them
    route_kernels.reference_points(np.ascontiguousarray(v_abs, dtype=np.float64), float(dt), n_horizon,
                                   float(lookahead_m), projected_arc(pp, pointer, x, y), pp.s[start : end + 1],
                                   p.x[start : end + 1], p.y[start : end + 1], pp.psi_unwrapped[start : end + 1],
                                   p.kappa[start : end + 1], float(wheelbase_m), s, rx, ry, rpsi, rk, rdelta)
    return Reference(rx, ry, rpsi, rk, rdelta, min(n_horizon, v_abs.shape[0] - 1), s)
