"""Footprint sample grid (paper VI-B) and the VI-A pixel transform, by hand."""

import math

import numpy as np
import pytest

from common.vehicle import load_vehicle
from services.local_planner.core import kernels
from services.local_planner.core.footprint import edge_samples, rectangle_footprint, vehicle_footprint
from tests import factories, oracle_planner


def test_paper_case_1_2_by_0_8_at_0_2_is_35_samples():
    # 1.2 m / 0.2 m = 6 gaps -> 7 points; 0.8 / 0.2 = 4 gaps -> 5 points; 7 x 5 = 35.
    fp = rectangle_footprint(0.15, 1.05, 0.8, 0.2)
    assert fp.n == 35
    xs = sorted(set(np.round(fp.x, 12)))
    ys = sorted(set(np.round(fp.y, 12)))
    assert xs == pytest.approx([-0.15, 0.05, 0.25, 0.45, 0.65, 0.85, 1.05])
    assert ys == pytest.approx([-0.4, -0.2, 0.0, 0.2, 0.4])


def test_enclosing_disk():
    # Centre half way between the bumpers: (1.05 - 0.15) / 2 = 0.45; radius to a corner hypot(0.6, 0.4).
    fp = rectangle_footprint(0.15, 1.05, 0.8, 0.2)
    assert (fp.cx, fp.cy) == pytest.approx((0.45, 0.0))
    assert fp.radius == pytest.approx(math.hypot(0.6, 0.4))


def test_warehouse_amr_at_5_cm():
    # 0.8 m / 0.05 = 16 gaps -> 17; 0.6 / 0.05 = 12 gaps -> 13; 221 samples; rear bumper at -0.15.
    fp = vehicle_footprint(load_vehicle("warehouse_amr"), 0.05)
    assert fp.n == 17 * 13
    assert fp.x.min() == pytest.approx(-0.15) and fp.x.max() == pytest.approx(0.65)
    assert fp.y.min() == pytest.approx(-0.3) and fp.y.max() == pytest.approx(0.3)


def test_edges_included_when_the_span_is_not_a_multiple_of_the_spacing():
    # 1.0 m at 0.3 m: ceil(3.33) = 4 gaps of 0.25 m -> 5 points, both edges.
    assert edge_samples(0.0, 1.0, 0.3).tolist() == pytest.approx([0.0, 0.25, 0.5, 0.75, 1.0])


@pytest.mark.parametrize("vehicle", ["tractor", "golf_cart", "utility_truck", "warehouse_amr", "parking_robot"])
@pytest.mark.parametrize("res", [0.05, 0.1, 0.2, 0.3])
def test_same_grid_as_the_oracle(vehicle, res):
    prof = load_vehicle(vehicle)
    fp = vehicle_footprint(prof, res)
    ox, oy = oracle_planner.footprint_grid(prof.rear_overhang_m, prof.front_m, prof.width_m, res)
    assert fp.n == len(ox)
    assert np.max(np.abs(fp.x - ox)) < 1e-12
    assert np.max(np.abs(fp.y - oy)) < 1e-12


def sweep_one_point(tile, cx, cy, res, x, y, psi=0.0, fp_x=(0.0,), fp_y=(0.0,)):
    """The kernel on one trajectory point (point 1; point 0 is the state and is not swept)."""
    tx, ty, tpsi = (np.array([[0.0, a]]) for a in (x, y, psi))
    sat = np.empty((tile.shape[0] + 1, tile.shape[1] + 1), np.int32)
    kernels.free_cell_integral(tile, sat)
    out = np.empty(1), np.empty(1, np.int64), np.empty(1), np.empty(1, np.int64)
    fx, fy = np.array(fp_x, float), np.array(fp_y, float)
    kernels.sweep_candidates(tx, ty, tpsi, 1, tile, sat, cx, cy, res, fx, fy, 0.0, 0.0, 1.0, False, 0.5, *out)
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
