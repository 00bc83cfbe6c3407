"""The hybrid A* kernels (numba, cached on disk): the heuristic's grid Dijkstra, the collision and the
proximity lookups."""

from __future__ import annotations

import heapq

import numba
import numpy as np


@numba.njit(cache=True, nogil=True)
def cost_to_go(cell_cost, goal_row, goal_col, cell_m):  # pragma: no cover - compiled
    """8-connected least cost from every cell to the goal cell, a step costing its length x the mean of its
    two cells' `cell_cost` (per metre, >= 1; inf: blocked); inf where unreachable."""
    rows, cols = cell_cost.shape
    dist = np.full((rows, cols), np.inf)
    dist[goal_row, goal_col] = 0.0
    heap = [(0.0, goal_row * cols + goal_col)]
    drs = np.array([-1, -1, -1, 0, 0, 1, 1, 1])
    dcs = np.array([-1, 0, 1, -1, 1, -1, 0, 1])
    diag = cell_m * np.sqrt(2.0)
    while len(heap) > 0:
        d, idx = heapq.heappop(heap)
        r = idx // cols
        c = idx - r * cols
        if d > dist[r, c]:
            continue
        for k in range(8):
            rr = r + drs[k]
            cc = c + dcs[k]
            if rr < 0 or rr >= rows or cc < 0 or cc >= cols or cell_cost[rr, cc] == np.inf:
                continue
            nd = d + (diag if drs[k] != 0 and dcs[k] != 0 else cell_m) * 0.5 * (cell_cost[r, c] + cell_cost[rr, cc])
            if nd < dist[rr, cc]:
                dist[rr, cc] = nd
                heapq.heappush(heap, (nd, rr * cols + cc))
    return dist


@numba.njit(cache=True, nogil=True)
def rows_free(free, west_x, north_y, res, px, py):  # pragma: no cover - compiled
    """Per row of the (k, m) point arrays: every point on a free cell (off the raster is not free)."""
    rows, cols = free.shape
    k, m = px.shape
    out = np.ones(k, dtype=np.bool_)
    for i in range(k):
        for j in range(m):
            c = np.floor((px[i, j] - west_x) / res)
            r = np.floor((north_y - py[i, j]) / res)
            if r < 0 or r >= rows or c < 0 or c >= cols or not free[int(r), int(c)]:
                out[i] = False
                break
    return out


@numba.njit(cache=True, nogil=True)
def rows_worst_at(cost, west_x, north_y, res, x, y, dx, dy):  # pragma: no cover - compiled
    """rows_worst of the points (x + dx, y + dy): one node's primitives without building the arrays."""
    rows, cols = cost.shape
    k, m = dx.shape
    out = np.zeros(k)
    for i in range(k):
        for j in range(m):
            c = np.floor((x + dx[i, j] - west_x) / res)
            r = np.floor((north_y - y - dy[i, j]) / res)
            if r < 0 or r >= rows or c < 0 or c >= cols:
                out[i] = np.inf
                break
            v = cost[int(r), int(c)]
            if v > out[i]:
                out[i] = v
                if v == np.inf:
                    break
    return out


def rows_worst(cost, west_x, north_y, res, px, py):
    """Per row of the (k, m) point arrays: the largest `cost` cell under its points (inf off the raster).
    rows_worst_at with the points as offsets from 0 (0.0 + p and n - 0.0 - p are p and n - p exactly)."""
    return rows_worst_at(cost, west_x, north_y, res, 0.0, 0.0, px, py)


def warm_up() -> None:
    """Compile (or load from the disk cache) every kernel at start, so no plan pays for it."""
    free = np.ones((3, 3), dtype=np.bool_)
    pts = np.zeros((1, 1))
    cost_to_go(np.ones((3, 3), dtype=np.float32), 1, 1, 1.0)  # hybrid_astar's coarse grid is float32
    rows_free(free, -1.5, 1.5, 1.0, pts, pts)
    cost = np.zeros((3, 3))
    rows_worst_at(cost, -1.5, 1.5, 1.0, 0.0, 0.0, pts, pts)
