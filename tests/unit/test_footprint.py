"""The footprint body (paper VI-B), the cells the sweep reads and the VI-A pixel transform, by hand."""

import math

import numpy as np
import pytest

from common.vehicle import load_vehicle
from services.local_planner.core import kernels
from services.local_planner.core.footprint import rectangle_footprint, vehicle_footprint
from tests import factories, oracle_planner


def test_paper_case_body_corners():
    # 0.15 m behind to 1.05 m ahead of the rear axle, 0.8 m wide: corners in order round the rectangle.
    fp = rectangle_footprint(0.15, 1.05, 0.8, 0.2)
    assert fp.x.tolist() == pytest.approx([-0.15, 1.05, 1.05, -0.15])
    assert fp.y.tolist() == pytest.approx([-0.4, -0.4, 0.4, 0.4])


def test_enclosing_disk():
    # Centre half way between the bumpers: (1.05 - 0.15) / 2 = 0.45; radius to a corner hypot(0.6, 0.4).
    fp = rectangle_footprint(0.15, 1.05, 0.8, 0.2)
    assert (fp.cx, fp.cy) == pytest.approx((0.45, 0.0))
    assert fp.radius == pytest.approx(math.hypot(0.6, 0.4))


def test_row_table_levels_cover_the_diagonal():
    # Diagonal 2 x 0.7211 = 1.442 m at 0.2 m: a row reads at most int(7.21) + 2 = 9 cells -> blocks up to 8: 4 levels.
    assert rectangle_footprint(0.15, 1.05, 0.8, 0.2).levels == 4
    # parking_robot 4.0 m x 1.7 m at 0.1 m: diagonal 4.346 m -> 43 + 2 = 45 cells -> blocks up to 32: 6 levels.
    assert vehicle_footprint(load_vehicle("parking_robot"), 0.1).levels == 6
    assert kernels.row_levels(1) == 1 and kernels.row_levels(2) == 2 and kernels.row_levels(3) == 2


def test_warehouse_amr_body():
    # rear bumper at -0.15, front at 0.65, +-0.3 m.
    fp = vehicle_footprint(load_vehicle("warehouse_amr"), 0.05)
    assert fp.x.min() == pytest.approx(-0.15) and fp.x.max() == pytest.approx(0.65)
    assert fp.y.min() == pytest.approx(-0.3) and fp.y.max() == pytest.approx(0.3)


@pytest.mark.parametrize("vehicle", ["tractor", "golf_cart", "utility_truck", "warehouse_amr", "parking_robot"])
@pytest.mark.parametrize("res", [0.05, 0.1, 0.2, 0.3])
def test_same_body_as_the_oracle_grid_spans(vehicle, res):
    prof = load_vehicle(vehicle)
    fp = vehicle_footprint(prof, res)
    ox, oy = oracle_planner.footprint_grid(prof.rear_overhang_m, prof.front_m, prof.width_m, res)
    assert (fp.x.min(), fp.x.max(), fp.y.min(), fp.y.max()) == pytest.approx((min(ox), max(ox), min(oy), max(oy)),
                                                                              abs=1e-12)


def sweep_one_point(tile, cx, cy, res, x, y, psi=0.0, fp_x=(0.0,), fp_y=(0.0,)):
    """The kernel on one trajectory point (point 1; point 0 is the state and is not swept)."""
    tx, ty, tc, ts = (np.array([[0.0, a]]) for a in (x, y, math.cos(psi), math.sin(psi)))
    index = kernels.tile_index(tile, 3)
    out = np.empty(1), np.empty(1, np.int64), np.empty(1), np.empty(1, np.int64)
    fx, fy = np.array(fp_x, float), np.array(fp_y, float)
    kernels.sweep_candidates(tx, ty, tc, ts, 1, *index, np.zeros(1, np.int64), cx, cy, res, fx, fy, 0.0, 0.0, 1.0,
                             False, 0.5, 1, *out)
    c_max, _, _, status = out
    return float(c_max[0]), int(status[0])


def test_pixel_transform_of_a_hand_picked_point():
    # 10 x 10 tile at 0.5 m centred on (100, 50): B = S = 10 * 0.5 / 2 = 2.5.
    # (101.2, 49.1): col = floor((101.2 - 100 + 2.5) / 0.5) = floor(7.4) = 7;
    #                row = floor((2.5 - (49.1 - 50)) / 0.5) = floor(6.8) = 6.
    assert factories.pixel_of(101.2, 49.1, 100.0, 50.0, 10, 10, 0.5) == (6, 7)
    tile = np.zeros((10, 10), np.float32)
    tile[6, 7] = 0.25
    assert sweep_one_point(tile, 100.0, 50.0, 0.5, 101.2, 49.1) == (0.25, kernels.STATUS_FEASIBLE)
    # The neighbouring cells read 0: (101.6, 49.1) is col 8, (101.2, 49.6) is row 5.
    assert sweep_one_point(tile, 100.0, 50.0, 0.5, 101.6, 49.1)[0] == 0.0
    assert sweep_one_point(tile, 100.0, 50.0, 0.5, 101.2, 49.6)[0] == 0.0


def test_row_zero_is_the_north_edge():
    # (x, y) = (cx, cy + 2.4) is 0.1 m inside the north edge: row floor((2.5 - 2.4) / 0.5) = 0.
    tile = np.zeros((10, 10), np.float32)
    tile[0, 5] = 0.5
    assert sweep_one_point(tile, 0.0, 0.0, 0.5, 0.1, 2.4)[0] == 0.5


def test_off_the_tile_counts_as_an_obstacle():
    tile = np.zeros((10, 10), np.float32)
    # x = 2.6 -> col floor(5.1 / 0.5) = 10 = cols: off the tile -> 1.0, a collision.
    assert sweep_one_point(tile, 0.0, 0.0, 0.5, 2.6, 0.0) == (1.0, kernels.STATUS_COLLISION)
    # y = 2.6 -> row floor(-0.1 / 0.5) = -1: off the north edge.
    assert sweep_one_point(tile, 0.0, 0.0, 0.5, 0.0, 2.6) == (1.0, kernels.STATUS_COLLISION)


def test_nan_cell_counts_as_an_obstacle():
    tile = np.zeros((10, 10), np.float32)
    tile[5, 5] = np.nan
    assert sweep_one_point(tile, 0.0, 0.0, 0.5, 0.1, -0.1) == (1.0, kernels.STATUS_COLLISION)


def test_footprint_cells_are_rotated_to_enu():
    # A sample 1 m ahead of the rear axle at (0.1, 0.1) with psi = 90 deg lands 1 m north, at (0.1, 1.1):
    # row floor((2.5 - 1.1) / 0.5) = floor(2.8) = 2, col floor((0.1 + 2.5) / 0.5) = floor(5.2) = 5.
    tile = np.zeros((10, 10), np.float32)
    tile[2, 5] = 0.75
    c, _ = sweep_one_point(tile, 0.0, 0.0, 0.5, 0.1, 0.1, math.pi / 2, fp_x=(1.0,), fp_y=(0.0,))
    assert c == 0.75
    # A sample 1 m to the left (l_y = 1) with psi = 0 lands at (0.1, 1.1) too: y_w = c_y + l_y.
    c, _ = sweep_one_point(tile, 0.0, 0.0, 0.5, 0.1, 0.1, 0.0, fp_x=(0.0,), fp_y=(1.0,))
    assert c == 0.75


def test_an_edge_cutting_a_cell_corner_reads_that_cell():
    # A body 1.0 m long, 0.2 m wide (x 0..1, y -0.1..0.1) at 45 deg from (0.3, 0.3), on 0.5 m cells centred on
    # (0, 0). Its right edge (y = -0.1) starts at (0.3 + 0.0707, 0.3 - 0.0707) = (0.371, 0.229) and rises at
    # 45 deg: it crosses x = 0.5 at y = 0.358 and y = 0.5 at x = 0.642, so it cuts the corner of the cell
    # x 0.5..1.0, y 0.0..0.5 (row floor((2.5 - 0.5) / 0.5) = 4, col floor((0.5 + 2.5) / 0.5) = 6).
    tile = np.zeros((10, 10), np.float32)
    tile[4, 6] = 1.0
    body = dict(fp_x=(0.0, 1.0), fp_y=(-0.1, 0.1))
    assert sweep_one_point(tile, 0.0, 0.0, 0.5, 0.3, 0.3, math.pi / 4, **body) == (1.0, kernels.STATUS_COLLISION)
    # The 0.5 m sample grid (x 0, 0.5, 1; y +-0.1) misses it: its nearest samples land at (0.371, 0.229), col 5,
    # and (0.724, 0.583), row 3.
    c, s = math.cos(math.pi / 4), math.sin(math.pi / 4)
    for lx, ly in zip(*oracle_planner.footprint_grid(0.0, 1.0, 0.2, 0.5)):
        row = math.floor((2.5 - (0.3 + s * lx + c * ly)) / 0.5)
        col = math.floor((0.3 + c * lx - s * ly + 2.5) / 0.5)
        assert (row, col) != (4, 6)
    # Shifted 0.2 m west, the body clears the cell: nothing read.
    assert sweep_one_point(tile, 0.0, 0.0, 0.5, 0.1, 0.3, math.pi / 4, **body) == (0.0, kernels.STATUS_FEASIBLE)


def sweep_pose(tile, x, y, cos_psi, sin_psi, fp_x, fp_y, column_table=True):
    """The kernel on one pose given by its heading's cos and sin (exact right angles), 1 m cells centred on (0, 0);
    the whole tile indexed, its column table built or not."""
    tx, ty, tc, ts = (np.array([[0.0, a]]) for a in (x, y, cos_psi, sin_psi))
    index = kernels.tile_index(tile, 3)
    index.box[4] = int(column_table)
    out = np.empty(1), np.empty(1, np.int64), np.empty(1), np.empty(1, np.int64)
    kernels.sweep_candidates(tx, ty, tc, ts, 1, *index, np.zeros(1, np.int64), 0.0, 0.0, 1.0, np.array(fp_x, float),
                             np.array(fp_y, float), 0.0, 0.0, 10.0, False, 0.5, 1, *out)
    return float(out[0][0])


@pytest.mark.parametrize("column_table", [True, False])
def test_a_body_on_the_cell_lines_reads_the_same_rule_along_rows_and_along_columns(column_table):
    # 10 x 10 cells of 1 m centred on (0, 0): u = x + 5, v = 5 - y. A body 3 m long (l_x 0..3), 1 m wide.
    body = dict(fp_x=(0.0, 3.0, 3.0, 0.0), fp_y=(-0.5, -0.5, 0.5, 0.5), column_table=column_table)
    # Facing east from (-3, 0.5): u 2..5, v 4..5, every edge on a cell line; swept by its rows, floor(4) = 4 to
    # floor(5) = 5, each from the column of floor(2) = 2 to that of floor(5) = 5 (its edges on u = 5 and v = 5
    # read the cells beyond them, those on u = 2 and v = 4 do not).
    for (row, col), read in {(4, 2): True, (5, 5): True, (4, 5): True, (5, 2): True, (3, 3): False, (4, 1): False,
                             (6, 5): False, (4, 6): False}.items():
        tile = np.zeros((10, 10), np.float32)
        tile[row, col] = 0.6
        assert sweep_pose(tile, -3.0, 0.5, 1.0, 0.0, **body) == (np.float32(0.6) if read else 0.0), (row, col)
    # Facing north from (-2.5, -1): x -3..-2, y -1..2, so u 2..3, v 3..6: 3 rows tall, 1 column wide, swept by
    # its columns, floor(2) = 2 to floor(3) = 3, each from the row of floor(3) = 3 to that of floor(6) = 6.
    for (row, col), read in {(3, 2): True, (6, 3): True, (6, 2): True, (3, 3): True, (2, 2): False, (3, 1): False,
                             (7, 3): False, (4, 4): False}.items():
        tile = np.zeros((10, 10), np.float32)
        tile[row, col] = 0.6
        assert sweep_pose(tile, -2.5, -1.0, 0.0, 1.0, **body) == (np.float32(0.6) if read else 0.0), (row, col)
