"""Compiled kernels of the threat core: the SDF tile (static crop and obstacle disks, one pass) and the
corridor test of the perceived obstacles (all of them, both positions, one pass).

The numba boundary (docs/style.md, 3): contiguous arrays and scalars in, the
tile written into a preallocated float32 output; no Structs, no logging.
`cache=True` and `nogil=True` (a perception callback in the same process is
never held behind a tile), and `warm_up()` compiles them when a `ThreatCore`
is built, so nothing compiles inside a cycle.

The arithmetic is the conventions as `tile.py` and `corridor.py` state them,
operation for operation (the same float64 expressions, libm's `hypot`,
`atan2`, `cos`, then for the tile one rounding to float32), so tiles equal
those of the numpy formulas they replaced bit for bit, and findings too but
for the last bit of an arc's atan2 (numpy's arctan2 is a SIMD routine of its
own; tests/property/test_threat_equivalence.py). Indices are clamped while
still floats (np.floor, not math.floor, which returns an integer), so a
far-away point never overflows one.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np

OFF_RASTER = 1.0  # tile cells beyond the static raster: occupied (tile.py)


@nb.njit(cache=True, nogil=True, error_model="numpy")  # numpy: no ZeroDivisionError branch in the SIMD loop
def stamp_disk_into(tile, cx, cy, res, inflation, ox, oy, radius):  # pragma: no cover - compiled
    """tile = max(tile, cost of a disk at (ox, oy)) within the disk's bounding box (reach = radius + inflation)."""
    rows, cols = tile.shape
    half_s = rows * res / 2
    half_b = cols * res / 2
    reach = radius + inflation
    # tile.cell_of of the box's north-west and south-east corners.
    r0 = max(np.floor((half_s - ((oy + reach) - cy)) / res), 0.0)
    c0 = max(np.floor(((ox - reach) - cx + half_b) / res), 0.0)
    r1 = min(np.floor((half_s - ((oy - reach) - cy)) / res) + 1.0, float(rows))
    c1 = min(np.floor(((ox + reach) - cx + half_b) / res) + 1.0, float(cols))
    if r0 >= r1 or c0 >= c1:
        return  # entirely off the tile
    west = cx - cols * res / 2  # west + (c + 0.5) res is tile.cell_centre's x
    far2 = reach * reach * (1.0 + 1e-9)  # a row entirely beyond this costs exactly 0.0 (1e-9: far above rounding)
    if inflation <= 0.0:  # a bare disk: 1.0 where d <= 0
        for r in range(int(r0), int(r1)):
            dy = (cy + rows * res / 2 - (r + 0.5) * res) - oy
            for c in range(int(c0), int(c1)):
                if math.hypot(west + (c + 0.5) * res - ox, dy) - radius <= 0.0:
                    tile[r, c] = 1.0
        return
    # Within reach, sqrt(dx^2 + dy^2) is within 1e-15 relative of hypot, so the formula's cost lies within
    # `tol` (1000 times that) of the sqrt one. Where every cost within `tol` rounds to the same float32
    # (clipping and rounding are monotone) that float32 is the formula's; a row with a cell where they do not
    # is done again with hypot. Branch-free on a row slice (no negative indices), the loop runs in SIMD lanes.
    tol = 1e-12 * (1.0 + 2.0 * reach / inflation)
    first = int(c0)
    for r in range(int(r0), int(r1)):
        dy = (cy + rows * res / 2 - (r + 0.5) * res) - oy  # tile.cell_centre
        dy2 = dy * dy
        if dy2 > far2:
            continue
        row = tile[r, first:int(c1)]
        unsure = 0
        for k in range(row.shape[0]):
            dx = west + ((first + k) + 0.5) * res - ox
            fast = 1.0 - (math.sqrt(dx * dx + dy2) - radius) / inflation
            lo = np.float32(min(max(fast - tol, 0.0), 1.0))
            hi = np.float32(min(max(fast + tol, 0.0), 1.0))
            unsure += np.int64(lo != hi)
            t = row[k]
            row[k] = lo if lo > t else t
        if unsure:  # lo <= the formula's value, so maxing that in as well leaves the formula's
            for k in range(row.shape[0]):
                d = math.hypot(west + ((first + k) + 0.5) * res - ox, dy) - radius
                v = np.float32(min(max(1.0 - d / inflation, 0.0), 1.0))
                if v > row[k]:
                    row[k] = v


@nb.njit(cache=True, nogil=True)
def build_tile_into(  # pragma: no cover - compiled
    field,                      # (map_rows, map_cols) float32 static cost field of the raster
    west_x, north_y, map_res,   # the raster's western / northern edge [m] and cell size [m]
    cx, cy, res, inflation,     # tile centre [m], cell size [m], inflation [m]
    disks,                      # (n, 3) float64: x, y, radius [m] of each perceived obstacle
    out,                        # (rows, cols) float32, written whole
):
    """The static field sampled at the tile's cell centres (nearest raster cell), then every finite disk maxed in."""
    rows, cols = out.shape
    map_rows, map_cols = field.shape
    raster_col = np.empty(cols, np.int64)  # -1: off the raster
    for c in range(cols):
        x = cx - cols * res / 2 + (c + 0.5) * res
        f = np.floor((x - west_x) / map_res)
        raster_col[c] = int(f) if 0.0 <= f < map_cols else -1
    # At the raster's own resolution the columns on the raster are one run of consecutive raster
    # columns (an integer-shifted crop): rows are then copied as slices.
    first, last = cols, -1
    for c in range(cols):
        if raster_col[c] >= 0:
            first = min(first, c)
            last = c
    run = last >= first
    for c in range(first, last + 1):
        run = run and raster_col[c] == raster_col[first] + (c - first)
    for r in range(rows):
        y = cy + rows * res / 2 - (r + 0.5) * res
        f = np.floor((north_y - y) / map_res)
        if not (0.0 <= f < map_rows):
            out[r, :] = OFF_RASTER
            continue
        src = int(f)
        if run:
            out[r, :first] = OFF_RASTER
            dst = out[r, first:last + 1]
            from_row = field[src, raster_col[first]:raster_col[last] + 1]
            for k in range(dst.shape[0]):  # a plain loop over slices copies in SIMD lanes
                dst[k] = from_row[k]
            out[r, last + 1:] = OFF_RASTER
        else:
            for c in range(cols):
                rc = raster_col[c]
                out[r, c] = field[src, rc] if rc >= 0 else OFF_RASTER
    for k in range(disks.shape[0]):
        ox, oy, radius = disks[k, 0], disks[k, 1], disks[k, 2]
        if math.isfinite(ox) and math.isfinite(oy) and math.isfinite(radius):
            stamp_disk_into(out, cx, cy, res, inflation, ox, oy, radius)


# --- the forward corridor (corridor.py) --------------------------------------------


@nb.njit(cache=True, nogil=True)
def corridor_coords(px, py, x, y, psi, kappa, direction, straight):  # pragma: no cover - compiled
    """(s, e) of the ENU point (px, py) in the corridor of a rear axle at (x, y, psi) (corridor.py)."""
    dx = px - x
    dy = py - y
    c, sn = math.cos(psi), math.sin(psi)
    lx = c * dx + sn * dy  # vehicle frame: x forward, y left
    ly = -sn * dx + c * dy
    if straight:
        return direction * lx, ly
    sigma = math.atan2(kappa * lx, 1.0 - kappa * ly) / kappa  # signed rear-axle travel
    e = 1.0 / abs(kappa) - math.hypot(lx, ly - 1.0 / kappa)
    return direction * sigma, e


@nb.njit(cache=True, nogil=True)
def to_corridor_into(px, py, x, y, psi, kappa, direction, straight, out_s, out_e):  # pragma: no cover - compiled
    for i in range(px.shape[0]):
        out_s[i], out_e[i] = corridor_coords(px[i], py[i], x, y, psi, kappa, direction, straight)


PREDICTION_STEP_S = 0.25  # spacing of the predicted positions a disk is tested at [s]


@nb.njit(cache=True, nogil=True)
def corridor_disks(  # pragma: no cover - compiled
    disks,                      # (n, 5) float64: x, y, vx, vy, radius of each obstacle [m, m/s]
    prediction_s, speed_abs,    # [s], |v| of the vehicle [m/s]
    x, y, psi, kappa, direction, straight,          # the corridor's rear axle and arc
    lead, half_width, outer_extra, length,          # its extent [m]
    out_gap, out_closing,       # (n,): gap [m] (NaN: not in the corridor) and closing speed [m/s]
):
    """Each disk at its position and where its velocity puts it every PREDICTION_STEP_S up to prediction_s; the
    nearest of those reaching into the corridor counts (a pedestrian about to step into the route is braked
    for where it will be, not only where it is).

    The gap is the free travel from the leading edge (0 when it already touches); the closing speed is |v| plus
    the disk's velocity against the travel direction where the rear axle is abreast of it (corridor.py).
    """
    for i in range(disks.shape[0]):
        ox, oy, vx, vy, radius = disks[i, 0], disks[i, 1], disks[i, 2], disks[i, 3], disks[i, 4]
        out_gap[i] = np.nan
        out_closing[i] = np.nan
        if not (math.isfinite(ox) and math.isfinite(oy) and math.isfinite(vx) and math.isfinite(vy)):
            continue
        best_gap = np.inf
        best_s = 0.0
        found = False
        n_pred = int(math.ceil(prediction_s / PREDICTION_STEP_S - 1e-9)) if prediction_s > 0.0 else 0
        for k in range(n_pred + 1):  # 0: perceived, then predicted (a tie keeps the earlier)
            t = min(k * PREDICTION_STEP_S, prediction_s)
            px = ox + vx * t
            py = oy + vy * t
            s, e = corridor_coords(px, py, x, y, psi, kappa, direction, straight)
            along = (s + radius >= lead) and (s - radius <= lead + length)
            across = (e - radius <= half_width) and (e + radius >= -(half_width + outer_extra))
            if along and across:
                gap = max(s - radius - lead, 0.0)
                if not found or gap < best_gap:
                    best_gap, best_s, found = gap, s, True
        if found:
            base = psi + (math.pi if direction < 0 else 0.0)
            heading = base + kappa * direction * best_s
            out_gap[i] = best_gap
            out_closing[i] = speed_abs + -(vx * math.cos(heading) + vy * math.sin(heading))


def warm_up() -> None:
    """Compile (or load from the disk cache) every kernel before the first cycle."""
    field = np.zeros((4, 4), np.float32)
    out = np.empty((4, 4), np.float32)
    build_tile_into(field, 0.0, 1.0, 0.25, 0.5, 0.5, 0.25, 0.5, np.zeros((1, 3)), out)
    stamp_disk_into(out, 0.5, 0.5, 0.25, 0.5, 0.5, 0.5, 0.1)
    one = np.zeros(1)
    for straight, kappa in ((True, 0.0), (False, 0.1)):
        to_corridor_into(one, one, 0.0, 0.0, 0.0, kappa, 1, straight, np.empty(1), np.empty(1))
        corridor_disks(np.zeros((1, 5)), 0.5, 1.0, 0.0, 0.0, 0.0, kappa, 1, straight, 1.0, 0.5, 0.0, 10.0,
                       np.empty(1), np.empty(1))
