"""DWA's per-cycle scoring, compiled (numba, cached on disk like the planner's kernels).

`score_samples` is steps 2-4 of `benchmarks/baselines/dwa.py` in one pass per
(v, omega) sample: the exact unicycle rollout, the footprint centre on the
SDF tile (`tile_values`' pixel transform; off the tile counts as 1.0), the
first collision point and Fox's admissible-velocity test, and the cost. It
computes what the NumPy formulation did, term by term in the same order, so
the chosen sample is the same (tests/unit/test_baselines.py compares them on
random inputs). Scalars and contiguous arrays in, the totals out.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

TURNING_EPS = 1e-9  # |omega| below this rolls out as a straight line


@nb.njit(cache=True, nogil=True)
def score_samples(  # pragma: no cover - compiled
    x, y, psi,                      # rear-axle pose [m, m, rad]
    vv, ww,                         # (S,) sampled speed [m/s] and yaw rate [rad/s]
    dt, n_steps,                    # rollout step [s] and steps (n_steps + 1 points from t = 0)
    centre_offset,                  # rear axle to the footprint centre [m]
    tile, tile_cx, tile_cy, res,    # (rows, cols) cost tile (row 0 north), its centre [m], cell [m]
    hit_cost, hard_decel,           # tile cost that is a collision point; braking for admissibility [m/s^2]
    goal_x, goal_y, goal_psi, lookahead, v_top,
    w_goal, w_heading, w_clearance, w_velocity,
    out_total,                      # (S,) cost; inf where the sample is not admissible
):
    """Fill out_total; return whether some admissible sample moves (v > 0)."""
    rows, cols = tile.shape
    half_w = cols * res / 2
    half_h = rows * res / 2
    sin0, cos0 = math.sin(psi), math.cos(psi)
    any_moving = False
    for i in range(vv.shape[0]):
        v, w = vv[i], ww[i]
        turning = abs(w) > TURNING_EPS
        peak = 0.0
        dist = np.inf
        hx = hy = hh = 0.0
        for j in range(n_steps + 1):
            k = j * dt
            h = psi + w * k
            if turning:
                px = x + v / w * (math.sin(h) - sin0)
                py = y - v / w * (math.cos(h) - cos0)
            else:
                px = x + v * k * cos0
                py = y + v * k * sin0
            cx = px + centre_offset * math.cos(h)
            cy = py + centre_offset * math.sin(h)
            col = math.floor((cx - tile_cx + half_w) / res)
            row = math.floor((half_h - (cy - tile_cy)) / res)
            if 0 <= row < rows and 0 <= col < cols:
                c = np.float64(tile[row, col])
            else:
                c = 1.0
            peak = c if j == 0 else max(peak, c)
            if dist == np.inf and (c > hit_cost or c >= 1.0):
                dist = v * k
            hx, hy, hh = px, py, h
        if not v <= math.sqrt(2.0 * dist * hard_decel):
            out_total[i] = np.inf
            continue
        if v > 0.0:
            any_moving = True
        d_goal = math.hypot(hx - goal_x, hy - goal_y) / max(lookahead, 1e-6)
        dpsi = abs(math.atan2(math.sin(hh - goal_psi), math.cos(hh - goal_psi))) / math.pi
        clearance = min(peak, 1.0)
        velocity = 1.0 - v / max(v_top, 1e-6)
        out_total[i] = w_goal * d_goal + w_heading * dpsi + w_clearance * clearance + w_velocity * velocity
    return any_moving
