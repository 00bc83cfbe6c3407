"""Threat SDF tile: pixel transform (paper VI-A), inflation gradient, disks, static crop.

Its cost per cycle is `steerstack bench threat` (benchmarks/threat_bench.py), not a test.
"""

import numpy as np
import pytest

from common.scenario import Polygon, World
from common.schemas import Header, Obstacle, VehicleState
from common.vehicle import VehicleProfile
from services.threat.core import ThreatCore, TileSpec, cell_centre, cell_of, inflation_cost, stamp_disk

VEHICLE = VehicleProfile(
    name="test", wheelbase_m=2.0, length_m=3.0, width_m=1.0, rear_overhang_m=0.5, track_m=0.8,
    max_steer_rad=0.5, max_steer_rate_radps=0.5, max_speed_mps=3.0, max_reverse_speed_mps=1.0,
    max_accel_mps2=1.0, comfort_decel_mps2=1.0, hard_decel_mps2=2.0,
)


def state(x=0.0, y=0.0, psi=0.0, v=0.0, delta=0.0, seq=0) -> VehicleState:
    return VehicleState(header=Header(vehicle="t", seq=seq, stamp_ns=0), x=x, y=y, psi=psi, v=v, delta=delta)


def test_pixel_transform_hand_worked_cell():
    spec = TileSpec(rows=200, cols=200, resolution_m=0.2)
    # B = S = 20 m. (10.05, 19.95) around centre (10, 20):
    # col = floor((0.05 + 20) / 0.2) = floor(100.25) = 100; row = floor((20 + 0.05) / 0.2) = 100.
    row, col = cell_of(spec, 10.0, 20.0, 10.05, 19.95)
    assert (int(row), int(col)) == (100, 100)
    # The north-west corner cell is (0, 0): x = cx - 19.9, y = cy + 19.9.
    row, col = cell_of(spec, 10.0, 20.0, 10.0 - 19.9, 20.0 + 19.9)
    assert (int(row), int(col)) == (0, 0)
    x, y = cell_centre(spec, 10.0, 20.0, 100, 100)
    assert (float(x), float(y)) == pytest.approx((10.1, 19.9))


def test_inflation_cost_linear_fall_off():
    assert float(inflation_cost(0.0, 0.5)) == 1.0
    assert float(inflation_cost(-0.2, 0.5)) == 1.0
    assert float(inflation_cost(0.2, 0.5)) == pytest.approx(0.6)
    assert float(inflation_cost(0.5, 0.5)) == 0.0
    assert float(inflation_cost(0.1, 0.0)) == 0.0


def test_disk_stamped_where_expected_with_gradient():
    spec = TileSpec(rows=20, cols=20, resolution_m=0.5, inflation_m=1.0)
    tile = np.zeros((20, 20), dtype=np.float32)
    # Disk of 0.5 m at (0.25, 0.25): the centre of cell (row 9, col 10) of the tile around (0, 0).
    stamp_disk(tile, spec, 0.0, 0.0, 0.25, 0.25, 0.5)
    assert tile[9, 10] == 1.0
    assert tile[9, 11] == 1.0  # centre 0.5 m away: on the boundary
    assert tile[9, 12] == pytest.approx(0.5)  # 1.0 m away -> 0.5 m beyond the boundary -> 1 - 0.5/1
    assert tile[9, 13] == 0.0  # 1.5 m away: at the end of the inflation
    assert tile[9 - 2, 10] == pytest.approx(0.5)  # north of it, same distance
    assert tile[0, 0] == 0.0 and tile.dtype == np.float32


def test_disk_off_the_tile_changes_nothing():
    spec = TileSpec(rows=20, cols=20, resolution_m=0.5, inflation_m=1.0)
    tile = np.zeros((20, 20), dtype=np.float32)
    stamp_disk(tile, spec, 0.0, 0.0, 50.0, 0.0, 1.0)
    stamp_disk(tile, spec, 0.0, 0.0, -1e300, 1e300, 1.0)  # far beyond any cell index: still nothing
    assert not tile.any()


def test_tile_far_off_the_raster_is_all_occupied():
    spec = TileSpec(rows=20, cols=20, resolution_m=0.5, inflation_m=1.0)
    core = ThreatCore.from_world(World(bounds=(0.0, 0.0, 20.0, 20.0)), VEHICLE, spec)
    assert (core.tile(state(x=1e12, y=-1e12), []) == 1.0).all()


def test_static_wall_gradient_and_outside_bounds():
    wall = Polygon(points=[(10.0, 0.0), (12.0, 0.0), (12.0, 20.0), (10.0, 20.0)])
    spec = TileSpec(rows=20, cols=20, resolution_m=0.5, inflation_m=1.0)
    core = ThreatCore.from_world(World(bounds=(0.0, 0.0, 20.0, 20.0), polygons=[wall]), VEHICLE, spec)
    tile = core.tile(state(x=8.0, y=10.0), [])
    # Row 9 has centre y = 10.25. Col 13 centre x = 9.75: 0.5 m from the wall's first cell centre
    # (10.25), minus half a cell = 0.25 m -> 0.75. Col 12 (9.25): 1.0 - 0.25 = 0.75 m -> 0.25.
    assert tile[9, 13] == pytest.approx(0.75)
    assert tile[9, 12] == pytest.approx(0.25)
    assert tile[9, 11] == 0.0
    assert tile[9, 14] == 1.0
    west = core.tile(state(x=1.0, y=10.0), [])
    assert west[9, 0] == 1.0  # x = -3.75: off the raster
    assert west[9, 7] == 1.0  # x = -0.25: the occupied border outside the bounds
    assert west[9, 8] == pytest.approx(0.75)  # x = 0.25: 0.5 m from the border cell centre


def test_dynamic_disk_adds_to_the_static_tile():
    spec = TileSpec(rows=20, cols=20, resolution_m=0.5, inflation_m=1.0)
    core = ThreatCore.from_world(World(bounds=(-50.0, -50.0, 50.0, 50.0)), VEHICLE, spec)
    tile = core.tile(state(), [Obstacle(id="p", kind="pedestrian", x=0.25, y=0.25, radius_m=0.5)])
    assert tile[9, 10] == 1.0 and tile[9, 12] == pytest.approx(0.5)
    assert tile.shape == (20, 20)

