"""Stage 4: time-indexed kinematic reference trajectory (paper III).

s(t_k) by trapezoidal integration of the shared speed profile, capped at the
lookahead distance L and at T_predict; each s(t_k) is located on the path by
segment walking (np.interp on cumulative arc) from the vehicle's projection
onto the path, with sub-segment interpolation of position, heading,
curvature and steering angle. The reference is {r_k} for k = 0..N_ref
(N_ref = min(T_predict / dt, the profile's steps)); the deviation sum of IV-E
runs over the same k, so candidate points past the horizon are not compared.
(Holding the last point for them, as first written, gave every candidate the
same metres of tail deviation: with L = v T_predict factor the rollout always
outlasts T_predict, and C_path saturated.) The arrays themselves hold the last
point past the horizon, for display.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from services.local_planner.core.path import PreparedPath


@dataclass(frozen=True)
class Reference:
    x: np.ndarray  # (n_steps+1,)
    y: np.ndarray
    psi: np.ndarray
    kappa: np.ndarray
    delta: np.ndarray
    n_horizon: int  # N_ref: reference steps before it holds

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


def arc_profile(v_abs: np.ndarray, dt: float, n_horizon: int, lookahead_m: float) -> np.ndarray:
    """s_k = s_{k-1} + (v_{k-1} + v_k) dt / 2 for k <= n_horizon, capped at L, then held."""
    n = v_abs.shape[0] - 1
    s = np.empty(n + 1)
    s[0] = 0.0
    steps = 0.5 * (v_abs[:-1] + v_abs[1:]) * dt
    s[1:] = np.cumsum(steps)
    h = min(n_horizon, n)
    s[h + 1 :] = s[h]
    return np.minimum(s, lookahead_m)


def reference_trajectory(
    pp: PreparedPath, pointer: int, x: float, y: float, v_abs: np.ndarray, dt: float,
    t_predict_s: float, lookahead_m: float, wheelbase_m: float,
) -> Reference:
    n_horizon = max(1, int(round(t_predict_s / dt)))
    s_rel = arc_profile(v_abs, dt, n_horizon, lookahead_m)
    start = int(pp.seg_start[pointer])
    end = int(pp.seg_end[pointer])
    s_seg = pp.s[start : end + 1]
    s_q = projected_arc(pp, pointer, x, y) + s_rel  # np.interp holds at the segment end
    p = pp.path
    rx = np.interp(s_q, s_seg, p.x[start : end + 1])
    ry = np.interp(s_q, s_seg, p.y[start : end + 1])
    rpsi = np.interp(s_q, s_seg, pp.psi_unwrapped[start : end + 1])
    rk = np.interp(s_q, s_seg, p.kappa[start : end + 1])
    return Reference(rx, ry, rpsi, rk, np.arctan(wheelbase_m * rk), min(n_horizon, v_abs.shape[0] - 1))
