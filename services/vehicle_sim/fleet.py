"""The vehicles of a fleet in one simulated world: each one's true footprint in the others' truth and perception.

After every plant has advanced to the same time, `node.see_each_other` tells each
simulator where the others truly are (`OtherVehicle`): the exact footprint
rectangle for contact (a touch counts as a collision for both: the gap between
two convex polygons is symmetric) and, for perception, the rectangle covered
by a few disks. `footprint_disks` cuts the rectangle into n = ceil(length /
width) equal slices along the heading and gives each slice its circumscribed
circle, so the disks cover the whole footprint (each reaches at most
hypot(length / 2n, width / 2) from its slice's centre, beyond the sides by
less than a third of the width). Every disk moves with the vehicle's velocity
(v along the heading; the yaw rate is left out).

On a real fleet the same obstacles come from the other vehicles' shared
`localization/state` and their profiles (docs/deploy.md, "Fleets").
"""

from __future__ import annotations

import math
from typing import NamedTuple

import numpy as np

from common.vehicle import VehicleProfile
from services.vehicle_sim import collision



class OtherVehicle(NamedTuple):
    """Another vehicle of the fleet as one simulator sees it: true, now."""

    id: str
    footprint: np.ndarray  # (4, 2) world corners, counter-clockwise
    disks: np.ndarray  # (n, 3) x, y, radius covering the footprint
    vx: float
    vy: float


def footprint_disks(profile: VehicleProfile, x: float, y: float, psi: float) -> np.ndarray:
    """Disks (n, 3) that together cover the profile's footprint rectangle at the rear-axle pose (x, y, psi)."""
    n = max(1, math.ceil(profile.length_m / profile.width_m - 1e-9))
    piece = profile.length_m / n
    radius = math.hypot(piece / 2.0, profile.width_m / 2.0)
    ahead = -profile.rear_overhang_m + piece * (np.arange(n) + 0.5)  # slice centres along the heading
    c, s = math.cos(psi), math.sin(psi)
    return np.column_stack([x + ahead * c, y + ahead * s, np.full(n, radius)])


def vehicle_gap(a_ccw: np.ndarray, b_ccw: np.ndarray) -> float:
    """Exact gap (m) between two convex footprints; 0.0 when they touch or overlap."""
    ea, eb = collision.edges_of(b_ccw)
    gap = collision.convex_to_edges_distance(a_ccw, ea, eb)
    if gap <= 0.0 or collision.inside_polygon(a_ccw[0], b_ccw):
        return 0.0
    return gap
