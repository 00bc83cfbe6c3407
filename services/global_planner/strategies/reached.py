"""Leading waypoints the start has already reached, one rule for every strategy that walks the waypoints.

A mission's route usually lists the start first (scenarios/README.md), and a replan starts wherever the
vehicle stopped: a leading waypoint (never the last) within `waypoint_reached_m` of the start, or already
passed along the next leg, is reached and dropped. Planning back to it opens the path with a reversal.
"""

from __future__ import annotations

import math

Point = tuple[float, float]


def reached(start: Point, first: Point, second: Point, radius_m: float) -> bool:
    """Whether the start has already reached `first` (a waypoint that is not the last): it lies within
    `radius_m` of it, or it is past it along the leg to `second` and within `radius_m` of that leg's line.
    Planning back to it would open the path with a reversal: a vehicle 6 cm past its first waypoint got a
    stub behind it, and the reversal's fillet took the whole next leg, leaving a 0.9 m radius at a real
    corner the truck could not drive (docs/design.md, "Global planner", a plan starts where the vehicle is)."""
    dx, dy = start[0] - first[0], start[1] - first[1]
    if math.hypot(dx, dy) < radius_m:
        return True
    lx, ly = second[0] - first[0], second[1] - first[1]
    length = math.hypot(lx, ly)
    if length == 0.0:
        return False
    along = (dx * lx + dy * ly) / length
    across = abs(dx * ly - dy * lx) / length
    return 0.0 < along < length and across < radius_m


def first_unreached(start: Point, points: list[Point], radius_m: float) -> int:
    """The index of the first of `points` (the waypoints after the start) not yet reached; the last one is
    never dropped, so the index is at most len(points) - 1."""
    i = 0
    while len(points) - i >= 2 and reached(start, points[i], points[i + 1], radius_m):
        i += 1
    return i
