"""The vehicle body the stage 6 sweep reads, in the rear-axle frame (paper VI-B).

A rectangle from the rear bumper (-rear_overhang_m) to the front bumper,
lateral span [-W/2, +W/2]; the sweep reads every tile cell it covers
(docs/paper-readings.md, Stage 6). Also the enclosing disk the sweep's exact
shortcut uses, and how many levels of the tile's row-max table the sweep needs
at a resolution.
"""

from __future__ import annotations

from dataclasses import dataclass

import numpy as np

from common.vehicle import VehicleProfile
from services.local_planner.core.kernels import row_levels


@dataclass(frozen=True)
class Footprint:
    x: np.ndarray  # (4,) the body's corners in order round it, rear-axle frame [m]
    y: np.ndarray
    cx: float  # centre of the enclosing disk [m]
    cy: float
    radius: float  # [m]
    reach: float  # the farthest any part of the body lies from the rear axle: |centre| + radius [m]
    levels: int  # levels of the tile's row-max table (kernels.TileIndex) at the footprint's resolution


def rectangle_footprint(rear_m: float, front_m: float, width_m: float, resolution_m: float) -> Footprint:
    x = np.array([-rear_m, front_m, front_m, -rear_m], float)
    y = np.array([-width_m / 2.0, -width_m / 2.0, width_m / 2.0, width_m / 2.0], float)
    cx = (front_m - rear_m) / 2.0
    cy = 0.0
    radius = float(np.max(np.hypot(x - cx, y - cy)))
    # A tile row crosses the body over at most its diagonal, so it reads at most diagonal / r + 2 cells.
    max_cells = int(2.0 * radius / resolution_m) + 2
    return Footprint(x=x, y=y, cx=cx, cy=cy, radius=radius, reach=abs(cx) + radius, levels=row_levels(max_cells))


def vehicle_footprint(profile: VehicleProfile, resolution_m: float, padding_m: float = 0.0) -> Footprint:
    """The body grown by `padding_m` on every side (the context's footprint padding: a body edge between a
    wall's cell centres reads a cell below 1.0, and the localization has its error too)."""
    return rectangle_footprint(profile.rear_overhang_m + padding_m, profile.front_m + padding_m,
                               profile.width_m + 2.0 * padding_m, resolution_m)
