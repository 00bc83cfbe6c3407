"""Exact 2-D geometry between the vehicle footprint and obstacles.

The footprint is a convex polygon (the rectangle of
`VehicleProfile.footprint_corners`, counter-clockwise, placed at a pose).
Obstacles are disks and sets of edges (polygon sides, occupancy-grid cell
boundaries). Distances are exact: the distance between two polygons that do
not overlap is the smallest vertex-to-edge distance either way; they overlap
when two edges properly cross or one holds a vertex of the other.

All functions are vectorised over numpy arrays of shape (N, 2).
"""

from __future__ import annotations

import math

import numpy as np


def place_footprint(corners: np.ndarray, x: float, y: float, psi: float) -> np.ndarray:
    """Footprint corners (rear-axle frame, (K, 2)) moved to the world pose (x, y, psi)."""
    c, s = math.cos(psi), math.sin(psi)
    rot = np.array([[c, -s], [s, c]])
    return corners @ rot.T + np.array([x, y])


def point_segment_distance(p: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """Distance from each point p (N, 2) to each segment a-b (M, 2): shape (N, M)."""
    ab = b - a  # (M, 2)
    ap = p[:, None, :] - a[None, :, :]  # (N, M, 2)
    len2 = np.einsum("ij,ij->i", ab, ab)
    # A zero-length segment is a point: project onto a.
    t = np.where(len2 > 0.0, np.einsum("nmj,mj->nm", ap, ab) / np.where(len2 > 0.0, len2, 1.0), 0.0)
    t = np.clip(t, 0.0, 1.0)
    closest = a[None, :, :] + t[:, :, None] * ab[None, :, :]
    return np.linalg.norm(p[:, None, :] - closest, axis=2)


def _cross(o: np.ndarray, a: np.ndarray, b: np.ndarray) -> np.ndarray:
    """z of (a - o) x (b - o), broadcasting."""
    return (a[..., 0] - o[..., 0]) * (b[..., 1] - o[..., 1]) - (a[..., 1] - o[..., 1]) * (b[..., 0] - o[..., 0])


def segments_cross(a1: np.ndarray, b1: np.ndarray, a2: np.ndarray, b2: np.ndarray) -> np.ndarray:
    """Proper crossings of segments a1-b1 (N, 2) with a2-b2 (M, 2): bool (N, M).

    Touching and collinear overlaps are not proper crossings; their distance is
    0 through the vertex-to-edge distances, which is how callers see them.
    """
    A1, B1 = a1[:, None, :], b1[:, None, :]
    A2, B2 = a2[None, :, :], b2[None, :, :]
    d1 = _cross(A1, B1, A2)
    d2 = _cross(A1, B1, B2)
    d3 = _cross(A2, B2, A1)
    d4 = _cross(A2, B2, B1)
    return (d1 * d2 < 0.0) & (d3 * d4 < 0.0)


def edges_of(poly: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Closed polygon (K, 2) -> edge starts and ends, each (K, 2)."""
    return poly, np.roll(poly, -1, axis=0)


def inside_convex(points: np.ndarray, poly_ccw: np.ndarray) -> np.ndarray:
    """Which points (N, 2) lie in or on the convex counter-clockwise polygon: bool (N,)."""
    a, b = edges_of(poly_ccw)
    return np.all(_cross(a[None, :, :], b[None, :, :], points[:, None, :]) >= 0.0, axis=1)


def inside_polygon(point: np.ndarray, poly: np.ndarray) -> bool:
    """Even-odd rule for one point and a simple polygon of either winding."""
    a, b = edges_of(poly)
    px, py = point
    straddles = (a[:, 1] > py) != (b[:, 1] > py)
    dy = np.where(straddles, b[:, 1] - a[:, 1], 1.0)
    x_at = a[:, 0] + (py - a[:, 1]) * (b[:, 0] - a[:, 0]) / dy
    return bool(np.count_nonzero(straddles & (px < x_at)) % 2)


def convex_to_points_distance(poly_ccw: np.ndarray, points: np.ndarray) -> np.ndarray:
    """Distance from the convex polygon (area included) to each point (N, 2): 0 inside."""
    a, b = edges_of(poly_ccw)
    d = point_segment_distance(points, a, b).min(axis=1)
    return np.where(inside_convex(points, poly_ccw), 0.0, d)


def convex_to_edges_distance(poly_ccw: np.ndarray, ea: np.ndarray, eb: np.ndarray) -> float:
    """Distance from the convex polygon to the nearest of the edges ea-eb (M, 2).

    0 when an edge crosses the polygon or an edge endpoint lies inside it.
    Containment of the polygon inside a closed obstacle is the caller's test.
    """
    if len(ea) == 0:
        return math.inf
    pa, pb = edges_of(poly_ccw)
    if segments_cross(pa, pb, ea, eb).any():
        return 0.0
    ends = np.concatenate([ea, eb])
    if inside_convex(ends, poly_ccw).any():
        return 0.0
    from_vertices = point_segment_distance(poly_ccw, ea, eb).min()
    to_vertices = point_segment_distance(ends, pa, pb).min()
    return float(min(from_vertices, to_vertices))


def convex_to_disks_clearance(poly_ccw: np.ndarray, disks: np.ndarray) -> float:
    """Smallest gap between the convex polygon and disks (D, 3: x, y, r); negative if overlapping."""
    if len(disks) == 0:
        return math.inf
    return float((convex_to_points_distance(poly_ccw, disks[:, :2]) - disks[:, 2]).min())


def convex_in_box_clearance(poly: np.ndarray, bounds: tuple[float, float, float, float]) -> float:
    """Gap from a convex polygon to the sides of the box it should lie in; negative if it sticks out.

    The distance to a straight side is linear along the polygon, so a vertex attains it.
    """
    xmin, ymin, xmax, ymax = bounds
    x, y = poly[:, 0], poly[:, 1]
    return float(np.min([x - xmin, xmax - x, y - ymin, ymax - y]))
