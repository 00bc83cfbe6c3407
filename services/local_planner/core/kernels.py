"""Compiled kernels of stages 5-6: Ackermann rollouts and the footprint SDF sweep.

The numba boundary (docs/style.md, 3): contiguous arrays and scalars in,
preallocated outputs, a status code per candidate; no Structs, no logging.
Every kernel is cached on disk (`cache=True`) and releases the GIL
(`nogil=True`) so an emergency-brake callback in the same process is never
held behind the optimizer. They run on the calling thread: on two shared cores
a parallel region waits for a worker thread to be scheduled, which cost more
than the second core saved (benchmarks/README.md, "Threads").

The sweep (docs/paper-readings.md, Stage 6) reads every cell the body
rectangle covers at a trajectory point, row by row: per tile row the body's
leftmost and rightmost point in that row give a column interval, and its
maximum is two reads of a per-row range-maximum table built once per tile
(`index_tile`), so a pose costs O(rows it spans), not O(cells it covers).

Exact shortcut: the index also holds a summed-area table of the tile's
non-free cells (value != 0, NaN included). The body lies within `fp_r` of the
footprint centre, so every cell it reads is in the pixel window of that disk
(plus one cell of margin for rounding). When the window is inside the tile and
holds no non-free cell, c_k = 0.0 without the row sweep; any other case runs
it, so results equal the full sweep bit for bit.

A time-indexed tile (core/frames.py) has one such index per frame, stacked (`FramesIndex`), and
`sweep_candidates_framed` reads swept point k + 1 in its step's frame; both sweeps are `_sweep`, so one frame
gives the one-frame sweep's bits.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba as nb
import numpy as np

STATUS_FEASIBLE = 0
STATUS_COLLISION = 1  # some footprint cell >= 1.0 (or off the tile, or NaN)
STATUS_OFF_CORRIDOR = 2  # set after the sweep: the rollout leaves the route corridor (core/blockage.py)


class TileIndex(NamedTuple):
    """A tile as the sweep reads it, built once per tile (`tile_index`)."""

    # (levels * rows, cols) float32: level k holds max(tile[r, c : c + 2**k]), level 0 the tile itself, in the
    # rows with a non-free cell (the sweep reads no other row: the integral says it is all 0.0).
    row_max: np.ndarray
    sat: np.ndarray  # (rows + 1, cols + 1) int32: non-free cells (value != 0, NaN included) in tile[:r, :c]


def row_levels(max_cells: int) -> int:
    """Levels of the row-max table that answer an interval of up to `max_cells` cells with two reads."""
    return max(1, int(max_cells).bit_length())


def tile_index(tile: np.ndarray, levels: int, sat: np.ndarray | None = None) -> TileIndex:
    """Build the sweep's index of a C-contiguous float32 tile; `sat` may be a reused (rows+1, cols+1) int32 buffer."""
    rows, cols = tile.shape
    if sat is None:
        sat = np.empty((rows + 1, cols + 1), np.int32)
    row_max = np.empty((levels * rows, cols), np.float32)
    index_tile(tile, sat, row_max)
    return TileIndex(row_max, sat)


class FramesIndex(NamedTuple):
    """A time-indexed tile as the sweep reads it: one TileIndex per frame, stacked; frame f's is
    (row_max[f], sat[f]). Built a frame at a time (`index_frames`): a frame no step reads is never indexed."""

    row_max: np.ndarray  # (frames, levels * rows, cols) float32
    sat: np.ndarray  # (frames, rows + 1, cols + 1) int32

    def frame(self, f: int) -> TileIndex:
        return TileIndex(self.row_max[f], self.sat[f])


def frames_index(frames: int, rows: int, cols: int, levels: int) -> FramesIndex:
    """Unbuilt buffers of a FramesIndex (`index_frames` fills them)."""
    return FramesIndex(np.empty((frames, levels * rows, cols), np.float32), np.empty((frames, rows + 1, cols + 1),
                                                                                      np.int32))


def index_frames(stack: np.ndarray, index: FramesIndex, lo: int, hi: int) -> None:
    """Index frames lo..hi-1 of a C-contiguous (frames, rows, cols) float32 stack into `index`; each frame is a
    C-contiguous 2D tile, the type a one-frame tile has, so no kernel compiles for it."""
    for f in range(lo, hi):
        index_tile(stack[f], index.sat[f], index.row_max[f])


@nb.njit(cache=True, nogil=True)
def free_cell_integral(tile, out):  # pragma: no cover - compiled
    """out[r, c] = number of non-free cells in tile[:r, :c]; out is (rows+1, cols+1) int32."""
    rows, cols = tile.shape
    for c in range(cols + 1):
        out[0, c] = 0
    for r in range(rows):
        out[r + 1, 0] = 0
        acc = 0
        for c in range(cols):
            if not (tile[r, c] == 0.0):
                acc += 1
            out[r + 1, c + 1] = out[r, c + 1] + acc


@nb.njit(cache=True, nogil=True)
def index_tile(tile, sat, row_max):  # pragma: no cover - compiled
    """The sweep's index of `tile` (see TileIndex): the free-cell integral into `sat`, the row-max table into
    `row_max`, whose height sets the levels. Levels k >= 1 read NaN as 1.0. Never read, so left as they were:
    level-k entries past cols - 2**k, and the rows with no non-free cell. One pass, a row at a time."""
    rows, cols = tile.shape
    levels = row_max.shape[0] // rows
    for c in range(cols + 1):
        sat[0, c] = 0
    for r in range(rows):
        src = tile[r]
        sat[r + 1, 0] = 0
        acc = 0
        for c in range(cols):
            if not (src[c] == 0.0):
                acc += 1
            sat[r + 1, c + 1] = sat[r, c + 1] + acc
        if acc == 0:
            continue
        dst = row_max[r]
        for c in range(cols):
            dst[c] = src[c]
        for k in range(1, levels):
            h = 1 << (k - 1)
            n = cols - (1 << k) + 1
            # Slices of distinct rows: the compiler sees they do not overlap and vectorizes.
            a = row_max[(k - 1) * rows + r, :n]
            b = row_max[(k - 1) * rows + r, h : h + n]
            d = row_max[k * rows + r, :n]
            if k == 1:
                for c in range(n):
                    x = a[c]
                    y = b[c]
                    x = np.float32(1.0) if x != x else x
                    y = np.float32(1.0) if y != y else y
                    d[c] = x if x > y else y
            else:
                for c in range(n):
                    x = a[c]
                    y = b[c]
                    d[c] = x if x > y else y


@nb.njit(cache=True, nogil=True)
def _interval_max(row_max, f, rows, level_of, r, c0, c1):  # pragma: no cover - compiled
    """max(frame f of the tile[r, c0..c1]) with NaN as 1.0, for 0 <= c0 <= c1 < cols: two reads at the level that fits
    (level_of[n]: the highest level whose blocks are at most n cells), more only when the table has fewer levels
    than the interval needs (a bare tile is one level)."""
    k = level_of[c1 - c0 + 1]
    w = 1 << k
    base = k * rows + r
    m = 0.0
    c = c0
    while c1 - c + 1 > 2 * w:  # only with too few levels: whole blocks first
        v = row_max[f, base, c]
        if v != v:
            v = 1.0
        if v > m:
            m = v
        c += w
    a = row_max[f, base, c]  # the last two blocks, overlapping
    b = row_max[f, base, c1 - w + 1]
    if a != a:
        a = 1.0
    if b != b:
        b = 1.0
    return max(m, max(a, b))


@nb.njit(cache=True, nogil=True)
def _edge(ua, va, ub, vb):  # pragma: no cover - compiled
    """Edge a-b from its lower-v end p to its upper-v end q: (pu, pv, qv, du/dv); qv == pv for a level edge."""
    if va < vb:
        return ua, va, vb, (ub - ua) / (vb - va)
    if vb < va:
        return ub, vb, va, (ua - ub) / (va - vb)
    return ua, va, va, 0.0


@nb.njit(cache=True, nogil=True)
def _cross(pu, pv, qv, slope, t, lo, hi):  # pragma: no cover - compiled
    """Widen [lo, hi] by where an edge crosses the row line v = t. An edge counts from its lower-v end up to
    but not at its upper-v end, so a line through a corner finds the corner itself."""
    if pv <= t and t < qv:
        u = pu + (t - pv) * slope
        if u < lo:
            lo = u
        if u > hi:
            hi = u
    return lo, hi


@nb.njit(cache=True, nogil=True)
def _corner_in_row(u, v, r, lo, hi):  # pragma: no cover - compiled
    if r <= v and v <= r + 1:
        if u < lo:
            lo = u
        if u > hi:
            hi = u
    return lo, hi


@nb.njit(cache=True, nogil=True)
def _body_cost(row_max, sat, f, rows, cols, level_of, u0, v0, u1, v1, u2, v2, u3,
               v3):  # pragma: no cover - compiled
    """c_k: the maximum over every cell of frame f the convex quadrilateral (pixel coordinates, corners in order)
    covers; cells off the tile read 1.0 (row_max, sat: a FramesIndex; indexed, not sliced, per frame). Row r reads columns floor(lo)..floor(hi), lo/hi the quadrilateral's extreme
    u over r <= v <= r + 1 (its corners there and its edges' crossings of the two row lines)."""
    au, av, aq, ak = _edge(u0, v0, u1, v1)
    bu, bv, bq, bk = _edge(u1, v1, u2, v2)
    cu, cv, cq, ck = _edge(u2, v2, u3, v3)
    du, dv, dq, dk = _edge(u3, v3, u0, v0)
    r_first = int(math.floor(min(min(v0, v1), min(v2, v3))))
    r_last = int(math.floor(max(max(v0, v1), max(v2, v3))))
    c_k = 0.0
    # v = r_first <= every corner's v: an edge meets that line only at a corner, which the corner checks read.
    lo_top, hi_top = math.inf, -math.inf
    for r in range(r_first, r_last + 1):
        t = float(r + 1)
        lo_bot, hi_bot = _cross(au, av, aq, ak, t, math.inf, -math.inf)
        lo_bot, hi_bot = _cross(bu, bv, bq, bk, t, lo_bot, hi_bot)
        lo_bot, hi_bot = _cross(cu, cv, cq, ck, t, lo_bot, hi_bot)
        lo_bot, hi_bot = _cross(du, dv, dq, dk, t, lo_bot, hi_bot)
        lo = min(lo_top, lo_bot)
        hi = max(hi_top, hi_bot)
        lo_top, hi_top = lo_bot, hi_bot
        lo, hi = _corner_in_row(u0, v0, r, lo, hi)
        lo, hi = _corner_in_row(u1, v1, r, lo, hi)
        lo, hi = _corner_in_row(u2, v2, r, lo, hi)
        lo, hi = _corner_in_row(u3, v3, r, lo, hi)
        if r < 0 or r >= rows:
            c_k = max(c_k, 1.0)  # off the tile: unknown is not free
            continue
        c0 = int(math.floor(lo))
        c1 = int(math.floor(hi))
        if c0 < 0 or c1 >= cols:
            c_k = max(c_k, 1.0)
            c0 = max(c0, 0)
            c1 = min(c1, cols - 1)
        if c0 <= c1 and sat[f, r + 1, cols] != sat[f, r, cols]:  # a row with no non-free cell reads 0.0
            v = _interval_max(row_max, f, rows, level_of, r, c0, c1)
            if v > c_k:
                c_k = v
    return c_k


@nb.njit(cache=True, nogil=True)
def rollout_candidates(  # pragma: no cover - compiled
    x0, y0, psi0, delta0,          # initial rear-axle state [m, m, rad, rad]
    rates,                          # (Nc,) steering rates after shaping [rad/s]
    v,                              # (n_steps+1,) signed speed profile [m/s]
    n_steps, dt, wheelbase, delta_max,
    ref_x, ref_y,                   # (n_steps+1,) reference trajectory [m]; NaN past its horizon
    out_x, out_y, out_psi, out_delta,   # (Nc, n_steps+1)
    out_sum_e,                      # (Nc,) inline deviation sum (IV-E) [m]
):
    """Stage 5: Ackermann integration in the paper's order (IV-D) with Sigma_e (IV-E)."""
    for i in range(rates.shape[0]):
        rate = rates[i]
        x = x0
        y = y0
        psi = psi0
        d = delta0
        out_x[i, 0] = x
        out_y[i, 0] = y
        out_psi[i, 0] = psi
        out_delta[i, 0] = d
        sum_e = math.hypot(x - ref_x[0], y - ref_y[0])
        d_tan, tan_d = math.nan, 0.0
        for k in range(n_steps):
            # delta, omega from the new delta, psi, x/y with the new psi.
            d = d + rate * dt
            if d > delta_max:
                d = delta_max
            elif d < -delta_max:
                d = -delta_max
            if d != d_tan:  # at the steering limit (or a zero rate) delta repeats: so does its tangent
                d_tan, tan_d = d, math.tan(d)
            omega = v[k] / wheelbase * tan_d
            psi = psi + omega * dt
            x = x + v[k] * math.cos(psi) * dt
            y = y + v[k] * math.sin(psi) * dt
            out_x[i, k + 1] = x
            out_y[i, k + 1] = y
            out_psi[i, k + 1] = psi
            out_delta[i, k + 1] = d
            if ref_x[k + 1] == ref_x[k + 1]:  # no reference point past its horizon: not compared
                sum_e += math.hypot(x - ref_x[k + 1], y - ref_y[k + 1])
        out_sum_e[i] = sum_e


@nb.njit(cache=True, nogil=True)
def sweep_candidates(  # pragma: no cover - compiled
    traj_x, traj_y, traj_psi,       # (Nc, n_steps+1) rollouts; points 1..n_steps are swept
    n_steps,
    row_max, sat,                   # the tile's index (TileIndex); a bare tile is a one-level row_max
    tile_cx, tile_cy, res,
    fp_x, fp_y,                     # footprint points, rear-axle frame [m]: the body is the rectangle they span
    fp_cx, fp_cy, fp_r,             # footprint disk: centre and radius [m]
    use_shortcut, peak_threshold,
    out_cmax, out_imax, out_cobs, out_status,  # (Nc,)
):
    """Stage 6 sweep over one frame: c_k = max over the body's cells, hard cut at 1.0, C_obs (VI-B, VI-D)."""
    _sweep(traj_x, traj_y, traj_psi, n_steps, row_max.reshape((1, row_max.shape[0], row_max.shape[1])),
           sat.reshape((1, sat.shape[0], sat.shape[1])), np.zeros(n_steps, np.int64), tile_cx, tile_cy, res,
           fp_x, fp_y, fp_cx, fp_cy, fp_r, use_shortcut, peak_threshold, out_cmax, out_imax, out_cobs, out_status)


@nb.njit(cache=True, nogil=True)
def sweep_candidates_framed(  # pragma: no cover - compiled
    traj_x, traj_y, traj_psi, n_steps,
    row_max, sat,                   # (frames, ...) one TileIndex per frame, stacked (`FramesIndex`)
    step_frame,                     # (n_steps,) int64: the frame swept point k + 1 reads (core/frames.py)
    tile_cx, tile_cy, res, fp_x, fp_y, fp_cx, fp_cy, fp_r, use_shortcut, peak_threshold,
    out_cmax, out_imax, out_cobs, out_status,
):
    """Stage 6 sweep over a time-indexed tile: as `sweep_candidates`, point k + 1 read in frame step_frame[k]."""
    _sweep(traj_x, traj_y, traj_psi, n_steps, row_max, sat, step_frame, tile_cx, tile_cy, res, fp_x, fp_y,
           fp_cx, fp_cy, fp_r, use_shortcut, peak_threshold, out_cmax, out_imax, out_cobs, out_status)


@nb.njit(cache=True, nogil=True)
def _sweep(traj_x, traj_y, traj_psi, n_steps, row_max3, sat3, step_frame, tile_cx, tile_cy, res, fp_x, fp_y,
           fp_cx, fp_cy, fp_r, use_shortcut, peak_threshold, out_cmax, out_imax, out_cobs,
           out_status):  # pragma: no cover - compiled
    """Both sweeps: the same arithmetic whatever the frame, so one frame gives the one-frame sweep's bits."""
    rows = sat3.shape[1] - 1
    cols = row_max3.shape[2]
    levels = row_max3.shape[1] // rows
    level_of = np.zeros(cols + 1, np.int64)  # the table level an interval of n cells is read at
    for n in range(2, cols + 1):
        k = level_of[n - 1]
        level_of[n] = k + 1 if k + 1 < levels and (2 << k) <= n else k
    half_w = cols * res / 2.0  # B
    half_h = rows * res / 2.0  # S
    inv_res = 1.0 / res
    x_lo, x_hi, y_lo, y_hi = fp_x.min(), fp_x.max(), fp_y.min(), fp_y.max()
    for i in range(traj_x.shape[0]):
        c_max = -1.0
        i_max = 0
        c_sum = 0.0
        status = STATUS_FEASIBLE
        for k in range(n_steps):
            f = step_frame[k]
            x = traj_x[i, k + 1]
            y = traj_y[i, k + 1]
            cpsi = math.cos(traj_psi[i, k + 1])
            spsi = math.sin(traj_psi[i, k + 1])
            c_k = -1.0
            if use_shortcut:
                wx = x + cpsi * fp_cx - spsi * fp_cy
                wy = y + spsi * fp_cx + cpsi * fp_cy
                # A product for a quotient: the window's cell of margin covers the rounding.
                c0 = int(math.floor((wx - fp_r - tile_cx + half_w) * inv_res)) - 1
                c1 = int(math.floor((wx + fp_r - tile_cx + half_w) * inv_res)) + 1
                r0 = int(math.floor((half_h - (wy + fp_r - tile_cy)) * inv_res)) - 1
                r1 = int(math.floor((half_h - (wy - fp_r - tile_cy)) * inv_res)) + 1
                if c0 >= 0 and r0 >= 0 and c1 < cols and r1 < rows:
                    busy = sat3[f, r1 + 1, c1 + 1] - sat3[f, r0, c1 + 1] - sat3[f, r1 + 1, c0] + sat3[f, r0, c0]
                    if busy == 0:
                        c_k = 0.0
            if c_k < 0.0:
                # The body's corners in pixel coordinates (VI-A without the floor), in order round it.
                u0 = (x + cpsi * x_lo - spsi * y_lo - tile_cx + half_w) / res
                v0 = (half_h - (y + spsi * x_lo + cpsi * y_lo - tile_cy)) / res
                u1 = (x + cpsi * x_hi - spsi * y_lo - tile_cx + half_w) / res
                v1 = (half_h - (y + spsi * x_hi + cpsi * y_lo - tile_cy)) / res
                u2 = (x + cpsi * x_hi - spsi * y_hi - tile_cx + half_w) / res
                v2 = (half_h - (y + spsi * x_hi + cpsi * y_hi - tile_cy)) / res
                u3 = (x + cpsi * x_lo - spsi * y_hi - tile_cx + half_w) / res
                v3 = (half_h - (y + spsi * x_lo + cpsi * y_hi - tile_cy)) / res
                c_k = _body_cost(row_max3, sat3, f, rows, cols, level_of, u0, v0, u1, v1, u2, v2, u3, v3)
            if c_k > c_max:
                c_max = c_k
                i_max = k  # 0-based index among the swept points 1..n_steps
            if c_k >= 1.0:
                status = STATUS_COLLISION
                break  # discarded whatever the rest costs
            c_sum += c_k
        out_status[i] = status
        out_imax[i] = i_max
        if status != STATUS_FEASIBLE:
            out_cmax[i] = c_max
            out_cobs[i] = 1.0
            continue
        out_cmax[i] = c_max
        # VI-D position-aware penalty (docs/paper-readings.md, Stage 6): a peak at or above
        # the threshold counts, discounted in the second half; else the mean.
        if c_max >= peak_threshold:
            if i_max > n_steps / 2.0:
                out_cobs[i] = c_max * (1.0 - i_max / n_steps)
            else:
                out_cobs[i] = c_max
        else:
            out_cobs[i] = c_sum / n_steps


def warm_up() -> None:
    """Compile (or load from the disk cache) every kernel before the first cycle."""
    tile = np.zeros((4, 4), np.float32)
    index = tile_index(tile, 2)
    wire_tile = tile.copy()
    wire_tile.setflags(write=False)  # a tile decoded from the wire is a read-only view: a type of its own
    tile_index(wire_tile, 2)
    n, nc = 2, 2
    rates = np.zeros(nc)
    v = np.ones(n + 1)
    ref = np.zeros(n + 1)
    tx, ty, tpsi, tdelta = (np.zeros((nc, n + 1)) for _ in range(4))
    rollout_candidates(0.0, 0.0, 0.0, 0.0, rates, v, n, 0.1, 1.0, 0.5, ref, ref, tx, ty, tpsi, tdelta, np.empty(nc))
    fp = np.zeros(1)
    outs = (np.empty(nc), np.empty(nc, np.int64), np.empty(nc), np.empty(nc, np.int64))
    sweep_candidates(tx, ty, tpsi, n, index.row_max, index.sat, 0.0, 0.0, 0.1, fp, fp, 0.0, 0.0, 0.0, True, 0.5, *outs)
    stack = np.zeros((2, 4, 4), np.float32)
    framed = frames_index(2, 4, 4, 2)
    for frames in (stack, np.frombuffer(stack.tobytes(), np.float32).reshape(stack.shape)):  # in process, wire
        index_frames(frames, framed, 0, 2)
    sweep_candidates_framed(tx, ty, tpsi, n, framed.row_max, framed.sat, np.zeros(n, np.int64), 0.0, 0.0, 0.1, fp,
                            fp, 0.0, 0.0, 0.0, True, 0.5, *outs)
