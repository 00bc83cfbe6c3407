"""The compiled per-cycle work (services/local_planner/core/route_kernels.py) against plain Python.

Each kernel replaced a numpy version; they are held to the numpy functions they replaced where numpy does the
same arithmetic (np.interp, cumsum: bit for bit) and to loop-by-loop plain-Python oracles written from
docs/paper-readings.md (Stages 3, 4 and 6, "Blocked routes and the corridor") otherwise, with
tests/oracle_planner.py's route distance, corridor rule, footprint cost and cost terms. libm's exp, atan2 and
hypot against CPython's and numpy's differ in the last bit now and then: those are compared within 1e-12.
"""

from __future__ import annotations

import math
from types import SimpleNamespace

import numpy as np
from hypothesis import HealthCheck, assume, given, settings
from hypothesis import strategies as st

from services.local_planner.core import Planner, PlannerState, kernels, route_kernels
from services.local_planner.core.blockage import (
    COARSE_MAX_M,
    CORRIDOR_STRIDE,
    blockage_ahead,
    hold_corridor,
    lateral_offsets,
)
from services.local_planner.core.cost import evaluate_costs
from services.local_planner.core.footprint import rectangle_footprint
from services.local_planner.core.inputs import TileIn, path_from_lists
from services.local_planner.core.longitudinal import BrakingDecision, speed_profile
from services.local_planner.core.path import prepare_path
from services.local_planner.core.reference import reference_trajectory
from tests import factories as F
from tests import oracle_planner as oracle

SETTINGS = settings(max_examples=60, deadline=None, suppress_health_check=[HealthCheck.too_slow])
finite = dict(allow_nan=False, allow_infinity=False)


def close(a: float, b: float, rel: float = 1e-12) -> bool:
    return a == b or abs(a - b) <= rel * max(1.0, abs(a), abs(b))


# -- stage 3: the speed profile -------------------------------------------------------------------------------


def oracle_speed_profile(v0: float, accel: float, v_goal: float, dt: float, lookahead_m: float,
                         max_steps: int) -> list[float]:
    """v_k = v_0 + clip(v_goal - v_0, -|a| dt k, |a| dt k) up to the first N with sum_{k<N} |v_k| dt >= L."""
    v, arc = [], 0.0
    for k in range(max_steps + 1):
        reach = abs(accel) * dt * k
        v.append(v0 + min(max(v_goal - v0, -reach), reach))
        if k > 0 and arc >= lookahead_m:
            break
        arc += abs(v[k]) * dt
    return v


@SETTINGS
@given(st.floats(-3.0, 3.0), st.floats(-3.0, 3.0), st.floats(0.0, 3.0), st.sampled_from([0.05, 0.1, 0.2]),
       st.floats(0.01, 15.0), st.integers(0, 250))
def test_speed_profile_matches_the_oracle(v0, accel, v_goal, dt, lookahead_m, max_steps):
    v = speed_profile(v0, BrakingDecision("accelerate", accel, v_goal), dt, lookahead_m, max_steps)
    assert v.tolist() == oracle_speed_profile(v0, accel, v_goal, dt, lookahead_m, max_steps)


# -- stage 4: the reference, and the route poses of the blockage search --------------------------------------


@st.composite
def routes(draw):
    """A random polyline route (steps of 0 .. 0.6 m, some repeated waypoints), one or two direction segments."""
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    n = draw(st.integers(2, 60))
    step = rng.uniform(0.0, 0.6, n - 1)
    step[rng.random(n - 1) < 0.05] = 0.0
    heading = np.cumsum(rng.normal(0.0, 0.25, n)) + rng.uniform(-4.0, 4.0)
    x = rng.uniform(-20.0, 20.0) + np.concatenate(([0.0], np.cumsum(step * np.cos(heading[:-1]))))
    y = rng.uniform(-20.0, 20.0) + np.concatenate(([0.0], np.cumsum(step * np.sin(heading[:-1]))))
    psi = np.arctan2(np.sin(heading), np.cos(heading))  # wrapped: the prepared path unwraps it
    direction = np.ones(n, int)
    if draw(st.booleans()):
        direction[int(rng.integers(1, n)) :] = -1
    path = path_from_lists("r", 0, x, y, psi, np.ones(n), rng.normal(0.0, 0.3, n), direction, np.zeros(n, int))
    return prepare_path(path), rng


@SETTINGS
@given(routes(), st.floats(0.05, 12.0), st.floats(0.3, 10.0), st.sampled_from([0.05, 0.1]))
def test_reference_is_np_interp_on_the_trapezoidal_arc(route, lookahead_m, t_predict_s, dt):
    pp, rng = route
    ptr = int(rng.integers(0, pp.n))
    x, y = pp.path.x[ptr] + rng.normal(0.0, 0.5), pp.path.y[ptr] + rng.normal(0.0, 0.5)
    v_abs = np.abs(rng.normal(1.0, 0.8, int(rng.integers(1, 120))))
    ref = reference_trajectory(pp, ptr, x, y, v_abs, dt, t_predict_s, lookahead_m, 0.9)
    # s_k by hand: trapezoidal up to N_ref, capped at L, held after.
    n_ref = min(max(1, round(t_predict_s / dt)), v_abs.size - 1)
    s, arc = [0.0], 0.0
    for k in range(1, v_abs.size):
        if k <= n_ref:
            arc += 0.5 * (v_abs[k - 1] + v_abs[k]) * dt
        s.append(min(arc, lookahead_m))
    assert ref.s.tolist() == s and ref.n_horizon == n_ref
    # r_k: the active segment at the projection's arc + s_k, as np.interp has it (held at the segment's ends).
    a, b = int(pp.seg_start[ptr]), int(pp.seg_end[ptr]) + 1
    seg = pp.s[a:b]
    if ptr < b - 1 and np.hypot(pp.path.x[ptr + 1] - pp.path.x[ptr], pp.path.y[ptr + 1] - pp.path.y[ptr]) > 0.0:
        tx, ty = pp.path.x[ptr + 1] - pp.path.x[ptr], pp.path.y[ptr + 1] - pp.path.y[ptr]
        seg_len = math.hypot(tx, ty)
        along = ((x - pp.path.x[ptr]) * tx + (y - pp.path.y[ptr]) * ty) / seg_len
        s0 = float(pp.s[ptr] + min(max(along, 0.0), seg_len))
    else:
        s0 = float(pp.s[ptr])
    q = s0 + np.array(s)
    pairs = ((ref.x, pp.path.x), (ref.y, pp.path.y), (ref.psi, pp.psi_unwrapped), (ref.kappa, pp.path.kappa))
    for got, values in pairs:
        assert got.tobytes() == np.interp(q, seg, values[a:b]).tobytes()
    assert all(close(d, math.atan(0.9 * k)) for d, k in zip(ref.delta.tolist(), ref.kappa.tolist()))


@SETTINGS
@given(routes(), st.floats(0.0, 2.0), st.floats(1.0, 30.0))
def test_route_tracks_are_the_route_poses_shifted_sideways(route, corridor_m, shown_m):
    pp, rng = route
    a, b = 0, int(pp.seg_end[0]) + 1
    seg = pp.s[a:b]
    s_q = np.sort(rng.uniform(-0.5, float(seg[-1]) + 0.5, int(rng.integers(1, 30))))
    offsets = np.ascontiguousarray(lateral_offsets(corridor_m, 0.1))
    cx, cy = float(pp.path.x[0]), float(pp.path.y[0])
    tx, ty, tc, ts = (np.full((s_q.size * offsets.size, 2), np.nan) for _ in range(4))
    n = route_kernels.route_tracks(s_q, seg, pp.path.x[a:b], pp.path.y[a:b], pp.psi_unwrapped[a:b], offsets,
                                   shown_m, shown_m, cx, cy, tx, ty, tc, ts)
    x, y, psi = (np.interp(s_q, seg, v[a:b]) for v in (pp.path.x, pp.path.y, pp.psi_unwrapped))
    shown = (np.abs(x - cx) <= shown_m) & (np.abs(y - cy) <= shown_m)
    assert n == (int(np.argmin(shown)) if not shown.all() else s_q.size)
    for i in range(n):
        for j, o in enumerate(offsets.tolist()):
            r = i * offsets.size + j
            pose = (x[i] + -math.sin(psi[i]) * o, y[i] + math.cos(psi[i]) * o, math.cos(psi[i]), math.sin(psi[i]))
            assert (tx[r, 0], ty[r, 0], tc[r, 0], ts[r, 0]) == pose == (tx[r, 1], ty[r, 1], tc[r, 1], ts[r, 1])
    assert np.isnan(tx[n * offsets.size :]).all()  # nothing written past the first pose the tile does not show


# -- the blockage search ------------------------------------------------------------------------------------------


def oracle_blockage(route, s_vehicle, horizon_m, corridor_m, tile, fp):
    """docs/paper-readings.md, "Blocked routes and the corridor", one pose at a time: poses every quarter of the
    body's length (a cell at least, 1 m at most) ahead of the vehicle, within the horizon, up to the first whose
    shifted footprint could leave the tile; the first one that no offset within the corridor makes passable is
    refined from the last passable one (or the vehicle) a cell apart. (distance, x, y) or None."""
    seg, px, py, ppsi = (v.tolist() for v in route)
    res = tile.resolution_m
    cells = tile.data.tolist()
    rows, cols = len(cells), len(cells[0])
    fx, fy = fp.x.tolist(), fp.y.tolist()

    def at(s):  # linear interpolation along the segment, held at its ends
        if s <= seg[0]:
            return px[0], py[0], ppsi[0]
        if s >= seg[-1]:
            return px[-1], py[-1], ppsi[-1]
        j = max(i for i in range(len(seg) - 1) if seg[i] <= s)
        t = (s - seg[j]) / (seg[j + 1] - seg[j])
        return tuple(v[j] + t * (v[j + 1] - v[j]) for v in (px, py, ppsi))

    def passable(x, y, psi):
        for o in [0.0] + lateral_offsets(corridor_m, res).tolist():
            ox, oy = x - math.sin(psi) * o, y + math.cos(psi) * o
            if oracle.point_cost(cells, tile.center_x, tile.center_y, res, ox, oy, psi, fx, fy) < 1.0:
                return True
        return False

    step = min(max(0.25 * (max(fx) - min(fx)), res), COARSE_MAX_M)
    reach = fp.radius + math.hypot(fp.cx, fp.cy) + corridor_m + res
    lo = s_vehicle
    for k in range(1, int((min(seg[-1], s_vehicle + horizon_m) - s_vehicle) / step) + 1):
        s = s_vehicle + k * step
        x, y, psi = at(s)
        if abs(x - tile.center_x) > cols * res / 2 - reach or abs(y - tile.center_y) > rows * res / 2 - reach:
            return None
        if not passable(x, y, psi):
            n = max(2, math.ceil((s - lo) / res) + 1)
            for i in range(1, n):
                sf = lo + (s - lo) * i / (n - 1)
                if not passable(*at(sf)):
                    return sf - s_vehicle, *at(sf)[:2]
        lo = s
    return None


@st.composite
def blocked_routes(draw):
    """A straight or bending route through a tile with blocks (some across it) and NaN cells."""
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    res = draw(st.sampled_from([0.1, 0.2]))
    n = 60
    bend = draw(st.floats(-0.05, 0.05))
    heading = draw(st.floats(-math.pi, math.pi)) + bend * np.arange(n)
    x = np.concatenate(([0.0], np.cumsum(0.25 * np.cos(heading[:-1]))))
    y = np.concatenate(([0.0], np.cumsum(0.25 * np.sin(heading[:-1]))))
    pp = prepare_path(path_from_lists("r", 0, x, y, np.arctan2(np.sin(heading), np.cos(heading)), np.ones(n),
                                      np.full(n, bend / 0.25), np.ones(n, int), np.zeros(n, int)))
    rows = cols = 120
    cx, cy = float(x[20]) + rng.normal(0.0, 1.0), float(y[20]) + rng.normal(0.0, 1.0)
    data = np.zeros((rows, cols), np.float32)
    for _ in range(draw(st.integers(0, 6))):
        k = int(rng.integers(4, n))  # on or beside the route
        c = int((x[k] - cx + cols * res / 2) / res) + int(rng.integers(-8, 9))
        r = int((rows * res / 2 - (y[k] - cy)) / res) + int(rng.integers(-8, 9))
        h, w = int(rng.integers(1, 12)), int(rng.integers(1, 12))
        data[max(r, 0) : max(r + h, 0), max(c, 0) : max(c + w, 0)] = rng.choice([1.0, 1.0, 0.6, np.nan])
    fp = rectangle_footprint(float(rng.uniform(0.0, 0.4)), float(rng.uniform(0.3, 1.4)),
                             float(rng.uniform(0.3, 1.0)), res)
    return pp, TileIn(data, cx, cy, res), fp, draw(st.floats(0.0, 1.5)), draw(st.sampled_from([math.inf, 6.0]))


@settings(max_examples=40, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(blocked_routes(), st.integers(0, 10))
def test_blockage_search_matches_the_oracle(case, pointer):
    pp, tile, fp, corridor_m, horizon_m = case
    # The buffers only: the search builds the window its route poses reach.
    index = kernels.empty_index(kernels.as_stack(np.ascontiguousarray(tile.data)), fp.levels)
    x, y = float(pp.path.x[pointer]), float(pp.path.y[pointer])
    got = blockage_ahead(pp, pointer, x, y, tile, index, fp, corridor_m, horizon_m)
    a, b = int(pp.seg_start[pointer]), int(pp.seg_end[pointer]) + 1
    route = (pp.s[a:b], pp.path.x[a:b], pp.path.y[a:b], pp.psi_unwrapped[a:b])
    want = oracle_blockage(route, float(pp.s[pointer]), horizon_m, corridor_m, tile, fp)
    if want is None:
        assert got is None
    else:
        assert got is not None
        assert all(abs(g - w) <= 1e-9 for g, w in zip((got.distance_m, got.x, got.y), want))
        assert got.radius_m == fp.radius


# -- stage 6: the route corridor and the cost terms ----------------------------------------------------------


@st.composite
def fans(draw):
    """Rollout-like tracks from one point, a reference polyline from it (some repeated points), statuses."""
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    n_c, n = draw(st.integers(1, 30)), draw(st.integers(1, 60))
    x0, y0 = rng.uniform(-20.0, 20.0, 2)
    tx = x0 + np.cumsum(rng.normal(0.3, 0.3, (n_c, n + 1)), axis=1)
    ty = y0 + np.cumsum(rng.normal(0.0, 0.3, (n_c, n + 1)), axis=1)
    tx[:, 0], ty[:, 0] = x0 + rng.normal(0.0, 0.5), y0 + rng.normal(0.0, 0.5)  # point 0: the vehicle, anywhere
    step = np.where(rng.random(n) < 0.1, 0.0, rng.uniform(0.0, 0.4, n))
    ref_x = x0 + np.concatenate(([0.0], np.cumsum(step)))
    ref_y = y0 + np.concatenate(([0.0], np.cumsum(np.where(step > 0.0, rng.normal(0.0, 0.1, n), 0.0))))
    if draw(st.booleans()) and draw(st.booleans()):
        ref_x[:], ref_y[:] = ref_x[0], ref_y[0]  # a reference that does not move
    status = rng.choice([0, 0, 0, 1], n_c).astype(np.int64)
    return tx, ty, ref_x, ref_y, draw(st.integers(0, n)), status, draw(st.floats(0.1, 3.0))


@SETTINGS
@given(fans())
def test_corridor_matches_the_oracle(fan):
    tx, ty, ref_x, ref_y, n_check, status, corridor_m = fan
    got = status.copy()
    bound = hold_corridor(tx, ty, ref_x, ref_y, n_check, corridor_m, 0.05, got)
    rx, ry = ref_x.tolist(), ref_y.tolist()
    exc = [oracle.excursion(xs, ys, rx, ry, n_check, CORRIDOR_STRIDE) for xs, ys in zip(tx.tolist(), ty.tolist())]
    clear = [e for e, s in zip(exc, status) if s == oracle.FEASIBLE]
    start = oracle.route_distance(float(tx[0, 0]), float(ty[0, 0]), rx, ry, n_check)
    want = oracle.corridor_bound(start, clear, corridor_m, 0.05)
    assert close(bound, want)
    for i, (s, e) in enumerate(zip(status.tolist(), exc)):
        assume(not (s == oracle.FEASIBLE and close(e, bound, 1e-9) and e != bound))  # a last bit either side
        assert got[i] == (oracle.OFF_CORRIDOR if s == oracle.FEASIBLE and e > bound else s)


@SETTINGS
@given(fans(), st.floats(0.5, 12.0), st.floats(-5.0, 12.0), st.floats(-4.0, 4.0))
def test_cost_terms_and_choice_match_the_oracle(fan, lookahead_m, d_eff, goal_psi):
    tx, ty, ref_x, ref_y, n_check, status, _ = fan
    rng = np.random.default_rng(int(status.sum() * 7919 + tx.shape[1]))
    psi = rng.uniform(-7.0, 7.0, tx.shape[0])
    sum_e = rng.uniform(0.0, 20.0, tx.shape[0])
    c_obs = rng.uniform(-0.2, 1.2, tx.shape[0])
    feasible = status == oracle.FEASIBLE
    gx, gy = float(ref_x[-1]), float(ref_y[-1])
    c = evaluate_costs(tx[:, -1], ty[:, -1], psi, sum_e, n_check + 1, c_obs, feasible, gx, gy, goal_psi,
                       lookahead_m, d_eff, 3.0, 1.0, 0.5, 2.0, 1.5)
    rollouts = [SimpleNamespace(x=[float(tx[i, -1])], y=[float(ty[i, -1])], psi=[float(psi[i])],
                                sum_e=float(sum_e[i]), n_compared=n_check + 1) for i in range(tx.shape[0])]
    sweeps = [SimpleNamespace(status=int(s), c_obs=float(o)) for s, o in zip(status, c_obs)]
    totals, chosen = oracle.total_costs(rollouts, sweeps, gx, gy, goal_psi, lookahead_m, d_eff, 3.0,
                                        1.0, 0.5, 2.0, 1.5)
    assert all(close(a, b) for a, b in zip(c.total.tolist(), totals))
    assert c.obs.tolist() == [min(max(o, 0.0), 1.0) for o in c_obs.tolist()]
    if chosen < 0:
        assert c.chosen == -1
    else:  # a minimum-cost one; the lowest index when totals tie to the bit
        assert c.chosen >= 0 and close(totals[c.chosen], totals[chosen])
        assert c.chosen == chosen or totals[c.chosen] != totals[chosen]


def test_warm_up_compiles_every_type_the_cycle_passes():
    """Planner construction compiles the kernels here for the cycle's argument types: no cycle compiles one,
    with a tile decoded from the wire (a read-only view) or an in-process one, forward or in reverse."""
    planner = Planner(F.params("golf_cart"))
    compiled = signatures()
    assert {"speed_profile", "reference_points", "route_tracks", "hold_corridor", "candidate_costs",
            "kernels.index_region", "kernels.index_box", "kernels.sweep_candidates",
            "kernels.rollout_candidates"} <= set(compiled)
    scenes = ((F.curved_path(30.0), F.state(1.0, 0.2, 0.1, 1.2)), (F.reverse_path(10.0), F.state(9.0, 0.0, 0.0, -0.3)))
    for path, s in scenes:
        tile = F.world_tile([(6.0, -0.5, 7.0, 0.5), (4.0, 2.0, 5.0, 3.0)], s.x, s.y)
        frozen = np.frombuffer(tile.data.tobytes(), np.float32).reshape(tile.data.shape)
        for data in (tile.data, frozen):
            out, _ = planner.step(PlannerState(), F.inputs(s, path, TileIn(data, tile.center_x, tile.center_y,
                                                                            tile.resolution_m)))
            assert out.diagnostics.reference is not None
    assert signatures() == compiled


def signatures() -> dict[str, int]:
    """How many type signatures each kernel the planner calls has compiled (the helpers compile into them):
    the route kernels' and stages 5-6's (kernels.py; the read-only wire tile once compiled the index mid-run)."""
    out = {name: len(f.signatures) for name, f in vars(route_kernels).items()
           if hasattr(f, "signatures") and not name.startswith("_")}
    out.update({f"kernels.{name}": len(f.signatures) for name, f in vars(kernels).items()
                if hasattr(f, "signatures") and not name.startswith("_")})
    return out
