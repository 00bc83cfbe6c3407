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
stage 6 sweep kernel itself, each pose a one-step track, over the sweep's
index of the window of the tile the route ahead can reach
(`kernels.index_region`); the poses, and the corridor's distances to the
route, are compiled (`route_kernels`).

A time-indexed tile is searched in frame 0, the cost at the tile's stamp: the question is what blocks the
route now (a wall, a parked van, a pedestrian standing on it), which is braked for comfortably; where a
moving obstacle will be is the stage 6 sweep's, each rollout step in its own frame. Reading later frames here
would brake for every crossing's whole predicted path as if it were a wall.
"""

from __future__ import annotations

import functools
import math

import msgspec
import numpy as np

from services.local_planner.core import kernels, route_kernels
from services.local_planner.core.footprint import Footprint
from services.local_planner.core.inputs import TileIn
from services.local_planner.core.path import PreparedPath

MAX_OFFSETS = 21  # lateral offsets tried per route pose (odd: the centre line is one)
COARSE_MAX_M = 1.0  # the longest step between route poses before refinement [m]
CORRIDOR_STRIDE = 2  # rollout steps between corridor checks (0.2 s at 10 Hz)
_ON_ROUTE = np.zeros(1)  # the offset of the centre-line check
_FRAME_0 = np.zeros(1, np.int64)  # the one swept point of a route pose reads frame 0 (never written to)


class Blockage(msgspec.Struct, frozen=True):
    """The first route point ahead with no free lateral offset within the corridor."""

    distance_m: float  # along the path from the vehicle's projection
    x: float  # the blocked path point [m]
    y: float
    radius_m: float  # the footprint's enclosing disk: the region a replan should avoid


def lateral_offsets(corridor_half_width_m: float, resolution_m: float) -> np.ndarray:
    """Offsets from -corridor to +corridor, evenly spaced no wider than a cell (at most MAX_OFFSETS)."""
    n = min(MAX_OFFSETS, 2 * int(math.ceil(corridor_half_width_m / resolution_m)) + 1)
    return np.linspace(-corridor_half_width_m, corridor_half_width_m, max(n, 1))


@functools.lru_cache(maxsize=16)
def _side_offsets(corridor_half_width_m: float, resolution_m: float) -> np.ndarray:
    """The nonzero lateral offsets, nearest the route first (fixed per parameter set; never written to)."""
    offsets = lateral_offsets(corridor_half_width_m, resolution_m)
    rest = offsets[np.argsort(np.abs(offsets), kind="stable")]
    return np.ascontiguousarray(rest[rest != 0.0])


def blockage_ahead(pp: PreparedPath, pointer: int, x: float, y: float, tile: TileIn, index: kernels.TileIndex,
                   fp: Footprint, corridor_half_width_m: float, horizon_m: float = math.inf) -> Blockage | None:
    """The blockage on the active segment ahead of the vehicle (x, y), within `horizon_m` and what the tile
    shows; None if clear.

    Poses are taken along the route every quarter of the footprint's length (a blocked stretch is at least
    about the footprint long, so none is stepped over), then the first blocked one is refined between the
    last passable pose and it to a cell. `index` holds the buffers of the sweep's index of the tile (its
    `tiles` the tile's frames; `kernels.empty_index`): its frame 0 is built here over the window the route
    poses reach, and stage 6 builds it again over its own.
    """
    p = pp.path
    start, end = int(pp.seg_start[pointer]), int(pp.seg_end[pointer])
    s_vehicle = along_track(pp, pointer, x, y)
    res = float(tile.resolution_m)
    xs = fp.x.tolist()  # a few points: Python's max and min are quicker than numpy's reductions
    length = max(xs) - min(xs)
    step = min(max(0.25 * length, res), COARSE_MAX_M)
    n_coarse = int((min(float(pp.s[end]), s_vehicle + horizon_m) - s_vehicle) / step)
    if n_coarse <= 0:
        return None
    route = (pp.s[start : end + 1], p.x[start : end + 1], p.y[start : end + 1], pp.psi_unwrapped[start : end + 1])
    # Poses are checked up to the first whose every shifted footprint is not on the tile.
    rows, cols = tile.data.shape
    reach = fp.radius + math.hypot(fp.cx, fp.cy) + corridor_half_width_m + res
    shown = (cols * res / 2.0 - reach, rows * res / 2.0 - reach)
    sweep = (tile, index, fp, _side_offsets(corridor_half_width_m, res))
    s_coarse = s_vehicle + step * np.arange(1, n_coarse + 1)
    # The index's window: the footprints of the coarse poses, and of the fine ones between them (shifted by the
    # corridor too once one is blocked on the route).
    k, bx, by = _first_blocked(s_coarse, route, shown, *sweep, index_reach=fp.reach + res + step,
                               corridor_m=corridor_half_width_m)
    if k < 0:
        return None
    # Refine between the last passable pose (or the vehicle) and the first blocked one, a cell apart; the
    # last fine pose is the coarse blocked one itself.
    lo = s_coarse[k - 1] if k > 0 else s_vehicle
    s_fine = np.linspace(lo, s_coarse[k], max(2, int(math.ceil((s_coarse[k] - lo) / res)) + 1))[1:]
    m, fx, fy = _first_blocked(s_fine[:-1], route, (math.inf, math.inf), *sweep)
    if m < 0:
        m, fx, fy = s_fine.size - 1, bx, by
    return Blockage(float(s_fine[m] - s_vehicle), fx, fy, fp.radius)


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


def _first_blocked(s_q: np.ndarray, route: tuple, shown: tuple[float, float], tile: TileIn,
                   index: kernels.TileIndex, fp: Footprint, offsets: np.ndarray, index_reach: float = 0.0,
                   corridor_m: float = 0.0) -> tuple[int, float, float]:
    """The first of the route poses at arcs s_q that is not passable (the footprint, shifted sideways by some
    offset, touches a cell >= 1.0 at every offset), and its route point; (-1, nan, nan) if none is. Poses past
    the first the tile does not show (`shown`: how far from the tile centre a pose may lie) are not checked.
    With `index_reach` > 0 frame 0 of `index` is first built over the window within that reach of the route
    poses, and within `corridor_m` more before their shifted footprints are swept; else the window built before
    serves (the refinement's poses lie between the coarse ones). A cell outside the window is read from the tile,
    so the window saves time and changes nothing else.

    The route itself first, every pose in one sweep: on a clear route that is all (the usual cycle). Then
    the offsets of the poses blocked on it, in one sweep that stops at the first pose with none free and
    skips a pose's offsets after its first free one (`kernels.sweep_candidates` with groups)."""
    cx, cy, res = float(tile.center_x), float(tile.center_y), float(tile.resolution_m)
    tx, ty, tc, ts = np.empty((4, s_q.shape[0], 2))  # one allocation: each a C-contiguous (n, 2) track array
    n = route_kernels.route_tracks(s_q, *route, _ON_ROUTE, shown[0], shown[1], cx, cy, tx, ty, tc, ts)
    if n == 0:
        return -1, math.nan, math.nan
    if index_reach > 0.0:
        kernels.index_region(index.tiles, 0, 1, tx[:n], ty[:n], tc[:n], ts[:n], fp.x, fp.y, index_reach, cx, cy, res,
                             index.sat, index.row_max, index.col_max, index.box)
    blocked = np.flatnonzero(~_free(tx[:n], ty[:n], tc[:n], ts[:n], tile, index, fp))
    if index_reach > 0.0 and blocked.shape[0] > 0 and corridor_m > 0.0:
        kernels.index_region(index.tiles, 0, 1, tx[:n], ty[:n], tc[:n], ts[:n], fp.x, fp.y, index_reach + corridor_m,
                             cx, cy, res, index.sat, index.row_max, index.col_max, index.box)
    n_off = offsets.shape[0]
    if blocked.shape[0] == 0:
        return -1, math.nan, math.nan
    free = np.zeros(blocked.shape[0], np.bool_)  # no offset to try (a corridor of no width): blocked
    if n_off > 0:
        sx, sy, sc, ss = np.empty((4, blocked.shape[0] * n_off, 2))
        route_kernels.route_tracks(s_q[blocked], *route, offsets, math.inf, math.inf, cx, cy, sx, sy, sc, ss)
        free = _free(sx, sy, sc, ss, tile, index, fp, n_off).reshape(blocked.shape[0], n_off).any(axis=1)
    if free.all():
        return -1, math.nan, math.nan
    i = int(blocked[np.argmin(free)])  # the first with no free offset (those after it were not swept)
    return i, float(tx[i, 0]), float(ty[i, 0])


def _free(tx: np.ndarray, ty: np.ndarray, tc: np.ndarray, ts: np.ndarray, tile: TileIn, index: kernels.TileIndex,
          fp: Footprint, group: int = 1) -> np.ndarray:
    """Per one-step track (`route_kernels.route_tracks`): the footprint on its pose touches no cell >= 1.0 of
    frame 0, by the stage 6 sweep itself; with `group` > 1 only as far as the first group of that many tracks
    with none free, and a group's tracks after its first free one not swept (False, as not asked)."""
    n = tx.shape[0]
    c_max, c_obs = np.empty((2, n))
    i_max, status = np.empty((2, n), np.int64)
    kernels.sweep_candidates(tx, ty, tc, ts, 1, *index, _FRAME_0, float(tile.center_x), float(tile.center_y),
                             float(tile.resolution_m), fp.x, fp.y, fp.cx, fp.cy, fp.radius, True, 1.0, int(group),
                             c_max, i_max, c_obs, status)
    return status == kernels.STATUS_FEASIBLE


def hold_corridor(tx: np.ndarray, ty: np.ndarray, ref_x: np.ndarray, ref_y: np.ndarray, n_horizon: int,
                  corridor_half_width_m: float, slack_m: float, status: np.ndarray) -> float:
    """Stage 6's route corridor over the swept rollouts (Nc, N+1): marks in `status` the collision-free ones
    that stray farther from the route than the bound `kernels.STATUS_OFF_CORRIDOR`, and returns the bound.

    A rollout's excursion is its largest distance from the route over points 0..N_ref, every
    CORRIDOR_STRIDE-th and the last: the distance to the route (the polyline of the reference points, which
    lie on it, its last segment a ray: running on past the route's end is braking's matter), not to the
    reference point of the same step, since a truck lagging the reference round a turn has not left its route.
    The bound is the corridor, or where the vehicle is now plus `slack_m` if that is farther out (it may keep
    its deviation, never grow it, so it can always steer back); when no collision-free rollout stays within
    it, the least straying one plus the slack (the vehicle is already headed out and cannot turn back in time:
    a hard stop mid-manoeuvre is worse than steering back)."""
    excursion = np.empty(tx.shape[0])
    return route_kernels.hold_corridor(tx, ty, ref_x, ref_y, int(n_horizon), CORRIDOR_STRIDE,
                                       float(corridor_half_width_m), float(slack_m), status,
                                       kernels.STATUS_FEASIBLE, kernels.STATUS_OFF_CORRIDOR, excursion)
