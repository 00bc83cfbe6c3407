"""A plain-Python, loop-by-loop reference of the planner's stages 5-6 (the test oracle).

Written from the paper (IV-D, IV-E, VI-A, VI-B, VI-D, VII) and
docs/paper-readings.md (Stages 5 and 6), not from the kernels: lists and `math` only,
one point and one footprint cell at a time, no shortcut and no row-maximum table. Readings shared with
the core are the documented ones: points k = 1..N of a rollout are swept
(point 0 is the current state), i_max is 0-based among the swept points.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

FEASIBLE = 0
COLLISION = 1


@dataclass
class Rollout:
    x: list[float]  # k = 0..N, point 0 = the initial state
    y: list[float]
    psi: list[float]
    delta: list[float]
    sum_e: float  # IV-E: sum over k = 0..N_ref of |p_k - r_k|
    n_compared: int  # N_ref + 1: the points that had a reference point


def rollout(x0: float, y0: float, psi0: float, delta0: float, rate: float, v: list[float], n_steps: int,
            dt: float, wheelbase: float, delta_max: float, ref_x: list[float], ref_y: list[float]) -> Rollout:
    """IV-D in the paper's order: delta, omega (new delta), psi, x and y (new psi); v from the profile."""
    xs, ys, psis, deltas = [x0], [y0], [psi0], [delta0]
    x, y, psi, delta = x0, y0, psi0, delta0
    sum_e = math.hypot(x - ref_x[0], y - ref_y[0])  # e_0
    n_compared = 1
    for k in range(n_steps):
        delta = min(max(delta + rate * dt, -delta_max), delta_max)
        omega = v[k] / wheelbase * math.tan(delta)
        psi = psi + omega * dt
        x = x + v[k] * math.cos(psi) * dt
        y = y + v[k] * math.sin(psi) * dt
        xs.append(x)
        ys.append(y)
        psis.append(psi)
        deltas.append(delta)
        if not math.isnan(ref_x[k + 1]):  # past the reference's horizon there is no r_k to compare with
            sum_e += math.hypot(x - ref_x[k + 1], y - ref_y[k + 1])  # e_{k+1}, inline
            n_compared += 1
    return Rollout(xs, ys, psis, deltas, sum_e, n_compared)


def footprint_grid(rear_m: float, front_m: float, width_m: float, spacing_m: float) -> tuple[list, list]:
    """Sample points of the body rectangle in the rear-axle frame, edges included, gaps <= spacing (VI-B).

    The sweep reads the rectangle they span (`point_cost`), so these and the four corners give the same costs."""

    def edge(lo: float, hi: float) -> list[float]:
        gaps = max(1, math.ceil((hi - lo) / spacing_m - 1e-9))
        return [lo + (hi - lo) * i / gaps for i in range(gaps + 1)]

    xs, ys = [], []
    for lx in edge(-rear_m, front_m):
        for ly in edge(-width_m / 2.0, width_m / 2.0):
            xs.append(lx)
            ys.append(ly)
    return xs, ys


def cell(tile, row: int, col: int) -> float:
    """One tile cell; off the tile and NaN count as 1.0 (unknown is not free)."""
    if row < 0 or col < 0 or row >= len(tile) or col >= len(tile[0]):
        return 1.0
    value = float(tile[row][col])
    return 1.0 if math.isnan(value) else value


def body_pixels(tile, cx_tile: float, cy_tile: float, res: float, c_x: float, c_y: float, psi: float,
                fp_x: list[float], fp_y: list[float]) -> list[tuple[float, float]]:
    """The corners (u, v) of the body rectangle the footprint points span, at (c_x, c_y, psi), in pixel
    coordinates (VI-A before the floor: col = floor(u), row = floor(v)), in order round it."""
    rows, cols = len(tile), len(tile[0])
    half_w = cols * res / 2.0
    half_h = rows * res / 2.0
    c, s = math.cos(psi), math.sin(psi)
    x_lo, x_hi, y_lo, y_hi = min(fp_x), max(fp_x), min(fp_y), max(fp_y)
    corners = []
    for lx, ly in ((x_lo, y_lo), (x_hi, y_lo), (x_hi, y_hi), (x_lo, y_hi)):
        x_w = c_x + c * lx - s * ly
        y_w = c_y + s * lx + c * ly
        corners.append(((x_w - cx_tile + half_w) / res, (half_h - (y_w - cy_tile)) / res))
    return corners


def body_cells(corners: list[tuple[float, float]]) -> list[tuple[int, int]]:
    """Every (row, col) the quadrilateral covers (docs/paper-readings.md, Stage 6), along whichever of rows and
    columns it spans fewer of (by columns when its v extent is the larger), line by line: row r reads from the
    cell of the body's leftmost to that of its rightmost point with r <= v <= r + 1 (a column the same with u and
    v exchanged). Those points are its corners in that band and its edges' crossings of the band's two lines; an
    edge counts from its lower-v end up to but not at its upper-v end, so a line through a corner finds the
    corner itself."""
    us, vs = [u for u, _ in corners], [v for _, v in corners]
    if max(vs) - min(vs) > max(us) - min(us):
        return [(row, col) for col, row in _line_cells([(v, u) for u, v in corners])]
    return _line_cells(corners)


def _line_cells(corners: list[tuple[float, float]]) -> list[tuple[int, int]]:
    """The cells of `body_cells` read row by row: (line, cell) for lines along v."""
    edges = list(zip(corners, corners[1:] + corners[:1]))
    vs = [v for _, v in corners]
    cells = []
    for row in range(math.floor(min(vs)), math.floor(max(vs)) + 1):
        us = [u for u, v in corners if row <= v <= row + 1]
        for t in (row, row + 1):
            for a, b in edges:
                (pu, pv), (qu, qv) = (a, b) if a[1] < b[1] else (b, a)
                if pv <= t < qv:
                    us.append(pu + (t - pv) * ((qu - pu) / (qv - pv)))
        cells.extend((row, col) for col in range(math.floor(min(us)), math.floor(max(us)) + 1))
    return cells


def point_cost(tile, cx_tile: float, cy_tile: float, res: float, c_x: float, c_y: float, psi: float,
               fp_x: list[float], fp_y: list[float]) -> float:
    """c_k: the maximum over every cell of the body rectangle the footprint points span, rotated to ENU at
    (c_x, c_y, psi) (VI-B)."""
    best = 0.0
    for row, col in body_cells(body_pixels(tile, cx_tile, cy_tile, res, c_x, c_y, psi, fp_x, fp_y)):
        best = max(best, cell(tile, row, col))
    return best


@dataclass
class Sweep:
    costs: list[float]  # c_k for the swept points k = 1..N (index 0 is point 1)
    c_max: float
    i_max: int  # 0-based among the swept points; the first maximum
    status: int
    c_obs: float  # VI-D obstacle cost; 1.0 when infeasible (discarded anyway)


def sweep(xs: list[float], ys: list[float], psis: list[float], tile, cx_tile: float, cy_tile: float, res: float,
          fp_x: list[float], fp_y: list[float], peak_threshold: float) -> Sweep:
    """Every point 1..N, every cell the body covers; hard cut at 1.0, then the position-aware penalty."""
    costs = [point_cost(tile, cx_tile, cy_tile, res, xs[k], ys[k], psis[k], fp_x, fp_y) for k in range(1, len(xs))]
    n = len(costs)
    c_max = max(costs)
    i_max = costs.index(c_max)
    if c_max >= 1.0:
        return Sweep(costs, c_max, i_max, COLLISION, 1.0)
    if c_max >= peak_threshold:
        c_obs = c_max * (1.0 - i_max / n) if i_max > n / 2.0 else c_max
    else:
        total = 0.0
        for c in costs:
            total += c
        c_obs = total / n
    return Sweep(costs, c_max, i_max, FEASIBLE, c_obs)


OFF_CORRIDOR = 2


def route_distance(x: float, y: float, ref_x: list[float], ref_y: list[float], n_horizon: int) -> float:
    """Distance from (x, y) to the polyline of the reference points 0..N_ref, its last segment a ray."""
    segs = [(ref_x[k], ref_y[k], ref_x[k + 1], ref_y[k + 1]) for k in range(n_horizon)
            if (ref_x[k + 1] - ref_x[k]) ** 2 + (ref_y[k + 1] - ref_y[k]) ** 2 > 0.0]
    if not segs:
        return math.hypot(x - ref_x[0], y - ref_y[0])
    best = math.inf
    for j, (ax, ay, bx, by) in enumerate(segs):
        dx, dy = bx - ax, by - ay
        t = ((x - ax) * dx + (y - ay) * dy) / (dx * dx + dy * dy)
        t = max(0.0, t if j == len(segs) - 1 else min(t, 1.0))
        best = min(best, math.hypot(x - (ax + t * dx), y - (ay + t * dy)))
    return best


def excursion(xs: list[float], ys: list[float], ref_x: list[float], ref_y: list[float], n_horizon: int,
              stride: int) -> float:
    """A rollout's largest distance from the route over points 0..N_ref, every stride-th and the last."""
    ks = sorted(set(range(0, n_horizon + 1, stride)) | {n_horizon})
    return max(route_distance(xs[k], ys[k], ref_x, ref_y, n_horizon) for k in ks)


def corridor_bound(start_distance: float, clear_excursions: list[float], corridor_m: float, slack_m: float) -> float:
    """max(corridor, where the vehicle is + slack); when no collision-free rollout fits, the least straying."""
    bound = max(corridor_m, start_distance + slack_m)
    if clear_excursions and not any(e <= bound for e in clear_excursions):
        bound = min(clear_excursions) + slack_m
    return bound


def wrap(a: float) -> float:
    return math.atan2(math.sin(a), math.cos(a))


def total_costs(rollouts: list[Rollout], sweeps: list[Sweep], goal_x: float, goal_y: float, goal_psi: float,
                lookahead_m: float, d_eff: float, d_threshold: float, w_g: float, w_h: float, w_p: float,
                w_obs: float) -> tuple[list[float], int]:
    """VII: the four terms with sigmoid-adapted goal and heading weights; (totals, chosen or -1)."""
    sigma = 1.0 / (1.0 + math.exp(min(2.0 * (d_eff / d_threshold - 1.0), 700.0)))
    wg, wh = w_g * (1.0 + 2.0 * sigma), w_h * (1.0 + 2.0 * sigma)
    totals = []
    for r, sw in zip(rollouts, sweeps):
        if sw.status != FEASIBLE:
            totals.append(math.inf)
            continue
        d2 = (r.x[-1] - goal_x) ** 2 + (r.y[-1] - goal_y) ** 2
        c_goal = 1.0 - math.exp(-d2 / (2.0 * lookahead_m**2))
        c_head = 1.0 - math.exp(-wrap(r.psi[-1] - goal_psi) ** 2 / (2.0 * math.pi**2))
        e_mean = r.sum_e / r.n_compared  # mean over the compared points (the prose of VII-A)
        c_path = 1.0 - math.exp(-0.5 * (20.0 * e_mean / lookahead_m) ** 2)
        c_obs = min(max(sw.c_obs, 0.0), 1.0)
        totals.append(wg * c_goal + wh * c_head + w_p * c_path + w_obs * c_obs)
    finite = [i for i, t in enumerate(totals) if t != math.inf]
    chosen = min(finite, key=lambda i: (totals[i], i)) if finite else -1
    return totals, chosen
