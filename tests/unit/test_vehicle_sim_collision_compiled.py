"""The simulator's compiled collision queries return what the vectorised forms they replaced returned."""

import math

import numpy as np

from services.vehicle_sim import collision

CORNERS = np.array([[-0.3, -0.3], [0.9, -0.3], [0.9, 0.3], [-0.3, 0.3]])


# -- the vectorised forms (the oracle) -----------------------------------------------------------------------------
def _cross(o, a, b):
    return (a[..., 0] - o[..., 0]) * (b[..., 1] - o[..., 1]) - (a[..., 1] - o[..., 1]) * (b[..., 0] - o[..., 0])


def segments_cross(a1, b1, a2, b2):
    A1, B1, A2, B2 = a1[:, None, :], b1[:, None, :], a2[None, :, :], b2[None, :, :]
    return (_cross(A1, B1, A2) * _cross(A1, B1, B2) < 0.0) & (_cross(A2, B2, A1) * _cross(A2, B2, B1) < 0.0)


def inside_convex(points, poly_ccw):
    a, b = collision.edges_of(poly_ccw)
    return np.all(_cross(a[None, :, :], b[None, :, :], points[:, None, :]) >= 0.0, axis=1)


def edges_distance(poly_ccw, ea, eb):
    pa, pb = collision.edges_of(poly_ccw)
    if segments_cross(pa, pb, ea, eb).any():
        return 0.0
    ends = np.concatenate([ea, eb])
    if inside_convex(ends, poly_ccw).any():
        return 0.0
    return float(min(collision.point_segment_distance(poly_ccw, ea, eb).min(),
                     collision.point_segment_distance(ends, pa, pb).min()))


def disks_clearance(poly_ccw, disks):
    a, b = collision.edges_of(poly_ccw)
    d = np.where(inside_convex(disks[:, :2], poly_ccw), 0.0,
                 collision.point_segment_distance(disks[:, :2], a, b).min(axis=1))
    return float((d - disks[:, 2]).min())


def inside_polygon(point, poly):
    a, b = collision.edges_of(poly)
    px, py = point
    straddles = (a[:, 1] > py) != (b[:, 1] > py)
    dy = np.where(straddles, b[:, 1] - a[:, 1], 1.0)
    x_at = a[:, 0] + (py - a[:, 1]) * (b[:, 0] - a[:, 0]) / dy
    return bool(np.count_nonzero(straddles & (px < x_at)) % 2)


def test_compiled_queries_equal_the_vectorised_ones_bit_for_bit():
    rng = np.random.default_rng(1)
    touching = 0
    for _ in range(2000):
        fp = collision.place_footprint(CORNERS, *rng.uniform(-2, 2, 2), rng.uniform(-4, 4))
        m = int(rng.integers(1, 40))
        ea = rng.uniform(-3, 3, (m, 2))
        eb = ea + rng.uniform(-1, 1, (m, 2))
        eb[0] = ea[0] if rng.random() < 0.2 else eb[0]  # a zero-length edge is a point
        disks = np.column_stack([rng.uniform(-3, 3, (m, 2)), rng.uniform(0.05, 0.5, m)])
        poly = rng.uniform(-2, 2, (int(rng.integers(3, 8)), 2))
        point = rng.uniform(-2, 2, 2)
        expected = edges_distance(fp, ea, eb)
        assert collision.convex_to_edges_distance(fp, ea, eb) == expected
        assert collision.convex_to_disks_clearance(fp, disks) == disks_clearance(fp, disks)
        assert collision.inside_polygon(point, poly) == inside_polygon(point, poly)
        touching += expected == 0.0
    assert 200 < touching < 1800  # both answers were exercised


def test_nothing_to_measure_is_infinitely_far():
    fp = collision.place_footprint(CORNERS, 0.0, 0.0, 0.0)
    assert collision.convex_to_edges_distance(fp, np.zeros((0, 2)), np.zeros((0, 2))) == math.inf
    assert collision.convex_to_disks_clearance(fp, np.zeros((0, 3))) == math.inf
