"""common/world.py: rasterization, exact distance transform, vehicle-centred window."""

import math

import numpy as np
import pytest

from common.scenario import Circle, OccupancyGrid, Polygon, World
from common.scenario import load_scenario
from common.world import StaticMap, distance_transform, points_in_polygon, rasterize, rasterize_scenario


def test_bounds_raster_has_an_occupied_border_and_free_inside():
    m = rasterize(World(bounds=(0.0, 0.0, 2.0, 1.0)), 0.5)
    # 2 m x 1 m at 0.5 m -> 4 x 2 cells inside, plus one border cell each side.
    assert m.shape == (4, 6)
    assert m.west_x == -0.5 and m.north_y == 1.5
    assert m.occupied[0].all() and m.occupied[-1].all()
    assert m.occupied[:, 0].all() and m.occupied[:, -1].all()
    assert not m.occupied[1:3, 1:5].any()


def test_circle_marks_cells_whose_centre_is_inside():
    m = rasterize(World(bounds=(0.0, 0.0, 10.0, 10.0), circles=[Circle(x=5.0, y=5.0, radius_m=0.6)]), 0.5)
    # Cell centres at 4.75 and 5.25 on both axes are 0.354 m from (5, 5); 5.75 is 0.79 m off in x.
    assert m.occupied_at(np.array([4.75, 5.25, 4.75]), np.array([4.75, 5.25, 5.25])).all()
    assert not m.occupied_at(np.array([5.75]), np.array([5.25])).any()


def test_polygon_either_winding_and_thin_wall_is_kept():
    square_cw = Polygon(points=[(2.0, 2.0), (2.0, 4.0), (4.0, 4.0), (4.0, 2.0)])
    thin = Polygon(points=[(6.0, 1.0), (6.05, 1.0), (6.05, 9.0), (6.0, 9.0)])  # 5 cm wide: covers no centre
    m = rasterize(World(bounds=(0.0, 0.0, 10.0, 10.0), polygons=[square_cw, thin]), 0.5)
    assert m.occupied_at(np.array([3.0]), np.array([3.0]))[0]
    assert not m.occupied_at(np.array([4.75]), np.array([3.0]))[0]
    # Every row the thin wall spans has an occupied cell at x in [6.0, 6.5).
    ys = np.arange(1.25, 9.0, 0.5)
    assert m.occupied_at(np.full(ys.shape, 6.25), ys).all()


def test_points_in_polygon_triangle():
    tri = np.array([[0.0, 0.0], [4.0, 0.0], [0.0, 4.0]])
    inside = points_in_polygon(np.array([1.0, 3.0, -0.1]), np.array([1.0, 3.0, 1.0]), tri)
    assert inside.tolist() == [True, False, False]


def test_distance_transform_is_exact_against_brute_force():
    rng = np.random.default_rng(7)
    occ = rng.random((23, 31)) < 0.04
    occ[0, 0] = True
    d = distance_transform(occ, 0.1)
    cells = np.argwhere(np.ones_like(occ))
    obstacles = np.argwhere(occ)
    brute = np.sqrt(((cells[:, None, :] - obstacles[None, :, :]) ** 2).sum(-1)).min(1).reshape(occ.shape) * 0.1
    np.testing.assert_allclose(d, brute, atol=1e-5)


def test_distance_transform_hand_value_and_empty_raster():
    occ = np.zeros((5, 5), dtype=bool)
    occ[0, 0] = True
    d = distance_transform(occ, 0.2)
    assert d[3, 4] == pytest.approx(0.2 * 5.0)  # 3-4-5 triangle
    assert np.isinf(distance_transform(np.zeros((3, 3), dtype=bool), 0.2)).all()


def test_window_is_a_shifted_crop_with_fill_off_the_raster():
    occ = np.zeros((10, 10), dtype=bool)
    field = np.arange(100, dtype=np.float32).reshape(10, 10)
    m = StaticMap(occ, 1.0, west_x=0.0, north_y=10.0)
    # 4 x 4 tile at 1 m centred on (5, 5): centres x = 3.5..6.5, y = 6.5..3.5 -> map rows 3..6, cols 3..6.
    np.testing.assert_array_equal(m.window(field, 5.0, 5.0, 4, 4, 1.0, fill=-1.0), field[3:7, 3:7])
    # Centred on the raster's north-west corner (0, 10): centres x = -1.5..1.5, y = 11.5..8.5,
    # so the tile's two west columns and two north rows are off the raster.
    w = m.window(field, 0.0, 10.0, 4, 4, 1.0, fill=-1.0)
    assert (w[:2, :] == -1).all() and (w[:, :2] == -1).all()
    assert w[2, 2] == field[0, 0]


def test_occupancy_grid_cells_raster_by_centre():
    grid_occupied = np.zeros((4, 6), dtype=bool)  # row 0 = south edge (common.scenario.load_grid)
    grid_occupied[0, 5] = True
    world = World(bounds=(0.0, 0.0, 3.0, 2.0), grid=OccupancyGrid(file="g.npy", resolution_m=0.5, origin=(0.0, 0.0)))
    m = rasterize(world, 0.25, grid_occupied)
    # Grid cell (row 0, col 5) spans x 2.5..3.0, y 0..0.5: the south-east corner, 2 x 2 raster cells.
    assert m.occupied_at(np.array([2.625, 2.875, 2.625]), np.array([0.125, 0.375, 0.375])).all()
    assert not m.occupied_at(np.array([2.375, 0.25]), np.array([0.125, 0.25])).any()


def test_rasterize_scenario_reads_the_grid_file(tmp_path):
    grid = np.zeros((4, 6), dtype=np.uint8)
    grid[3, 0] = 255  # north-west grid cell: x 0..0.5, y 1.5..2.0
    np.save(tmp_path / "g.npy", grid)
    (tmp_path / "s.toml").write_text(
        'name = "g"\nvehicle = "golf_cart"\n'
        '[world]\nbounds = [0.0, 0.0, 3.0, 2.0]\n'
        '[world.grid]\nfile = "g.npy"\nresolution_m = 0.5\norigin = [0.0, 0.0]\n'
        '[start]\nx = 1.0\ny = 1.0\npsi = 0.0\n'
        '[mission]\nwaypoints = [[2.0, 1.0]]\n'
    )
    m = rasterize_scenario(load_scenario(tmp_path / "s.toml"), 0.5)
    assert m.occupied_at(np.array([0.25]), np.array([1.75]))[0]
    assert not m.occupied_at(np.array([0.25]), np.array([0.25]))[0]


def test_rasterize_rejects_bad_resolution():
    with pytest.raises(ValueError, match="resolution_m"):
        rasterize(World(bounds=(0.0, 0.0, 1.0, 1.0)), 0.0)
    assert math.isfinite(rasterize(World(bounds=(0.0, 0.0, 1.0, 1.0)), 0.25).distance_m.max())
