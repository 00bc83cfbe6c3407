"""How close a vehicle's footprint comes to the static world, on the planner's raster.

Clearance of a point = the raster's distance from the centre of the cell it
lies in to the nearest occupied cell centre, less half a cell diagonal (the
point may sit anywhere in its cell): conservative by at most one cell
diagonal, exact in the limit of fine rasters. Off the raster is occupied.
The footprint is sampled as a grid of points over the rectangle (spacing at
most one cell), so an obstacle smaller than the vehicle is never missed inside it.
"""

from __future__ import annotations

import math

import numpy as np

from common.vehicle import VehicleProfile
from common.world import StaticMap


def clearance(static: StaticMap, x, y) -> np.ndarray:
    """Clearance (m) at ENU points; -inf off the raster."""
    row, col = static.cell_of(x, y)
    rows, cols = static.shape
    inside = (row >= 0) & (row < rows) & (col >= 0) & (col < cols)
    out = np.full(row.shape, -np.inf)
    out[inside] = static.distance_m[row[inside], col[inside]] - static.resolution_m * math.sqrt(0.5)
    return out


def footprint_samples(vehicle: VehicleProfile, spacing_m: float) -> np.ndarray:
    """(n, 2) points in the rear-axle frame covering the footprint rectangle, edges included."""
    xs = np.linspace(-vehicle.rear_overhang_m, vehicle.front_m,
                     max(int(math.ceil(vehicle.length_m / spacing_m)), 1) + 1)
    ys = np.linspace(-vehicle.width_m / 2, vehicle.width_m / 2, max(int(math.ceil(vehicle.width_m / spacing_m)), 1) + 1)
    gx, gy = np.meshgrid(xs, ys)
    return np.column_stack([gx.ravel(), gy.ravel()])


def outline_samples(vehicle: VehicleProfile, spacing_m: float) -> np.ndarray:
    """The points of footprint_samples on the rectangle's outline (the same points, fewer)."""
    pts = footprint_samples(vehicle, spacing_m)
    edge = (np.isclose(pts[:, 0], pts[:, 0].min()) | np.isclose(pts[:, 0], pts[:, 0].max())
            | np.isclose(pts[:, 1], pts[:, 1].min()) | np.isclose(pts[:, 1], pts[:, 1].max()))
    return pts[edge]


def footprint_clearance(static: StaticMap, vehicle: VehicleProfile, x, y, psi) -> np.ndarray:
    """Smallest clearance of the footprint at each pose (arrays of poses)."""
    x, y, psi = (np.atleast_1d(np.asarray(a, dtype=float)) for a in (x, y, psi))
    pts = footprint_samples(vehicle, static.resolution_m)
    c, s = np.cos(psi)[:, None], np.sin(psi)[:, None]
    wx = x[:, None] + c * pts[None, :, 0] - s * pts[None, :, 1]
    wy = y[:, None] + s * pts[None, :, 0] + c * pts[None, :, 1]
    return clearance(static, wx, wy).min(axis=1)
