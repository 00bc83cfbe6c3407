"""The true static world of a scenario, as geometry the footprint is checked against.

Obstacles: everything outside `world.bounds`, circles, polygons and the
occupied cells of the occupancy grid (if any). Grid cells enter as the
boundary edges between occupied and free cells plus a cell lookup for a
footprint that lies wholly inside an occupied region. Dynamic actors are
passed in per query as disks.
"""

from __future__ import annotations

import math

import numpy as np

from common.scenario import World
from services.vehicle_sim import collision


class GridCells:
    """Occupied cells of an occupancy grid (row 0 = south edge)."""

    def __init__(self, occupied: np.ndarray, resolution_m: float, origin: tuple[float, float]) -> None:
        self.occupied = occupied
        self.resolution_m = resolution_m
        self.origin = origin

    def boundary_edges(self) -> tuple[np.ndarray, np.ndarray]:
        """Cell sides with an occupied cell on one side and a free cell (or the grid's edge) on the other."""
        r, (ox, oy) = self.resolution_m, self.origin
        padded = np.pad(self.occupied, 1, constant_values=False)
        # Vertical sides: between columns c-1 and c of row i, at x = ox + c*r.
        rows, cols = np.nonzero(padded[1:-1, 1:] != padded[1:-1, :-1])
        va = np.column_stack([ox + cols * r, oy + rows * r])
        vb = np.column_stack([ox + cols * r, oy + (rows + 1) * r])
        # Horizontal sides: between rows i-1 and i of column c, at y = oy + i*r.
        rows, cols = np.nonzero(padded[1:, 1:-1] != padded[:-1, 1:-1])
        ha = np.column_stack([ox + cols * r, oy + rows * r])
        hb = np.column_stack([ox + (cols + 1) * r, oy + rows * r])
        return np.concatenate([va, ha]).astype(float), np.concatenate([vb, hb]).astype(float)

    def is_occupied(self, point: np.ndarray) -> bool:
        col = math.floor((point[0] - self.origin[0]) / self.resolution_m)
        row = math.floor((point[1] - self.origin[1]) / self.resolution_m)
        rows, cols = self.occupied.shape
        return 0 <= row < rows and 0 <= col < cols and bool(self.occupied[row, col])


class TrueWorld:
    def __init__(self, world: World, grid: GridCells | None = None) -> None:
        self.bounds = world.bounds
        self.circles = np.array([[c.x, c.y, c.radius_m] for c in world.circles], dtype=float).reshape(-1, 3)
        self.polygons = [np.asarray(p.points, dtype=float) for p in world.polygons]
        starts, ends = [], []
        for poly in self.polygons:
            a, b = collision.edges_of(poly)
            starts.append(a)
            ends.append(b)
        self.grid = grid
        if grid is not None:
            a, b = grid.boundary_edges()
            starts.append(a)
            ends.append(b)
        self.edge_a = np.concatenate(starts) if starts else np.zeros((0, 2))
        self.edge_b = np.concatenate(ends) if ends else np.zeros((0, 2))

    def clearance(self, footprint_ccw: np.ndarray, actor_disks: np.ndarray | None = None) -> float:
        """Distance (m) from the placed footprint to the nearest obstacle; 0.0 when they touch or overlap."""
        gap = collision.convex_in_box_clearance(footprint_ccw, self.bounds)
        disks = self.circles if actor_disks is None or len(actor_disks) == 0 else np.vstack([self.circles, actor_disks])
        gap = min(gap, collision.convex_to_disks_clearance(footprint_ccw, disks))
        if gap <= 0.0:
            return 0.0
        gap = min(gap, collision.convex_to_edges_distance(footprint_ccw, self.edge_a, self.edge_b))
        if gap <= 0.0 or self._inside_closed_obstacle(footprint_ccw[0]):
            return 0.0
        return gap

    def _inside_closed_obstacle(self, point: np.ndarray) -> bool:
        """A footprint with no crossing edges is wholly inside an obstacle iff one vertex is."""
        if any(collision.inside_polygon(point, poly) for poly in self.polygons):
            return True
        return self.grid is not None and self.grid.is_occupied(point)
