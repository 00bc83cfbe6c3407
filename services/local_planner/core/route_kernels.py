"""Compiled per-cycle work around the stage 5-6 kernels: the lookahead goal's walk, the speed profile, the
reference on the path, the route poses of the blockage search, the route corridor and the cost terms.

The numba boundary of docs/style.md, 3: contiguous arrays and scalars in, preallocated outputs, no Structs,
no logging; `cache=True` and `nogil=True` (the e-brake callback runs in the same process), and `warm_up()`
compiles them before the first cycle. Each is a few microseconds of work, so none is parallel: starting the
thread pool would cost more than it saves. No fastmath: each computes its numpy predecessor's expressions in
the same order, so results are the same to the bit, except where libm's exp, atan, atan2 and hypot differ
from numpy's vectorised ones in the last bit, and where the corridor's nearest segment, chosen on squared
distances, is another one within a last bit.

Nothing here calls into `core/kernels.py` (numba's disk cache would not notice a change there): the
blockage search hands its route poses to the stage 6 sweep itself, as one-step tracks (`route_tracks`).
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np


@nb.njit(cache=True, nogil=True)
def _segment_at(xp, x, j):  # pragma: no cover - compiled
    """The largest j with xp[j] <= x (xp non-decreasing; 0 when x < xp[0]), walked from the guess j."""
    n = xp.shape[0]
    j = min(max(j, 0), n - 1)
    while j > 0 and xp[j] > x:
        j -= 1
    while j < n - 1 and xp[j + 1] <= x:
        j += 1
    return j


@nb.njit(cache=True, nogil=True)
def _interp(xp, fp, x, j):  # pragma: no cover - compiled
    """np.interp(x, xp, fp) operation for operation, j = _segment_at(xp, x, ...): held at both ends."""
    n = xp.shape[0]
    if x != x:
        return x
    if x < xp[0]:
        return fp[0]
    if x > xp[n - 1]:
        return fp[n - 1]
    if j == n - 1:
        return fp[j]
    x0 = xp[j]  # one read each: repeated reads after a branch cost more than the arithmetic
    x1 = xp[j + 1]
    f0 = fp[j]
    f1 = fp[j + 1]
    if x0 == x:
        return f0
    slope = (f1 - f0) / (x1 - x0)
    r = slope * (x - x0) + f0
    if r != r:  # NaN from one side (an infinite slope): numpy tries the other
        r = slope * (x - x1) + f1
        if r != r and f0 == f1:
            r = f0
    return r


@nb.njit(cache=True, nogil=True)
def speed_profile(speed0, accel, v_goal, dt, lookahead_m, max_steps, out_v):  # pragma: no cover - compiled
    """Stage 3's shared profile into out_v[0..N] (out_v holds max_steps + 1); returns N.

    v_k = v_0 + clip(v_goal - v_0, -|a| dt k, |a| dt k); N is the first step count whose arc
    sum_{k<N} |v_k| dt reaches L, at most max_steps."""
    rate = abs(accel) * dt
    gap = v_goal - speed0
    arc = 0.0  # sum_{i<k} |v_i| dt
    for k in range(max_steps + 1):
        reach = rate * k
        lo = -reach
        c = gap if gap > lo else lo  # numpy's clip, ties included
        c = c if c < reach else reach
        out_v[k] = speed0 + c
        if k > 0 and arc >= lookahead_m:
            return k
        arc += abs(out_v[k]) * dt
    return max_steps


@nb.njit(cache=True, nogil=True)
def eligible(gx, gy, x, y, travel_heading, half_angle):  # pragma: no cover - compiled
    """A goal candidate (gx, gy) lies within +-half_angle of the direction of travel from (x, y), or at it."""
    dx = gx - x
    dy = gy - y
    if dx == 0.0 and dy == 0.0:
        return True
    rel = math.atan2(dy, dx) - travel_heading
    rel = math.atan2(math.sin(rel), math.cos(rel))
    return abs(rel) <= half_angle


@nb.njit(cache=True, nogil=True)
def lookahead_walk(  # pragma: no cover - compiled
    s, px, py, limits,              # the path's arc, positions and curvature speed limits (whole path)
    pointer, end,                   # the nearest-point pointer and its segment's last waypoint
    x, y, travel_heading, lookahead_m, half_angle,
):
    """Stage 2's goal walk (core/lookahead.py): (gx, gy, i, v_target), the goal point, the waypoint it lies on
    or after, and the least speed limit from the pointer to the waypoint after it."""
    target = s[pointer] + lookahead_m
    j = pointer  # np.searchsorted(s[pointer:end + 1], target, side="left") + pointer
    while j <= end and s[j] < target:
        j += 1
    if j <= end and j > pointer:
        seg = s[j] - s[j - 1]
        frac = (target - s[j - 1]) / seg if seg > 0.0 else 1.0
        gx = px[j - 1] + frac * (px[j] - px[j - 1])
        gy = py[j - 1] + frac * (py[j] - py[j - 1])
        if eligible(gx, gy, x, y, travel_heading, half_angle):
            v_target = limits[pointer]
            for m in range(pointer + 1, j + 1):
                v_target = min(v_target, limits[m])
            return gx, gy, j - 1, v_target
        k = j
    else:
        k = min(max(j, pointer), end)
    while k < end and not eligible(px[k], py[k], x, y, travel_heading, half_angle):
        k += 1
    v_target = limits[pointer]
    for m in range(pointer + 1, k + 1):
        v_target = min(v_target, limits[m])
    return px[k], py[k], k, v_target


@nb.njit(cache=True, nogil=True)
def reference_points(  # pragma: no cover - compiled
    v_abs, dt, n_horizon, lookahead_m,   # (N+1,) speed magnitudes; N_ref steps; the arc cap L [m]
    s0,                                  # arc of the vehicle's projection onto the path [m]
    s_seg, seg_x, seg_y, seg_psi, seg_kappa,  # the active segment's waypoints: arc, pose, curvature
    wheelbase,
    out_s, out_x, out_y, out_psi, out_kappa, out_delta,  # (N+1,)
):
    """Stage 4: s_k trapezoidal on the profile up to N_ref, capped at L, held after; r_k on the segment at
    s0 + s_k (held at its end); delta_k = atan(wheelbase kappa_k)."""
    n = v_abs.shape[0] - 1
    h = min(n_horizon, n)
    s = 0.0
    j = 0
    for k in range(n + 1):
        if 1 <= k <= h:
            s += 0.5 * (v_abs[k - 1] + v_abs[k]) * dt
        s_k = min(s, lookahead_m)
        out_s[k] = s_k
        q = s0 + s_k
        j = _segment_at(s_seg, q, j)
        out_x[k] = _interp(s_seg, seg_x, q, j)
        out_y[k] = _interp(s_seg, seg_y, q, j)
        out_psi[k] = _interp(s_seg, seg_psi, q, j)
        kappa = _interp(s_seg, seg_kappa, q, j)
        out_kappa[k] = kappa
        out_delta[k] = math.atan(wheelbase * kappa)


@nb.njit(cache=True, nogil=True)
def route_tracks(  # pragma: no cover - compiled
    s_q,                            # (n,) arcs along the path, ascending [m]
    s_seg, seg_x, seg_y, seg_psi,   # the active segment's waypoints: arc [m], position, unwrapped heading
    offsets,                        # (n_off,) lateral offsets, left of the route positive [m]
    lim_x, lim_y, tile_cx, tile_cy,  # a pose is shown by the tile while |x - cx| <= lim_x, |y - cy| <= lim_y
    out_x, out_y, out_cos, out_sin,  # (n * n_off, 2): one-step sweep tracks, row i * n_off + j; the heading's cos, sin
):
    """The route poses at s_q, each shifted sideways by every offset, as one-step tracks for the stage 6 sweep
    (both points the shifted pose: the sweep reads point 1). Stops at the first pose the tile does not
    show; returns how many poses were written."""
    n_off = offsets.shape[0]
    j = 0
    for i in range(s_q.shape[0]):
        s = s_q[i]
        j = _segment_at(s_seg, s, j)
        x = _interp(s_seg, seg_x, s, j)
        y = _interp(s_seg, seg_y, s, j)
        psi = _interp(s_seg, seg_psi, s, j)
        if not (abs(x - tile_cx) <= lim_x and abs(y - tile_cy) <= lim_y):
            return i
        sin_psi = math.sin(psi)
        cos_psi = math.cos(psi)
        nx = -sin_psi  # left normal of the body heading
        ny = cos_psi
        for m in range(n_off):
            r = i * n_off + m
            out_x[r, 0] = out_x[r, 1] = x + nx * offsets[m]
            out_y[r, 0] = out_y[r, 1] = y + ny * offsets[m]
            out_cos[r, 0] = out_cos[r, 1] = cos_psi
            out_sin[r, 0] = out_sin[r, 1] = sin_psi
    return s_q.shape[0]


_WINDOW = 1  # route segments read first for a point, those just before its rollout step: the one before is the
# nearest for 84 % of the 1000-candidate paper case's points, the next for the rest (2 or 3 measured slower)


@nb.njit(cache=True, nogil=True)
def _route_segments(ref_x, ref_y, last):  # pragma: no cover - compiled
    """The polyline of ref points 0..last+1, computed once per route and read for every point by
    `hold_corridor`: (seg, boxes, frame).

    seg (5, last + 1): each segment k as its start, its (dx, dy) and its squared length. frame (5,): point 0,
    the unit direction of the chord from it to point last+1 ((1, 0) if none) and the largest |coordinate| of
    the points (the scale of the rounding margin). boxes (8, last + 1), in that frame, the extents along and
    across the chord (least, greatest) of points 0..k (rows 0-3: segments 0..k-1) and of points k..last
    (rows 4-7: segments k..last-1, the ray left out); a non-finite point makes them infinite."""
    seg = np.empty((5, max(last + 1, 0)))
    for k in range(last + 1):
        ax = ref_x[k]
        ay = ref_y[k]
        dx = ref_x[k + 1] - ax
        dy = ref_y[k + 1] - ay
        seg[0, k] = ax
        seg[1, k] = ay
        seg[2, k] = dx
        seg[3, k] = dy
        seg[4, k] = dx * dx + dy * dy
    n = max(last + 1, 0)
    boxes = np.empty((8, n))
    frame = np.zeros(5)
    if n == 0:
        return seg, boxes, frame
    ox = ref_x[0]
    oy = ref_y[0]
    ux = ref_x[last + 1] - ox
    uy = ref_y[last + 1] - oy
    chord = math.hypot(ux, uy)
    if chord > 0.0 and chord < np.inf:
        ux /= chord
        uy /= chord
    else:  # any direction bounds the points; this one only for want of a better
        ux = 1.0
        uy = 0.0
    reach = 0.0  # a NaN point is in no segment of length (its squared length is NaN): left out
    for k in range(last + 2):
        reach = abs(ref_x[k]) if abs(ref_x[k]) > reach else reach
        reach = abs(ref_y[k]) if abs(ref_y[k]) > reach else reach
    frame[0] = ox
    frame[1] = oy
    frame[2] = ux
    frame[3] = uy
    frame[4] = reach
    for k in range(n):
        qx = ref_x[k] - ox
        qy = ref_y[k] - oy
        along = qx * ux + qy * uy
        across = qy * ux - qx * uy
        if abs(qx) < np.inf and abs(qy) < np.inf and abs(along) < np.inf and abs(across) < np.inf:
            boxes[0, k] = boxes[1, k] = boxes[4, k] = boxes[5, k] = along
            boxes[2, k] = boxes[3, k] = boxes[6, k] = boxes[7, k] = across
        else:
            boxes[0, k] = boxes[2, k] = boxes[4, k] = boxes[6, k] = -np.inf
            boxes[1, k] = boxes[3, k] = boxes[5, k] = boxes[7, k] = np.inf
    for k in range(1, n):
        boxes[0, k] = min(boxes[0, k], boxes[0, k - 1])
        boxes[1, k] = max(boxes[1, k], boxes[1, k - 1])
        boxes[2, k] = min(boxes[2, k], boxes[2, k - 1])
        boxes[3, k] = max(boxes[3, k], boxes[3, k - 1])
    for k in range(n - 2, -1, -1):
        boxes[4, k] = min(boxes[4, k], boxes[4, k + 1])
        boxes[5, k] = max(boxes[5, k], boxes[5, k + 1])
        boxes[6, k] = min(boxes[6, k], boxes[6, k + 1])
        boxes[7, k] = max(boxes[7, k], boxes[7, k + 1])
    return seg, boxes, frame


@nb.njit(cache=True, nogil=True)
def _residual(px, py, ax, ay, dx, dy, seg2, ray):  # pragma: no cover - compiled
    """(px, py) less its nearest point on the segment from (ax, ay) by (dx, dy), seg2 = dx^2 + dy^2 > 0 (or a
    ray). The scan's clamps as selects, without its branches: t = 0 unless num > 0, else 1 if num >= seg2
    (not on the ray), else num / seg2 clamped to [0, 1]; the division rounds monotonically, so the quotient
    clamps to the same 0.0 or 1.0 where the scan skipped it, and no bit changes."""
    num = (px - ax) * dx + (py - ay) * dy
    q = num / (seg2 if seg2 > 0.0 else 1.0)  # a zero-length segment's result is discarded by the caller
    t = q if q > 0.0 else 0.0
    if not ray:
        t = t if t < 1.0 else 1.0
        t = 1.0 if num >= seg2 else t
    t = t if num > 0.0 else 0.0
    return px - (ax + t * dx), py - (ay + t * dy)


@nb.njit(cache=True, nogil=True)
def _nearer(px, py, ax, ay, dx, dy, seg2, j, best, chosen, ex, ey):  # pragma: no cover - compiled
    """The nearest segment so far once segment j (from (ax, ay) by (dx, dy), seg2 = its squared length) is read:
    (squared distance, index, residual), the first of equal squared distances; a segment of no length (or NaN)
    is never taken. Scalars only: a call passing the arrays would count their references each time."""
    if not seg2 > 0.0:
        return best, chosen, ex, ey
    rx, ry = _residual(px, py, ax, ay, dx, dy, seg2, False)
    d2 = rx * rx + ry * ry
    if d2 < best or (d2 == best and j < chosen):
        return d2, j, rx, ry
    return best, chosen, ex, ey


@nb.njit(cache=True, nogil=True)
def _beyond(along, across, a_lo, a_hi, c_lo, c_hi, margin, best):  # pragma: no cover - compiled
    """Whether every point of the box [a_lo, a_hi] x [c_lo, c_hi] (along, across the route's chord) is provably
    farther than sqrt(best) from the point at (along, across), so that no segment in it can have a squared
    distance <= best as the scan computes it: the gaps to the box, each less `margin`, squared and summed,
    less 1e-9 of that. Every rounding here and in a segment's squared distance is a few ulps of the
    coordinates' magnitude (`margin` is 1e-9 of it, at least 1e-9) or of the result; a NaN gap counts 0."""
    ga = 0.0
    if a_lo - along > ga:
        ga = a_lo - along
    if along - a_hi > ga:
        ga = along - a_hi
    gc = 0.0
    if c_lo - across > gc:
        gc = c_lo - across
    if across - c_hi > gc:
        gc = across - c_hi
    ga = ga - margin if ga > margin else 0.0
    gc = gc - margin if gc > margin else 0.0
    return (ga * ga + gc * gc) * (1.0 - 1e-9) > best


@nb.njit(cache=True, nogil=True)
def hold_corridor(  # pragma: no cover - compiled
    tx, ty,                 # (Nc, N+1) rollouts; point 0 is the vehicle
    ref_x, ref_y, n_horizon,  # the reference points 0..N_ref: the route
    stride,                 # rollout steps between checks (and the last, N_ref)
    corridor_m, slack_m,
    status, clear, off,     # (Nc,) status codes: the collision-free code, the code for leaving the corridor
    out_excursion,          # (Nc,) each collision-free rollout's largest distance from the route; NaN for others
):
    """Stage 6's route corridor: the bound is the corridor, or where the vehicle is now plus the slack if it is
    outside; when no collision-free rollout stays within it, the least straying one plus the slack. Marks
    the collision-free rollouts beyond the bound `off`; returns the bound.

    A point's distance to the route: to the polyline of ref points 0..last+1 (zero-length segments skipped),
    its last segment, `last`, extended as a ray; with no segment of length, to point 0. The nearest segment
    is the one with the least squared distance, the first of ties, as a scan of every segment in order finds
    it (ties settled on the index, so the order of the visits changes no bit); its distance is numpy's hypot.
    The scan reads the ray and the _WINDOW segments before the point's rollout step first, then walks down
    and up from them while the segments left on that side are not `_beyond` the best so far (one test each
    side, nearly always). Written out here, not in a function per point: a call that passes the arrays costs
    two reference-count updates per array and point, more than the segments it saves (measured)."""
    h = n_horizon + 1
    stride = max(stride, 1)
    last = -1
    for k in range(h - 1):
        dx = ref_x[k + 1] - ref_x[k]
        dy = ref_y[k + 1] - ref_y[k]
        if dx * dx + dy * dy > 0.0:
            last = k
    seg, boxes, frame = _route_segments(ref_x, ref_y, last)
    w = min(_WINDOW, max(last, 0))
    bound = corridor_m
    any_clear = False
    any_within = False
    least = np.inf
    for i in range(-1, tx.shape[0]):  # -1: the vehicle (rollout 0's point 0), for the bound
        if i >= 0 and status[i] != clear:
            out_excursion[i] = np.nan
            continue
        row = max(i, 0)
        e = -np.inf
        k = 0
        while True:
            px = tx[row, k]
            py = ty[row, k]
            if last < 0:
                d = math.hypot(px - ref_x[0], py - ref_y[0])
            else:
                ex, ey = _residual(px, py, seg[0, last], seg[1, last], seg[2, last], seg[3, last], seg[4, last], True)
                best = ex * ex + ey * ey
                chosen = last
                if not best < np.inf:  # the scan takes no segment at inf or NaN
                    best = np.inf
                    chosen = -1
                    ex = 0.0
                    ey = 0.0
                w0 = min(max(k - _WINDOW, 0), last - w)
                for j in range(w0, w0 + w):
                    best, chosen, ex, ey = _nearer(px, py, seg[0, j], seg[1, j], seg[2, j], seg[3, j], seg[4, j], j,
                                                   best, chosen, ex, ey)
                qx = px - frame[0]
                qy = py - frame[1]
                along = qx * frame[2] + qy * frame[3]
                across = qy * frame[2] - qx * frame[3]
                margin = 1e-9 * (1.0 + abs(px) + abs(py) + frame[4])
                for j in range(w0 - 1, -1, -1):  # segments 0..j: points 0..j+1
                    if _beyond(along, across, boxes[0, j + 1], boxes[1, j + 1], boxes[2, j + 1], boxes[3, j + 1],
                               margin, best):
                        break
                    best, chosen, ex, ey = _nearer(px, py, seg[0, j], seg[1, j], seg[2, j], seg[3, j], seg[4, j], j,
                                                   best, chosen, ex, ey)
                for j in range(w0 + w, last):  # segments j..last-1: points j..last
                    if _beyond(along, across, boxes[4, j], boxes[5, j], boxes[6, j], boxes[7, j], margin, best):
                        break
                    best, chosen, ex, ey = _nearer(px, py, seg[0, j], seg[1, j], seg[2, j], seg[3, j], seg[4, j], j,
                                                   best, chosen, ex, ey)
                d = math.hypot(ex, ey)
            if i < 0:
                bound = max(corridor_m, d + slack_m)
                break
            if d > e:
                e = d
            if k == h - 1:
                break
            k = min(k + stride, h - 1)
        if i < 0:
            continue
        out_excursion[i] = e
        any_clear = True
        if e <= bound:
            any_within = True
        if e < least:
            least = e
    if any_clear and not any_within:
        bound = least + slack_m
    for i in range(tx.shape[0]):
        if status[i] == clear and out_excursion[i] > bound:
            status[i] = off
    return bound


@nb.njit(cache=True, nogil=True)
def candidate_costs(  # pragma: no cover - compiled
    end_x, end_y, end_psi, sum_e, n_points, c_obs, feasible,  # (Nc,) per candidate; n_points divides Sigma_e
    goal_x, goal_y, goal_psi, lookahead_m,
    w_goal, w_heading, w_path, w_obs,  # the adapted goal and heading weights, the fixed path and obstacle ones
    out_goal, out_heading, out_path, out_obs, out_total,  # (Nc,)
):
    """Stage 6's four terms and total (VII-A, VII-B); +inf where infeasible. Returns the chosen candidate, the
    lowest total with ties to the lowest index, or -1 when none is feasible."""
    two_l2 = 2.0 * lookahead_m**2
    two_pi2 = 2.0 * math.pi**2
    chosen = -1
    best = np.inf
    for i in range(end_x.shape[0]):
        d = math.hypot(end_x[i] - goal_x, end_y[i] - goal_y)
        cg = 1.0 - math.exp(-(d**2) / two_l2)
        a = end_psi[i] - goal_psi
        e = math.atan2(math.sin(a), math.cos(a))  # wrapped to [-pi, pi]
        ch = 1.0 - math.exp(-(e**2) / two_pi2)
        z = 20.0 * (sum_e[i] / n_points) / lookahead_m
        cp = 1.0 - math.exp(-0.5 * z**2)
        co = c_obs[i]
        co = co if co > 0.0 else 0.0
        co = co if co < 1.0 else 1.0
        out_goal[i] = cg
        out_heading[i] = ch
        out_path[i] = cp
        out_obs[i] = co
        if feasible[i]:
            total = w_goal * cg + w_heading * ch + w_path * cp + w_obs * co
            if chosen < 0 or total < best:
                chosen = i
                best = total
        else:
            total = np.inf
        out_total[i] = total
    return chosen


def warm_up() -> None:
    """Compile (or load from the disk cache) every kernel here for the types the cycle passes."""
    v = np.ones(3)
    speed_profile(0.5, 0.5, 1.0, 0.1, 1.0, 2, np.empty(3))
    lookahead_walk(np.array([0.0, 1.0, 2.0]), v, v, v, 0, 2, 0.0, 0.0, 0.0, 1.5, 2.0)
    s = np.array([0.0, 1.0])
    reference_points(v, 0.1, 2, 1.0, 0.0, s, s, s, s, s, 0.5, *(np.empty(3) for _ in range(6)))
    tracks = [np.empty((2, 2)) for _ in range(4)]
    route_tracks(s, s, s, s, s, np.zeros(1), 1.0, 1.0, 0.0, 0.0, *tracks)
    tx = np.zeros((2, 3))
    hold_corridor(tx, tx, v, v, 2, 2, 1.0, 0.05, np.zeros(2, np.int64), 0, 2, np.empty(2))
    z = np.zeros(2)
    candidate_costs(z, z, z, z, 1, z, np.ones(2, np.bool_), 0.0, 0.0, 0.0, 1.0, 1.0, 1.0, 1.0, 1.0,
                    *(np.empty(2) for _ in range(5)))
