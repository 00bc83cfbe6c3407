"""The line-by-line sweep (kernels.sweep_candidates over a kernels.TileIndex: rows, or columns for a steep pose)
against the oracle's cell-by-cell one.

Tiles with random blobs, gradients, NaN and 1.0 cells; tile centres anywhere; poses scattered over the tile
and past its edges, some on exact cell lines and right angles, some repeated to the end (a rollout at rest);
several bodies (down to a point) and resolutions. The kernel runs with the row-max table at the footprint's
levels, with more, and as a bare tile (one level), each with the free-window shortcut on and off, over the
whole tile's index and over that of a random window of it (the cells outside a window are read from the tile
itself): status, i_max, c_max and C_obs must equal the oracle's bit for bit every time. Then what the cells
are: every cell the body overlaps is read (a single obstacle cell collides exactly when the body overlaps it,
up to a rounding margin), and never fewer than the paper's sample grid reads. The steep poses apart too: bodies
within 23 deg of north or south, facing either way, on tall and wide tiles (a vehicle reversing into a bay,
where a pose spans the most rows: it is read by columns), over windows with and without the column table.
"""

from __future__ import annotations

import math

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from services.local_planner.core import kernels
from services.local_planner.core.footprint import rectangle_footprint
from tests import oracle_planner as oracle

SETTINGS = settings(max_examples=80, deadline=None, suppress_health_check=[HealthCheck.too_slow])
RIGHT_ANGLES = [0.0, math.pi / 2, math.pi, -math.pi / 2, math.pi / 4]
STEEP_LO, STEEP_HI = math.radians(67.0), math.radians(113.0)  # |heading| of a steep pose [rad]
STEEP_ANGLES = [math.pi / 2, -math.pi / 2, math.atan2(3.0, 1.0), -math.atan2(3.0, -1.0), math.radians(67.0)]


@st.composite
def tiles(draw, shape=None):
    res = draw(st.sampled_from([0.05, 0.1, 0.2, 0.25, 0.5]))
    rows, cols = draw(shape if shape is not None else st.tuples(st.integers(3, 48), st.integers(3, 48)))
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    tile = np.zeros((rows, cols), np.float32)
    for _ in range(draw(st.integers(0, 6))):  # blobs: solid, a gradient value, or nearly solid
        r0, c0 = int(rng.integers(0, rows)), int(rng.integers(0, cols))
        h, w = int(rng.integers(1, max(2, rows // 3))), int(rng.integers(1, max(2, cols // 3)))
        tile[r0 : r0 + h, c0 : c0 + w] = np.float32(rng.choice([1.0, rng.uniform(0.0, 1.0), 0.999999]))
    for _ in range(draw(st.integers(0, 5))):
        tile[int(rng.integers(0, rows)), int(rng.integers(0, cols))] = rng.choice([np.nan, 1.0, 0.999999, 1e-7])
    if draw(st.booleans()):  # a haze everywhere: the mean-cost branch and the row maxima both busy
        haze = rng.uniform(0.0, 0.4, (rows, cols)).astype(np.float32)
        tile = np.where(np.isnan(tile), tile, np.maximum(tile, haze)).astype(np.float32)
    cx, cy = draw(st.floats(-100.0, 100.0)), draw(st.floats(-100.0, 100.0))
    return tile, res, cx, cy, rng


TALL = st.tuples(st.integers(24, 64), st.integers(8, 24))  # rows, cols


@st.composite
def sweep_scenes(draw, steep: bool = False):
    """A sweep case. `steep`: the bodies (up to 40 cells long) along a tall tile's columns, every heading
    within 23 deg of north or south, facing either way (67-113 deg and -67..-113 deg: a pose spans many rows
    and few columns, like a vehicle reversing into a bay), or, the tile transposed, along a wide tile's rows
    within 23 deg of east or west (few rows, long intervals); the poses on the tile's inner half."""
    flat = steep and draw(st.booleans())
    tile, res, cx, cy, rng = draw(tiles(TALL if steep else None))
    if flat:
        tile = np.ascontiguousarray(tile.T)
    rows, cols = tile.shape
    half_w, half_h = cols * res / 2.0, rows * res / 2.0
    # Body sizes in cells (0 = a degenerate edge or a point).
    rear, front, width = (draw(st.integers(0, n)) * res * draw(st.sampled_from([1.0, 0.37, 1.13]))
                          for n in ((10, 30, 10) if steep else (6, 14, 10)))
    fp = rectangle_footprint(rear, front, width, res)
    n_c, n_steps = draw(st.integers(1, 5)), draw(st.integers(1, 12))
    # Poses over the tile and up to a body length past its edges (steep: a quarter of its short side in from them).
    margin = -min(half_w, half_h) / 2.0 if steep else rear + front + 2 * res
    tx = cx + rng.uniform(-half_w - margin, half_w + margin, (n_c, n_steps + 1))
    ty = cy + rng.uniform(-half_h - margin, half_h + margin, (n_c, n_steps + 1))
    if steep:
        tpsi = rng.choice([-1.0, 1.0], (n_c, n_steps + 1)) * rng.uniform(STEEP_LO, STEEP_HI, (n_c, n_steps + 1))
        if flat:
            tpsi = tpsi - math.pi / 2  # within 23 deg of east or west
    else:
        tpsi = rng.uniform(-math.pi, math.pi, (n_c, n_steps + 1))
    if draw(st.booleans()):  # exact cell lines and right angles: the boundary cases of the row rule
        tx = cx - half_w + res * np.round((tx - cx + half_w) / res)
        ty = cy - half_h + res * np.round((ty - cy + half_h) / res)
        tpsi = rng.choice(STEEP_ANGLES if steep else RIGHT_ANGLES, (n_c, n_steps + 1)) - (math.pi / 2 if flat else 0.0)
    if draw(st.booleans()):  # at rest from some point on: the pose repeats to the end (the sweep reuses its c_k)
        k = draw(st.integers(1, n_steps))
        for a in (tx, ty, tpsi):
            a[:, k:] = a[:, k : k + 1]
    peak = draw(st.sampled_from([0.0, 0.3, 0.5, 1.0]))
    return dict(tile=tile, res=res, cx=cx, cy=cy, fp=fp, tx=tx, ty=ty, tpsi=tpsi, n_steps=n_steps, peak=peak)


def trig(tpsi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """cos and sin of every heading by math.cos / math.sin, as the oracle takes them."""
    c = np.array([[math.cos(a) for a in row] for row in tpsi.tolist()]).reshape(tpsi.shape)
    s = np.array([[math.sin(a) for a in row] for row in tpsi.tolist()]).reshape(tpsi.shape)
    return c, s


def run_kernel(c, levels: int, shortcut: bool, box: tuple | None = None):
    """The sweep over the whole tile's index at `levels` (1: the bare tile as a one-level table), or over the
    index of the window `box` (r0, c0, n_rows, n_cols, column table built or not) only."""
    tile = np.ascontiguousarray(c["tile"])
    if box is None:
        index = kernels.tile_index(tile, levels)
    else:
        index = kernels.empty_index(kernels.as_stack(tile), levels)
        index.box[:] = box
        kernels.index_box(index.tiles, 0, 1, index.sat, index.row_max, index.col_max, index.box)
    n_c = c["tx"].shape[0]
    out = np.empty(n_c), np.empty(n_c, np.int64), np.empty(n_c), np.empty(n_c, np.int64)
    fp = c["fp"]
    kernels.sweep_candidates(c["tx"], c["ty"], *trig(c["tpsi"]), c["n_steps"], *index,
                             np.zeros(c["n_steps"], np.int64), float(c["cx"]), float(c["cy"]), float(c["res"]), fp.x,
                             fp.y, fp.cx, fp.cy, fp.radius, shortcut, float(c["peak"]), 1, *out)
    return out


@st.composite
def windows(draw, rows: int, cols: int) -> tuple[int, int, int, int, int]:
    """A window of a rows x cols tile: anywhere, down to one cell, or empty; its column table built or not (the
    steep poses then read their columns from the tile)."""
    r0, c0 = draw(st.integers(0, rows)), draw(st.integers(0, cols))
    return r0, c0, draw(st.integers(0, rows - r0)), draw(st.integers(0, cols - c0)), draw(st.integers(0, 1))


@SETTINGS
@given(sweep_scenes(), st.data())
def test_row_sweep_equals_the_oracle_bit_for_bit(c, data):
    assert_sweep_equals_the_oracle(c, data)


@SETTINGS
@given(sweep_scenes(steep=True), st.data())
def test_steep_poses_equal_the_oracle_bit_for_bit(c, data):
    """Bodies along the columns, facing north or south (where a pose spans the most rows per column), on tall
    and wide tiles: the same bits as the oracle, each table depth, shortcut on and off, any window."""
    assert_sweep_equals_the_oracle(c, data)


def assert_sweep_equals_the_oracle(c, data):
    cells = c["tile"].tolist()
    fp_x, fp_y = c["fp"].x.tolist(), c["fp"].y.tolist()
    expected = [oracle.sweep(c["tx"][i].tolist(), c["ty"][i].tolist(), c["tpsi"][i].tolist(), cells, c["cx"],
                             c["cy"], c["res"], fp_x, fp_y, c["peak"]) for i in range(c["tx"].shape[0])]
    box = data.draw(windows(*c["tile"].shape))
    for levels in (1, c["fp"].levels, c["fp"].levels + 2):
        for shortcut in (False, True):
            for window in (None, box):
                c_max, i_max, c_obs, status = run_kernel(c, levels, shortcut, window)
                for i, o in enumerate(expected):
                    assert (status[i], i_max[i], c_max[i]) == (o.status, o.i_max, o.c_max), (levels, shortcut, window)
                    if o.status == oracle.FEASIBLE:
                        assert c_obs[i] == o.c_obs


@SETTINGS
@given(tiles(), st.integers(1, 7))
def test_row_max_table_holds_the_maxima_of_every_power_of_two_span(t, levels):
    tile, _, _, _, _ = t
    rows, cols = tile.shape
    index = kernels.tile_index(np.ascontiguousarray(tile), levels)
    row_max, sat = index.row_max[0], index.sat[0]
    clean = np.where(np.isnan(tile), np.float32(1.0), tile)
    busy = ~(tile == 0.0)
    kept = busy.any(axis=1)  # the rows the sweep reads: the others are all 0.0, by the free-cell integral
    assert np.array_equal(row_max[:rows][kept], tile[kept], equal_nan=True)  # level 0 is the tile itself
    for k in range(1, levels):
        w = 1 << k
        for c in range(cols - w + 1):
            assert np.array_equal(row_max[k * rows : (k + 1) * rows, c][kept], clean[kept, c : c + w].max(axis=1))
    assert sat[1:, 1:].tolist() == busy.cumsum(0).cumsum(1).tolist() and not sat[0].any() and not sat[:, 0].any()


@SETTINGS
@given(tiles(), st.integers(1, 7))
def test_column_max_table_holds_the_maxima_of_every_power_of_two_span(t, levels):
    """The steep poses' table: the row table's, of the tile's columns (window column q at k * cols + q)."""
    tile, _, _, _, _ = t
    rows, cols = tile.shape
    col_max = kernels.tile_index(np.ascontiguousarray(tile), levels).col_max[0]
    clean = np.where(np.isnan(tile), np.float32(1.0), tile)
    kept = (~(tile == 0.0)).any(axis=0)  # the columns the sweep reads
    assert np.array_equal(col_max[:cols][kept], tile.T[kept], equal_nan=True)
    for k in range(1, levels):
        w = 1 << k
        for r in range(rows - w + 1):
            assert np.array_equal(col_max[k * cols : (k + 1) * cols, r][kept], clean[r : r + w, kept].max(axis=0))


def separation(a: np.ndarray, b: np.ndarray) -> float:
    """Signed distance between two convex polygons along the separating axes: > 0 apart, < 0 overlapping."""
    gap = -math.inf
    for poly in (a, b):
        for j in range(len(poly)):
            ex, ey = poly[(j + 1) % len(poly)] - poly[j]
            norm = math.hypot(ex, ey)
            if norm == 0.0:
                continue
            axis = np.array([-ey, ex]) / norm
            pa, pb = a @ axis, b @ axis
            gap = max(gap, pb.min() - pa.max(), pa.min() - pb.max())
    return gap


@st.composite
def single_obstacles(draw):
    res = draw(st.sampled_from([0.05, 0.1, 0.2, 0.5]))
    n = 48  # the body (at most 13.4 cells from the rear axle) stays on the tile: off it reads 1.0
    rear, front, width = (draw(st.floats(0.0, 1.0)) * n * res / 4 for _ in range(3))
    fp = rectangle_footprint(rear, front, max(width, res / 4), res)
    half = n * res / 2.0
    cx, cy = draw(st.floats(-50.0, 50.0)), draw(st.floats(-50.0, 50.0))
    x = cx + draw(st.floats(-half / 4, half / 4))
    y = cy + draw(st.floats(-half / 4, half / 4))
    psi = draw(st.floats(-math.pi, math.pi))
    return res, n, fp, cx, cy, x, y, psi, draw(st.integers(0, n - 1)), draw(st.integers(0, n - 1))


@settings(max_examples=300, deadline=None)
@given(single_obstacles())
def test_a_single_obstacle_cell_collides_exactly_when_the_body_overlaps_it(case):
    res, n, fp, cx, cy, x, y, psi, r, col = case
    tile = np.zeros((n, n), np.float32)
    tile[r, col] = 1.0
    c_max, _, _, status = run_kernel(dict(tile=tile, res=res, cx=cx, cy=cy, fp=fp, tx=np.full((1, 2), x),
                                          ty=np.full((1, 2), y), tpsi=np.full((1, 2), psi), n_steps=1, peak=0.5),
                                     fp.levels, True)
    c, s = math.cos(psi), math.sin(psi)
    body = np.array([[x + c * lx - s * ly, y + s * lx + c * ly] for lx, ly in zip(fp.x, fp.y)])
    x0, y1 = cx - n * res / 2 + col * res, cy + n * res / 2 - r * res  # the cell's west and north edges
    cell = np.array([[x0, y1 - res], [x0 + res, y1 - res], [x0 + res, y1], [x0, y1]])
    gap = separation(body, cell)
    if gap < -1e-9:
        assert status[0] == kernels.STATUS_COLLISION  # the body overlaps the cell: it is read
    elif gap > 1e-9:
        assert status[0] == kernels.STATUS_FEASIBLE and c_max[0] == 0.0  # clear of it: not read


def sample_grid_cost(cells, cx, cy, res, x, y, psi, grid_x, grid_y) -> float:
    """The paper's VI-B reading: the maximum over the cells under the sample points (VI-A transform)."""
    half_w, half_h = len(cells[0]) * res / 2.0, len(cells) * res / 2.0
    c, s = math.cos(psi), math.sin(psi)
    return max(oracle.cell(cells, math.floor((half_h - (y + s * lx + c * ly - cy)) / res),
                           math.floor((x + c * lx - s * ly - cx + half_w) / res)) for lx, ly in zip(grid_x, grid_y))


@SETTINGS
@given(sweep_scenes())
def test_never_fewer_cells_than_the_sample_grid(c):
    """Each pose's c_k is at least the sample grid's: every sample lies in the body."""
    cells, res, fp = c["tile"].tolist(), c["res"], c["fp"]
    grid_x, grid_y = oracle.footprint_grid(-float(fp.x.min()), float(fp.x.max()), float(fp.y.max() - fp.y.min()), res)
    for i in range(c["tx"].shape[0]):
        for k in range(1, c["n_steps"] + 1):
            x, y, psi = float(c["tx"][i, k]), float(c["ty"][i, k]), float(c["tpsi"][i, k])
            if psi in RIGHT_ANGLES:
                continue  # a sample exactly on a cell line may round to either side of it
            body = oracle.point_cost(cells, c["cx"], c["cy"], res, x, y, psi, fp.x.tolist(), fp.y.tolist())
            assert body >= sample_grid_cost(cells, c["cx"], c["cy"], res, x, y, psi, grid_x, grid_y)


@SETTINGS
@given(sweep_scenes(), st.integers(2, 4))
def test_grouped_sweep_answers_which_group_first_has_no_free_member(c, group):
    """The blockage search's question (core/blockage.py): with the candidates in groups, each swept candidate
    reads as without groups, the first group with no collision-free member is the same, and what the question
    does not need (a group's members after its first free one, everything after that first group) is skipped."""
    tile = np.ascontiguousarray(c["tile"])
    fp = c["fp"]

    def sweep(g):
        n_c = c["tx"].shape[0]
        out = np.empty(n_c), np.empty(n_c, np.int64), np.empty(n_c), np.empty(n_c, np.int64)
        kernels.sweep_candidates(c["tx"], c["ty"], *trig(c["tpsi"]), c["n_steps"], *kernels.tile_index(tile, fp.levels),
                                 np.zeros(c["n_steps"], np.int64), float(c["cx"]), float(c["cy"]), float(c["res"]),
                                 fp.x, fp.y, fp.cx, fp.cy, fp.radius, True, float(c["peak"]), g, *out)
        return out[3]

    plain, grouped = sweep(1), sweep(group)
    swept = grouped != kernels.STATUS_SKIPPED
    assert np.array_equal(grouped[swept], plain[swept])
    groups = [range(lo, min(lo + group, plain.shape[0])) for lo in range(0, plain.shape[0], group)]
    first = next((j for j, g in enumerate(groups) if all(plain[i] != kernels.STATUS_FEASIBLE for i in g)), None)
    for j, g in enumerate(groups):
        if first is not None and j > first:
            assert all(grouped[i] == kernels.STATUS_SKIPPED for i in g)
            continue
        free = [i for i in g if plain[i] == kernels.STATUS_FEASIBLE]
        assert all(swept[i] for i in g if not free or i <= free[0])  # swept up to its first free member
        assert all(not swept[i] for i in g if free and i > free[0])
