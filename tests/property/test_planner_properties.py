"""Properties of Planner.step on hypothesis-generated scenes (paths, states, obstacle tiles).

1. Every "optimizer" trajectory is kinematically feasible: |delta| <= delta_max, each step's
   steering change <= u_max dt, or u_return dt back toward straight (delta_0 = the state's), consecutive points obey the IV-D
   integration, and no published point's footprint touches a cell >= 1.0 (the oracle's full sweep).
2. Over a sequence of cycles with the vehicle moved along its output (plus lateral noise),
   the progress metric never decreases and the nearest-point pointer never moves backwards.
"""

from __future__ import annotations

import math

import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from services.local_planner.core import Planner, PlannerState
from tests import factories as F
from tests import oracle_planner as oracle

VEHICLES = {"warehouse_amr": 0.05, "golf_cart": 0.2, "parking_robot": 0.2}
PLANNERS: dict[tuple, Planner] = {}


def planner_for(vehicle: str, context: str) -> Planner:
    key = (vehicle, context)
    if key not in PLANNERS:
        PLANNERS[key] = Planner(F.params(vehicle, context))
    return PLANNERS[key]


@st.composite
def paths(draw, scale: float):
    kind = draw(st.sampled_from(["straight", "arc", "curved", "uturn", "reverse", "cusp"]))
    if kind == "straight":
        return F.straight_path(30.0 * scale, 0.25 * scale, heading=draw(st.floats(-math.pi, math.pi)))
    if kind == "arc":
        sweep = draw(st.sampled_from([-1.0, 1.0])) * draw(st.floats(0.5, 3.0))
        return F.arc_path(draw(st.floats(3.0, 15.0)) * scale, sweep, 0.25 * scale)
    if kind == "curved":
        return F.curved_path(30.0 * scale, 0.25 * scale, draw(st.floats(0.0, 2.0)) * scale, 30.0 * scale)
    if kind == "uturn":
        return F.u_turn_path(8.0 * scale, draw(st.floats(2.0, 4.0)) * scale, 0.25 * scale)
    if kind == "cusp":
        return F.cusp_path(8.0 * scale, 6.0 * scale, 0.25 * scale)
    return F.reverse_path(10.0 * scale, 0.25 * scale, x0=10.0 * scale)


@st.composite
def scenes(draw):
    vehicle = draw(st.sampled_from(sorted(VEHICLES)))
    res = VEHICLES[vehicle]
    scale = 0.25 if vehicle == "warehouse_amr" else 1.0
    context = draw(st.sampled_from(["open_area_following", "precision_arrival", "reverse_docking"]))
    planner = planner_for(vehicle, context)
    veh = planner.params.vehicle
    path = draw(paths(scale))
    i = draw(st.integers(0, path.x.shape[0] // 2))
    travel = path.psi[i]
    lat = draw(st.floats(-0.5, 0.5)) * scale
    x = float(path.x[i] - lat * math.sin(travel))
    y = float(path.y[i] + lat * math.cos(travel))
    direction = int(path.direction[i])
    v_cap = veh.max_speed_mps if direction > 0 else veh.max_reverse_speed_mps
    s = F.state(x, y, float(path.psi[i] + draw(st.floats(-0.4, 0.4))), direction * draw(st.floats(0.0, v_cap)),
                draw(st.floats(-veh.max_steer_rad, veh.max_steer_rad)))
    # Obstacles: random blocks around (not on) the vehicle, random NaN / 1.0 cells, an offset centre.
    rows = cols = 200
    half = rows * res / 2.0
    cx = x + draw(st.floats(-3.0, 3.0)) * res
    cy = y + draw(st.floats(-3.0, 3.0)) * res
    tile = F.empty_tile(rows, cols, res, cx, cy)
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    body = math.hypot(veh.length_m, veh.width_m)
    reach = min(half, planner.params.context.lookahead_max_m + body)
    n_path = path.x.shape[0]
    for _ in range(draw(st.integers(0, 10))):  # within the candidates' reach, half of them on the path ahead
        w, h = rng.uniform(0.1, 2.0, 2) * scale
        if rng.uniform() < 0.5:
            j = min(n_path - 1, i + int(rng.integers(1, int(reach / (0.25 * scale)) + 2)))
            bx, by = path.x[j] - x + rng.uniform(-1.5, 1.0) * scale, path.y[j] - y + rng.uniform(-1.5, 1.0) * scale
        else:
            bx, by = rng.uniform(-reach, reach, 2)
        if math.hypot(bx + w / 2, by + h / 2) < body + math.hypot(w, h) / 2 + 0.1:
            continue  # not on the vehicle
        F.paint_rect(tile, x + bx, y + by, x + bx + w, y + by + h, float(rng.choice([1.0, rng.uniform(0.2, 1.0)])))
    for _ in range(draw(st.integers(0, 20))):
        r, c = rng.integers(0, rows, 2)
        if math.hypot((c + 0.5) * res - half + cx - x, half - (r + 0.5) * res + cy - y) > body + 0.2:
            tile.data[r, c] = rng.choice([np.nan, 1.0])
    if draw(st.booleans()):
        F.inflate(tile, 3 * res)
    return planner, path, s, tile


def check_feasible(planner: Planner, s, out, tile, cells: list | None = None) -> None:
    t, d = out.trajectory, out.diagnostics
    veh, dt = planner.params.vehicle, planner.params.optimizer.dt_s
    assert np.all(np.abs(t.delta) <= veh.max_steer_rad)
    steps = np.diff(np.concatenate(([s.delta], t.delta)))
    # The fan's return side (back toward straight from the state's angle) has its own bound, >= u_max.
    back = np.sign(steps) == -np.sign(s.delta)
    assert np.all(np.abs(steps) <= np.where(back, d.u_return_radps, d.u_max_radps) * dt + 1e-12)
    assert d.u_return_radps >= d.u_max_radps
    # IV-D from each previous point (the state for point 0) with its speed and the next delta.
    px, py, ppsi, pv = s.x, s.y, s.psi, s.v
    for k in range(t.x.shape[0]):
        psi = ppsi + pv / veh.wheelbase_m * math.tan(t.delta[k]) * dt
        x = px + pv * math.cos(psi) * dt
        y = py + pv * math.sin(psi) * dt
        assert abs(psi - t.psi[k]) <= 1e-9 and abs(x - t.x[k]) <= 1e-9 and abs(y - t.y[k]) <= 1e-9
        px, py, ppsi, pv = t.x[k], t.y[k], t.psi[k], t.v[k]
    assert t.t.tolist() == [dt * (k + 1) for k in range(t.x.shape[0])]
    # No published point's footprint touches a cell >= 1.0: the oracle's full sweep (off-tile = 1.0)
    # over the planner's footprint sample points.
    fp = planner.footprint(tile.resolution_m)
    cells = tile.data.tolist() if cells is None else cells
    sw = oracle.sweep([s.x, *t.x], [s.y, *t.y], [s.psi, *t.psi], cells, tile.center_x, tile.center_y,
                      tile.resolution_m, fp.x.tolist(), fp.y.tolist(), planner.params.optimizer.peak_threshold)
    assert sw.status == oracle.FEASIBLE and sw.c_max < 1.0


@settings(max_examples=50, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(scenes())
def test_optimizer_trajectories_are_kinematically_feasible_and_clear(scene):
    planner, path, s, tile = scene
    out, _ = planner.step(PlannerState(), F.inputs(s, path, tile))
    if out.trajectory.source == "optimizer":
        check_feasible(planner, s, out, tile)
    else:
        assert out.trajectory.source == "stop"
        assert np.all(out.trajectory.v == 0.0)


@settings(max_examples=25, deadline=None, suppress_health_check=[HealthCheck.too_slow, HealthCheck.data_too_large])
@given(scenes(), st.integers(0, 2**32 - 1), st.floats(0.0, 0.3))
def test_progress_and_pointer_are_monotone_over_cycles(scene, seed, noise):
    planner, path, s, tile0 = scene
    rng = np.random.default_rng(seed)
    st_ = PlannerState()
    last_progress, last_pointer = -1.0, -1
    cells = tile0.data.tolist()
    scale = 0.25 if planner.params.vehicle.name == "warehouse_amr" else 1.0
    for cycle in range(30):
        tile = F.TileIn(tile0.data, s.x, s.y, tile0.resolution_m)  # the scene's cost pattern, vehicle-centred
        out, st_ = planner.step(st_, F.inputs(s, path, tile))
        assert st_.progress >= last_progress
        if st_.route_id:  # the pointer is only meaningful once a route is tracked
            assert st_.pointer >= last_pointer
            last_pointer = st_.pointer
        last_progress = st_.progress
        t = out.trajectory
        if t.source == "optimizer" and cycle % 3 == 0:
            check_feasible(planner, s, out, tile, cells)
        if st_.completed:
            break
        # Moved along the output (point 0), with lateral noise; a stop trajectory leaves it in place.
        off = rng.uniform(-noise, noise) * scale
        x, y, psi = t.x[0], t.y[0], t.psi[0]
        s = F.state(x - off * math.sin(psi), y + off * math.cos(psi), psi, t.v[0], t.delta[0])
