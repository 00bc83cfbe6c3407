"""Static world geometry: a scenario `World` rasterized once, plus its distance field.

The raster shares the SDF tile's layout (paper VI-A): row 0 is the northern
edge, rows grow southwards, columns grow eastwards. A cell is occupied when
its centre lies inside a circle or polygon, outside `world.bounds`, or on an
occupied cell of the grid file (read by
common.scenario.load_grid, one reading for every service). A shape that covers no cell centre (a wall
thinner than a cell) is kept by marking the cells its outline passes through,
so thin obstacles never vanish. The raster has a one-cell occupied border
around the bounds, and anything beyond the raster is occupied too.

`distance_m` is the exact Euclidean distance from each cell centre to the
nearest occupied cell centre (0 on occupied cells), by the two-pass
lower-envelope transform of Felzenszwalb and Huttenlocher ("Distance
Transforms of Sampled Functions", 2012), computed once.

`window()` samples a field at the cell centres of a vehicle-centred tile
(nearest cell): at equal resolutions that is an integer-shifted crop.
"""

from __future__ import annotations

import math
import numba
import numpy as np

from common.scenario import OccupancyGrid, Polygon, Scenario, World, load_grid


class StaticMap:
    """An occupancy raster of the static world and its distance field (metres)."""

    def __init__(self, occupied: np.ndarray, resolution_m: float, west_x: float, north_y: float) -> None:
        self.occupied = np.ascontiguousarray(occupied, dtype=bool)
        self.resolution_m = float(resolution_m)
        self.west_x = float(west_x)  # ENU x of the western edge of column 0
        self.north_y = float(north_y)  # ENU y of the northern edge of row 0
        self.distance_m = distance_transform(self.occupied, self.resolution_m)

    @property
    def shape(self) -> tuple[int, int]:
        return self.occupied.shape

    def cell_of(self, x, y) -> tuple[np.ndarray, np.ndarray]:
        """(row, col) of the cells containing ENU points (may fall outside the raster)."""
        r = self.resolution_m
        col = np.floor((np.asarray(x, dtype=float) - self.west_x) / r).astype(np.int64)
        row = np.floor((self.north_y - np.asarray(y, dtype=float)) / r).astype(np.int64)
        return row, col

    def occupied_at(self, x, y) -> np.ndarray:
        """Occupancy at ENU points; points off the raster are occupied."""
        row, col = self.cell_of(x, y)
        rows, cols = self.shape
        inside = (row >= 0) & (row < rows) & (col >= 0) & (col < cols)
        out = np.ones(row.shape, dtype=bool)
        out[inside] = self.occupied[row[inside], col[inside]]
        return out

    def window(self, field: np.ndarray, cx: float, cy: float, rows: int, cols: int,
               resolution_m: float, fill: float) -> np.ndarray:
        """`field` (same shape as the raster) sampled at the centres of a tile centred on (cx, cy).

        Tile cell (row, col) has its centre at x = cx - B + (col + 1/2) r,
        y = cy + S - (row + 1/2) r, with B = cols r / 2, S = rows r / 2 (paper
        VI-A). Cells off the raster get `fill`. Rows and columns are separable,
        so this is one gather of `rows x cols` values.
        """
        r = resolution_m
        xs = cx - cols * r / 2 + (np.arange(cols) + 0.5) * r
        ys = cy + rows * r / 2 - (np.arange(rows) + 0.5) * r
        map_rows, map_cols = self.shape
        ri = np.floor((self.north_y - ys) / self.resolution_m).astype(np.int64)
        ci = np.floor((xs - self.west_x) / self.resolution_m).astype(np.int64)
        row_ok = (ri >= 0) & (ri < map_rows)
        col_ok = (ci >= 0) & (ci < map_cols)
        out = field[np.ix_(np.clip(ri, 0, map_rows - 1), np.clip(ci, 0, map_cols - 1))]  # a copy
        out[~row_ok, :] = fill
        out[:, ~col_ok] = fill
        return out


def rasterize_scenario(scenario: Scenario, resolution_m: float) -> StaticMap:
    """The static raster of a loaded scenario (its grid file read by common.scenario.load_grid)."""
    return rasterize(scenario.world, resolution_m, load_grid(scenario))


def rasterize(world: World, resolution_m: float, grid_occupied: np.ndarray | None = None) -> StaticMap:
    """Build the static occupancy raster of `world` at `resolution_m` (once per process).

    `grid_occupied`: the occupancy of `world.grid` as bools, row 0 = south edge
    (common.scenario.load_grid); ignored when the world has no grid.
    """
    r = float(resolution_m)
    if not r > 0.0:
        raise ValueError(f"resolution_m={resolution_m} must be > 0")
    xmin, ymin, xmax, ymax = world.bounds
    west_x = xmin - r  # one occupied border cell around the bounds
    north_y = ymax + r
    cols = int(math.ceil((xmax - xmin) / r)) + 2
    rows = int(math.ceil((ymax - ymin) / r)) + 2
    xs = west_x + (np.arange(cols) + 0.5) * r
    ys = north_y - (np.arange(rows) + 0.5) * r
    occupied = ~((ys[:, None] >= ymin) & (ys[:, None] <= ymax) & (xs[None, :] >= xmin) & (xs[None, :] <= xmax))
    for circle in world.circles:
        _mark_circle(occupied, xs, ys, circle.x, circle.y, circle.radius_m, west_x, north_y, r)
    for polygon in world.polygons:
        _mark_polygon(occupied, xs, ys, polygon, west_x, north_y, r)
    if world.grid is not None and grid_occupied is not None:
        occupied |= _grid_occupancy(world.grid, np.asarray(grid_occupied, dtype=bool), xs, ys)
    return StaticMap(occupied, r, west_x, north_y)


def _index_range(lo: float, hi: float, origin: float, r: float, n: int, flip: bool) -> tuple[int, int]:
    """Index range [a, b) of cells whose centre may lie in [lo, hi] along one axis."""
    if flip:  # rows count southwards from `origin` (the northern edge)
        lo, hi = origin - hi, origin - lo
    else:
        lo, hi = lo - origin, hi - origin
    a = max(int(math.floor(lo / r)) - 1, 0)
    b = min(int(math.ceil(hi / r)) + 1, n)
    return a, max(a, b)


def _mark_circle(occ, xs, ys, x, y, radius, west_x, north_y, r) -> None:
    r0, r1 = _index_range(y - radius, y + radius, north_y, r, occ.shape[0], flip=True)
    c0, c1 = _index_range(x - radius, x + radius, west_x, r, occ.shape[1], flip=False)
    inside = (xs[None, c0:c1] - x) ** 2 + (ys[r0:r1, None] - y) ** 2 <= radius * radius
    if inside.any():
        occ[r0:r1, c0:c1] |= inside
    else:  # smaller than a cell: keep the cell holding the centre
        _mark_points(occ, np.array([x]), np.array([y]), west_x, north_y, r)


def _mark_polygon(occ, xs, ys, polygon: Polygon, west_x, north_y, r) -> None:
    pts = np.asarray(polygon.points, dtype=float)
    r0, r1 = _index_range(pts[:, 1].min(), pts[:, 1].max(), north_y, r, occ.shape[0], flip=True)
    c0, c1 = _index_range(pts[:, 0].min(), pts[:, 0].max(), west_x, r, occ.shape[1], flip=False)
    inside = points_in_polygon(xs[None, c0:c1], ys[r0:r1, None], pts)
    if inside.any():
        occ[r0:r1, c0:c1] |= inside
        return
    # Thinner than a cell: mark the cells the outline passes through.
    closed = np.vstack([pts, pts[:1]])
    for (ax, ay), (bx, by) in zip(closed[:-1], closed[1:]):
        n = max(int(math.ceil(math.hypot(bx - ax, by - ay) / (r / 4))), 1)
        t = np.linspace(0.0, 1.0, n + 1)
        _mark_points(occ, ax + t * (bx - ax), ay + t * (by - ay), west_x, north_y, r)


def _mark_points(occ, x, y, west_x, north_y, r) -> None:
    col = np.floor((x - west_x) / r).astype(np.int64)
    row = np.floor((north_y - y) / r).astype(np.int64)
    ok = (row >= 0) & (row < occ.shape[0]) & (col >= 0) & (col < occ.shape[1])
    occ[row[ok], col[ok]] = True


def points_in_polygon(x: np.ndarray, y: np.ndarray, pts: np.ndarray) -> np.ndarray:
    """Even-odd rule (either winding); `x`, `y` broadcast. Points on an edge may land either side."""
    x, y = np.broadcast_arrays(x, y)
    inside = np.zeros(x.shape, dtype=bool)
    n = len(pts)
    for i in range(n):
        ax, ay = pts[i]
        bx, by = pts[(i + 1) % n]
        if ay == by:
            continue  # a horizontal edge never crosses a horizontal ray
        crosses = (ay > y) != (by > y)
        x_cross = ax + (y - ay) * (bx - ax) / (by - ay)
        inside ^= crosses & (x < x_cross)
    return inside


def _grid_occupancy(grid: OccupancyGrid, occupied: np.ndarray, xs: np.ndarray, ys: np.ndarray) -> np.ndarray:
    """Raster cells whose centre falls on an occupied grid cell (`occupied`: row 0 = south edge)."""
    g_rows, g_cols = occupied.shape
    gc = np.floor((xs - grid.origin[0]) / grid.resolution_m).astype(np.int64)
    gr = np.floor((ys - grid.origin[1]) / grid.resolution_m).astype(np.int64)
    row_ok = (gr >= 0) & (gr < g_rows)
    col_ok = (gc >= 0) & (gc < g_cols)
    occ = occupied[np.ix_(np.clip(gr, 0, g_rows - 1), np.clip(gc, 0, g_cols - 1))].copy()
    # Off the grid file is the world's business (bounds, shapes), not occupied.
    occ[~row_ok, :] = False
    occ[:, ~col_ok] = False
    return occ


# --- exact Euclidean distance transform ------------------------------------------


def distance_transform(occupied: np.ndarray, resolution_m: float) -> np.ndarray:
    """Distance (m) from every cell centre to the nearest occupied cell centre (float32).

    Squared distances are transformed along columns, then along rows; both
    passes are exact, so the result is the exact Euclidean distance. With no
    occupied cell at all every distance is +inf.
    """
    big = float(occupied.size) ** 2 + 1.0  # larger than any squared in-raster distance
    f = np.where(occupied, 0.0, big)
    cols_done = _squared_edt_rows(np.ascontiguousarray(f.T)).T
    both = _squared_edt_rows(np.ascontiguousarray(cols_done))
    dist = np.sqrt(both) * resolution_m
    dist[both >= big] = np.inf
    return dist.astype(np.float32)


@numba.njit(cache=True, nogil=True)
def _squared_edt_rows(f):  # pragma: no cover - compiled
    """1-D lower envelope of parabolas (Felzenszwalb-Huttenlocher) on every row of `f`."""
    rows, n = f.shape
    out = np.empty_like(f)
    v = np.empty(n, dtype=np.int64)  # parabola apexes in the envelope
    z = np.empty(n + 1, dtype=np.float64)  # boundaries between them
    for i in range(rows):
        row = f[i]
        k = 0
        v[0] = 0
        z[0] = -np.inf
        z[1] = np.inf
        for q in range(1, n):
            s = ((row[q] + q * q) - (row[v[k]] + v[k] * v[k])) / (2.0 * q - 2.0 * v[k])
            while s <= z[k]:
                k -= 1
                s = ((row[q] + q * q) - (row[v[k]] + v[k] * v[k])) / (2.0 * q - 2.0 * v[k])
            k += 1
            v[k] = q
            z[k] = s
            z[k + 1] = np.inf
        k = 0
        for q in range(n):
            while z[k + 1] < q:
                k += 1
            d = q - v[k]
            out[i, q] = d * d + row[v[k]]
    return out
