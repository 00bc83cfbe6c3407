"""The vehicle-centred SDF tile (paper VI-A): 0.0 free .. 1.0 obstacle, row 0 = north edge.

Pixel transform: col = floor((x - cx + B) / r), row = floor((S - (y - cy)) / r),
B = cols r / 2, S = rows r / 2. Cell values:

- 1.0 inside an obstacle (and off the world bounds / off the static raster);
- 1 - d / inflation_m at boundary distance d < inflation_m (linear fall-off);
- 0.0 at d >= inflation_m.

Static obstacles: the cost field is computed once over the whole raster and
cropped per cycle; their boundary distance is the centre-to-centre distance
to the nearest occupied cell minus half a cell (the occupied cell's near edge).
Dynamic obstacles are disks stamped exactly (d = |p - c| - radius), each only
within its bounding box, by taking the maximum with what is there.

Per cycle the crop and the disks are one compiled pass (kernels.py), the
same arithmetic as the formulas here.
"""

from __future__ import annotations

import numpy as np

from common.schemas import Obstacle
from common.world import StaticMap
from services.threat.core import kernels
from services.threat.core.params import TileSpec


def inflation_cost(distance_m, inflation_m: float):
    """Cost at boundary distance `distance_m` (<= 0 is inside: 1.0)."""
    d = np.asarray(distance_m, dtype=np.float64)
    if inflation_m <= 0.0:
        return np.where(d <= 0.0, 1.0, 0.0)
    return np.clip(1.0 - d / inflation_m, 0.0, 1.0)


def static_cost_field(static: StaticMap, inflation_m: float) -> np.ndarray:
    """Cost of every static raster cell (float32), once per process."""
    boundary = np.maximum(static.distance_m.astype(np.float64) - static.resolution_m / 2, 0.0)
    cost = inflation_cost(boundary, inflation_m)
    cost[static.occupied] = 1.0
    return cost.astype(np.float32)


def cell_of(spec: TileSpec, cx: float, cy: float, x, y) -> tuple[np.ndarray, np.ndarray]:
    """(row, col) of ENU points in the tile centred on (cx, cy) (paper VI-A)."""
    r = spec.resolution_m
    b = spec.cols * r / 2
    s = spec.rows * r / 2
    col = np.floor((np.asarray(x, dtype=float) - cx + b) / r).astype(np.int64)
    row = np.floor((s - (np.asarray(y, dtype=float) - cy)) / r).astype(np.int64)
    return row, col


def cell_centre(spec: TileSpec, cx: float, cy: float, row, col) -> tuple[np.ndarray, np.ndarray]:
    """ENU centre of tile cells (the inverse of `cell_of`)."""
    r = spec.resolution_m
    x = cx - spec.cols * r / 2 + (np.asarray(col) + 0.5) * r
    y = cy + spec.rows * r / 2 - (np.asarray(row) + 0.5) * r
    return x, y


def stamp_disk(tile: np.ndarray, spec: TileSpec, cx: float, cy: float, ox: float, oy: float, radius_m: float) -> None:
    """Max a disk obstacle (radius + inflation fall-off) into `tile` (float32, C order), in place, within its
    bounding box."""
    kernels.stamp_disk_into(tile, float(cx), float(cy), float(spec.resolution_m), float(spec.inflation_m),
                            float(ox), float(oy), float(radius_m))


def obstacle_disks(obstacles: list[Obstacle]) -> np.ndarray:
    """(n, 3) float64 x, y, radius of the perceived obstacles: what crosses into the kernel."""
    return np.array([(ob.x, ob.y, ob.radius_m) for ob in obstacles], dtype=np.float64).reshape(-1, 3)


def build_tile(static: StaticMap, static_cost: np.ndarray, spec: TileSpec, cx: float, cy: float,
               obstacles: list[Obstacle]) -> np.ndarray:
    """The float32 (rows, cols) tile centred on (cx, cy): static crop (off the raster 1.0), then the finite disks."""
    tile = np.empty((spec.rows, spec.cols), dtype=np.float32)
    kernels.build_tile_into(static_cost, static.west_x, static.north_y, static.resolution_m, float(cx), float(cy),
                            float(spec.resolution_m), float(spec.inflation_m), obstacle_disks(obstacles), tile)
    return tile
