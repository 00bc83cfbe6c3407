"""Shared test builders for the local planner: paths, tiles, states, params, inputs.

Paths go through `path_from_lists` (the core's own constructor); tiles are
painted in ENU coordinates with the paper's VI-A pixel transform
(col = floor((x - cx + B)/r), row = floor((S - (y - cy))/r), B = cols r/2,
S = rows r/2, row 0 = north edge), written out here so a test never needs
the code under test to place an obstacle.
"""

from __future__ import annotations

from pathlib import Path

import math

import numpy as np

from services.local_planner.core import (
    PathIn,
    PlannerInputs,
    ThreatIn,
    TileIn,
    VehicleStateIn,
    load_params,
    path_from_lists,
)

# -- paths ------------------------------------------------------------------


def _path(x, y, psi, kappa, direction, *, v_max: float = 2.0, route_id: str = "r", revision: int = 0,
          segment_id=None) -> PathIn:
    n = len(x)
    seg = np.zeros(n, int) if segment_id is None else segment_id
    return path_from_lists(route_id, revision, x, y, psi, np.full(n, v_max), kappa, direction, seg)


def straight_path(length_m: float = 20.0, spacing_m: float = 0.25, *, x0: float = 0.0, y0: float = 0.0,
                  heading: float = 0.0, v_max: float = 2.0, route_id: str = "straight", revision: int = 0) -> PathIn:
    """Forward along `heading` from (x0, y0); body heading = travel heading, kappa = 0."""
    n = int(round(length_m / spacing_m)) + 1
    s = np.arange(n) * spacing_m
    return _path(x0 + s * math.cos(heading), y0 + s * math.sin(heading), np.full(n, heading), np.zeros(n),
                 np.ones(n, int), v_max=v_max, route_id=route_id, revision=revision)


def arc_path(radius_m: float, sweep_rad: float, spacing_m: float = 0.25, *, v_max: float = 2.0,
             route_id: str = "arc") -> PathIn:
    """Forward from the origin heading east on a circle of radius_m: left for sweep > 0, right for < 0."""
    n = max(2, int(math.ceil(abs(radius_m * sweep_rad) / spacing_m)) + 1)
    th = np.linspace(0.0, sweep_rad, n)  # heading along the arc
    sign = 1.0 if sweep_rad >= 0 else -1.0
    x = radius_m * np.abs(np.sin(th))
    y = sign * radius_m * (1.0 - np.cos(th))
    return _path(x, y, th, np.full(n, sign / radius_m), np.ones(n, int), v_max=v_max, route_id=route_id)


def curved_path(length_m: float = 30.0, spacing_m: float = 0.25, amplitude_m: float = 1.5,
                wavelength_m: float = 40.0, *, v_max: float = 2.0, route_id: str = "curved") -> PathIn:
    """Forward along y = A sin(2 pi x / lambda) with analytic heading and curvature."""
    n = int(round(length_m / spacing_m)) + 1
    x = np.arange(n) * spacing_m
    k = 2.0 * math.pi / wavelength_m
    y = amplitude_m * np.sin(k * x)
    dy = amplitude_m * k * np.cos(k * x)
    ddy = -amplitude_m * k * k * np.sin(k * x)
    psi = np.arctan(dy)
    kappa = ddy / (1.0 + dy * dy) ** 1.5
    return _path(x, y, psi, kappa, np.ones(n, int), v_max=v_max, route_id=route_id)


def u_turn_path(leg_m: float = 8.0, radius_m: float = 2.0, spacing_m: float = 0.25, *, v_max: float = 1.5,
                route_id: str = "uturn") -> PathIn:
    """East along y = 0, a left half circle, then west along y = 2 radius."""
    n_leg = int(round(leg_m / spacing_m))
    x1 = np.arange(n_leg) * spacing_m
    n_arc = max(4, int(math.ceil(math.pi * radius_m / spacing_m)))
    th = np.linspace(0.0, math.pi, n_arc + 1)
    xa = leg_m + radius_m * np.sin(th)
    ya = radius_m * (1.0 - np.cos(th))
    x2 = leg_m - np.arange(1, n_leg + 1) * spacing_m
    x = np.concatenate((x1, xa, x2))
    y = np.concatenate((np.zeros(n_leg), ya, np.full(n_leg, 2.0 * radius_m)))
    psi = np.concatenate((np.zeros(n_leg), th, np.full(n_leg, math.pi)))
    kappa = np.concatenate((np.zeros(n_leg), np.full(n_arc + 1, 1.0 / radius_m), np.zeros(n_leg)))
    return _path(x, y, psi, kappa, np.ones(x.shape[0], int), v_max=v_max, route_id=route_id)


def reverse_path(length_m: float = 10.0, spacing_m: float = 0.25, *, x0: float = 0.0, v_max: float = 0.5,
                 route_id: str = "reverse") -> PathIn:
    """Reverse westward from (x0, 0): travel heading pi, body heading psi = 0 (flipped), direction -1."""
    n = int(round(length_m / spacing_m)) + 1
    x = x0 - np.arange(n) * spacing_m
    return _path(x, np.zeros(n), np.zeros(n), np.zeros(n), -np.ones(n, int), v_max=v_max, route_id=route_id)


def cusp_path(forward_m: float = 5.0, reverse_m: float = 4.0, spacing_m: float = 0.25, *, v_max: float = 1.0,
              route_id: str = "cusp") -> PathIn:
    """Forward east to x = forward_m, then reverse back west; body heading 0 throughout.

    The reverse segment starts on the cusp waypoint (duplicated), segment ids 0 and 1.
    """
    nf = int(round(forward_m / spacing_m)) + 1
    nr = int(round(reverse_m / spacing_m)) + 1
    xf = np.arange(nf) * spacing_m
    xr = forward_m - np.arange(nr) * spacing_m
    x = np.concatenate((xf, xr))
    n = x.shape[0]
    direction = np.concatenate((np.ones(nf, int), -np.ones(nr, int)))
    seg = np.concatenate((np.zeros(nf, int), np.ones(nr, int)))
    return _path(x, np.zeros(n), np.zeros(n), np.zeros(n), direction, v_max=v_max, route_id=route_id,
                 segment_id=seg)


# -- tiles ------------------------------------------------------------------


def pixel_of(x: float, y: float, cx: float, cy: float, rows: int, cols: int, res: float) -> tuple[int, int]:
    """(row, col) of an ENU point, paper VI-A."""
    half_w = cols * res / 2.0  # B
    half_h = rows * res / 2.0  # S
    return math.floor((half_h - (y - cy)) / res), math.floor((x - cx + half_w) / res)


def empty_tile(rows: int = 200, cols: int = 200, res: float = 0.2, cx: float = 0.0, cy: float = 0.0) -> TileIn:
    return TileIn(np.zeros((rows, cols), np.float32), center_x=cx, center_y=cy, resolution_m=res)


def paint_rect(tile: TileIn, x0: float, y0: float, x1: float, y1: float, value: float = 1.0) -> TileIn:
    """Set every cell the ENU rectangle [x0, x1] x [y0, y1] overlaps to `value` (max with what is there)."""
    rows, cols = tile.data.shape
    r_top, c_left = pixel_of(x0, y1, tile.center_x, tile.center_y, rows, cols, tile.resolution_m)
    r_bot, c_right = pixel_of(x1, y0, tile.center_x, tile.center_y, rows, cols, tile.resolution_m)
    r_a, r_b = max(r_top, 0), min(r_bot, rows - 1)
    c_a, c_b = max(c_left, 0), min(c_right, cols - 1)
    if r_a <= r_b and c_a <= c_b:
        block = tile.data[r_a : r_b + 1, c_a : c_b + 1]
        np.maximum(block, np.float32(value), out=block)
    return tile


def inflate(tile: TileIn, radius_m: float) -> TileIn:
    """Add a linear proximity gradient 1 - d/radius around cells at 1.0, in place (never lowers a cell)."""
    res = tile.resolution_m
    occ = tile.data >= 1.0
    reach = int(math.ceil(radius_m / res))
    rows, cols = occ.shape
    grad = np.zeros(occ.shape, np.float32)
    for dr in range(-reach, reach + 1):
        for dc in range(-reach, reach + 1):
            value = np.float32(max(0.0, 1.0 - math.hypot(dr, dc) * res / radius_m))
            if value <= 0.0:
                continue
            src = occ[max(0, -dr) : rows - max(0, dr), max(0, -dc) : cols - max(0, dc)]
            dst = grad[max(0, dr) : rows - max(0, -dr), max(0, dc) : cols - max(0, -dc)]
            np.maximum(dst, np.where(src, value, np.float32(0.0)), out=dst)
    np.maximum(tile.data, grad, out=tile.data)
    return tile


class WorldMap:
    """A world-fixed grid (north-west corner x_min, y_max) painted and inflated once; `tile_at` cuts the
    vehicle-centred tile a threat service would send, its centre snapped to the grid (< res/2 away)."""

    def __init__(self, rects, x_min: float, y_min: float, x_max: float, y_max: float, res: float,
                 inflation_m: float = 0.0) -> None:
        rows, cols = int(math.ceil((y_max - y_min) / res)), int(math.ceil((x_max - x_min) / res))
        self.x_min, self.y_max, self.res = x_min, y_max, res
        # As a tile centred on the grid's own centre, painting uses the same VI-A transform.
        grid = TileIn(np.zeros((rows, cols), np.float32), center_x=x_min + cols * res / 2.0,
                      center_y=y_max - rows * res / 2.0, resolution_m=res)
        for r in rects:
            paint_rect(grid, *r)
        if inflation_m > 0.0:
            inflate(grid, inflation_m)
        self.grid = grid

    def tile_at(self, x: float, y: float, rows: int = 200, cols: int = 200) -> TileIn:
        c0 = int(round((x - self.x_min) / self.res)) - cols // 2
        r0 = int(round((self.y_max - y) / self.res)) - rows // 2
        data = np.ones((rows, cols), np.float32)  # beyond the map: unknown
        g = self.grid.data
        ra, rb = max(r0, 0), min(r0 + rows, g.shape[0])
        ca, cb = max(c0, 0), min(c0 + cols, g.shape[1])
        if ra < rb and ca < cb:
            data[ra - r0 : rb - r0, ca - c0 : cb - c0] = g[ra:rb, ca:cb]
        cx = self.x_min + (c0 + cols / 2.0) * self.res
        cy = self.y_max - (r0 + rows / 2.0) * self.res
        return TileIn(data, center_x=cx, center_y=cy, resolution_m=self.res)


# -- states, params, inputs ---------------------------------------------------


def state(x: float = 0.0, y: float = 0.0, psi: float = 0.0, v: float = 0.0, delta: float = 0.0) -> VehicleStateIn:
    return VehicleStateIn(x=float(x), y=float(y), psi=float(psi), v=float(v), delta=float(delta))


def params(vehicle: str = "warehouse_amr", context: str = "open_area_following", *, optimizer: dict | None = None,
           **context_overrides):
    return load_params(vehicle, context, context_overrides=context_overrides or None,
                       optimizer_overrides=optimizer)


def world_tile(rects, cx: float, cy: float, rows: int = 200, cols: int = 200, res: float = 0.2) -> TileIn:
    """A vehicle-centred tile (centre cx, cy) of world-fixed rectangles (x0, y0, x1, y1[, value])."""
    t = empty_tile(rows, cols, res, cx, cy)
    for r in rects:
        paint_rect(t, *r)
    return t


def aisle_rects(width_m: float = 2.0, wall_m: float = 0.3, x0: float = -50.0, x1: float = 50.0,
                y_centre: float = 0.0) -> list[tuple[float, float, float, float]]:
    """Walls of an east-west aisle of free width width_m, as world rectangles for `world_tile`."""
    h = width_m / 2.0
    return [(x0, y_centre + h, x1, y_centre + h + wall_m), (x0, y_centre - h - wall_m, x1, y_centre - h)]


def inputs(st: VehicleStateIn | None, path: PathIn | None, tile: TileIn | None = None, *,
           threat: ThreatIn | None = None, emergency: bool = False, active: bool = True) -> PlannerInputs:
    return PlannerInputs(state=st, path=path, tile=tile, threat=threat or ThreatIn(), active=active,
                         emergency=emergency)


# --- scenarios -----------------------------------------------------------------

CONTRACT_SCENARIO_TOML = """\
name = "contract_yard"
vehicle = "golf_cart"
sdf_resolution_m = 0.2
sdf_size_cells = 100
inflation_m = 0.5

[world]
bounds = [-20.0, -20.0, 40.0, 20.0]

[[world.polygons]]
points = [[10.0, 3.0], [12.0, 3.0], [12.0, 5.0], [10.0, 5.0]]

[[world.circles]]
x = 20.0
y = -4.0
radius_m = 1.0

[start]
x = 0.0
y = 0.0
psi = 0.0

[mission]
waypoints = [[15.0, 0.0], [15.0, 10.0]]
"""


def write_contract_scenario(directory: Path) -> Path:
    """A small golf-cart yard for service contract tests."""
    path = directory / "contract_yard.toml"
    path.write_text(CONTRACT_SCENARIO_TOML)
    return path


def amr_drive_toml(name: str, *, length: float, end_y: float = 0.0, limit_s: float = 30.0,
                   bounds: tuple[float, float, float, float] = (-1.0, -1.5, 12.0, 1.5), extra: str = "",
                   noise: str = "none", criteria: str = "") -> str:
    """A short warehouse-AMR scenario: from the origin to (length, end_y), heading east, in `bounds`; `extra`
    adds world tables, `criteria` a [criteria] `what` (the file then joins a suite)."""
    text = f"""
name = "{name}"
vehicle = "warehouse_amr"
time_limit_s = {limit_s}
sdf_resolution_m = 0.05
sdf_size_cells = 200
inflation_m = 0.3

[world]
bounds = [{bounds[0]}, {bounds[1]}, {bounds[2]}, {bounds[3]}]
{extra}
[start]
x = 0.0
y = 0.0
psi = 0.0

[mission]
waypoints = [[0.0, 0.0], [{length}, {end_y}, 0.0]]
context = "precision_arrival"

[noise]
profile = "{noise}"
"""
    return text + (f'\n[criteria]\nwhat = "{criteria}"\n' if criteria else "")
