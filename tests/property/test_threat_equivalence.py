"""The threat core's compiled tile and vectorised corridor test against the plain numpy formulas they replaced.

The oracle below is the previous implementation, kept verbatim in meaning: the tile is
`StaticMap.window` of the static cost field (nearest raster cell at every tile cell centre, 1.0 off
the raster) with each finite disk stamped by numpy over its bounding box; the corridor test takes one
obstacle at a time. Hypothesis draws random worlds (circles and polygons, the raster at the tile's
resolution or another), tile sizes, inflations (0 included), vehicle poses near, on and beyond the
world's edge, and obstacles on, across and off the tile's edge. Tiles are equal bit for bit; findings
(ids, gaps, closing speeds) and assessments too on a straight corridor, and on an arc within 1e-12:
the kernel's atan2 is libm's, numpy's arctan2 a SIMD routine that differs from it in the last bit.
"""

from __future__ import annotations

import math

import numpy as np
import pytest
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from common.scenario import Circle, Polygon, World
from common.schemas import Header, Obstacle, VehicleState
from common.vehicle import VehicleProfile
from common.world import rasterize
from services.threat.core import ThreatCore, ThreatParams, ThreatState, TileSpec, cell_centre, cell_of, inflation_cost
from services.threat.core.assessment import Finding, dynamic_findings
from services.threat.core.tile import build_tile, static_cost_field
from services.threat.core.kernels import PREDICTION_STEP_S

VEHICLE = VehicleProfile(
    name="test", wheelbase_m=2.0, length_m=3.0, width_m=1.0, rear_overhang_m=0.5, track_m=0.8,
    max_steer_rad=0.5, max_steer_rate_radps=0.5, max_speed_mps=3.0, max_reverse_speed_mps=1.0,
    max_accel_mps2=1.0, comfort_decel_mps2=1.0, hard_decel_mps2=2.0,
)
BOUNDS = (-10.0, -8.0, 12.0, 9.0)


# --- the oracle: the numpy implementation the kernels replaced ----------------------


def oracle_stamp_disk(tile, spec, cx, cy, ox, oy, radius_m) -> None:
    reach = radius_m + spec.inflation_m
    r0, c0 = cell_of(spec, cx, cy, ox - reach, oy + reach)
    r1, c1 = cell_of(spec, cx, cy, ox + reach, oy - reach)
    r0, c0 = max(int(r0), 0), max(int(c0), 0)
    r1, c1 = min(int(r1) + 1, spec.rows), min(int(c1) + 1, spec.cols)
    if r0 >= r1 or c0 >= c1:
        return
    xs, ys = cell_centre(spec, cx, cy, np.arange(r0, r1)[:, None], np.arange(c0, c1)[None, :])
    d = np.hypot(xs - ox, ys - oy) - radius_m
    patch = tile[r0:r1, c0:c1]
    np.maximum(patch, inflation_cost(d, spec.inflation_m).astype(np.float32), out=patch)


def oracle_tile(static, static_cost, spec, cx, cy, obstacles) -> np.ndarray:
    tile = static.window(static_cost, cx, cy, spec.rows, spec.cols, spec.resolution_m, fill=1.0)
    for ob in obstacles:
        if math.isfinite(ob.x) and math.isfinite(ob.y) and math.isfinite(ob.radius_m):
            oracle_stamp_disk(tile, spec, cx, cy, ob.x, ob.y, ob.radius_m)
    return tile


def oracle_to_corridor(c, px, py):
    dx = np.asarray(px, dtype=float) - c.x
    dy = np.asarray(py, dtype=float) - c.y
    cos, sn = math.cos(c.psi), math.sin(c.psi)
    lx = cos * dx + sn * dy
    ly = -sn * dx + cos * dy
    if c.straight:
        return c.direction * lx, ly
    k = c.kappa
    sigma = np.arctan2(k * lx, 1.0 - k * ly) / k
    e = 1.0 / abs(k) - np.hypot(lx, ly - 1.0 / k)
    return c.direction * sigma, e


def oracle_findings(c, speed_mps, obstacles, params) -> list[Finding]:
    found = []
    for ob in obstacles:
        # Perceived, then every PREDICTION_STEP_S up to prediction_s (the last step cut to it).
        n = math.ceil(params.prediction_s / PREDICTION_STEP_S - 1e-9) if params.prediction_s > 0 else 0
        ts = np.minimum(np.arange(n + 1) * PREDICTION_STEP_S, params.prediction_s)
        xs, ys = ob.x + ob.vx * ts, ob.y + ob.vy * ts
        s, e = oracle_to_corridor(c, xs, ys)
        r = ob.radius_m
        along = (s + r >= c.lead_m) & (s - r <= c.lead_m + c.length_m)
        across = (e - r <= c.half_width_m) & (e + r >= -(c.half_width_m + c.outer_extra_m))
        inside = along & across
        if not inside.any():
            continue
        gaps = np.maximum(s - r - c.lead_m, 0.0)
        i = int(np.argmin(np.where(inside, gaps, np.inf)))
        base = c.psi + (math.pi if c.direction < 0 else 0.0)
        heading = float(base + c.kappa * c.direction * s[i])
        against = -(ob.vx * math.cos(heading) + ob.vy * math.sin(heading))
        found.append(Finding(ob.id, float(gaps[i]), abs(speed_mps) + against, static=False))
    return found


# --- strategies ----------------------------------------------------------------------

coord = st.floats(-14.0, 14.0, allow_nan=False)


@st.composite
def worlds(draw) -> World:
    circles = [Circle(x=draw(coord), y=draw(coord), radius_m=draw(st.floats(0.02, 2.0)))
               for _ in range(draw(st.integers(0, 4)))]
    polygons = []
    for _ in range(draw(st.integers(0, 3))):
        x, y = draw(coord), draw(coord)
        w, h = draw(st.floats(0.03, 5.0)), draw(st.floats(0.03, 5.0))
        polygons.append(Polygon(points=[(x, y), (x + w, y), (x + w, y + h), (x, y + h)]))
    return World(bounds=BOUNDS, circles=circles, polygons=polygons)


@st.composite
def obstacle_lists(draw, cx: float, cy: float, reach_m: float) -> list[Obstacle]:
    """Obstacles around (cx, cy): on the tile, across its edge and off it; some moving, some standing."""
    near = st.floats(-1.4 * reach_m, 1.4 * reach_m, allow_nan=False)
    speed = st.one_of(st.just(0.0), st.floats(-3.0, 3.0, allow_nan=False))
    return [
        Obstacle(id=f"o{i}", kind="pedestrian", x=cx + draw(near), y=cy + draw(near),
                 radius_m=draw(st.one_of(st.just(0.0), st.floats(0.0, 1.5))), vx=draw(speed), vy=draw(speed))
        for i in range(draw(st.integers(0, 12)))
    ]


@st.composite
def tile_cases(draw):
    res = draw(st.sampled_from([0.05, 0.1, 0.2, 0.25, 0.5]))
    spec = TileSpec(rows=draw(st.integers(16, 72)), cols=draw(st.integers(16, 72)), resolution_m=res,
                    inflation_m=draw(st.one_of(st.just(0.0), st.floats(0.01, 2.0))))
    raster_res = draw(st.sampled_from([res, res, 0.07, 0.3]))  # ThreatCore's own, or another one
    cx, cy = draw(coord), draw(coord)
    obstacles = draw(obstacle_lists(cx, cy, max(spec.rows, spec.cols) * res / 2))
    return draw(worlds()), spec, raster_res, cx, cy, obstacles


@settings(max_examples=150, deadline=None, suppress_health_check=[HealthCheck.too_slow])
@given(tile_cases())
def test_compiled_tile_equals_the_numpy_formulas(case):
    world, spec, raster_res, cx, cy, obstacles = case
    static = rasterize(world, raster_res)
    cost = static_cost_field(static, spec.inflation_m)
    got = build_tile(static, cost, spec, cx, cy, obstacles)
    want = oracle_tile(static, cost, spec, cx, cy, obstacles)
    assert got.dtype == np.float32 and got.shape == (spec.rows, spec.cols)
    np.testing.assert_array_equal(got, want)


@st.composite
def assessment_cases(draw):
    x, y = draw(st.floats(-5.0, 5.0)), draw(st.floats(-5.0, 5.0))
    state = VehicleState(header=Header(vehicle="t", seq=0, stamp_ns=0), x=x, y=y,
                         psi=draw(st.floats(-math.pi, math.pi)),
                         v=draw(st.one_of(st.just(0.0), st.floats(-1.0, 3.0))),
                         delta=draw(st.one_of(st.just(0.0), st.floats(-0.5, 0.5))))
    params = ThreatParams(prediction_s=draw(st.sampled_from([0.0, 0.5, 1.5])))
    return state, params, draw(obstacle_lists(x, y, 10.0)), draw(st.sampled_from([1, -1]))


@settings(max_examples=200, deadline=None)
@given(assessment_cases())
def test_vectorised_corridor_test_equals_one_obstacle_at_a_time(case):
    state, params, obstacles, last_direction = case
    core = ThreatCore.from_world(World(bounds=(-40.0, -40.0, 40.0, 40.0)), VEHICLE,
                                 TileSpec(rows=16, cols=16, resolution_m=0.5), params)
    direction = last_direction if abs(state.v) < params.stationary_speed_mps else (1 if state.v > 0 else -1)
    corridor = core.corridor(state, direction)
    got = dynamic_findings(corridor, state.v, obstacles, params)
    want = oracle_findings(corridor, state.v, obstacles, params)
    if corridor.straight:
        assert got == want
    else:  # numpy's arctan2 is a SIMD routine that differs from libm's (the kernel's) in the last bit now and then
        assert [(f.obstacle_id, f.static) for f in got] == [(f.obstacle_id, f.static) for f in want]
        for g, w in zip(got, want):
            assert g.gap_m == pytest.approx(w.gap_m, rel=1e-12, abs=1e-12)
            assert g.closing_mps == pytest.approx(w.closing_mps, rel=1e-12, abs=1e-12)
    result, _ = core.assess(ThreatState(direction=last_direction), state, obstacles, 0)
    assert (result.forward_distance_m is None) == (not want)
    if want:
        assert result.forward_distance_m == pytest.approx(min(f.gap_m for f in want), rel=1e-12, abs=1e-12)
