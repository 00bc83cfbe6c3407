"""Where the mission's waypoints lie on the dense global path, and which remain.

A replan (RECOVERING) goes from the vehicle's current pose to the waypoints
not yet passed. "Passed" compares each waypoint's dense path index with the
local planner's monotone path pointer (PlannerStatus.pointer).
"""

from __future__ import annotations

from collections.abc import Sequence

from common.schemas import Pose2D


def waypoint_indices(path_x: Sequence[float], path_y: Sequence[float], waypoints: Sequence[Pose2D]) -> tuple[int, ...]:
    """Dense path index of each waypoint, non-decreasing.

    Each waypoint takes the nearest path point at or after the previous
    waypoint's index (the earliest on ties), so a route that revisits a place
    keeps the order of the mission; the last waypoint is the end of the path.
    """
    n = len(path_x)
    if n == 0:
        return tuple(0 for _ in waypoints)
    indices: list[int] = []
    lo = 0
    for i, w in enumerate(waypoints):
        if i == len(waypoints) - 1:
            indices.append(n - 1)
            break
        best, best_d2 = lo, float("inf")
        for k in range(lo, n):
            d2 = (path_x[k] - w.x) ** 2 + (path_y[k] - w.y) ** 2
            if d2 < best_d2:
                best, best_d2 = k, d2
        indices.append(best)
        lo = best
    return tuple(indices)


def remaining(
    waypoints: Sequence[Pose2D], directions: Sequence[int], indices: Sequence[int], pointer: int
) -> tuple[tuple[Pose2D, ...], tuple[int, ...]]:
    """Waypoints whose path index is ahead of `pointer` (the final one always remains), with their directions."""
    keep = [i for i, idx in enumerate(indices) if idx > pointer]
    if not keep:
        keep = [len(waypoints) - 1]
    return tuple(waypoints[i] for i in keep), tuple(directions[i] for i in keep) if directions else ()
