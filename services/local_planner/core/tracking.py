"""Stage 1: monotonic nearest-point tracker and lateral deviation (paper II-A).

The pointer only moves forward, and only inside the active direction
segment: past a cusp the next segment's waypoints lie on top of the current
ones, and the switch is made by the direction logic, not by proximity.
"""

from __future__ import annotations

import math

import numpy as np

from services.local_planner.core.path import PreparedPath


def initial_pointer(pp: PreparedPath, x: float, y: float, travel_heading: float) -> int:
    """First cycle on a path: the nearest waypoint whose travel direction is within
    90 deg of the vehicle's (so a U-turn's return leg is not picked); any nearest if none."""
    p = pp.path
    d2 = (p.x - x) ** 2 + (p.y - y) ** 2
    seg_heading = p.psi + np.where(p.direction < 0, math.pi, 0.0)
    aligned = np.cos(seg_heading - travel_heading) > 0.0
    if np.any(aligned):
        d2 = np.where(aligned, d2, np.inf)
    return int(np.argmin(d2))


def advance_pointer(pp: PreparedPath, pointer: int, x: float, y: float) -> int:
    """Scan forward from `pointer` to the nearest waypoint; stop at the first increase."""
    px, py = pp.path.x, pp.path.y
    end = int(pp.seg_end[pointer])
    best = pointer
    best_d = math.hypot(px[pointer] - x, py[pointer] - y)
    for i in range(pointer + 1, end + 1):
        d = math.hypot(px[i] - x, py[i] - y)
        if d < best_d:
            best, best_d = i, d
        elif d > best_d:
            break  # the distance has begun to increase after the first minimum
        # equal (a duplicated waypoint): not an increase, scan on
    return best


def lateral_deviation(pp: PreparedPath, pointer: int, x: float, y: float) -> float:
    """Signed cross-track error from the path at the pointer, left of the path positive [m]."""
    p = pp.path
    i = pointer if pointer < pp.seg_end[pointer] else max(pointer - 1, int(pp.seg_start[pointer]))
    j = min(i + 1, pp.last)
    tx, ty = p.x[j] - p.x[i], p.y[j] - p.y[i]
    norm = math.hypot(tx, ty)
    if norm == 0.0:  # degenerate (duplicated waypoint): use the body heading's travel direction
        heading = p.psi[i] + (math.pi if p.direction[i] < 0 else 0.0)
        tx, ty, norm = math.cos(heading), math.sin(heading), 1.0
    return (tx * (y - p.y[i]) - ty * (x - p.x[i])) / norm
