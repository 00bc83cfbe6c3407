"""Stage 6's route corridor (`route_kernels.hold_corridor`) against the scan it replaced, bit for bit.

The kernel reads the segment before a point's rollout step and the ray first, then stops walking the route
either way once a box round the rest of it is provably farther than the best so far; the oracle here is the
scan it replaced, compiled as it was (numba's libm hypot, which CPython's math.hypot differs from in the last
bit): every segment, in order, the first strictly least squared distance. Hypothesis draws the routes where
a skip could go wrong: zero-length segments and repeated points, hairpins and U-turns whose far segments come
back close, routes retraced exactly (ties between segments to the bit), grid routes and points (ties again),
far-off coordinates (rounding at scale), squares that underflow or overflow, routes of 0 to 3 segments,
and a few non-finite values.
"""

from __future__ import annotations

import math

import numba as nb
import numpy as np
from hypothesis import HealthCheck, given, settings
from hypothesis import strategies as st

from services.local_planner.core import route_kernels

SETTINGS = settings(max_examples=400, deadline=None, suppress_health_check=[HealthCheck.too_slow])
CLEAR, OTHER, OFF = 0, 1, 2


@nb.njit(cache=False)
def scan_distance(px, py, ref_x, ref_y, last):  # pragma: no cover - compiled
    """The replaced `_route_distance`: every segment of length in order, the first least d2, its hypot."""
    if last < 0:
        return math.hypot(px - ref_x[0], py - ref_y[0])
    best = np.inf
    ex = 0.0
    ey = 0.0
    for k in range(last + 1):
        ax = ref_x[k]
        ay = ref_y[k]
        dx = ref_x[k + 1] - ax
        dy = ref_y[k + 1] - ay
        seg2 = dx * dx + dy * dy
        if not seg2 > 0.0:
            continue
        num = (px - ax) * dx + (py - ay) * dy
        if not num > 0.0:
            t = 0.0
        elif k < last and num >= seg2:
            t = 1.0
        else:
            t = num / seg2
            t = t if t > 0.0 else 0.0
            if k < last and not t < 1.0:
                t = 1.0
        rx = px - (ax + t * dx)
        ry = py - (ay + t * dy)
        d2 = rx * rx + ry * ry
        if d2 < best:
            best = d2
            ex = rx
            ey = ry
    return math.hypot(ex, ey)


@nb.njit(cache=False)
def last_segment(ref_x, ref_y, n_horizon):  # pragma: no cover - compiled
    last = -1
    for k in range(n_horizon):
        dx = ref_x[k + 1] - ref_x[k]
        dy = ref_y[k + 1] - ref_y[k]
        if dx * dx + dy * dy > 0.0:
            last = k
    return last


@nb.njit(cache=False)
def scan_corridor(tx, ty, ref_x, ref_y, n_horizon, stride, corridor_m, slack_m, status, clear, off,
                  out_excursion):  # pragma: no cover - compiled
    """The replaced `hold_corridor`, line for line, on `scan_distance`."""
    h = n_horizon + 1
    stride = max(stride, 1)
    last = last_segment(ref_x, ref_y, n_horizon)
    bound = max(corridor_m, scan_distance(tx[0, 0], ty[0, 0], ref_x, ref_y, last) + slack_m)
    any_clear = False
    any_within = False
    least = np.inf
    for i in range(tx.shape[0]):
        if status[i] != clear:
            out_excursion[i] = np.nan
            continue
        e = -np.inf
        k = 0
        while True:
            d = scan_distance(tx[i, k], ty[i, k], ref_x, ref_y, last)
            if d > e:
                e = d
            if k == h - 1:
                break
            k = min(k + stride, h - 1)
        out_excursion[i] = e
        any_clear = True
        if e <= bound:
            any_within = True
        if e < least:
            least = e
    if any_clear and not any_within:
        bound = least + slack_m
    for i in range(tx.shape[0]):
        if status[i] == clear and out_excursion[i] > bound:
            status[i] = off
    return bound


def bits(a: np.ndarray) -> list[int]:
    return np.ascontiguousarray(a, dtype=np.float64).view(np.uint64).tolist()


@st.composite
def routes(draw):
    """(ref_x, ref_y, n_horizon, scale): the reference points 0..N_ref of one of the shapes the module docstring
    lists; a random offset moves some far from the origin."""
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    n = draw(st.sampled_from([0, 1, 2, 3, 4, 5, 8]) | st.integers(0, 120))
    shape = draw(st.sampled_from(["walk", "hairpin", "u_turn", "retraced", "grid", "still", "spiral"]))
    if shape == "walk":  # a meandering route, some steps zero, some repeated points
        step = np.where(rng.random(n) < 0.2, 0.0, rng.uniform(0.0, 0.4, n))
        heading = np.cumsum(rng.normal(0.0, draw(st.sampled_from([0.05, 0.3, 1.5])), n))
        x = np.concatenate(([0.0], np.cumsum(step * np.cos(heading))))
        y = np.concatenate(([0.0], np.cumsum(step * np.sin(heading))))
    elif shape == "hairpin":  # out and back along a parallel line a little apart (0 apart: on itself)
        gap = draw(st.sampled_from([0.0, 1e-12, 1e-3, 0.05, 0.5]))
        m = n // 2
        s = np.cumsum(rng.uniform(0.0, 0.3, n + 1)) - rng.uniform(0.0, 0.3)
        x = np.where(np.arange(n + 1) <= m, s, 2 * s[m] - s)
        y = np.where(np.arange(n + 1) <= m, 0.0, gap)
    elif shape == "u_turn":  # a half circle: the two legs' segments face each other across the diameter
        r = draw(st.sampled_from([0.05, 0.5, 2.0]))
        a = np.linspace(0.0, draw(st.sampled_from([math.pi, 1.5 * math.pi, 4 * math.pi])), n + 1)
        x, y = r * np.sin(a), r - r * np.cos(a)
    elif shape == "retraced":  # the same few points over and over: segments equal to the bit
        m = draw(st.integers(1, 4))
        base_x, base_y = rng.normal(0.0, 1.0, m + 1), rng.normal(0.0, 1.0, m + 1)
        cyc = np.concatenate((np.arange(m + 1), np.arange(m - 1, 0, -1))) if m > 1 else np.array([0, 1])
        idx = np.resize(cyc, n + 1)
        x, y = base_x[idx], base_y[idx]
    elif shape == "grid":  # integer points: exact arithmetic, many ties
        x = np.cumsum(rng.integers(-1, 2, n + 1)).astype(float)
        y = np.cumsum(rng.integers(-1, 2, n + 1)).astype(float)
    elif shape == "still":
        x, y = np.zeros(n + 1), np.zeros(n + 1)
    else:  # a tight spiral: many segments near every point
        a = np.linspace(0.0, 6 * math.pi, n + 1)
        x, y = 0.02 * a * np.cos(a), 0.02 * a * np.sin(a)
    offset = draw(st.sampled_from([0.0, 0.0, 13.7, -2.5e3, 4.2e6]))
    scale = draw(st.sampled_from([1.0] * 8 + [1e-160, 1e155]))  # squares that underflow to 0, overflow to inf
    x, y = (x + offset) * scale, (y - 0.5 * offset) * scale
    if n > 0 and draw(st.integers(0, 19)) == 0:  # a non-finite value the route should never hold
        (x if draw(st.booleans()) else y)[rng.integers(0, n + 1)] = draw(st.sampled_from([np.nan, np.inf, -np.inf]))
    extra = draw(st.integers(0, 3))  # reference points past N_ref, which the corridor does not read
    x = np.concatenate((x, x[-1] + rng.normal(0.0, 1.0, extra)))
    y = np.concatenate((y, y[-1] + rng.normal(0.0, 1.0, extra)))
    return np.ascontiguousarray(x), np.ascontiguousarray(y), n, scale


@st.composite
def corridor_cases(draw):
    """A route and rollouts near it: along it with noise, on its points (ties at the joints), on a grid
    (ties between segments) or anywhere; statuses, stride, corridor."""
    ref_x, ref_y, n, unit = draw(routes())
    rng = np.random.default_rng(draw(st.integers(0, 2**32 - 1)))
    n_c, n_steps = draw(st.integers(1, 12)), n + draw(st.integers(0, 4))
    finite = np.isfinite(ref_x[: n + 1]) & np.isfinite(ref_y[: n + 1])
    cx = np.where(finite, ref_x[: n + 1], 0.0)
    cy = np.where(finite, ref_y[: n + 1], 0.0)
    pick = rng.integers(0, n + 1, (n_c, n_steps + 1))
    how = draw(st.sampled_from(["near", "on", "grid", "far", "mixed"]))
    spread = draw(st.sampled_from([1e-9, 0.01, 0.3, 3.0])) * unit
    near_x, near_y = cx[pick] + rng.normal(0.0, spread, pick.shape), cy[pick] + rng.normal(0.0, spread, pick.shape)
    along = np.minimum(np.arange(n_steps + 1), n)  # the rollout's steps follow the route's
    track_x = cx[along] + np.cumsum(rng.normal(0.0, spread, pick.shape), axis=1)
    track_y = cy[along] + np.cumsum(rng.normal(0.0, spread, pick.shape), axis=1)
    grid_x = np.round(near_x / unit * 2.0) / 2.0 * unit
    grid_y = np.round(near_y / unit * 2.0) / 2.0 * unit
    far_x = cx.mean() + rng.normal(0.0, 50.0 * unit, pick.shape)
    far_y = cy.mean() + rng.normal(0.0, 50.0 * unit, pick.shape)
    options = {"near": (track_x, track_y), "on": (cx[pick], cy[pick]), "grid": (grid_x, grid_y), "far": (far_x, far_y)}
    if how == "mixed":
        choice = rng.integers(0, 4, pick.shape)
        stacked = [options[k] for k in ("near", "on", "grid", "far")]
        tx = np.choose(choice, [s[0] for s in stacked])
        ty = np.choose(choice, [s[1] for s in stacked])
    else:
        tx, ty = options[how]
    tx, ty = np.ascontiguousarray(tx, dtype=np.float64), np.ascontiguousarray(ty, dtype=np.float64)
    if draw(st.integers(0, 9)) == 0:
        tx[rng.integers(0, n_c), rng.integers(0, n_steps + 1)] = draw(st.sampled_from([np.nan, np.inf]))
    status = rng.choice([CLEAR, CLEAR, CLEAR, OTHER], n_c).astype(np.int64)
    stride = draw(st.sampled_from([0, 1, 2, 2, 3, 7]))
    corridor_m = draw(st.sampled_from([0.0, 0.1, 1.0, 3.0]))
    return tx, ty, ref_x, ref_y, n, stride, corridor_m, status


@SETTINGS
@given(corridor_cases())
def test_corridor_is_the_full_scan_to_the_bit(case):
    tx, ty, ref_x, ref_y, n, stride, corridor_m, status = case
    got_status, want_status = status.copy(), status.copy()
    got_exc, want_exc = np.empty(tx.shape[0]), np.empty(tx.shape[0])
    got = route_kernels.hold_corridor(tx, ty, ref_x, ref_y, n, stride, corridor_m, 0.05, got_status, CLEAR, OFF,
                                      got_exc)
    want = scan_corridor(tx, ty, ref_x, ref_y, n, stride, corridor_m, 0.05, want_status, CLEAR, OFF, want_exc)
    assert bits(np.array([got])) == bits(np.array([want]))
    assert bits(got_exc) == bits(want_exc)
    assert got_status.tolist() == want_status.tolist()


def one_point_rollouts(xs, ys, n_steps):
    """A rollout per point and step, the point at that step and NaN at every other (a NaN point is 0.0 from
    the route in both kernels, so each rollout's excursion is its one point's distance)."""
    tx = np.full((len(xs) * (n_steps + 1), n_steps + 1), np.nan)
    ty = np.full_like(tx, np.nan)
    for p, (x, y) in enumerate(zip(xs, ys)):
        for k in range(n_steps + 1):
            tx[p * (n_steps + 1) + k, k] = x
            ty[p * (n_steps + 1) + k, k] = y
    return tx, ty


@SETTINGS
@given(corridor_cases())
def test_every_point_at_every_step_is_the_full_scan_to_the_bit(case):
    """Each point read from every step's window, not only its own: a window far from the nearest segment
    costs time, never a bit."""
    tx, ty, ref_x, ref_y, n, _, _, _ = case
    points = list(zip(tx.ravel().tolist(), ty.ravel().tolist()))[:20]
    px, py = one_point_rollouts([p[0] for p in points], [p[1] for p in points], n)
    status = np.full(px.shape[0], CLEAR, np.int64)
    got_exc, want_exc = np.empty(px.shape[0]), np.empty(px.shape[0])
    route_kernels.hold_corridor(px, py, ref_x, ref_y, n, 1, 1.0, 0.05, status.copy(), CLEAR, OFF, got_exc)
    scan_corridor(px, py, ref_x, ref_y, n, 1, 1.0, 0.05, status.copy(), CLEAR, OFF, want_exc)
    assert bits(got_exc) == bits(want_exc)
    last = last_segment(ref_x, ref_y, n)
    for (x, y), e in zip(np.repeat(np.array(points), n + 1, axis=0).tolist(), got_exc.tolist()):
        d = scan_distance(x, y, ref_x, ref_y, last)
        if d == d:  # a NaN point's rollout is all NaN: no excursion of its own
            assert bits(np.array([e])) == bits(np.array([d]))


def test_a_hairpin_whose_far_leg_is_nearest_is_found():
    """A point at step 1 lies beside the way back (segment 14-15), far from its own step's window."""
    x = np.concatenate((np.arange(9) * 0.5, 4.0 - np.arange(1, 9) * 0.5))
    y = np.concatenate((np.zeros(9), np.full(8, 0.4)))
    tx, ty = one_point_rollouts([0.6], [0.39], 16)
    got = np.empty(tx.shape[0])
    route_kernels.hold_corridor(tx, ty, x, y, 16, 1, 3.0, 0.05, np.zeros(tx.shape[0], np.int64), CLEAR, OFF, got)
    assert abs(got[1] - 0.01) < 1e-12
    assert bits(got) == bits(np.full(17, scan_distance(0.6, 0.39, x, y, last_segment(x, y, 16))))
