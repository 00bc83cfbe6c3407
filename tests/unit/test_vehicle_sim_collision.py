"""Footprint clearance against disks, polygons, bounds and grid cells, worked out by hand.

The footprint is the warehouse AMR's rectangle in the rear-axle frame:
x from -0.15 to +0.65 m, y from -0.3 to +0.3 m.
"""

import math

import numpy as np
import pytest

from common.scenario import Circle, Polygon, World
from common.vehicle import load_vehicle
from services.vehicle_sim import collision
from services.vehicle_sim.true_world import GridCells, TrueWorld

CORNERS = np.asarray(load_vehicle("warehouse_amr").footprint_corners(), dtype=float)
FAR_BOUNDS = (-100.0, -100.0, 100.0, 100.0)


def footprint(x=0.0, y=0.0, psi=0.0):
    return collision.place_footprint(CORNERS, x, y, psi)


def world(circles=(), polygons=(), bounds=FAR_BOUNDS):
    return TrueWorld(
        World(
            bounds=bounds,
            circles=[Circle(x=x, y=y, radius_m=r) for x, y, r in circles],
            polygons=[Polygon(points=p) for p in polygons],
        )
    )


def test_place_footprint_rotates_about_the_rear_axle():
    fp = footprint(1.0, 2.0, math.pi / 2)
    # The front-right corner (0.65, -0.3) turns to (0.3, 0.65) and shifts by (1, 2).
    assert fp[1] == pytest.approx([1.3, 2.65])


def test_circle_ahead():
    # Front bumper at x = 0.65; circle edge at 2.0 - 0.5 = 1.5: gap 0.85.
    assert world(circles=[(2.0, 0.0, 0.5)]).clearance(footprint()) == pytest.approx(0.85)


def test_circle_off_a_corner():
    # Nearest point is the corner (0.65, 0.3): |(1.0, 1.0)| - 0.5 = 0.914214.
    assert world(circles=[(1.65, 1.3, 0.5)]).clearance(footprint()) == pytest.approx(math.sqrt(2.0) - 0.5)


def test_circle_ahead_of_a_turned_vehicle():
    # Heading north, the bumper is at y = 0.65: gap to (0, 2) r 0.5 is 0.85.
    assert world(circles=[(0.0, 2.0, 0.5)]).clearance(footprint(psi=math.pi / 2)) == pytest.approx(0.85)


def test_circle_overlapping_is_zero():
    assert world(circles=[(0.9, 0.0, 0.3)]).clearance(footprint()) == 0.0  # reaches x = 0.6 < 0.65
    assert world(circles=[(0.2, 0.0, 0.1)]).clearance(footprint()) == 0.0  # centre inside


def test_polygon_face_on():
    # Square x 1..2: its west face is 1.0 - 0.65 = 0.35 from the bumper.
    square = [(1.0, -1.0), (2.0, -1.0), (2.0, 1.0), (1.0, 1.0)]
    assert world(polygons=[square]).clearance(footprint()) == pytest.approx(0.35)


def test_polygon_vertex_pointing_at_the_bumper():
    # Triangle apex (1.0, 0.0) against the bumper edge x = 0.65: 0.35 (a vertex-to-edge distance).
    triangle = [(1.0, 0.0), (2.0, 1.0), (2.0, -1.0)]
    assert world(polygons=[triangle]).clearance(footprint()) == pytest.approx(0.35)


def test_polygon_diagonal_corner_to_corner():
    # Corner (1, 1) to corner (0.65, 0.3): sqrt(0.35^2 + 0.7^2) = 0.782624.
    square = [(1.0, 1.0), (2.0, 1.0), (2.0, 2.0), (1.0, 2.0)]
    assert world(polygons=[square]).clearance(footprint()) == pytest.approx(math.hypot(0.35, 0.7))


def test_polygon_crossing_without_a_vertex_inside():
    # A thin bar through the vehicle: none of either's vertices lies in the other, edges cross.
    bar = [(-1.0, -0.05), (1.0, -0.05), (1.0, 0.05), (-1.0, 0.05)]
    assert world(polygons=[bar]).clearance(footprint()) == 0.0


def test_polygon_inside_the_footprint_and_footprint_inside_a_polygon():
    speck = [(0.1, 0.0), (0.2, 0.0), (0.15, 0.1)]
    assert world(polygons=[speck]).clearance(footprint()) == 0.0
    hall = [(-5.0, -5.0), (5.0, -5.0), (5.0, 5.0), (-5.0, 5.0)]
    assert world(polygons=[hall]).clearance(footprint()) == 0.0


def test_concave_polygon_pocket_is_free():
    # A U-shaped wall open to the west; the vehicle sits in the pocket x 0..1.2 (rear at -0.15 sticks out).
    u_wall = [(-1.0, 1.0), (1.5, 1.0), (1.5, -1.0), (-1.0, -1.0), (-1.0, -0.5), (1.0, -0.5), (1.0, 0.5), (-1.0, 0.5)]
    # Gaps: sides 0.5 - 0.3 = 0.2, back wall 1.0 - 0.65 = 0.35; the arm tip (-1, +-0.5) is farther.
    assert world(polygons=[u_wall]).clearance(footprint()) == pytest.approx(0.2)


def test_bounds():
    # Inside (-1, -1, 3, 1): nearest side is y = +-1, 1 - 0.3 = 0.7.
    assert world(bounds=(-1.0, -1.0, 3.0, 1.0)).clearance(footprint()) == pytest.approx(0.7)
    # Rear sticks out of xmin = 0: collision.
    assert world(bounds=(0.0, -1.0, 3.0, 1.0)).clearance(footprint()) == 0.0


def test_actor_disks_are_obstacles_too():
    w = world()
    assert w.clearance(footprint(), np.array([[1.65, 0.0, 0.5]])) == pytest.approx(0.5)


def test_grid_cells():
    # One occupied cell, x 1.5..2.0, y -0.25..0.25: gap 1.5 - 0.65 = 0.85.
    grid = GridCells(np.array([[False, True]]), 0.5, (1.0, -0.25))
    w = TrueWorld(World(bounds=FAR_BOUNDS), grid)
    assert w.clearance(footprint()) == pytest.approx(0.85)
    # A footprint wholly inside an occupied block touches no boundary edge but collides.
    block = GridCells(np.ones((8, 8), dtype=bool), 0.5, (-2.0, -2.0))
    assert TrueWorld(World(bounds=FAR_BOUNDS), block).clearance(footprint()) == 0.0


def test_grid_boundary_edges_of_one_cell():
    a, b = GridCells(np.array([[True]]), 1.0, (0.0, 0.0)).boundary_edges()
    sides = {tuple(sorted([tuple(p), tuple(q)])) for p, q in zip(a.tolist(), b.tolist())}
    assert sides == {
        ((0.0, 0.0), (0.0, 1.0)),
        ((1.0, 0.0), (1.0, 1.0)),
        ((0.0, 0.0), (1.0, 0.0)),
        ((0.0, 1.0), (1.0, 1.0)),
    }


def test_point_segment_distance_cases():
    a = np.array([[0.0, 0.0], [1.0, 1.0]])
    b = np.array([[2.0, 0.0], [1.0, 1.0]])  # second segment is a point
    d = collision.point_segment_distance(np.array([[1.0, 1.0], [3.0, 0.0]]), a, b)
    assert d == pytest.approx(np.array([[1.0, 0.0], [1.0, math.hypot(2.0, 1.0)]]))
