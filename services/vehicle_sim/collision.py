"""Exact 2-D geometry between the vehicle footprint and obstacles.

The footprint is a convex polygon (the rectangle of
`VehicleProfile.footprint_corners`, counter-clockwise, placed at a pose).
Obstacles are disks and sets of edges (polygon sides, occupancy-grid cell
boundaries). Distances are exact: the distance between two polygons that do
not overlap is the smallest vertex-to-edge distance either way; they overlap
when two edges properly cross or one holds a vertex of the other.

Points and edges are numpy arrays of shape (N, 2). The queries the simulator
makes at every 50 Hz step (`convex_to_edges_distance`,
`convex_to_disks_clearance`, `inside_polygon`) run as compiled loops (numba,
cached on disk): a vectorised form allocated a (4, M, 2) array per query.
They do the vectorised arithmetic in the same order, one pair at a time, so
they return the same values
(tests/unit/test_vehicle_sim_collision_compiled.py keeps the vectorised forms
as the oracle).
"""

from __future__ import annotations

import math

import numba as nb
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


def edges_of(poly: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """Closed polygon (K, 2) -> edge starts and ends, each (K, 2)."""
    return poly, np.roll(poly, -1, axis=0)


def inside_polygon(point: np.ndarray, poly: np.ndarray) -> bool:
    """Even-odd rule for one point and a simple polygon of either winding."""
    return bool(_inside_polygon(float(point[0]), float(point[1]), np.ascontiguousarray(poly, dtype=np.float64)))


def convex_to_edges_distance(poly_ccw: np.ndarray, ea: np.ndarray, eb: np.ndarray) -> float:
    """Distance from the convex polygon to the nearest of the edges ea-eb (M, 2).

    0 when an edge crosses the polygon or an edge endpoint lies inside it.
    Containment of the polygon inside a closed obstacle is the caller's test.
    """
    if len(ea) == 0:
        return math.inf
    as_f64 = lambda a: np.ascontiguousarray(a, dtype=np.float64)  # noqa: E731  (the kernel's one layout)
    return float(_convex_to_edges(as_f64(poly_ccw), as_f64(ea), as_f64(eb)))


def convex_to_disks_clearance(poly_ccw: np.ndarray, disks: np.ndarray) -> float:
    """Smallest gap between the convex polygon and disks (D, 3: x, y, r); negative if overlapping."""
    if len(disks) == 0:
        return math.inf
    return float(_convex_to_disks(np.ascontiguousarray(poly_ccw, dtype=np.float64),
                                  np.ascontiguousarray(disks, dtype=np.float64)))


# -- compiled forms of the per-step queries (the vectorised arithmetic, one pair at a time) ----------------------
@nb.njit(cache=True, nogil=True)
def _segment_distance(px, py, ax, ay, bx, by):  # pragma: no cover - compiled
    abx, aby = bx - ax, by - ay
    apx, apy = px - ax, py - ay
    len2 = abx * abx + aby * aby
    t = (apx * abx + apy * aby) / len2 if len2 > 0.0 else 0.0
    t = min(max(t, 0.0), 1.0)
    dx, dy = px - (ax + t * abx), py - (ay + t * aby)
    return math.sqrt(dx * dx + dy * dy)


@nb.njit(cache=True, nogil=True)
def _cross_xy(ox, oy, ax, ay, bx, by):  # pragma: no cover - compiled
    return (ax - ox) * (by - oy) - (ay - oy) * (bx - ox)


@nb.njit(cache=True, nogil=True)
def _inside_convex_xy(poly, px, py):  # pragma: no cover - compiled
    k = poly.shape[0]
    for i in range(k):
        j = (i + 1) % k
        if not _cross_xy(poly[i, 0], poly[i, 1], poly[j, 0], poly[j, 1], px, py) >= 0.0:
            return False
    return True


@nb.njit(cache=True, nogil=True)
def _convex_to_point(poly, px, py):  # pragma: no cover - compiled
    if _inside_convex_xy(poly, px, py):
        return 0.0
    k = poly.shape[0]
    best = np.inf
    for i in range(k):
        j = (i + 1) % k
        best = min(best, _segment_distance(px, py, poly[i, 0], poly[i, 1], poly[j, 0], poly[j, 1]))
    return best


@nb.njit(cache=True, nogil=True)
def _convex_to_disks(poly, disks):  # pragma: no cover - compiled
    best = np.inf
    for d in range(disks.shape[0]):
        best = min(best, _convex_to_point(poly, disks[d, 0], disks[d, 1]) - disks[d, 2])
    return best


@nb.njit(cache=True, nogil=True)
def _convex_to_edges(poly, ea, eb):  # pragma: no cover - compiled
    k, m = poly.shape[0], ea.shape[0]
    for i in range(k):  # a proper crossing
        j = (i + 1) % k
        a1x, a1y, b1x, b1y = poly[i, 0], poly[i, 1], poly[j, 0], poly[j, 1]
        for e in range(m):
            a2x, a2y, b2x, b2y = ea[e, 0], ea[e, 1], eb[e, 0], eb[e, 1]
            d1 = _cross_xy(a1x, a1y, b1x, b1y, a2x, a2y)
            d2 = _cross_xy(a1x, a1y, b1x, b1y, b2x, b2y)
            d3 = _cross_xy(a2x, a2y, b2x, b2y, a1x, a1y)
            d4 = _cross_xy(a2x, a2y, b2x, b2y, b1x, b1y)
            if d1 * d2 < 0.0 and d3 * d4 < 0.0:
                return 0.0
    for e in range(m):  # an edge end inside
        if _inside_convex_xy(poly, ea[e, 0], ea[e, 1]) or _inside_convex_xy(poly, eb[e, 0], eb[e, 1]):
            return 0.0
    best = np.inf
    for i in range(k):  # polygon vertices to the edges, edge ends to the polygon's sides
        j = (i + 1) % k
        for e in range(m):
            best = min(best, _segment_distance(poly[i, 0], poly[i, 1], ea[e, 0], ea[e, 1], eb[e, 0], eb[e, 1]),
                       _segment_distance(ea[e, 0], ea[e, 1], poly[i, 0], poly[i, 1], poly[j, 0], poly[j, 1]),
                       _segment_distance(eb[e, 0], eb[e, 1], poly[i, 0], poly[i, 1], poly[j, 0], poly[j, 1]))
    return best


@nb.njit(cache=True, nogil=True)
def _inside_polygon(px, py, poly):  # pragma: no cover - compiled
    k = poly.shape[0]
    crossings = 0
    for i in range(k):
        j = (i + 1) % k
        ax, ay, bx, by = poly[i, 0], poly[i, 1], poly[j, 0], poly[j, 1]
        if (ay > py) != (by > py):
            if px < ax + (py - ay) * (bx - ax) / (by - ay):
                crossings += 1
    return crossings % 2 == 1


def convex_in_box_clearance(poly: np.ndarray, bounds: tuple[float, float, float, float]) -> float:
    """Gap from a convex polygon to the sides of the box it should lie in; negative if it sticks out.

    The distance to a straight side is linear along the polygon, so a vertex attains it.
    """
    xmin, ymin, xmax, ymax = bounds
    x, y = poly[:, 0], poly[:, 1]
    return float(np.min([x - xmin, xmax - x, y - ymin, ymax - y]))


def warm_up() -> None:
    """Compile (or load from the disk cache) the per-step queries before the first step: a first step that
    compiles would stall the 50 Hz loop for a second in a fresh clone."""
    square = np.array([[0.0, 0.0], [1.0, 0.0], [1.0, 1.0], [0.0, 1.0]])
    convex_to_edges_distance(square, square + 2.0, square + 3.0)
    convex_to_disks_clearance(square, np.array([[3.0, 3.0, 0.5]]))
    inside_polygon(np.array([0.5, 0.5]), square)
