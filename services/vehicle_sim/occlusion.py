"""Line of sight through the true static world: is a perceived actor hidden behind an obstacle?

With `perception.occlusion = true` (scenarios/README.md, `[perception]`) the
simulated sensor reports an actor only when it can see some of it: a sight line
from the sensor to the actor's centre, or to either point of its rim square to
the line of sight, crosses no static obstacle. The tests are exact: a sight line
against every polygon side and occupied-cell boundary of the world (a segment
from outside an obstacle into it must cross its boundary; one that only grazes
a corner counts as blocked) and against every circle. The world's bounds never block: the sensor and the actors are inside
them, and the bounds are convex. Other actors do not hide one another.
"""

from __future__ import annotations

import math

import numpy as np

from services.vehicle_sim import collision
from services.vehicle_sim.true_world import TrueWorld


def _cross(ox, oy, ax, ay, bx, by):
    return (ax - ox) * (by - oy) - (ay - oy) * (bx - ox)


class LineOfSight:
    def __init__(self, world: TrueWorld) -> None:
        self.edge_a, self.edge_b = world.edge_a, world.edge_b
        self.circles = world.circles

    def blocked(self, p: tuple[float, float], q: tuple[float, float]) -> bool:
        """The segment p-q properly crosses a static edge or passes through a static circle."""
        (px, py), (qx, qy) = p, q
        a, b = self.edge_a, self.edge_b
        if len(a):
            d1 = _cross(px, py, qx, qy, a[:, 0], a[:, 1])
            d2 = _cross(px, py, qx, qy, b[:, 0], b[:, 1])
            d3 = _cross(a[:, 0], a[:, 1], b[:, 0], b[:, 1], px, py)
            d4 = _cross(a[:, 0], a[:, 1], b[:, 0], b[:, 1], qx, qy)
            # The sight line's ends strictly either side of the edge's line, the edge's ends either side of or
            # on the sight line (a line through the shared corner of two cell sides crosses there), not along it.
            if np.any((d1 * d2 <= 0.0) & ((d1 != 0.0) | (d2 != 0.0)) & (d3 * d4 < 0.0)):
                return True
        if len(self.circles):
            seg_a, seg_b = np.array([[px, py]]), np.array([[qx, qy]])
            gaps = collision.point_segment_distance(self.circles[:, :2], seg_a, seg_b)[:, 0]
            if np.any(gaps < self.circles[:, 2]):
                return True
        return False

    def visible(self, sensor: tuple[float, float], x: float, y: float, radius_m: float) -> bool:
        """Some of the disk (x, y, radius_m) can be seen from `sensor`: its centre or a rim point square to the
        line of sight."""
        sx, sy = sensor
        dist = math.hypot(x - sx, y - sy)
        if dist == 0.0:
            return True
        nx, ny = -(y - sy) / dist * radius_m, (x - sx) / dist * radius_m
        return any(not self.blocked(sensor, target) for target in ((x, y), (x + nx, y + ny), (x - nx, y - ny)))
