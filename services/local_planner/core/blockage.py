"""What blocks the route ahead (stage 3's obstacle distance) and the route corridor (stage 6's bound).

The paper brakes for the path's end and for a danger obstacle the threat
service names; a wall across the route is neither, so the vehicle kept its
speed until every candidate failed the hard cut and then stopped at once
(docs/paper-readings.md, "Blocked routes and the corridor"). Here the route
itself is checked, ahead of the vehicle along the active segment: a path
point is *passable* when the footprint, placed on the path pose shifted
sideways by some offset within the corridor, touches no cell >= 1.0. The
first point that is not passable is the blockage; its distance along the path
is braked for like the path's end, so the vehicle comes to rest the context's
stop margin short of it. Measured along the path (it turns with the route),
a shelf end beside a turn ahead never counts, which a straight ray would.

Only what the tile shows is checked (a shifted footprint off the tile ends the
search: unknown is not reported as blocked, the sweep's hard cut still treats
it as not free). The footprint cost of every (point, offset) pose is the
stage 6 sweep kernel itself, each pose a one-step track.
"""

from __future__ import annotations

import math
from dataclasses import dataclass

import numpy as np

from services.local_planner.core import kernels
from services.local_planner.core.footprint import Footprint
from services.local_planner.core.inputs import TileIn
from services.local_planner.core.path import PreparedPath

MAX_OFFSETS = 21  # lateral offsets tried per route pose (odd: the centre line is one)
OFFSETS_PER_ROUND = 4  # offsets tried at once for the poses not yet found passable
COARSE_MAX_M = 1.0  # the longest step between route poses before refinement [m]
CORRIDOR_STRIDE = 2  # rollout steps between corridor checks (0.2 s at 10 Hz)


@dataclass(frozen=True)
class Blockage:
    """The first route point ahead with no free lateral offset within the corridor."""

    distance_m: float  # along the path from the vehicle's projection
    x: float  # the blocked path point [m]
    y: float
    radius_m: float  # the footprint's enclosing disk: the region a replan should avoid


def lateral_offsets(corridor_half_width_m: float, resolution_m: float) -> np.ndarray:
    """Offsets from -corridor to +corridor, evenly spaced no wider than a cell (at most MAX_OFFSETS)."""
    n = min(MAX_OFFSETS, 2 * int(math.ceil(corridor_half_width_m / resolution_m)) + 1)
    return np.linspace(-corridor_half_width_m, corridor_half_width_m, max(n, 1))


def blockage_ahead(pp: PreparedPath, pointer: int, x: float, y: float, tile: TileIn, index: kernels.TileIndex,
                   fp: Footprint, corridor_half_width_m: float, horizon_m: float = math.inf) -> Blockage | None:
    """The blockage on the active segment ahead of the vehicle (x, y), within `horizon_m` and what the tile
    shows; None if clear.

    Poses are taken along the route every quarter of the footprint's length (a blocked stretch is at least
    about the footprint long, so none is stepped over), then the first blocked one is refined between the
    last passable pose and it to a cell. `index` is the tile as the sweep reads it (kernels.tile_index),
    shared with stage 6.
    """
    p = pp.path
    start, end = int(pp.seg_start[pointer]), int(pp.seg_end[pointer])
    s_vehicle = along_track(pp, pointer, x, y)
    s_seg = pp.s[start : end + 1]
    res = float(tile.resolution_m)
    length = float(fp.x.max() - fp.x.min())
    step = min(max(0.25 * length, res), COARSE_MAX_M)
    s_coarse = s_vehicle + step * np.arange(1, int((min(float(s_seg[-1]), s_vehicle + horizon_m) - s_vehicle) / step) + 1)
    if s_coarse.size == 0:
        return None
    psi_seg = np.unwrap(p.psi[start : end + 1])

    def poses(s_q: np.ndarray):
        return (np.interp(s_q, s_seg, p.x[start : end + 1]), np.interp(s_q, s_seg, p.y[start : end + 1]),
                np.interp(s_q, s_seg, psi_seg))

    offsets = lateral_offsets(corridor_half_width_m, res)
    # Keep the poses whose every shifted footprint lies on the tile, up to the first that does not.
    rows, cols = tile.data.shape
    half_w, half_h = cols * res / 2.0, rows * res / 2.0
    reach = fp.radius + math.hypot(fp.cx, fp.cy) + float(np.max(np.abs(offsets))) + res
    xs, ys, psis = poses(s_coarse)
    on_tile = (np.abs(xs - tile.center_x) <= half_w - reach) & (np.abs(ys - tile.center_y) <= half_h - reach)
    n = int(np.argmin(on_tile)) if not on_tile.all() else s_coarse.size
    if n == 0:
        return None
    passable = _passable(xs[:n], ys[:n], psis[:n], offsets, tile, index, fp)
    if passable.all():
        return None
    k = int(np.argmin(passable))
    # Refine between the last passable pose (or the vehicle) and the first blocked one, a cell apart.
    lo = s_coarse[k - 1] if k > 0 else s_vehicle
    s_fine = np.linspace(lo, s_coarse[k], max(2, int(math.ceil((s_coarse[k] - lo) / res)) + 1))[1:]
    fx, fy, fpsi = poses(s_fine)
    fine = _passable(fx, fy, fpsi, offsets, tile, index, fp)
    m = int(np.argmin(fine))  # the last fine pose is the coarse blocked one: always one
    return Blockage(float(s_fine[m] - s_vehicle), float(fx[m]), float(fy[m]), fp.radius)


def along_track(pp: PreparedPath, pointer: int, x: float, y: float) -> float:
    """The vehicle's arc length on the path: the pointer's, plus its offset along the path's direction there
    (not clamped: a pointer just ahead of the vehicle must not shorten every distance measured from it)."""
    p = pp.path
    a, b = (pointer, pointer + 1) if pointer < pp.last else (pointer - 1, pointer)
    tx, ty = p.x[b] - p.x[a], p.y[b] - p.y[a]
    seg = math.hypot(tx, ty)
    if seg == 0.0:
        return float(pp.s[pointer])
    return float(pp.s[pointer] + ((x - p.x[pointer]) * tx + (y - p.y[pointer]) * ty) / seg)


def _passable(xs: np.ndarray, ys: np.ndarray, psis: np.ndarray, offsets: np.ndarray, tile: TileIn,
              index: kernels.TileIndex, fp: Footprint) -> np.ndarray:
    """Per pose: whether the footprint, shifted sideways by some offset, touches no cell >= 1.0.

    The route itself first: on a clear route that one check per pose is all (the usual cycle). Then the
    offsets nearest the route, a few at a time, only for the poses still without a free one."""
    free = _free(xs, ys, psis, np.zeros(1), tile, index, fp)[:, 0]
    rest = offsets[np.argsort(np.abs(offsets), kind="stable")]
    rest = rest[rest != 0.0]
    for lo in range(0, rest.size, OFFSETS_PER_ROUND):
        todo = np.flatnonzero(~free)
        if todo.size == 0:
            break
        free[todo] = _free(xs[todo], ys[todo], psis[todo], rest[lo : lo + OFFSETS_PER_ROUND], tile, index,
                           fp).any(axis=1)
    return free


def _free(xs: np.ndarray, ys: np.ndarray, psis: np.ndarray, offsets: np.ndarray, tile: TileIn,
          index: kernels.TileIndex, fp: Footprint) -> np.ndarray:
    """(n_points, n_offsets): the shifted footprint touches no cell >= 1.0 (each pose a one-step sweep track)."""
    nx, ny = -np.sin(psis), np.cos(psis)  # left normal of the body heading
    n_pts, n_off = xs.size, offsets.size
    n = n_pts * n_off
    tx, ty, tpsi = np.empty((n, 2)), np.empty((n, 2)), np.empty((n, 2))
    tx[:, 1] = (xs[:, None] + nx[:, None] * offsets[None, :]).ravel()
    ty[:, 1] = (ys[:, None] + ny[:, None] * offsets[None, :]).ravel()
    tpsi[:, 1] = np.repeat(psis, n_off)
    tx[:, 0], ty[:, 0], tpsi[:, 0] = tx[:, 1], ty[:, 1], tpsi[:, 1]
    c_max, c_obs = np.empty(n), np.empty(n)
    i_max, status = np.empty(n, np.int64), np.empty(n, np.int64)
    kernels.sweep_candidates(tx, ty, tpsi, 1, index.row_max, index.sat, float(tile.center_x),
                             float(tile.center_y), float(tile.resolution_m), fp.x, fp.y, fp.cx, fp.cy, fp.radius,
                             True, 1.0, c_max, i_max, c_obs, status)
    return status.reshape(n_pts, n_off) == kernels.STATUS_FEASIBLE


def corridor_excursion(tx: np.ndarray, ty: np.ndarray, ref_x: np.ndarray, ref_y: np.ndarray, n_horizon: int,
                       stride: int = CORRIDOR_STRIDE) -> np.ndarray:
    """Per candidate, the largest distance of its rollout from the route over the reference's horizon
    (points 0..N_ref, every `stride`-th and the last; see `route_distance`). The distance to the route, not to
    the reference point of the same step: a truck lagging the reference round a turn has not left its route."""
    h = n_horizon + 1
    ks = np.unique(np.append(np.arange(0, h, stride), h - 1))
    return route_distance(tx[:, ks], ty[:, ks], ref_x, ref_y, n_horizon).max(axis=1)


def route_distance(px: np.ndarray, py: np.ndarray, ref_x: np.ndarray, ref_y: np.ndarray,
                   n_horizon: int) -> np.ndarray:
    """Distance of each point (any shape) to the polyline of the reference points 0..N_ref, which lie on the
    route, its last segment extended as a ray (running on past the route's end is braking's matter)."""
    h = n_horizon + 1
    px, py = px[..., None], py[..., None]
    ax, ay = ref_x[: h - 1], ref_y[: h - 1]
    dx, dy = ref_x[1:h] - ax, ref_y[1:h] - ay
    seg2 = dx * dx + dy * dy
    keep = seg2 > 0.0
    if not keep.any():  # a reference that does not move: distance to its point
        return np.hypot(px[..., 0] - ref_x[0], py[..., 0] - ref_y[0])
    ax, ay, dx, dy, seg2 = ax[keep], ay[keep], dx[keep], dy[keep], seg2[keep]
    hi = np.ones_like(seg2)
    hi[-1] = np.inf  # the last segment continues as a ray
    t = np.clip(((px - ax) * dx + (py - ay) * dy) / seg2, 0.0, hi)
    return np.hypot(px - (ax + t * dx), py - (ay + t * dy)).min(axis=-1)
