"""The compiled kernels of stages 5-6 against the plain-Python oracle (tests/oracle_planner.py).

Inputs are hypothesis-generated: random states, steering rates, speed
profiles, reference points, tiles with random blobs and random NaN / 1.0
cells, footprints, tile centres offset from the vehicle. The kernels are
called exactly as planner.py calls them (contiguous float64 arrays, the float32
tile's index from `tile_index` at the footprint's levels). tests/property/test_sweep_rows.py
holds the sweep's own cases (poses past the tile's edges, bare tiles, boundary lines).

Equality: steering angles, statuses, i_max, c_max and C_obs bit for bit; positions and headings within
1e-12 (relative, or absolute below 1): the kernel takes tan(delta) and cos/sin(psi) from rotations by the
step, not from libm each step (kernels.py), a few ulps from the oracle's per-step libm calls; the cosines
and sines it hands the sweep within 1e-12 of cos/sin of its own headings; the deviation sum Sigma_e within
1e-12 relative. The sweep is given the oracle's cosines and sines (math.cos, math.sin), so its cells are
the oracle's.
"""

from __future__ import annotations

import dataclasses

import math

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from services.local_planner.core import Planner, PlannerState, kernels
from services.local_planner.core.footprint import rectangle_footprint
from services.local_planner.core.blockage import CORRIDOR_STRIDE
from services.local_planner.core.planner import CORRIDOR_SLACK_M
from tests import factories as F
from tests import oracle_planner as oracle
from tests.property.test_planner_properties import scenes

SETTINGS = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])


def close(a, b, tol: float = 1e-12) -> bool:
    """Equal within tol, relative to the magnitude or absolute below 1, element by element."""
    a, b = np.asarray(a, float), np.asarray(b, float)
    return bool(np.all(np.abs(a - b) <= tol * np.maximum(1.0, np.abs(b))))


def trig(tpsi: np.ndarray) -> tuple[np.ndarray, np.ndarray]:
    """cos and sin of every heading by math.cos / math.sin, as the oracle takes them."""
    c = np.array([[math.cos(a) for a in row] for row in tpsi.tolist()]).reshape(tpsi.shape)
    s = np.array([[math.sin(a) for a in row] for row in tpsi.tolist()]).reshape(tpsi.shape)
    return c, s

finite = dict(allow_nan=False, allow_infinity=False)


@st.composite
def rollout_case(draw):
    n_c = draw(st.integers(1, 9))
    n_steps = draw(st.integers(1, 60))
    delta_max = draw(st.floats(0.2, 1.0))
    return dict(
        x0=draw(st.floats(-50.0, 50.0, **finite)),
        y0=draw(st.floats(-50.0, 50.0, **finite)),
        psi0=draw(st.floats(-4.0, 4.0, **finite)),
        delta0=draw(st.floats(-delta_max, delta_max)),
        rates=np.array(draw(st.lists(st.floats(-1.5, 1.5, **finite), min_size=n_c, max_size=n_c))),
        v=np.array(draw(st.lists(st.floats(-2.5, 2.5, **finite), min_size=n_steps + 1, max_size=n_steps + 1))),
        n_steps=n_steps,
        dt=draw(st.floats(0.01, 0.3)),
        wheelbase=draw(st.floats(0.3, 3.5)),
        delta_max=delta_max,
        ref_dx=draw(st.floats(-3.0, 3.0)),
        ref_dy=draw(st.floats(-3.0, 3.0)),
    )


def run_rollout_kernel(c):
    n_c, n = c["rates"].shape[0], c["n_steps"]
    ref_x = np.ascontiguousarray(c["x0"] + c["ref_dx"] * np.arange(n + 1) / max(n, 1))
    ref_y = np.ascontiguousarray(c["y0"] + c["ref_dy"] * np.sin(np.arange(n + 1)))
    tx, ty, tpsi, tdelta, tc, ts = (np.empty((n_c, n + 1)) for _ in range(6))
    sum_e = np.empty(n_c)
    kernels.rollout_candidates(float(c["x0"]), float(c["y0"]), float(c["psi0"]), float(c["delta0"]), c["rates"],
                               c["v"], n, float(c["dt"]), float(c["wheelbase"]), float(c["delta_max"]), ref_x, ref_y,
                               n + 1, tx, ty, tpsi, tdelta, tc, ts, sum_e)
    return ref_x, ref_y, tx, ty, tpsi, tdelta, tc, ts, sum_e


@SETTINGS
@given(rollout_case())
def test_rollout_matches_oracle(c):
    ref_x, ref_y, tx, ty, tpsi, tdelta, tc, ts, sum_e = run_rollout_kernel(c)
    for i, rate in enumerate(c["rates"]):
        r = oracle.rollout(c["x0"], c["y0"], c["psi0"], c["delta0"], float(rate), c["v"].tolist(), c["n_steps"],
                           c["dt"], c["wheelbase"], c["delta_max"], ref_x.tolist(), ref_y.tolist())
        assert close(tx[i], r.x) and close(ty[i], r.y) and close(tpsi[i], r.psi)
        assert tdelta[i].tolist() == r.delta
        assert close(tc[i], np.cos(tpsi[i])) and close(ts[i], np.sin(tpsi[i]))
        assert abs(sum_e[i] - r.sum_e) <= 1e-12 * max(1.0, abs(r.sum_e))


@SETTINGS
@given(rollout_case())
def test_rollout_is_deterministic_and_compares_only_the_reference_horizon(c):
    """The same inputs give the same bits; points past n_compared leave Sigma_e alone (IV-E over N_ref)."""
    a = run_rollout_kernel(c)
    b = run_rollout_kernel(c)
    assert all(x.tobytes() == y.tobytes() for x, y in zip(a, b))
    ref_x, ref_y, tx, ty = a[0], a[1], a[2], a[3]
    n = c["n_steps"]
    n_compared = 1 + n // 2
    sum_e = np.empty(tx.shape[0])
    outs = [np.empty_like(tx) for _ in range(6)]
    kernels.rollout_candidates(float(c["x0"]), float(c["y0"]), float(c["psi0"]), float(c["delta0"]), c["rates"],
                               c["v"], n, float(c["dt"]), float(c["wheelbase"]), float(c["delta_max"]), ref_x, ref_y,
                               n_compared, *outs, sum_e)
    for i in range(tx.shape[0]):
        expected = 0.0
        for k in range(n_compared):
            expected += math.hypot(outs[0][i, k] - ref_x[k], outs[1][i, k] - ref_y[k])
        assert abs(sum_e[i] - expected) <= 1e-12 * max(1.0, expected)


@st.composite
def sweep_case(draw):
    res = draw(st.sampled_from([0.1, 0.2, 0.25, 0.5]))
    rows = draw(st.integers(6, max(6, int(12.0 / res))))
    cols = draw(st.integers(6, max(6, int(12.0 / res))))
    seed = draw(st.integers(0, 2**32 - 1))
    rng = np.random.default_rng(seed)
    tile = np.zeros((rows, cols), np.float32)
    for _ in range(draw(st.integers(0, 5))):  # blobs: a gradient value or a solid obstacle
        r0, c0 = int(rng.integers(0, rows)), int(rng.integers(0, cols))
        h, w = int(rng.integers(1, max(2, rows // 4))), int(rng.integers(1, max(2, cols // 4)))
        tile[r0 : r0 + h, c0 : c0 + w] = np.float32(rng.choice([1.0, rng.uniform(0.0, 1.0), rng.uniform(0.5, 1.0)]))
    for _ in range(draw(st.integers(0, 4))):
        tile[int(rng.integers(0, rows)), int(rng.integers(0, cols))] = rng.choice([np.nan, 1.0, 0.999999])
    if draw(st.booleans()):  # a light haze everywhere keeps the mean-cost branch busy
        haze = rng.uniform(0.0, 0.3, (rows, cols)).astype(np.float32)
        tile = np.where(np.isnan(tile), tile, np.maximum(tile, haze)).astype(np.float32)
    half_w, half_h = cols * res / 2.0, rows * res / 2.0
    x0 = draw(st.floats(-100.0, 100.0, **finite))
    y0 = draw(st.floats(-100.0, 100.0, **finite))
    # Tile centre offset from the vehicle (a stale or shifted tile), sometimes far enough to leave it.
    shift = draw(st.sampled_from([0.0, 0.25, 1.0]))
    cx = x0 + shift * draw(st.floats(-half_w, half_w))
    cy = y0 + shift * draw(st.floats(-half_h, half_h))
    n_c = draw(st.integers(1, 6))
    n_steps = draw(st.integers(1, 30))
    speed = draw(st.floats(-1.0, 1.0))
    psi0 = draw(st.floats(-math.pi, math.pi))
    rates = rng.uniform(-0.8, 0.8, n_c)
    v = np.full(n_steps + 1, speed)
    tx, ty, tpsi, tdelta, tc, ts = (np.empty((n_c, n_steps + 1)) for _ in range(6))
    ref = np.zeros(n_steps + 1)
    kernels.rollout_candidates(x0, y0, psi0, 0.0, rates, v, n_steps, 0.1, 0.8, 0.6, ref, ref, n_steps + 1, tx, ty,
                               tpsi, tdelta, tc, ts, np.empty(n_c))
    scale = min(half_w, half_h)  # a body that fits the tile most of the time
    rear = draw(st.floats(0.0, 0.3)) * scale
    front = draw(st.floats(0.05, 0.6)) * scale
    width = draw(st.floats(0.1, 0.6)) * scale
    fp = rectangle_footprint(rear, front, width, res)
    return dict(tile=tile, res=res, cx=cx, cy=cy, tx=tx, ty=ty, tpsi=tpsi, n_steps=n_steps, fp=fp,
                peak=draw(st.sampled_from([0.0, 0.3, 0.5, 0.5, 0.9, 1.0])))


def run_sweep_kernel(c, shortcut: bool, region: bool = False):
    """The sweep over the whole tile's index, or (`region`) over the index of the window the poses reach, as a
    cycle builds it."""
    fp = c["fp"]
    tile = np.ascontiguousarray(c["tile"])
    if region:
        index = kernels.empty_index(kernels.as_stack(tile), fp.levels)
        kernels.index_region(index.tiles, 0, 1, c["tx"], c["ty"], *trig(c["tpsi"]), fp.x, fp.y, fp.reach,
                             float(c["cx"]), float(c["cy"]), float(c["res"]), index.sat, index.row_max, index.col_max,
                             index.box)
    else:
        index = kernels.tile_index(tile, fp.levels)
    n_c = c["tx"].shape[0]
    c_max, c_obs = np.empty(n_c), np.empty(n_c)
    i_max, status = np.empty(n_c, np.int64), np.empty(n_c, np.int64)
    kernels.sweep_candidates(c["tx"], c["ty"], *trig(c["tpsi"]), c["n_steps"], *index, np.zeros(c["n_steps"], np.int64),
                             float(c["cx"]), float(c["cy"]), float(c["res"]), fp.x, fp.y, fp.cx, fp.cy, fp.radius,
                             bool(shortcut), float(c["peak"]), 1, c_max, i_max, c_obs, status)
    return c_max, i_max, c_obs, status


@SETTINGS
@given(sweep_case(), st.booleans(), st.booleans())
def test_sweep_matches_oracle(c, shortcut, region):
    c_max, i_max, c_obs, status = run_sweep_kernel(c, shortcut, region)
    tile = c["tile"].tolist()
    fp_x, fp_y = c["fp"].x.tolist(), c["fp"].y.tolist()
    for i in range(c["tx"].shape[0]):
        o = oracle.sweep(c["tx"][i].tolist(), c["ty"][i].tolist(), c["tpsi"][i].tolist(), tile, c["cx"], c["cy"],
                         c["res"], fp_x, fp_y, c["peak"])
        assert status[i] == o.status
        assert i_max[i] == o.i_max
        assert c_max[i] == o.c_max
        if o.status == oracle.FEASIBLE:
            assert c_obs[i] == o.c_obs


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(sweep_case())
def test_shortcut_is_identical_to_full_sweep(c):
    full = run_sweep_kernel(c, False)
    for shortcut, region in ((True, False), (True, True), (False, True)):
        for a, b in zip(run_sweep_kernel(c, shortcut, region), full):
            assert a.tobytes() == b.tobytes()


def test_shortcut_is_identical_on_many_seeded_cases():
    """2000 seeded cases of obstacle-dense tiles and trajectories grazing them and the tile edge."""
    rng = np.random.default_rng(20240601)
    n_cases, differing, shortcut_used = 2000, 0, 0
    for _ in range(n_cases):
        rows, cols = int(rng.integers(8, 40)), int(rng.integers(8, 40))
        res = float(rng.choice([0.05, 0.1, 0.2, 0.5]))
        tile = np.zeros((rows, cols), np.float32)
        for _ in range(int(rng.integers(0, 5))):
            r0, c0 = int(rng.integers(0, rows)), int(rng.integers(0, cols))
            tile[r0 : r0 + int(rng.integers(1, 5)), c0 : c0 + int(rng.integers(1, 5))] = rng.choice(
                [1.0, np.nan, rng.uniform(0.0, 1.0), 1e-7])
        n_c, n_steps = int(rng.integers(1, 6)), int(rng.integers(1, 30))
        x0, y0 = rng.uniform(-30.0, 30.0, 2)
        cx = x0 + rng.uniform(-cols * res / 2, cols * res / 2)
        cy = y0 + rng.uniform(-rows * res / 2, rows * res / 2)
        tx, ty, tpsi, tdelta, tc, ts = (np.empty((n_c, n_steps + 1)) for _ in range(6))
        ref = np.zeros(n_steps + 1)
        kernels.rollout_candidates(float(x0), float(y0), float(rng.uniform(-4, 4)), 0.0, rng.uniform(-1, 1, n_c),
                                   np.full(n_steps + 1, float(rng.uniform(-2, 2))), n_steps, 0.1, 0.8, 0.6, ref, ref,
                                   n_steps + 1, tx, ty, tpsi, tdelta, tc, ts, np.empty(n_c))
        fp = rectangle_footprint(float(rng.uniform(0, 0.8)), float(rng.uniform(0.1, 2.0)),
                                 float(rng.uniform(0.2, 1.5)), res)
        case = dict(tile=tile, res=res, cx=cx, cy=cy, tx=tx, ty=ty, tpsi=tpsi, n_steps=n_steps, fp=fp,
                    peak=float(rng.choice([0.0, 0.5, 1.0])))
        b = run_sweep_kernel(case, False)
        for a in (run_sweep_kernel(case, True), run_sweep_kernel(case, True, True)):
            differing += any(x.tobytes() != y.tobytes() for x, y in zip(a, b))
        shortcut_used += bool(np.any(tile == 0.0))
    assert differing == 0
    assert shortcut_used > n_cases // 2  # the cases do exercise free windows


def test_free_cell_integral_counts_non_free_cells():
    tile = np.array([[0.0, 0.5, 0.0], [np.nan, 0.0, 1.0]], np.float32)
    sat = kernels.tile_index(tile, 1).sat[0]
    # sat[r, c] = non-free cells (value != 0, NaN included) in tile[:r, :c], counted by hand.
    assert sat.tolist() == [[0, 0, 0, 0], [0, 0, 1, 1], [0, 1, 2, 3]]


def test_index_region_is_the_poses_window_grown_by_the_reach():
    """A 10 x 10 tile of 1 m cells centred on (0, 0) (B = S = 5): poses x in [0.5, 1.5], y = 0.2, reach 1 m give
    columns floor(5 + 0.5 - 1) - 2 = 2 .. floor(5 + 1.5 + 1) + 2 = 9 and rows floor(5 - 1.2) - 2 = 1 ..
    floor(5 + 0.8) + 2 = 7; the window's integral counts its own cells."""
    tile = np.zeros((10, 10), np.float32)
    tile[4, 5] = 0.5
    tile[0, 0] = 1.0  # outside the window: not counted
    index = kernels.empty_index(kernels.as_stack(tile), 2)
    xs, ys = np.array([[0.5, 1.5]]), np.array([[0.2, 0.2]])
    east, north = (np.array([[1.0, 1.0]]), np.array([[0.0, 0.0]])), (np.array([[0.0, 0.0]]), np.array([[1.0, 1.0]]))
    body_x, body_y = np.array([0.0, 4.0, 4.0, 0.0]), np.array([-1.0, -1.0, 1.0, 1.0])  # 4 m x 2 m
    cells = kernels.index_region(index.tiles, 0, 1, xs, ys, *east, body_x, body_y, 1.0, 0.0, 0.0, 1.0, index.sat,
                                 index.row_max, index.col_max, index.box)
    assert index.box.tolist() == [1, 2, 7, 8, 0] and cells == 56  # facing east: no column table
    assert index.sat[0, 7, 8] == 1  # the one non-free cell in the window
    # Facing north the two poses save (1 - 0) * (4 - 2) / 1 = 2 lines each: the column table pays only when
    # 4 lines * COLUMN_TABLE_LINE_COST >= 56 cells * 2 levels.
    kernels.index_region(index.tiles, 0, 1, xs, ys, *north, body_x, body_y, 1.0, 0.0, 0.0, 1.0, index.sat,
                         index.row_max, index.col_max, index.box)
    assert index.box[4] == (4 * kernels.COLUMN_TABLE_LINE_COST >= 56 * 2)
    far = np.array([[40.0, 41.0]])  # no pose near the tile: an empty window
    assert kernels.index_region(index.tiles, 0, 1, far, far, *north, body_x, body_y, 1.0, 0.0, 0.0, 1.0, index.sat,
                                index.row_max, index.col_max, index.box) == 0
    assert index.box.tolist() == [0, 0, 0, 0, 0]


@settings(max_examples=30, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(scenes())
def test_planner_stages_5_and_6_match_the_oracle(scene):
    """Inside Planner.step: every candidate's rollout, sweep, cost and the choice against the oracle."""
    base, path, s, tile = scene
    planner = Planner(base.params, keep_rollouts=True, warm=False)
    out, _ = planner.step(PlannerState(), F.inputs(s, path, tile))
    if out.trajectory.source != "optimizer":
        return  # the speed profile is only published with an optimizer trajectory
    d, c = out.diagnostics, out.diagnostics.candidates
    p = planner.params
    veh, ctx, opt = p.vehicle, p.context, p.optimizer
    v = [s.v, *out.trajectory.v.tolist()]  # point 0 is planned from the state's own speed
    delta0 = min(max(s.delta, -veh.max_steer_rad), veh.max_steer_rad)
    fp = planner.footprint(tile.resolution_m)
    cells = tile.data.tolist()
    rollouts, sweeps = [], []
    for i, rate in enumerate(c.rates.tolist()):
        r = oracle.rollout(s.x, s.y, s.psi, delta0, rate, v, d.n_steps, opt.dt_s, veh.wheelbase_m,
                           veh.max_steer_rad, *(a.tolist() for a in d.reference.compared()))
        assert close(c.x[i], r.x) and close(c.y[i], r.y)
        assert abs(c.sum_e[i] - r.sum_e) <= 1e-12 * max(1.0, r.sum_e)
        sw = oracle.sweep(r.x, r.y, r.psi, cells, tile.center_x, tile.center_y, tile.resolution_m,
                          fp.x.tolist(), fp.y.tolist(), opt.peak_threshold)
        rollouts.append(r)
        sweeps.append(sw)
    # The route corridor over the swept, collision-free rollouts (oracle.corridor_bound has the rule).
    ref = d.reference
    rx, ry = ref.x.tolist(), ref.y.tolist()
    n_check = planner._corridor_steps(abs(v[0]), ref.n_horizon)
    exc = [oracle.excursion(r.x, r.y, rx, ry, n_check, CORRIDOR_STRIDE) for r in rollouts]
    bound = oracle.corridor_bound(oracle.route_distance(s.x, s.y, rx, ry, n_check),
                                  [e for e, sw in zip(exc, sweeps) if sw.status == oracle.FEASIBLE],
                                  ctx.corridor_half_width_m, CORRIDOR_SLACK_M)
    sweeps = [dataclasses.replace(sw, status=oracle.OFF_CORRIDOR) if sw.status == oracle.FEASIBLE and e > bound
              else sw for sw, e in zip(sweeps, exc)]
    for i, sw in enumerate(sweeps):
        assert (c.status[i], c.i_max[i], c.c_max[i]) == (sw.status, sw.i_max, sw.c_max)
        if sw.status == oracle.FEASIBLE:
            assert c.costs.obs[i] == min(max(sw.c_obs, 0.0), 1.0)
    totals, chosen = oracle.total_costs(rollouts, sweeps, d.goal.x, d.goal.y, d.goal.psi, d.lookahead_m, d.d_eff_m,
                                        ctx.d_threshold_m, ctx.w_goal, ctx.w_heading, ctx.w_path, ctx.w_obs)
    for a, b in zip(c.costs.total.tolist(), totals):
        assert a == b or abs(a - b) <= 1e-12 * max(1.0, abs(b))
    assert chosen >= 0
    assert totals[d.chosen] <= totals[chosen] + 1e-12 * max(1.0, abs(totals[chosen]))  # a minimum-cost one
    assert close(out.trajectory.x, rollouts[d.chosen].x[1:])
    assert close(out.trajectory.psi, rollouts[d.chosen].psi[1:])
    assert out.trajectory.delta.tolist() == rollouts[d.chosen].delta[1:]
