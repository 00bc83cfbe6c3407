"""Compiled kernels of stages 5-6: Ackermann rollouts and the footprint SDF sweep.

The numba boundary (docs/style.md, 3): contiguous arrays and scalars in,
preallocated outputs, a status code per candidate; no Structs, no logging.
Every kernel is cached on disk (`cache=True`) and releases the GIL
(`nogil=True`) so an emergency-brake callback in the same process is never
held behind the optimizer. They run on the calling thread: on two shared cores
a parallel region waits for a worker thread to be scheduled, which cost more
than the second core saved (benchmarks/README.md, "Threads").

The rollouts (docs/paper-readings.md, Stage 5) integrate IV-D in the paper's order, but without three libm
calls per step: tan(delta) follows the steering's rotation by the fixed step deltadot dt (one division), and
cos/sin(psi) rotate by the step's heading change through a short Taylor series (exact cos/sin whenever that
change is too large for it). The headings' cosines and sines are kept for the sweep, which would otherwise
compute them again per point.

The sweep (docs/paper-readings.md, Stage 6) reads every cell the body
rectangle covers at a trajectory point, a line at a time: per tile row the
body's leftmost and rightmost point in that row give a column interval, and its
maximum is two reads of a per-row range-maximum table, so a pose costs
O(rows it spans), not O(cells it covers). A pose spanning more rows than
columns (steep) is read by columns instead: the same code and rule on the
transposed tile, index and corners, through a per-column table.

The tables are built per cycle only over the window of the tile the poses to be swept can reach
(`index_region`: their bounding box grown by the body's reach), not the whole tile, the column table only
when the steep poses pay for it; a cell outside the window, or a column without its table, is read from the
tile itself, so any window gives the same bits (the window and the tables only save time).

Exact shortcut: the index also holds a summed-area table of the window's
non-free cells (value != 0, NaN included). The body lies within `fp_r` of the
footprint centre, so every cell it reads is in the pixel window of that disk
(plus one cell of margin for rounding), and in that of the body's own bounding box (plus one cell), the
tighter one near an obstacle: when either window is inside the indexed window and holds no non-free cell,
c_k = 0.0 without the line sweep; any other case runs it, so results equal the full sweep bit for bit. A point
whose pose and frame repeat the point before (a rollout come to rest) takes that point's c_k.

A tile is a stack of frames (a time-indexed tile, core/frames.py; a one-frame tile is a stack of one), each
frame with its own table and integral over the same window (`TileIndex`), and `sweep_candidates` reads
swept point k + 1 in its step's frame.
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numba as nb
import numpy as np

STATUS_FEASIBLE = 0
STATUS_COLLISION = 1  # some footprint cell >= 1.0 (or off the tile, or NaN)
STATUS_OFF_CORRIDOR = 2  # set after the sweep: the rollout leaves the route corridor (core/blockage.py)
STATUS_SKIPPED = 3  # not swept: a member of its group was collision-free, or a whole group before it was not

# Taylor coefficients of sin(h) and cos(h): for |h| <= ROTATION_MAX_RAD the first omitted terms are at most
# 3e-18 relative (h^11 / 11!, h^12 / 12!), so a step's rotation is correct to the last bit or two.
_S3, _S5, _S7, _S9 = -1.0 / 6.0, 1.0 / 120.0, -1.0 / 5040.0, 1.0 / 362880.0
_C2, _C4, _C6, _C8, _C10 = -0.5, 1.0 / 24.0, -1.0 / 720.0, 1.0 / 40320.0, -1.0 / 3628800.0
ROTATION_MAX_RAD = 0.1  # larger heading changes per step take libm's cos and sin of the heading itself
# One line read of the sweep costs about as much as building this many cells of one level of a table (measured
# on the parking garage's reversing cycles: 6-7 ns a line, 0.2-0.4 ns a cell and level): `index_region` builds
# the column table when the steep poses save more than that.
COLUMN_TABLE_LINE_COST = 20.0
COLUMN_TABLE_SAMPLE = 4  # `index_region` estimates the steep poses' saving from every fourth point of a track


class TileIndex(NamedTuple):
    """A tile as the sweep reads it (`index_region` builds it for a cycle's poses).

    Frame f of a stack: its cells `tiles[f]`, and over the window `box` = (r0, c0, n_rows, n_cols) of tile
    cells its row-max table, its column-max table (when built: box[4] == 1) and its free-cell integral, indexed
    relative to the window's corner. Cells outside the window, and the columns of a window whose column table
    was not built, are read from `tiles` itself."""

    tiles: np.ndarray  # (frames, rows, cols) float32
    # (frames, levels * rows, cols) float32: level k, window row q at k * rows + q, holds
    # max(tile[r0 + q, c0 + c : c0 + c + 2**k]) for c < n_cols - 2**k + 1 (level 0 the tile itself), in the window
    # rows with a non-free cell (the sweep reads no other row: the integral says it is all 0.0).
    row_max: np.ndarray
    # (frames, levels * cols, rows) float32: the same for the window's columns, level k, window column q at
    # k * cols + q, holding max(tile[r0 + r : r0 + r + 2**k, c0 + q]); read by the sweep of steep poses.
    col_max: np.ndarray
    sat: np.ndarray  # (frames, rows + 1, cols + 1) int32: [f, q, c] = non-free cells in the window's [:q, :c]
    box: np.ndarray  # (5,) int64: r0, c0, n_rows, n_cols, 1 when col_max is built over the window (else 0)


def row_levels(max_cells: int) -> int:
    """Levels of the row-max table that answer an interval of up to `max_cells` cells with two reads."""
    return max(1, int(max_cells).bit_length())


def as_stack(tile: np.ndarray) -> np.ndarray:
    """A C-contiguous (rows, cols) tile as a stack of one frame (a view: a read-only tile stays read-only)."""
    return tile.reshape((1,) + tile.shape)


def empty_index(stack: np.ndarray, levels: int) -> TileIndex:
    """Unbuilt buffers of an index of a (frames, rows, cols) stack (`index_region` fills them)."""
    frames, rows, cols = stack.shape
    return TileIndex(stack, np.empty((frames, levels * rows, cols), np.float32),
                     np.empty((frames, levels * cols, rows), np.float32),
                     np.empty((frames, rows + 1, cols + 1), np.int32), np.zeros(5, np.int64))


def tile_index(tile: np.ndarray, levels: int) -> TileIndex:
    """The whole of a C-contiguous float32 tile (rows, cols) or stack (frames, rows, cols) indexed, every frame,
    both tables: what the sweep reads for any pose (tests and tools; a cycle indexes its poses' window,
    `index_region`)."""
    stack = as_stack(tile) if tile.ndim == 2 else tile
    index = empty_index(stack, levels)
    index.box[:] = (0, 0, stack.shape[1], stack.shape[2], 1)
    index_box(stack, 0, stack.shape[0], index.sat, index.row_max, index.col_max, index.box)
    return index


@nb.njit(cache=True, nogil=True)
def _index_frame(src, f, sat, row_max, r0, c0, nr, nc):  # pragma: no cover - compiled
    """Frame f's free-cell integral and row-max table over the window (see TileIndex). Levels k >= 1 read NaN
    as 1.0. Never read, so left as they were: level-k entries past n_cols - 2**k, and the window rows with no
    non-free cell. One pass, a row at a time."""
    rows = src.shape[1]
    levels = row_max.shape[1] // rows
    for c in range(nc + 1):
        sat[f, 0, c] = 0
    for q in range(nr):
        row = src[f, r0 + q, c0 : c0 + nc]
        up = sat[f, q]
        out = sat[f, q + 1]
        out[0] = 0
        acc = 0
        for c in range(nc):
            if not (row[c] == 0.0):
                acc += 1
            out[c + 1] = up[c + 1] + acc
        if acc == 0:
            continue
        dst = row_max[f, q]
        for c in range(nc):
            dst[c] = row[c]
        for k in range(1, levels):
            h = 1 << (k - 1)
            n = nc - (1 << k) + 1
            if n <= 0:
                break
            # Slices of distinct rows: the compiler sees they do not overlap and vectorizes.
            a = row_max[f, (k - 1) * rows + q, :n]
            b = row_max[f, (k - 1) * rows + q, h : h + n]
            d = row_max[f, k * rows + q, :n]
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
def _index_columns(src, f, sat, col_max, r0, c0, nr, nc):  # pragma: no cover - compiled
    """Frame f's column-max table over the window (see TileIndex), from its free-cell integral (built first):
    the window columns with a non-free cell, level 0 the column itself, levels k >= 1 reading NaN as 1.0. The
    levels are `_index_frame`'s loop written out again: one function for both, called per line, made the builds
    10-20% slower (measured: paper window 6.9 -> 8.4 us, parking garage 19.6 -> 21.8 us)."""
    cols = src.shape[2]
    levels = col_max.shape[1] // cols
    for q in range(nc):
        if sat[f, nr, q + 1] == sat[f, nr, q]:
            continue  # no non-free cell in this window column: the sweep reads 0.0 for it
        dst = col_max[f, q]
        for r in range(nr):
            dst[r] = src[f, r0 + r, c0 + q]
        for k in range(1, levels):
            h = 1 << (k - 1)
            n = nr - (1 << k) + 1
            if n <= 0:
                break
            a = col_max[f, (k - 1) * cols + q, :n]
            b = col_max[f, (k - 1) * cols + q, h : h + n]
            d = col_max[f, k * cols + q, :n]
            if k == 1:
                for r in range(n):
                    x = a[r]
                    y = b[r]
                    x = np.float32(1.0) if x != x else x
                    y = np.float32(1.0) if y != y else y
                    d[r] = x if x > y else y
            else:
                for r in range(n):
                    x = a[r]
                    y = b[r]
                    d[r] = x if x > y else y


@nb.njit(cache=True, nogil=True)
def index_box(stack, lo, hi, sat, row_max, col_max, box):  # pragma: no cover - compiled
    """Index frames lo..hi-1 of the stack over the window `box` (r0, c0, n_rows, n_cols; inside the tile), the
    column table too when box[4] is 1."""
    for f in range(lo, hi):
        _index_frame(stack, f, sat, row_max, box[0], box[1], box[2], box[3])
        if box[4] == 1:
            _index_columns(stack, f, sat, col_max, box[0], box[1], box[2], box[3])


@nb.njit(cache=True, nogil=True)
def index_region(  # pragma: no cover - compiled
    stack, lo, hi,                  # (frames, rows, cols) float32; the frames lo..hi-1 to index
    xs, ys,                         # (m, p) every pose to be swept (rear axle) [m]
    cs, ss,                         # (m, p) cos and sin of their headings
    fp_x, fp_y,                     # footprint points, rear-axle frame [m]: the body is the rectangle they span
    reach,                          # how far from its rear axle a pose's body reaches [m]
    tile_cx, tile_cy, res,
    sat, row_max, col_max, box,     # a TileIndex's buffers; box (5,) int64 is set to the window
):
    """Index frames lo..hi-1 over the window of tile cells within `reach` (plus two cells for rounding) of the
    poses' bounding box, cut to the tile: every cell the sweep can read at these poses, and the free-window
    shortcut's pixel windows. The column table too when the steep poses save more line reads than building it
    costs (`COLUMN_TABLE_LINE_COST`: speed only, the sweep reads the same cells either way). Returns the number
    of window cells (0: no pose near the tile)."""
    rows = stack.shape[1]
    cols = stack.shape[2]
    levels = row_max.shape[1] // rows
    x_lo = np.inf
    x_hi = -np.inf
    y_lo = np.inf
    y_hi = -np.inf
    for i in range(xs.shape[0]):
        for k in range(xs.shape[1]):
            x = xs[i, k]
            y = ys[i, k]
            x_lo = min(x_lo, x)
            x_hi = max(x_hi, x)
            y_lo = min(y_lo, y)
            y_hi = max(y_hi, y)
    # Lines a pose sweeps by columns instead of rows saves: its rows minus its columns, (|s| - |c|)(L - W) / res;
    # estimated from every COLUMN_TABLE_SAMPLE-th point of each track, scaled to them all (speed only: summing
    # every point added 1.7 us to the paper case's index build, every fourth 1.0 us).
    aspect = ((fp_x.max() - fp_x.min()) - (fp_y.max() - fp_y.min())) / res
    saved = 0.0
    sampled = 0
    for i in range(xs.shape[0]):
        for k in range(0, xs.shape[1], COLUMN_TABLE_SAMPLE):
            saved += max((abs(ss[i, k]) - abs(cs[i, k])) * aspect, 0.0)
            sampled += 1
    if sampled > 0:
        saved *= xs.shape[0] * xs.shape[1] / sampled
    half_w = cols * res / 2.0
    half_h = rows * res / 2.0
    r0 = rows
    r1 = -1
    c0 = cols
    c1 = -1
    if x_lo <= x_hi and y_lo <= y_hi:  # a NaN pose (never given) or none: an empty window, all read from tiles
        u_lo = math.floor((x_lo - reach - tile_cx + half_w) / res) - 2.0
        u_hi = math.floor((x_hi + reach - tile_cx + half_w) / res) + 2.0
        v_lo = math.floor((half_h - (y_hi + reach - tile_cy)) / res) - 2.0
        v_hi = math.floor((half_h - (y_lo - reach - tile_cy)) / res) + 2.0
        c0 = int(max(u_lo, 0.0)) if u_lo < cols else cols
        c1 = int(min(u_hi, cols - 1.0)) if u_hi >= 0.0 else -1
        r0 = int(max(v_lo, 0.0)) if v_lo < rows else rows
        r1 = int(min(v_hi, rows - 1.0)) if v_hi >= 0.0 else -1
    if r1 < r0 or c1 < c0:
        box[:] = 0
        return 0
    box[0] = r0
    box[1] = c0
    box[2] = r1 - r0 + 1
    box[3] = c1 - c0 + 1
    box[4] = 1 if saved * COLUMN_TABLE_LINE_COST >= box[2] * box[3] * levels else 0
    index_box(stack, lo, hi, sat, row_max, col_max, box)
    return box[2] * box[3]


@nb.njit(cache=True, nogil=True)
def _scan_max(stack, f, r, c0, c1):  # pragma: no cover - compiled
    """max(frame f of the tile[r, c0..c1]) with NaN as 1.0, cell by cell (outside the indexed window)."""
    m = 0.0
    for c in range(c0, c1 + 1):
        v = stack[f, r, c]
        if v != v:
            v = 1.0
        if v > m:
            m = v
    return m


@nb.njit(cache=True, nogil=True)
def _interval_max(row_max, f, rows, level_of, q, c0, c1):  # pragma: no cover - compiled
    """max(frame f of window row q, window columns c0..c1) with NaN as 1.0, for 0 <= c0 <= c1 < n_cols: two reads
    at the level that fits (level_of[n]: the highest level whose blocks are at most n cells), more only when the
    table has fewer levels than the interval needs (a bare tile is one level)."""
    k = level_of[c1 - c0 + 1]
    w = 1 << k
    base = k * rows + q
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
def _body_cost(stack, row_max, sat, f, box, inside, level_of, u0, v0, u1, v1, u2, v2, u3,
               v3):  # pragma: no cover - compiled
    """c_k: the maximum over every cell of frame f the convex quadrilateral (pixel coordinates, corners in order)
    covers; cells off the tile read 1.0. Row r reads columns floor(lo)..floor(hi), lo/hi the quadrilateral's
    extreme u over r <= v <= r + 1 (its corners there and its edges' crossings of the two row lines): from the
    index inside its window, from the tile outside it (`inside`: every row interval is in the window and the
    tile, known before). The sweep of a steep pose calls it on the transposed tile, index and corners
    (`sweep_candidates`): its rows are then the tile's columns, and the rule the same along them."""
    rows = stack.shape[1]
    cols = stack.shape[2]
    br0 = box[0]
    bc0 = box[1]
    br1 = br0 + box[2]  # one past the window
    bc1 = bc0 + box[3]
    nc = box[3]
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
        c0 = int(math.floor(lo))
        c1 = int(math.floor(hi))
        if inside:
            q = r - br0
            if c0 <= c1 and sat[f, q + 1, nc] != sat[f, q, nc]:
                v = _interval_max(row_max, f, rows, level_of, q, c0 - bc0, c1 - bc0)
                if v > c_k:
                    c_k = v
            continue
        if r < 0 or r >= rows:
            c_k = max(c_k, 1.0)  # off the tile: unknown is not free
            continue
        if c0 < 0 or c1 >= cols:
            c_k = max(c_k, 1.0)
            c0 = max(c0, 0)
            c1 = min(c1, cols - 1)
        if c0 > c1:
            continue
        if br0 <= r and r < br1 and bc0 <= c0 and c1 < bc1:
            q = r - br0
            if sat[f, q + 1, nc] != sat[f, q, nc]:  # a window row with no non-free cell reads 0.0
                v = _interval_max(row_max, f, rows, level_of, q, c0 - bc0, c1 - bc0)
                if v > c_k:
                    c_k = v
        else:
            v = _scan_max(stack, f, r, c0, c1)
            if v > c_k:
                c_k = v
    return c_k


@nb.njit(cache=True, nogil=True)
def _window_busy(sat, f, r0, r1, c0, c1, br0, bc0, br1, bc1):  # pragma: no cover - compiled
    """The non-free cells of frame f in rows r0..r1, columns c0..c1 (inclusive) from the free-cell integral of
    the indexed window (rows br0..br1, columns bc0..bc1); -1 when the cells are not all in the window."""
    if c0 < bc0 or r0 < br0 or c1 > bc1 or r1 > br1:
        return -1
    q0, q1, a0, a1 = r0 - br0, r1 - br0 + 1, c0 - bc0, c1 - bc0 + 1
    return sat[f, q1, a1] - sat[f, q0, a1] - sat[f, q1, a0] + sat[f, q0, a0]


@nb.njit(cache=True, nogil=True)
def rollout_candidates(  # pragma: no cover - compiled
    x0, y0, psi0, delta0,          # initial rear-axle state [m, m, rad, rad]
    rates,                          # (Nc,) steering rates after shaping [rad/s]
    v,                              # (n_steps+1,) signed speed profile [m/s]
    n_steps, dt, wheelbase, delta_max,
    ref_x, ref_y,                   # (n_steps+1,) reference trajectory [m]
    n_compared,                     # points 0..n_compared-1 are compared with it (N_ref + 1)
    out_x, out_y, out_psi, out_delta,   # (Nc, n_steps+1)
    out_cos, out_sin,               # (Nc, n_steps+1) cos and sin of out_psi, for the sweep
    out_sum_e,                      # (Nc,) inline deviation sum (IV-E) [m]
):
    """Stage 5: Ackermann integration in the paper's order (IV-D) with Sigma_e (IV-E).

    delta_{k+1} = clamp(delta_k + rate dt) as written; tan(delta_{k+1}) by rotating (cos, sin)(delta) by the
    fixed rate dt while delta moves (tan(delta_max) once it holds at the limit); cos/sin(psi_{k+1}) by rotating
    the previous ones by omega dt (exact libm values past ROTATION_MAX_RAD). psi itself is summed as written.
    Each step is within a few ulps of the libm-per-step integration, and the same inputs give the same bits."""
    tan_max = math.tan(delta_max)
    cd0 = math.cos(delta0)
    sd0 = math.sin(delta0)
    c0 = math.cos(psi0)
    s0 = math.sin(psi0)
    dx = x0 - ref_x[0]
    dy = y0 - ref_y[0]
    e0 = math.sqrt(dx * dx + dy * dy) if n_compared > 0 else 0.0
    gdt = dt / wheelbase
    for i in range(rates.shape[0]):
        step = rates[i] * dt
        cb = math.cos(step)
        sb = math.sin(step)
        x = x0
        y = y0
        psi = psi0
        d = delta0
        cd = cd0
        sd = sd0
        c = c0
        s = s0
        sum_e = e0
        out_x[i, 0] = x0
        out_y[i, 0] = y0
        out_psi[i, 0] = psi0
        out_delta[i, 0] = delta0
        out_cos[i, 0] = c0
        out_sin[i, 0] = s0
        tan_d = sd0 / cd0
        for k in range(n_steps):
            vk = v[k]
            dn = d + step
            if dn > delta_max:
                dn = delta_max
                tan_d = tan_max
            elif dn < -delta_max:
                dn = -delta_max
                tan_d = -tan_max
            elif dn != d:  # at the steering limit (or a zero rate) delta repeats: so does its tangent
                cdn = cd * cb - sd * sb
                sd = sd * cb + cd * sb
                cd = cdn
                tan_d = sd / cd
            d = dn
            h = vk * gdt * tan_d  # omega dt
            psi = psi + h
            if -ROTATION_MAX_RAD < h and h < ROTATION_MAX_RAD:
                h2 = h * h
                sh = h + h * h2 * (_S3 + h2 * (_S5 + h2 * (_S7 + h2 * _S9)))
                ch = 1.0 + h2 * (_C2 + h2 * (_C4 + h2 * (_C6 + h2 * (_C8 + h2 * _C10))))
                cn = c * ch - s * sh
                s = s * ch + c * sh
                c = cn
            else:
                c = math.cos(psi)
                s = math.sin(psi)
            x = x + vk * c * dt
            y = y + vk * s * dt
            out_x[i, k + 1] = x
            out_y[i, k + 1] = y
            out_psi[i, k + 1] = psi
            out_delta[i, k + 1] = d
            out_cos[i, k + 1] = c
            out_sin[i, k + 1] = s
            if k + 1 < n_compared:  # no reference point past its horizon: not compared
                dx = x - ref_x[k + 1]
                dy = y - ref_y[k + 1]
                sum_e += math.sqrt(dx * dx + dy * dy)
        out_sum_e[i] = sum_e


@nb.njit(cache=True, nogil=True)
def sweep_candidates(  # pragma: no cover - compiled
    traj_x, traj_y,                 # (Nc, n_steps+1) rollouts; points 1..n_steps are swept
    traj_cos, traj_sin,             # (Nc, n_steps+1) cos and sin of their headings
    n_steps,
    tiles, row_max, col_max, sat, box,  # a TileIndex
    step_frame,                     # (n_steps,) int64: the frame swept point k + 1 reads (core/frames.py)
    tile_cx, tile_cy, res,
    fp_x, fp_y,                     # footprint points, rear-axle frame [m]: the body is the rectangle they span
    fp_cx, fp_cy, fp_r,             # footprint disk: centre and radius [m]
    use_shortcut, peak_threshold,
    group,                          # > 1: the blockage search's groups of candidates (one route pose's offsets)
    out_cmax, out_imax, out_cobs, out_status,  # (Nc,)
):
    """Stage 6 sweep: c_k = max over the body's cells in its step's frame, hard cut at 1.0, C_obs (VI-B, VI-D).

    With `group` > 1 the candidates are consecutive groups of that many, and only which group first has no
    collision-free member is asked (core/blockage.py): a group's members after a collision-free one, and every
    candidate after a group with none, are not swept (STATUS_SKIPPED); the others exactly as without groups."""
    rows = tiles.shape[1]
    cols = tiles.shape[2]
    levels = row_max.shape[1] // rows
    level_of = np.zeros(max(rows, cols) + 1, np.int64)  # the table level an interval of n cells is read at
    for n in range(2, level_of.shape[0]):
        k = level_of[n - 1]
        level_of[n] = k + 1 if k + 1 < levels and (2 << k) <= n else k
    half_w = cols * res / 2.0  # B
    half_h = rows * res / 2.0  # S
    inv_res = 1.0 / res
    br0 = box[0]
    bc0 = box[1]
    br1 = br0 + box[2] - 1  # the window's last row and column
    bc1 = bc0 + box[3] - 1
    x_lo, x_hi, y_lo, y_hi = fp_x.min(), fp_x.max(), fp_y.min(), fp_y.max()
    # A steep pose is swept along the columns: the row sweep of the transposed tile (views), through the column
    # table when built; else every column read from the tile (an empty window).
    tiles_t = tiles.transpose(0, 2, 1)
    sat_t = sat.transpose(0, 2, 1)  # the transposed tile's free-cell integral is the integral transposed
    box_t = np.zeros(5, np.int64)
    if box[4] == 1:
        box_t[0] = box[1]
        box_t[1] = box[0]
        box_t[2] = box[3]
        box_t[3] = box[2]
    group_free = False  # a member of the current group was collision-free
    done = False  # a whole group collided: nothing after it is asked
    for i in range(traj_x.shape[0]):
        if group > 1:
            if i % group == 0:
                group_free = False
            if done or group_free:
                out_status[i] = STATUS_SKIPPED
                out_imax[i] = 0
                out_cmax[i] = np.nan
                out_cobs[i] = 1.0
                continue
        c_max = -1.0
        i_max = 0
        c_sum = 0.0
        status = STATUS_FEASIBLE
        c_k = -1.0
        hit = False  # the point before read a non-zero cell: its box's window is not tried (it would not be free)
        for k in range(n_steps):
            f = step_frame[k]
            x = traj_x[i, k + 1]
            y = traj_y[i, k + 1]
            cpsi = traj_cos[i, k + 1]
            spsi = traj_sin[i, k + 1]
            # The pose of the point before in the same frame (a rollout at rest repeats it to the end of the
            # profile): the same cells, the same c_k.
            same = (k > 0 and x == traj_x[i, k] and y == traj_y[i, k] and cpsi == traj_cos[i, k]
                    and spsi == traj_sin[i, k] and f == step_frame[k - 1])
            if not same:
                c_k = -1.0
            inside = False  # every cell the body reads is in the indexed window (so on the tile)
            if use_shortcut and not same:
                wx = x + cpsi * fp_cx - spsi * fp_cy
                wy = y + spsi * fp_cx + cpsi * fp_cy
                # A product for a quotient: the window's cell of margin covers the rounding.
                c0 = int(math.floor((wx - fp_r - tile_cx + half_w) * inv_res)) - 1
                c1 = int(math.floor((wx + fp_r - tile_cx + half_w) * inv_res)) + 1
                r0 = int(math.floor((half_h - (wy + fp_r - tile_cy)) * inv_res)) - 1
                r1 = int(math.floor((half_h - (wy - fp_r - tile_cy)) * inv_res)) + 1
                busy = _window_busy(sat, f, r0, r1, c0, c1, br0, bc0, br1, bc1)
                if busy >= 0:
                    inside = True
                    if busy == 0:
                        c_k = 0.0
            if c_k < 0.0 and not same and use_shortcut and not hit:
                # The window of the body's own bounding box, from its corners' pixel coordinates by a product (a
                # cell of margin again): every cell the body reads lies in it, and near an obstacle it may be free
                # where the disk's is not.
                ua = (x + cpsi * x_lo - spsi * y_lo - tile_cx + half_w) * inv_res
                ub = (x + cpsi * x_hi - spsi * y_lo - tile_cx + half_w) * inv_res
                uc = (x + cpsi * x_hi - spsi * y_hi - tile_cx + half_w) * inv_res
                ud = (x + cpsi * x_lo - spsi * y_hi - tile_cx + half_w) * inv_res
                va = (half_h - (y + spsi * x_lo + cpsi * y_lo - tile_cy)) * inv_res
                vb = (half_h - (y + spsi * x_hi + cpsi * y_lo - tile_cy)) * inv_res
                vc = (half_h - (y + spsi * x_hi + cpsi * y_hi - tile_cy)) * inv_res
                vd = (half_h - (y + spsi * x_lo + cpsi * y_hi - tile_cy)) * inv_res
                c0 = int(math.floor(min(min(ua, ub), min(uc, ud)))) - 1
                c1 = int(math.floor(max(max(ua, ub), max(uc, ud)))) + 1
                r0 = int(math.floor(min(min(va, vb), min(vc, vd)))) - 1
                r1 = int(math.floor(max(max(va, vb), max(vc, vd)))) + 1
                busy = _window_busy(sat, f, r0, r1, c0, c1, br0, bc0, br1, bc1)
                if busy >= 0:
                    inside = True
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
                # Swept along whichever of rows and columns it spans fewer of (a steep pose by columns), the row
                # rule along those lines (docs/paper-readings.md, Stage 6): fewer lines, the same cells but where
                # a corner lies exactly on a cell line.
                if max(max(v0, v1), max(v2, v3)) - min(min(v0, v1), min(v2, v3)) > (
                        max(max(u0, u1), max(u2, u3)) - min(min(u0, u1), min(u2, u3))):
                    c_k = _body_cost(tiles_t, col_max, sat_t, f, box_t, inside and box[4] == 1, level_of, v0, u0, v1,
                                     u1, v2, u2, v3, u3)
                else:
                    c_k = _body_cost(tiles, row_max, sat, f, box, inside, level_of, u0, v0, u1, v1, u2, v2, u3, v3)
                hit = c_k > 0.0
            if c_k > c_max:
                c_max = c_k
                i_max = k  # 0-based index among the swept points 1..n_steps
            if c_k >= 1.0:
                status = STATUS_COLLISION
                break  # discarded whatever the rest costs
            c_sum += c_k
        out_status[i] = status
        out_imax[i] = i_max
        if group > 1:
            group_free = status == STATUS_FEASIBLE
            done = not group_free and (i % group == group - 1 or i == traj_x.shape[0] - 1)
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
    """Compile (or load from the disk cache) every kernel before the first cycle, for a tile built in process
    and one decoded from the wire (a read-only view: a type of its own), of one frame or several."""
    n, nc = 2, 2
    rates = np.zeros(nc)
    v = np.ones(n + 1)
    ref = np.zeros(n + 1)
    tx, ty, tpsi, tdelta, tc, ts = (np.zeros((nc, n + 1)) for _ in range(6))
    rollout_candidates(0.0, 0.0, 0.0, 0.0, rates, v, n, 0.1, 1.0, 0.5, ref, ref, n + 1, tx, ty, tpsi, tdelta, tc,
                       ts, np.empty(nc))
    fp = np.zeros(1)
    outs = (np.empty(nc), np.empty(nc, np.int64), np.empty(nc), np.empty(nc, np.int64))
    stack = np.zeros((2, 4, 4), np.float32)
    for frames in (stack, np.frombuffer(stack.tobytes(), np.float32).reshape(stack.shape)):  # in process, wire
        index = empty_index(frames, 2)
        index_region(frames, 0, 2, tx, ty, tc, ts, fp, fp, 0.1, 0.0, 0.0, 0.1, index.sat, index.row_max,
                     index.col_max, index.box)
        index_box(frames, 0, 2, index.sat, index.row_max, index.col_max, index.box)
        sweep_candidates(tx, ty, tc, ts, n, *index, np.zeros(n, np.int64), 0.0, 0.0, 0.1, fp, fp, 0.0, 0.0, 0.0,
                         True, 0.5, 1, *outs)
